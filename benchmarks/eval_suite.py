"""Wall time and throughput of an evaluation suite (default: ``standard``, 2 jobs), against
named anchors measured in the same run.

Anchors:

- SB3's ``evaluate_policy`` on a single env with a classical baseline (what a user would write
  by hand; 10 episodes, the best of ``max(5, --repeats)`` timed repeats after a warm-up), in
  this process;
- the same anchor over 50 episodes, timed in the same rounds as the suite (anchor, then
  suite, ``--repeats`` times): on a machine whose speed drifts (a shared host) both see the
  same load, and each round gives its own ratio;
- with ``--against REF``: the same suite run by the code of git revision ``REF`` (a temporary
  ``git worktree``, the same virtual environment), so that a change of the evaluator is
  measured as a speed-up on the same machine under the same load.

The suite runs in a fresh Python process per measurement (this checkout's, and the
worktree's), each after an untimed warm-up on one small scenario that fills its numba cache,
so that neither side pays compilation. Prints the suite's wall time against its budget (10 min
for ``standard`` on the 2-core machines), controller-steps/s, the CPU seconds of the suite's
processes (median over the rounds; with ``--against``, of both), the ratios, and the targets:
evaluator >= 50x ``evaluate_policy``, and >= 4x ``REF`` with ``--against``. Exits with 1 when
the suite overruns its budget (the two ratio targets are printed, not enforced: they are the
standard suite's). Usage: ``python benchmarks/eval_suite.py [--suite S]
[--jobs J] [--seeds N] [--controllers A,B] [--against REF] [--json PATH]``.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import harness

import armbench

BUDGET_S = {"quick": 60.0, "standard": 600.0}
ANCHOR = "SB3 evaluate_policy (LQR, one env)"
INTERLEAVED = "SB3 evaluate_policy (LQR, one env), in the suite's rounds"
INTERLEAVED_EPISODES = 50  # about 2 s per sample
EVALUATOR = "evaluator"
ANCHOR_TARGET = 50.0  # evaluator / evaluate_policy (issue 12)
AGAINST_TARGET = 4.0  # evaluator / the same suite on the code of --against (issue 12)
ANCHOR_REPEATS = 5  # the anchor's timed repeats at least (about 0.5 s each)

#: Runs ``evaluate`` in a child process with the armbench of ``root`` and prints its counts.
CHILD = """
import json, sys, tempfile
root = sys.argv[1]
sys.path.insert(0, root)
import armbench
if not armbench.__file__.startswith(root):
    raise SystemExit(f"imported armbench from {armbench.__file__}, not from {root}")
from armbench.evaluate import evaluate
kw = json.loads(sys.argv[2])
with tempfile.TemporaryDirectory() as tmp:
    r = evaluate(out_dir=tmp, **kw)
