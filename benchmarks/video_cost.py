"""What ``armbench evaluate --video`` adds to a suite's wall time (default: ``quick``, 2 jobs).

Runs the suite once without videos into a fresh directory, then the same command with
``video=True`` (every unit is reused, so the second run's extra time is the videos' cost) and
prints both wall times, the frames drawn and the panels per second. Usage:
``python benchmarks/video_cost.py [--suite S] [--jobs J] [--seeds N]``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from armbench.evaluate import evaluate


def main(argv: list[str] | None = None) -> int:
    """Run the suite twice into one directory and print the measurements."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--suite", default="quick")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--seeds", type=int, help="seeds per case (default: the suite's)")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        kw = {"suite_name": args.suite, "seeds": args.seeds, "jobs": args.jobs, "out_dir": tmp}
        t0 = time.perf_counter()
        evaluate(**kw)  # type: ignore[arg-type]
        plain = time.perf_counter() - t0
        t0 = time.perf_counter()
        again = evaluate(**kw)  # type: ignore[arg-type]
        reused = time.perf_counter() - t0
        t0 = time.perf_counter()
        with_video = evaluate(video=True, **kw)  # type: ignore[arg-type]
        video = time.perf_counter() - t0
        meta = json.loads((Path(tmp) / "run.json").read_text())
    assert again.reused == with_video.reused == len(with_video.units)
    frames = sum(v["frames"] for v in meta["videos"])
    panels = sum(v["frames"] * len(v["controllers"]) for v in meta["videos"])
    extra = video - reused
    print(
        f"suite {args.suite}, {args.jobs} jobs: evaluate {plain:.1f} s; rerun (all units "
        f"reused) {reused:.1f} s; rerun with --video {video:.1f} s, so the videos cost "
        f"{extra:.1f} s ({extra / plain:.0%} of the evaluation) for {len(meta['videos'])} "
        f"videos, {frames} frames, {panels} panels ({panels / max(extra, 1e-9):.0f} panels/s)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
