"""Wall time and throughput of an evaluation suite (default: ``standard``, 2 jobs).

Prints the suite's wall time against its budget (10 min for ``standard`` on the 2-core
machines), controller-steps/s of the evaluator, and the same measure of an anchor run in the
same process: SB3's ``evaluate_policy`` on a single env with a classical baseline (what a user
would write by hand). Exits with 1 when the suite overruns its budget. Usage:
``python benchmarks/eval_suite.py [--suite S] [--jobs J] [--seeds N]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import gymnasium as gym

import armbench  # noqa: F401
from armbench.baselines import make
from armbench.evaluate import evaluate

BUDGET_S = {"quick": 60.0, "standard": 600.0}


def anchor_steps_per_second(episodes: int = 4) -> float:
    """``evaluate_policy`` of LQR on KhanTracking-v0: env steps per second."""
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    env = Monitor(gym.make("armbench/KhanTracking-v0"))
    policy = make("lqr", env)
    evaluate_policy(policy, env, n_eval_episodes=1)  # warm-up
    t0 = time.perf_counter()
    _, lengths = evaluate_policy(policy, env, n_eval_episodes=episodes, return_episode_rewards=True)
    return float(sum(lengths)) / (time.perf_counter() - t0)  # type: ignore[arg-type]


def main(argv: list[str] | None = None) -> int:
    """Run the suite into a fresh directory and print the measurements."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--suite", default="standard")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--seeds", type=int, help="seeds per case (default: the suite's)")
    p.add_argument("--controllers", help="comma-separated (default: all)")
    args = p.parse_args(argv)
    anchor = anchor_steps_per_second()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        result = evaluate(
            suite_name=args.suite,
            seeds=args.seeds,
            jobs=args.jobs,
            out_dir=Path(tmp),
            controllers=args.controllers.split(",") if args.controllers else None,
        )
        wall = time.perf_counter() - t0
    rate = result.controller_steps / wall
    budget = BUDGET_S.get(args.suite)
    print(
        f"suite {args.suite}: {len(result.units)} units, {len(result.rows)} rows, jobs {args.jobs}"
    )
    print(f"wall time {wall:.1f} s" + (f" (budget {budget:.0f} s)" if budget else ""))
    print(f"evaluator: {rate:,.0f} controller-steps/s ({result.controller_steps:,} steps)")
    print(f"anchor, SB3 evaluate_policy (LQR, one env): {anchor:,.0f} steps/s")
    print(f"ratio evaluator / anchor: {rate / anchor:.1f}x")
    if budget is not None and wall > budget:
        print(f"OVER BUDGET: {wall:.1f} s > {budget:.0f} s")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