print(json.dumps({"steps": r.controller_steps, "units": len(r.units), "rows": len(r.rows)}))
"""


def run_child(root: Path, kwargs: dict[str, Any]) -> dict[str, float]:
    """``evaluate(**kwargs)`` in a fresh process on the armbench at ``root``: its counts and
    ``cpu_s``, the CPU seconds (user + system) of the process and its workers.

    Raises
    ------
    RuntimeError
        The child failed (its stderr's tail is in the message).
    """
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    done = subprocess.run(
        [sys.executable, "-c", CHILD, str(root), json.dumps(kwargs)],
        capture_output=True,
        text=True,
        check=False,
    )
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise RuntimeError(f"the suite at {root} failed:\n{done.stderr[-2000:]}")
    counts = dict(json.loads(done.stdout.strip().splitlines()[-1]))
    # CPU seconds of the child and its workers (waited for): less sensitive than the wall
    # time to other tenants of a shared host, which take cores rather than cycles
    counts["cpu_s"] = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return counts


def suite_call(
    root: Path, kwargs: dict[str, Any], seen: list[dict[str, float]]
) -> Callable[[], float]:
    """A measurement entry: the suite on the armbench at ``root`` (after a warm-up on one
    small scenario); returns its controller steps and appends its counts to ``seen``."""
    scenarios = ["khan-quintic", "bhadra-step-q1", "marques-steps-stable", "marques-steps-inverted"]
    warm = {"scenarios": scenarios, "seeds": 1, "jobs": 1}  # a scenario of every headline task
    run_child(root, {**warm, "controllers": kwargs.get("controllers")})

    def call() -> float:
        seen.append(run_child(root, kwargs))
        return float(seen[-1]["steps"])

    return call


@contextmanager
def worktree(ref: str) -> Iterator[Path]:
    """A temporary detached ``git worktree`` of ``ref`` of this checkout (removed afterwards).

    Raises
    ------
    ValueError
        ``ref`` is not a revision of this repository.
    """
    repo = Path(armbench.__file__).resolve().parents[1]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "ref"
        made = subprocess.run(
            ["git", "-C", str(repo), "worktree", "add", "--detach", str(path), ref],
            capture_output=True,
            text=True,
            check=False,
        )
        if made.returncode != 0:
            raise ValueError(f"--against {ref!r}: cannot check it out: {made.stderr.strip()}")
        try:
            yield path
        finally:
            subprocess.run(
                ["git", "-C", str(repo), "worktree", "remove", "--force", str(path)],
                capture_output=True,
                check=False,
            )


def main(argv: list[str] | None = None) -> int:
    """Run the suite (and the anchors) and print the measurements."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    harness.add_common_args(p, repeats=1)
    p.add_argument("--suite", default="standard")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--seeds", type=int, help="seeds per case (default: the suite's)")
    p.add_argument("--controllers", help="comma-separated (default: all)")
    p.add_argument("--against", metavar="REF", help="also time the suite at git revision REF")
    args = p.parse_args(argv)
    run = harness.Run(
        "armbench evaluation suite", {k: v for k, v in vars(args).items() if k != "json"}
    )
    run.print_header()
    anchor_repeats = max(ANCHOR_REPEATS, args.repeats)  # a short measurement: best of several
    [anchor] = run.add(
        harness.measure(
            {ANCHOR: harness.evaluate_policy_call("armbench/KhanTracking-v0", 10)},
            "steps/s",
            anchor_repeats,
        )
    ).values()
    kwargs: dict[str, Any] = {"suite_name": args.suite, "seeds": args.seeds, "jobs": args.jobs}
    kwargs["controllers"] = args.controllers.split(",") if args.controllers else None
    here = Path(armbench.__file__).resolve().parents[1]
    counts: list[dict[str, float]] = []
    against: list[dict[str, float]] = []
    interleaved = harness.evaluate_policy_call("armbench/KhanTracking-v0", INTERLEAVED_EPISODES)
    interleaved()  # its warm-up
    with worktree(args.against) if args.against else _nothing() as ref_root:
        calls = {INTERLEAVED: interleaved, EVALUATOR: suite_call(here, kwargs, counts)}
        if ref_root is not None:
            calls[f"evaluator at {args.against}"] = suite_call(ref_root, kwargs, against)
        measured = run.add(harness.measure(calls, "steps/s", args.repeats, warmup=0))
    evaluator = measured[EVALUATOR]
    wall, budget = min(evaluator.wall_s), BUDGET_S.get(args.suite)
    c = counts[0]
    print(f"suite {args.suite}: {c['units']} units, {c['rows']} rows, jobs {args.jobs}")
    print(f"wall time {wall:.1f} s" + (f" (budget {budget:.0f} s)" if budget else ""))
    print(f"evaluator: {evaluator.best:,.0f} controller-steps/s ({c['steps']:,} steps)")
    cpu = statistics.median(x["cpu_s"] for x in counts)
    print(f"CPU time (the suite's processes, median of the rounds): {cpu:.1f} s")
    print(f"anchor, {ANCHOR}: {anchor.best:,.0f} steps/s")
    to_anchor = run.ratio(EVALUATOR, ANCHOR)
    print(f"ratio evaluator / anchor: {to_anchor:.1f}x")
    rounds = [e / a for e, a in zip(evaluator.samples, measured[INTERLEAVED].samples, strict=True)]
    same_rounds = statistics.median(rounds)  # each round's suite against its own anchor
    run.ratios[f"{EVALUATOR} / {INTERLEAVED}, median of the rounds"] = same_rounds
    print(
        f"ratio evaluator / anchor in the same rounds: median {same_rounds:.1f}x (per round: "
        + ", ".join(f"{r:.1f}x" for r in rounds)
        + ")"
    )
    run.targets.append(  # the targets are for the standard suite: informational here
        harness.Target("evaluator / evaluate_policy", to_anchor, ANCHOR_TARGET, stretch=True)
    )
    run.targets.append(
        harness.Target(
            "evaluator / evaluate_policy, median of the same-round ratios",
            same_rounds,
            ANCHOR_TARGET,
            stretch=True,
        )
    )
    if args.against:
        name = f"evaluator at {args.against}"
        old = measured[name]
        if against[0]["steps"] != c["steps"] or against[0]["rows"] != c["rows"]:
            print(f"note: {args.against} ran {against[0]} against {c} here")
        speedup = min(old.wall_s) / wall
        print(f"{args.against}: wall time {min(old.wall_s):.1f} s; speed-up {speedup:.2f}x")
        old_cpu = statistics.median(x["cpu_s"] for x in against)
        print(f"{args.against}: CPU time {old_cpu:.1f} s; {old_cpu / cpu:.2f}x this one's")
        run.targets.append(
            harness.Target(
                f"suite wall time, {args.against} / this", speedup, AGAINST_TARGET, stretch=True
            )
        )
    if budget is not None:
        detail = f"{wall:.1f} s of {budget:.0f} s"
        run.targets.append(
            harness.Target(f"suite {args.suite} within budget", budget / wall, 1.0, detail)
        )
        if wall > budget:
            print(f"OVER BUDGET: {wall:.1f} s > {budget:.0f} s")
    return run.finish(args.json, check=True)


@contextmanager
def _nothing() -> Iterator[None]:
    yield None


if __name__ == "__main__":
    raise SystemExit(main())
