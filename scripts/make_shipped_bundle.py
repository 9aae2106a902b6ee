"""Regenerate the submission bundle of every shipped controller on the standard suite.

Usage (from the repository root)::

    python scripts/make_shipped_bundle.py [--out docs/shipped-bundle] [--results DIR] [--jobs N]
        [--traces] [--zip]

Every classical baseline (``nmpc`` only when named, as ``armbench evaluate`` does) and every
shipped agent, on the ``standard`` suite at its seeds. The bundle is kept small: the units
without their first-seed traces and the report's figures without the per-case response
figures (the docs' leaderboard shows the Pareto plots); ``--traces`` keeps both. ``--results``
evaluates into a results folder whose finished units are reused (an interrupted run resumes).
The documentation build (``docs/conf.py``) turns the bundle (the folder, or ``--zip``'s
``docs/shipped-bundle.zip``) into the site's leaderboard pages. Measured on 2 shared cores:
848 units, 33 min; 51 MB as a folder, 7.1 MB zipped (94 MB with ``--traces``).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

from armbench.evaluate.bundle import make_bundle, slim_bundle
from armbench.evaluate.bundlefiles import write_zip

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    """Write the bundle; print its size and the time it took."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "shipped-bundle")
    parser.add_argument("--results", type=Path, help="results folder to evaluate into (reused)")
    parser.add_argument("--jobs", type=int, help="worker processes (default: CPU count)")
    parser.add_argument("--traces", action="store_true", help="keep traces and response figures")
    parser.add_argument(
        "--zip", action="store_true", help="keep only OUT.zip (what the docs build also reads)"
    )
    args = parser.parse_args(argv)
    if args.out.exists():
        shutil.rmtree(args.out)
    start = time.perf_counter()
    made = make_bundle(
        args.out,
        suite_name="standard",
        results_dir=args.results,
        jobs=args.jobs,
        traces=args.traces,
        command="python scripts/make_shipped_bundle.py " + " ".join(sys.argv[1:]),
    )
    if not args.traces:
        slim_bundle(args.out, drop=("figures/response_*.png", "figures/robustness_*.png"))
    size = sum(p.stat().st_size for p in args.out.rglob("*") if p.is_file())
    where = args.out
    if args.zip:
        where = write_zip(args.out, args.out.with_suffix(".zip"))
        shutil.rmtree(args.out)
        size = where.stat().st_size
    print(
        f"{where}: {made.units} units, {size / 1e6:.2f} MB, "
        f"{time.perf_counter() - start:.0f} s; verify: armbench verify {where}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
