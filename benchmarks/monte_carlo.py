"""A 1,000-seed Monte Carlo of ``marques-uncertainty`` for every classical controller.

Issue 12's target: every classical controller's 1,000 episodes (24 s at 1 ms each: 24 M
controller steps per controller) in under two minutes on the 2-core machines (``--jobs 2``).
Prints the wall time, each controller's share (its units' compute time), controller-steps/s,
and the ratio to an anchor measured in the same run: SB3's ``evaluate_policy`` of LQR on one
``MarquesStable-v0`` env (what a user would write by hand). ``mpc`` solves a QP per step and
is reported apart (``--with-mpc``): its 1,000 episodes are hours, not minutes. Usage:
``python benchmarks/monte_carlo.py [--seeds N] [--jobs J] [--with-mpc] [--json PATH]``.
"""

from __future__ import annotations

import argparse
import tempfile
from collections import defaultdict
from pathlib import Path
from typing import Any

import harness

import armbench  # noqa: F401
from armbench.evaluate import evaluate

SCENARIO = "marques-uncertainty"
#: the classical baselines that apply to the [Marques] arm, without the QP controllers
CLASSICAL = (
    "pd",
    "pid",
    "computed-torque",
    "lqr",
    "marques-hinf",
    "lqg-ltr",
    "hinf-loopshaping",
    "hinf-mixsyn",
)
BUDGET_S = 120.0
ANCHOR = "SB3 evaluate_policy (LQR, one MarquesStable-v0 env)"
MONTE_CARLO = "Monte Carlo"


def main(argv: list[str] | None = None) -> int:
    """Run the Monte Carlo and print the measurements."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    harness.add_common_args(p, repeats=1)
    p.add_argument("--seeds", type=int, default=1000, help="episodes per controller")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--with-mpc", action="store_true", help="add mpc (hours at 1,000 seeds)")
    args = p.parse_args(argv)
    controllers = [*CLASSICAL, "mpc"] if args.with_mpc else list(CLASSICAL)
    run = harness.Run("armbench Monte Carlo", {k: v for k, v in vars(args).items() if k != "json"})
    run.print_header()
    [anchor] = run.add(
        harness.measure(
            {ANCHOR: harness.evaluate_policy_call("armbench/MarquesStable-v0", 1)},
            "steps/s",
            args.repeats,
        )
    ).values()
    print(f"anchor, {ANCHOR}: {anchor.best:,.0f} steps/s")
    results: list[Any] = []
    with tempfile.TemporaryDirectory() as tmp:

        def monte_carlo() -> float:
            results.append(
                evaluate(
                    scenarios=[SCENARIO],
                    controllers=controllers,
                    seeds=args.seeds,
                    jobs=args.jobs,
                    out_dir=Path(tmp) / str(len(results)),
                    figures=False,
                )
            )
            return float(results[-1].controller_steps)

        calls = {MONTE_CARLO: monte_carlo}
        [mc] = run.add(harness.measure(calls, "steps/s", args.repeats, warmup=0)).values()
    result = results[0]
    compute: dict[str, float] = defaultdict(float)
    for unit in result.units:
        compute[unit.key.split("__")[0]] += unit.wall_time_s
    rows = [[name, f"{seconds:.1f}"] for name, seconds in sorted(compute.items())]
    print(harness.format_table(["controller", "compute [s]"], rows))
    wall = min(mc.wall_s)
    print(f"{args.seeds} seeds x {len(controllers)} controllers: wall time {wall:.1f} s")
    print(f"Monte Carlo: {mc.best:,.0f} controller-steps/s ({result.controller_steps:,} steps)")
    print(f"ratio Monte Carlo / anchor: {run.ratio(MONTE_CARLO, ANCHOR):.1f}x")
    run.targets.append(
        harness.Target(
            f"{args.seeds} seeds of {SCENARIO} within {BUDGET_S:.0f} s",
            BUDGET_S / wall,
            1.0,
            f"{wall:.1f} s",
        )
    )
    return run.finish(args.json, check=False)


if __name__ == "__main__":
    raise SystemExit(main())
