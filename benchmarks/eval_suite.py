"""Wall time and throughput of an evaluation suite (default: ``standard``, 2 jobs).

Prints the suite's wall time against its budget (10 min for ``standard`` on the 2-core
machines), controller-steps/s of the evaluator, and the same measure of an anchor run in the
same process: SB3's ``evaluate_policy`` on a single env with a classical baseline (what a user
would write by hand; ``--repeats`` timed repeats after a warm-up, the suite itself runs once).
Exits with 1 when the suite overruns its budget. Usage:
``python benchmarks/eval_suite.py [--suite S] [--jobs J] [--seeds N] [--json PATH]``.
"""

from __future__ import annotations

import argparse
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import harness

import armbench  # noqa: F401
from armbench.baselines import make
from armbench.evaluate import evaluate

BUDGET_S = {"quick": 60.0, "standard": 600.0}
ANCHOR = "SB3 evaluate_policy (LQR, one env)"
EVALUATOR = "evaluator"


def anchor_call(episodes: int = 4) -> Callable[[], float]:
    """``evaluate_policy`` of LQR on KhanTracking-v0 over ``episodes``: returns the env steps."""
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    env = Monitor(gym.make("armbench/KhanTracking-v0"))
    policy = make("lqr", env)

    def call() -> float:
        _, lengths = evaluate_policy(policy, env, episodes, return_episode_rewards=True)
        return float(sum(lengths))  # type: ignore[arg-type]

    return call


def main(argv: list[str] | None = None) -> int:
    """Run the suite into a fresh directory and print the measurements."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    harness.add_common_args(p, repeats=1)
    p.add_argument("--suite", default="standard")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--seeds", type=int, help="seeds per case (default: the suite's)")
    p.add_argument("--controllers", help="comma-separated (default: all)")
    args = p.parse_args(argv)
    run = harness.Run(
        "armbench evaluation suite", {k: v for k, v in vars(args).items() if k != "json"}
    )
    run.print_header()
    [anchor] = run.add(harness.measure({ANCHOR: anchor_call()}, "steps/s", args.repeats)).values()
    results: list[Any] = []
    with tempfile.TemporaryDirectory() as tmp:
        kw: dict[str, Any] = {"suite_name": args.suite, "seeds": args.seeds, "jobs": args.jobs}
        kw["controllers"] = args.controllers.split(",") if args.controllers else None

        def suite() -> float:
            results.append(evaluate(out_dir=Path(tmp), **kw))
            return float(results[-1].controller_steps)

        calls = {EVALUATOR: suite}
        [evaluator] = run.add(harness.measure(calls, "steps/s", 1, warmup=0)).values()
    result, wall, budget = results[0], evaluator.wall_s[0], BUDGET_S.get(args.suite)
    print(
        f"suite {args.suite}: {len(result.units)} units, {len(result.rows)} rows, jobs {args.jobs}"
    )
    print(f"wall time {wall:.1f} s" + (f" (budget {budget:.0f} s)" if budget else ""))
    print(
        f"evaluator: {evaluator.best:,.0f} controller-steps/s ({result.controller_steps:,} steps)"
    )
    print(f"anchor, SB3 evaluate_policy (LQR, one env): {anchor.best:,.0f} steps/s")
    print(f"ratio evaluator / anchor: {run.ratio(EVALUATOR, ANCHOR):.1f}x")
    if budget is not None:
        detail = f"{wall:.1f} s of {budget:.0f} s"
        run.targets.append(
            harness.Target(f"suite {args.suite} within budget", budget / wall, 1.0, detail)
        )
        if wall > budget:
            print(f"OVER BUDGET: {wall:.1f} s > {budget:.0f} s")
    return run.finish(args.json, check=True)


if __name__ == "__main__":
    raise SystemExit(main())
