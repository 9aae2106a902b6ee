"""Regenerate the submission bundle of every shipped controller on the standard suite.

Usage (from the repository root)::

    python scripts/make_shipped_bundle.py [--out docs/shipped-bundle] [--results DIR] [--jobs N]
        [--traces] [--folder]

Every classical baseline (``nmpc`` only when named, as ``armbench evaluate`` does) and every
shipped agent, all generations (``agents-all``: the v0 agents stay next to their successors),
on the ``standard`` suite at its seeds. The bundle is kept small: the units without their
first-seed traces and the report's figures without the per-case response figures and the cost
heatmap (the docs' leaderboard shows the tables and the Pareto plots); ``--traces`` keeps
them. It is written as
``OUT.zip`` with LZMA compression (the file the repository holds); ``--folder`` keeps the
folder instead. ``--results`` evaluates into a results folder whose finished units are reused
(an interrupted run resumes). The documentation build (``docs/conf.py``) turns the bundle
into the site's leaderboard pages; ``armbench verify docs/shipped-bundle.zip`` re-executes it.
The sizes and times it took are in docs/guide/bundles.md.
"""

from __future__ import annotations

import argparse
import shlex
import shutil
import time
from pathlib import Path

from armbench.evaluate.bundles.bundle import make_bundle, slim_bundle
from armbench.evaluate.bundles.bundlefiles import write_zip
from armbench.evaluate.run.controllers import shipped_controllers

ROOT = Path(__file__).resolve().parents[1]
#: what the shipped bundle leaves out: the per-case response and robustness figures and the
#: cost heatmap (1 MB at 29 controllers x 80 cases); the site shows tables and Pareto plots
SLIM_DROP = ("figures/response_*.png", "figures/robustness_*.png", "figures/cost_heatmap.png")


def main(argv: list[str] | None = None) -> int:
    """Write the bundle; print its size and the time it took."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "shipped-bundle")
    parser.add_argument("--results", type=Path, help="results folder to evaluate into (reused)")
    parser.add_argument("--jobs", type=int, help="worker processes (default: CPU count)")
    parser.add_argument("--traces", action="store_true", help="keep traces and response figures")
    parser.add_argument("--folder", action="store_true", help="keep the folder, not OUT.zip")
    args = parser.parse_args(argv)
    archive = args.out.with_suffix(".zip")
    for old in (args.out, archive):
        if old.is_dir():
            shutil.rmtree(old)
        elif old.exists():
            old.unlink()
    start = time.perf_counter()
    made = make_bundle(
        args.out,
        controllers=shipped_controllers(),
        suite_name="standard",
        results_dir=args.results,
        jobs=args.jobs,
        traces=args.traces,
        command=shlex.join(["python", "scripts/make_shipped_bundle.py", *(argv or [])]),
    )
    if not args.traces:
        slim_bundle(args.out, drop=SLIM_DROP)
    size = sum(p.stat().st_size for p in args.out.rglob("*") if p.is_file())
    where = args.out
    if not args.folder:
        where = write_zip(args.out, archive, method="lzma")
        print(f"{args.out}: {size / 1e6:.2f} MB as a folder")
        shutil.rmtree(args.out)
        size = where.stat().st_size
    print(
        f"{where}: {made.units} units, {size / 1e6:.2f} MB, "
        f"{time.perf_counter() - start:.0f} s; verify: armbench verify {where}"
    )
    return 0


if __name__ == "__main__":
    import sys

    raise SystemExit(main(sys.argv[1:]))
