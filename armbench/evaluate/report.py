"""The comparison report: a markdown leaderboard, per-scenario tables and PNG figures.

Built only from stored results (``results.json`` and the unit files' traces), so
``armbench report DIR`` rebuilds exactly what ``armbench evaluate`` wrote.
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from armbench.envs.signals import Disturbance
from armbench.evaluate.results import (
    CellStats,
    cell_stats,
    index,
    linear_values,
    sweep_stats,
    wilson,
)
from armbench.evaluate.runner import Row, write_atomic
from armbench.evaluate.scenarios import SCENARIOS
from armbench.evaluate.timing import decision_time_markdown, decision_times

CATEGORIES = ("tracking", "disturbance", "robustness")
_ROBUST_TAGS = {"noise", "delay", "saturation", "sweep", "held-out"}
LINEAR_COLUMNS = (
    ("gain_margin_db", "GM [dB]"),
    ("phase_margin_deg", "PM [deg]"),
    ("disk_margin", "disk margin"),
    ("peak_sensitivity_db", "peak \\|S\\| [dB]"),
    ("spectral_radius", "spectral radius"),
    ("fragility_stable_fraction", "stable at 1 % coefficient perturbation"),
)


def task_of(label: str) -> str:
    """The registered task a scenario label runs on (``?`` for an unknown scenario)."""
    scenario = SCENARIOS.get(label.partition("/")[0])
    return scenario.task if scenario is not None else "?"


def category(label: str) -> str:
    """``tracking``, ``disturbance``, ``robustness`` or ``linear`` for a scenario label."""
    base, _, case_label = label.partition("/")
    scenario = SCENARIOS.get(base)
    if scenario is None:
        return "tracking"
    if scenario.kind == "linear":
        return "linear"
    if _ROBUST_TAGS & set(scenario.tags):
        return "robustness"
    case = next((c for c in scenario.cases if c.label == case_label), scenario.cases[0])
    cfg = scenario.config(case)
    return "disturbance" if cfg.disturbance != Disturbance() else "tracking"


@dataclass(frozen=True)
class Leader:
    """One leaderboard line."""

    controller: str
    cases: int
    episodes: int
    successes: int
    diverged: int
    errors: int
    mean_rank: float
    by_category: dict[str, tuple[int, int]]  # successes, episodes


def _fmt(x: float, digits: int = 3) -> str:
    if isinstance(x, float) and math.isnan(x):
        return "–"
    if isinstance(x, float) and math.isinf(x):
        return "∞" if x > 0 else "-∞"
    return f"{x:.{digits}g}"


def _pct(successes: int, n: int) -> str:
    if n == 0:
        return "–"
    lo, hi = wilson(successes, n)
    return f"{100 * successes / n:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]"


def leaderboard(rows: Sequence[Row]) -> list[Leader]:
    """Leaderboard lines, best first (success rate, then mean cost rank)."""
    cells = {k: cell_stats(v) for k, v in index(rows).items() if category(k[1]) != "linear"}
    by_case: dict[str, list[tuple[str, CellStats]]] = defaultdict(list)
    for (ctrl, label), st in cells.items():
        by_case[label].append((ctrl, st))
    ranks: dict[str, list[float]] = defaultdict(list)
    for entries in by_case.values():
        keys = [_cost_key(st) for _, st in entries]
        for ctrl, key in zip((c for c, _ in entries), keys, strict=True):
            better = sum(k < key for k in keys)
            ties = sum(k == key for k in keys)
            ranks[ctrl].append(better + (ties + 1) / 2)  # tied controllers share the mean rank
    leaders = []
    for ctrl in sorted({c for c, _ in cells}):
        mine = [(label, st) for (c, label), st in cells.items() if c == ctrl]
        cats: dict[str, tuple[int, int]] = {}
        for cat in CATEGORIES:
            sel = [st for label, st in mine if category(label) == cat]
            cats[cat] = (sum(s.successes for s in sel), sum(s.episodes for s in sel))
        leaders.append(
            Leader(
                ctrl,
                len(mine),
                sum(s.episodes for _, s in mine),
                sum(s.successes for _, s in mine),
                sum(s.diverged for _, s in mine),
                sum(s.errors for _, s in mine),
                float(np.mean(ranks[ctrl])) if ranks[ctrl] else math.nan,
                cats,
            )
        )
    return sorted(leaders, key=lambda x: (-x.successes / max(x.episodes, 1), x.mean_rank))


def _cost_key(st: CellStats) -> tuple[float, float]:
    """Rank: higher success rate first, then lower mean cost (lost or failed: inf)."""
    cost = st.cost_mean if not math.isnan(st.cost_mean) else math.inf
    return (-st.success_rate if math.isfinite(st.success_rate) else 0.0, cost)


def leaderboards_by_task(rows: Sequence[Row]) -> str:
    """One leaderboard per task: every controller there ran on the same cases and seeds."""
    tasks = sorted({task_of(r["scenario"]) for r in rows if category(r["scenario"]) != "linear"})
    parts = []
    for task in tasks:
        sel = [r for r in rows if task_of(r["scenario"]) == task]
        parts += [f"### {task}", "", leaderboard_markdown(sel), ""]
    return "\n".join(parts).rstrip()


def leaderboard_markdown(rows: Sequence[Row]) -> str:
    """The leaderboard as a markdown table."""
    lines = [
        "| controller | cases | episodes | success [95 % CI] | diverged | errors | mean rank "
        "| tracking | disturbance | robustness |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for ld in leaderboard(rows):
        cats = " | ".join(_pct(*ld.by_category[c]) for c in CATEGORIES)
        lines.append(
            f"| {ld.controller} | {ld.cases} | {ld.episodes} | {_pct(ld.successes, ld.episodes)} "
            f"| {ld.diverged} | {ld.errors} | {_fmt(ld.mean_rank)} | {cats} |"
        )
    return "\n".join(lines)


def _scenario_tables(rows: Sequence[Row]) -> list[str]:
    groups = index(rows)
    labels = sorted({label for _, label in groups if category(label) != "linear"})
    out = []
    for label in labels:
        base = label.partition("/")[0]
        desc = SCENARIOS[base].description if base in SCENARIOS else ""
        out += [
            f"### {label}",
            "",
            desc,
            "",
            "| controller | success | lost | cost [95 % CI] | IAE | overshoot % | settling s | "
            "ss error | peak input | saturated | input TV/s | dist. error RMS | recovery s |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        ]
        entries = [(c, cell_stats(v)) for (c, lb), v in groups.items() if lb == label]
        for ctrl, st in sorted(entries, key=lambda e: (_cost_key(e[1]), e[0])):
            m = st.metrics
            out.append(
                f"| {ctrl} | {st.successes}/{st.episodes} | {st.diverged} | {_fmt(st.cost_mean)} "
                f"[{_fmt(st.cost_ci[0])}, {_fmt(st.cost_ci[1])}] "
                + " ".join(
                    f"| {_fmt(m.get(k, math.nan))}"
                    for k in (
                        "iae",
                        "overshoot_pct",
                        "settling_time_s",
                        "steady_state_error",
                        "peak_input",
                        "saturated_fraction",
                        "input_variation_per_s",
                        "disturbance_error_rms",
                        "recovery_time_s",
                    )
                )
                + " |"
            )
        out.append("")
    return out


def _linear_tables(rows: Sequence[Row]) -> list[str]:
    groups = index(rows)
    labels = sorted({label for _, label in groups if category(label) == "linear"})
    out = []
    for label in labels:
        out += [
            f"### {label}",
            "",
            "| controller | " + " | ".join(h for _, h in LINEAR_COLUMNS) + " |",
            "|---|" + "---:|" * len(LINEAR_COLUMNS),
        ]
        for (ctrl, lb), grp in sorted(groups.items()):
            if lb != label:
                continue
            vals = linear_values(grp)
            if vals.get("error") == 1.0:
                out.append(f"| {ctrl} | " + " | ".join("error" for _ in LINEAR_COLUMNS) + " |")
                continue
            cells = " | ".join(_fmt(vals.get(k, math.nan)) for k, _ in LINEAR_COLUMNS)
            out.append(f"| {ctrl} | {cells} |")
        out.append("")
    return out


def _sweep_tables(rows: Sequence[Row]) -> list[str]:
    groups = index(rows)
    out = []
    for name, scenario in SCENARIOS.items():
        if "sweep" not in scenario.tags and "held-out" not in scenario.tags:
            continue
        labels = scenario.case_names()
        ctrls = sorted({c for c, lb in groups if lb in labels})
        if not ctrls:
            continue
        nominal = (
            scenario.label(next(c for c in scenario.cases if c.label == scenario.nominal_case))
            if scenario.nominal_case
            else None
        )
        out += [
            f"### {name}",
            "",
            scenario.description
            + (f" (cost relative to the nominal case {scenario.nominal_case})" if nominal else ""),
            "",
            "| controller | "
            + " | ".join(lb.partition("/")[2] or lb for lb in labels)
            + " | success [95 % CI] | worst cost | CVaR10 cost [95 % CI] |",
            "|---|" + "---:|" * (len(labels) + 3),
        ]
        for ctrl in ctrls:
            cells, costs, succ, eps = [], {}, 0, 0
            nominal_rows = groups.get((ctrl, nominal)) if nominal else None
            base = cell_stats(nominal_rows).cost_mean if nominal_rows else math.nan
            for lb in labels:
                grp = groups.get((ctrl, lb))
                if grp is None:
                    cells.append("–")
                    continue
                st = cell_stats(grp)
                succ, eps = succ + st.successes, eps + st.episodes
                cost = (
                    f"{_fmt(st.cost_mean / base)}x"
                    if nominal and math.isfinite(base) and base > 0
                    else _fmt(st.cost_mean)
                )
                cells.append(f"{st.successes}/{st.episodes}, {cost}")
                costs[lb] = {
                    int(r["seed"]): float(r["value"])
                    for r in grp
                    if r["metric"] == "cost" and r["seed"] is not None
                }
            ss = sweep_stats(costs)
            out.append(
                f"| {ctrl} | {' | '.join(cells)} | {_pct(succ, eps)} | {_fmt(ss['worst_cost'])} "
                f"| {_fmt(ss['cvar10_cost'])} [{_fmt(ss['cvar10_ci_low'])}, "
                f"{_fmt(ss['cvar10_ci_high'])}] |"
            )
        out.append("")
    return out


def build_report(out_dir: Path, rows: Sequence[Row], meta: dict[str, Any]) -> str:
    """Write ``report.md`` and ``figures/*.png`` into ``out_dir``; return the markdown."""
    from armbench.evaluate.figures import write_figures
    from armbench.evaluate.video import videos_markdown

    figures = write_figures(out_dir, rows, traces(out_dir, meta.get("unit_keys")))
    errors = [
        (u["key"], u["message"].splitlines()[0])
        for u in unit_files(out_dir, meta.get("unit_keys"))
        if u.get("status") == "error"
    ]
    lines = [
        "# armbench evaluation report",
        "",
        f"- command: `{meta.get('command', '')}`",
        f"- armbench {meta.get('armbench_version', '')}; suite/scenarios: "
        f"{meta.get('selection', '')}; seeds: {meta.get('seeds', '')}",
        f"- units: {meta.get('units', '')} ({len(errors)} with an error)",
        *(
            [
                f"- {len(meta['recomputed_invalid'])} stored unit(s) failed their checksum or "
                "schema check and were recomputed"
            ]
            if meta.get("recomputed_invalid")
            else []
        ),
        "",
        "Success: no divergence and every joint's true error within the scenario's band over "
        "the final window (see `armbench scenarios`). Intervals: Wilson 95 % for success "
        "rates, bootstrap 95 % for mean costs. Mean rank: average over cases of the "
        "controller's rank (success rate, then cost) among the controllers run on that case.",
        "",
        "## Leaderboard by task",
        "",
        "Within a task every controller listed ran the same cases and seeds, so its success "
        "rate and mean rank compare directly.",
        "",
        leaderboards_by_task(rows),
        "",
        "## All tasks pooled",
        "",
        "Controllers that apply to several tasks ran more (and different) cases than the agents, "
        "which run on their own task only: compare within a task above.",
        "",
        leaderboard_markdown(rows),
        "",
        *[
            f"![{p.stem}](figures/{p.name})"
            for p in figures
            if p.stem in ("leaderboard", "cost_heatmap")
        ],
        "",
        "## Scenarios",
        "",
        "Per-joint metrics: mean over the episodes that were not lost of the worst joint "
        "(absolute values); `lost`: episodes that left the safe region or whose controller "
        "diverged (their cost is ∞). Scenarios without sensor noise or random draws "
        "(`block-coulomb-disturbance`) repeat the same episode for every seed.",
        "",
        *_scenario_tables(rows),
    ]
    sweeps = _sweep_tables(rows)
    if sweeps:
        lines += [
            "## Robustness",
            "",
            "Per case: successes/episodes and the mean cost (relative to the nominal case where "
            "the sweep has one). Worst case and CVaR 10 % of the cost over every case and seed; "
            "the CVaR's 95 % interval is a bootstrap over seeds (a seed brings its episode of "
            "every case).",
            "",
            *sweeps,
        ]
    timing = decision_time_markdown(
        decision_times(unit_files(out_dir, meta.get("unit_keys")), task_of)
    )
    if timing:
        lines += [
            "## Decision time",
            "",
            "Wall time of the controller's `predict` per step on this machine, per episode "
            "(a batched call is divided by its episodes); a controller whose p99 exceeds the "
            "control period is not real-time at that period (the simulation holds the plant "
            "while it decides).",
            "",
            *timing,
            "",
        ]
    if meta.get("unversioned"):
        lines += [
            f"Recomputed on every run (neither a version nor a source file): "
            f"{', '.join(meta['unversioned'])}.",
            "",
        ]
    linear = _linear_tables(rows)
    if linear:
        lines += ["## Linearised closed loops", "", *linear]
    if errors:
        lines += ["## Errors", ""] + [f"- `{k}`: {m}" for k, m in errors] + [""]
    lines += videos_markdown(meta.get("videos") or [])
    lines += ["## Figures", ""] + [f"- [{p.name}](figures/{p.name})" for p in figures] + [""]
    text = "\n".join(lines)
    write_atomic(out_dir / "report.md", text)
    return text


def unit_files(out_dir: Path, keys: Sequence[str] | None) -> list[dict[str, Any]]:
    """The stored units of a run (``keys`` from its ``run.json``; None: every stored unit)."""
    units = []
    paths = (
        sorted((out_dir / "units").glob("*.json"))
        if keys is None
        else [out_dir / "units" / f"{k}.json" for k in keys]
    )
    for path in paths:
        if not path.is_file():
            continue
        try:
            units.append(json.loads(path.read_text()))
        except json.JSONDecodeError:
            continue
    return units


def traces(out_dir: Path, keys: Sequence[str] | None) -> dict[tuple[str, str], dict[str, Any]]:
    """The stored first-seed time responses, by (controller, scenario label)."""
    out = {}
    for unit in unit_files(out_dir, keys):
        if unit.get("trace") and unit.get("rows"):
            first = unit["rows"][0]
            out[(first["controller"], first["scenario"])] = unit["trace"]
    return out
