"""Judge the training seeds of a residual agent against its base and ship the median seed.

``python scripts/ship_residual.py RUN_DIR [RUN_DIR ...] [--dry-run]``: the runs of one task and
base (``armbench train --residual BASE``, one per seed). Every seed's best evaluated agent
(``agent-best/``) and the base run the task's standard-suite cases on the same seeds
(:func:`armbench.evaluate.evaluate`); each seed gets the verdicts of
:mod:`armbench.evaluate.shipping.residual_verdicts`. The median seed by robustness IQM ratio
ships as ``armbench/agents/pretrained/<algo>-<task>-residual/`` with ``card.md`` showing every seed;
``--dry-run`` prints the card without shipping. ``--work DIR`` keeps the evaluation (resumable);
``--notes FILE`` adds a "What was tried" section (the variants that did not ship, with numbers).
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import tempfile
from pathlib import Path

from armbench.agents import pretrained_dir
from armbench.agents.artifact import read_agent, write_agent
from armbench.evaluate import evaluate
from armbench.evaluate.run.controllers import resolve
from armbench.evaluate.shipping.residual_cards import SeedVerdict, residual_card
from armbench.evaluate.shipping.residual_verdicts import residual_verdict, tangent_radius
from armbench.evaluate.spec.scenarios import SUITES, get_scenario


def train_command(run: Path) -> str:
    """The ``armbench train`` command of a residual run (from its ``config.json``)."""
    cfg = json.loads((run / "config.json").read_text())
    c = cfg["config"]
    mask = ",".join(c["residual"].get("masked_inputs") or ()) or '""'
    return (
        f"armbench train --algo {c['algo']} --task {c['task']} --residual "
        f"{c['residual']['base']} --residual-fraction {c['residual']['fraction']:g} "
        f"--residual-mask {mask} --seed {c['seed']} --timesteps {cfg['timesteps']} "
        f"--eval-freq {c['eval_freq']}"
        + "".join(f" --hyperparams {k}={v}" for k, v in sorted(c.get("overrides", {}).items()))
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--dry-run", action="store_true")
    parser.add_argument("--work", type=Path)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument(
        "--notes", type=Path, help="markdown of what was tried, for the card's own section"
    )
    args = parser.parse_args()
    metas = [read_agent(run / "agent-best")[0] for run in args.runs]
    task, base = metas[0]["task"], metas[0]["residual"]["base"]
    if any(m["task"] != task or m["residual"]["base"] != base for m in metas):
        raise SystemExit("the runs must be of one task and one base")
    names, seeds_n = SUITES["standard"]
    scenarios = [n for n in names if get_scenario(n).task == task]
    controllers = [(base, base)] + [
        (f"seed{m['seed']}", str((run / "agent-best").resolve()))
        for m, run in zip(metas, args.runs, strict=True)
    ]
    work = args.work or Path(tempfile.mkdtemp(prefix="ship-residual-"))
    result = evaluate(
        scenarios=scenarios,
        controllers=controllers,
        seeds=seeds_n,
        out_dir=work,
        jobs=args.jobs,
        figures=False,
    )
    rows = result.rows
    base_radius = tangent_radius(resolve(base).build, task)
    verdicts = []
    for m, run in zip(metas, args.runs, strict=True):
        label = f"seed{m['seed']}"
        radius = tangent_radius(resolve(str(run / "agent-best")).build, task)
        cfg = json.loads((run / "config.json").read_text())
        verdicts.append(
            SeedVerdict(
                int(m["seed"]),
                int(m.get("timesteps", cfg["timesteps"])),
                float(cfg["wall_time_s"]),
                residual_verdict(rows, label, base, task, radius, base_radius),
                train_command(run),
            )
        )
    ranked = sorted(verdicts, key=lambda s: _robust_ratio(s))
    shipped = ranked[(len(ranked) - 1) // 2]
    cases = sorted(
        {r["scenario"] for r in rows if r["controller"] == base and r["seed"] is not None}
    )
    name = f"{metas[0]['algo']}-{task}-residual"
    meta = next(m for m in metas if int(m["seed"]) == shipped.seed)
    card = residual_card(name, meta, verdicts, shipped, rows, cases, seeds_n)
    if args.notes is not None:
        head, _, tail = card.partition("## Reproduce")
        card = f"{head}## What was tried\n\n{args.notes.read_text().strip()}\n\n## Reproduce{tail}"
    print(card)
    if args.dry_run:
        return
    run = args.runs[[int(m["seed"]) for m in metas].index(shipped.seed)]
    meta, layers = read_agent(run / "agent-best")
    meta = {k: v for k, v in meta.items() if k not in ("format_version", "layers")}
    meta["name"] = name
    out = pretrained_dir() / name
    if out.exists():
        shutil.rmtree(out)
    write_agent(out, meta, layers)
    (out / "card.md").write_text(card)
    print(f"shipped seed {shipped.seed} as {out}")


def _robust_ratio(s: SeedVerdict) -> float:
    c = s.verdict.categories.get("robustness")
    return math.inf if c is None or math.isnan(c.iqm_ratio) else c.iqm_ratio


if __name__ == "__main__":
    main()
