"""What ``armbench evaluate --video`` adds to a suite's wall time (default: ``quick``, 2 jobs).

Runs the suite once without videos into a fresh directory, then the same command with
``video=True`` (every unit is reused, so the second run's extra time is the videos' cost) and
prints both wall times, the frames drawn and the panels per second. The three runs depend on
each other (the reruns reuse the first run's units), so each is timed once, in order. Usage:
``python benchmarks/video_cost.py [--suite S] [--jobs J] [--seeds N] [--json PATH]``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path
from typing import Any

import harness

from armbench.evaluate import evaluate


def main(argv: list[str] | None = None) -> int:
    """Run the suite three times into one directory and print the measurements."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    harness.add_common_args(p, repeats=None)
    p.add_argument("--suite", default="quick")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--seeds", type=int, help="seeds per case (default: the suite's)")
    args = p.parse_args(argv)
    run = harness.Run("armbench video cost", {k: v for k, v in vars(args).items() if k != "json"})
    run.print_header()
    results: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        kw: dict[str, Any] = {"suite_name": args.suite, "seeds": args.seeds, "jobs": args.jobs}

        def timed_evaluate(name: str, video: bool) -> None:
            def call() -> None:
                results[name] = evaluate(out_dir=tmp, video=video, **kw)

            run.add(harness.measure({name: call}, "s", repeats=1, warmup=0))

        timed_evaluate("evaluate", video=False)
        timed_evaluate("rerun", video=False)
        timed_evaluate("rerun with --video", video=True)
        meta = json.loads((Path(tmp) / "run.json").read_text())
    again, with_video = results["rerun"], results["rerun with --video"]
    if not again.reused == with_video.reused == len(with_video.units):
        raise RuntimeError(
            f"the reruns should reuse all {len(with_video.units)} units, reused "
            f"{again.reused} and {with_video.reused}: the video cost would include evaluation"
        )
    plain, reused, video = (run.measurements[n].best for n in results)
    frames = sum(v["frames"] for v in meta["videos"])
    panels = sum(v["frames"] * len(v["controllers"]) for v in meta["videos"])
    extra = video - reused
    print(
        f"suite {args.suite}, {args.jobs} jobs: evaluate {plain:.1f} s; rerun (all units "
        f"reused) {reused:.1f} s; rerun with --video {video:.1f} s, so the videos cost "
        f"{extra:.1f} s ({extra / plain:.0%} of the evaluation) for {len(meta['videos'])} "
        f"videos, {frames} frames, {panels} panels ({panels / max(extra, 1e-9):.0f} panels/s)"
    )
    return run.finish(args.json)


if __name__ == "__main__":
    raise SystemExit(main())
