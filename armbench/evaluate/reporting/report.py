"""The comparison report: a markdown leaderboard, per-scenario tables and PNG figures.

Built only from stored results (``results.json`` and the unit files' traces), so
``armbench report DIR`` rebuilds exactly what ``armbench evaluate`` wrote.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from armbench.evaluate.reporting.timing import decision_time_markdown, decision_times
from armbench.evaluate.run.notices import notify
from armbench.evaluate.run.results import (
    CellStats,
    cell_table,
    index,
    linear_values,
    sweep_stats,
    wilson,
)
from armbench.evaluate.run.runner import Row
from armbench.evaluate.run.storage import decode_trace, read_unit_file
from armbench.evaluate.spec.scenarios import CATEGORIES, SCENARIOS, Scenario
from armbench.evaluate.spec.stats import (
    MIN_SEEDS_FOR_INTERVALS,
    PairwiseTest,
    best_group,
    deduplicate,
    iqm_interval,
    min_blocks,
    pairwise_tests,
    rank_intervals,
    untestable,
)
from armbench.files import write_atomic

ALPHA = 0.05  # family-wise error rate of the paired tests (Holm)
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
    """``tracking``, ``disturbance``, ``robustness`` or ``linear`` for a scenario label (read
    from today's registry: a scenario registered or replaced later is seen)."""
    base, _, case_label = label.partition("/")
    scenario = SCENARIOS.get(base)
    return "tracking" if scenario is None else _scenario_category(scenario, case_label)


#: ``(id(scenario), case label) -> (scenario, category)``: a case's category needs its
#: validated config, built once per scenario object (the object is kept, so its id is not
#: reused; a scenario replaced in the registry is a new object, a new entry)
_CATEGORIES: dict[tuple[int, str], tuple[Scenario, str]] = {}


def _scenario_category(scenario: Scenario, case_label: str) -> str:
    key = (id(scenario), case_label)
    hit = _CATEGORIES.get(key)
    if hit is not None and hit[0] is scenario:
        return hit[1]
    case = next((c for c in scenario.cases if c.label == case_label), scenario.cases[0])
    cat = scenario.category(case)
    _CATEGORIES[key] = (scenario, cat)
    return cat


@dataclass(frozen=True)
class Leader:
    """One leaderboard line (``position_ci``: stratified-bootstrap 95 % interval)."""

    controller: str
    cases: int
    episodes: int
    successes: int
    diverged: int
    errors: int
    mean_rank: float
    by_category: dict[str, tuple[int, int]]  # successes, episodes
    position: int = 0
    position_ci: tuple[int, int] | None = None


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


def score_blocks(rows: Sequence[Row]) -> dict[str, dict[tuple[str, int], float]]:
    """``{controller: {(case label, seed): score}}`` of the episode rows (linear ones left out;
    a failed unit's ``nan`` stays, :mod:`armbench.evaluate.spec.stats` counts it as lost)."""
    out: dict[str, dict[tuple[str, int], float]] = defaultdict(dict)
    for r in rows:
        if r["metric"] == "score" and r["seed"] is not None and category(r["scenario"]) != "linear":
            out[r["controller"]][(r["scenario"], int(r["seed"]))] = float(r["value"])
    return dict(out)


def success_blocks(rows: Sequence[Row]) -> dict[str, dict[tuple[str, int], bool]]:
    """``{controller: {(case label, seed): met the success band}}`` of the episode rows (a
    failed unit has no ``success`` row: it is missing here, which counts as a miss)."""
    out: dict[str, dict[tuple[str, int], bool]] = defaultdict(dict)
    for r in rows:
        if (
            r["metric"] == "success"
            and r["seed"] is not None
            and r["joint"] is None
            and category(r["scenario"]) != "linear"
        ):
            out[r["controller"]][(r["scenario"], int(r["seed"]))] = float(r["value"]) == 1.0
    return dict(out)


Cells = Mapping[tuple[str, str], CellStats]


def _cells_of(rows: Sequence[Row], cells: Cells | None) -> Cells:
    """The cells of ``rows``: taken from ``cells`` (a :func:`cell_table` of these rows or of
    more) when given, else computed."""
    if cells is None:
        return cell_table(rows)
    return {k: cells[k] for k in {(r["controller"], r["scenario"]) for r in rows}}


def category_counts(cells: Cells) -> dict[str, dict[str, tuple[int, int]]]:
    """``{controller: {category: (successes, episodes)}}`` over the episode cells (the
    leaderboard's category columns and the success figure; no ranking needed)."""
    out: dict[str, dict[str, list[int]]] = {}
    for (ctrl, label), st in sorted(cells.items()):
        cat = category(label)
        if cat == "linear":
            continue
        per = out.setdefault(ctrl, {c: [0, 0] for c in CATEGORIES})
        per[cat][0] += st.successes
        per[cat][1] += st.episodes
    return {c: {k: (v[0], v[1]) for k, v in per.items()} for c, per in out.items()}


def leaderboard(rows: Sequence[Row], cells: Cells | None = None) -> list[Leader]:
    """Leaderboard lines, best first: by mean rank over cases, where a controller's rank on a
    case is by its missed episodes first (fewer is better) and then by its mean score (the
    benchmark score, lower is better; a lost episode makes a case's mean ``inf``): a controller
    that misses the success band never outranks one that meets it on the same episodes
    (:mod:`armbench.evaluate.spec.stats`). With a stratified-bootstrap interval of each position
    (:func:`armbench.evaluate.spec.stats.rank_intervals`). Ties: higher success rate first, then
    name. ``cells``: a :func:`cell_table` of ``rows`` (or of rows that include them), to
    reuse. The bootstrap makes this the report's costliest statistic: a report computes it
    once per task and once pooled (:class:`TaskTables`) and passes the lines on."""
    cells = {k: v for k, v in _cells_of(rows, cells).items() if category(k[1]) != "linear"}
    ranks = {
        r.controller: r for r in rank_intervals(score_blocks(rows), successes=success_blocks(rows))
    }
    counts = category_counts(cells)
    leaders = []
    for ctrl in sorted({c for c, _ in cells}):
        mine = [st for (c, _), st in cells.items() if c == ctrl]
        rk = ranks.get(ctrl)
        leaders.append(
            Leader(
                ctrl,
                len(mine),
                sum(s.episodes for s in mine),
                sum(s.successes for s in mine),
                sum(s.diverged for s in mine),
                sum(s.errors for s in mine),
                rk.mean_rank if rk else math.nan,
                counts[ctrl],
                rk.position if rk else 0,
                rk.position_ci if rk else None,
            )
        )
    return sorted(
        leaders,
        key=lambda x: (
            x.mean_rank if not math.isnan(x.mean_rank) else math.inf,
            -x.successes / max(x.episodes, 1),
            x.controller,
        ),
    )


def _score_key(st: CellStats) -> tuple[float, float]:
    """Order of a scenario table: lower mean score first (lost or failed: inf), then cost."""
    score = st.score_mean if not math.isnan(st.score_mean) else math.inf
    cost = st.cost_mean if not math.isnan(st.cost_mean) else math.inf
    return (score, cost)


def rows_by_task(rows: Sequence[Row]) -> dict[str, list[Row]]:
    """The rows of every task that has episode (not only linear) scenarios, by task name."""
    out: dict[str, list[Row]] = defaultdict(list)
    for r in rows:
        out[task_of(r["scenario"])].append(r)
    tasks = {task_of(r["scenario"]) for r in rows if category(r["scenario"]) != "linear"}
    return {t: out[t] for t in sorted(tasks)}


@dataclass(frozen=True)
class TaskTables:
    """What a report computes once from its rows: the cells and each task's statistics."""

    cells: Cells
    tasks: dict[str, list[Row]]
    statistics: dict[str, TaskStatistics]
    pooled: tuple[Leader, ...] = ()  # the leaderboard of all tasks' rows

    @classmethod
    def build(
        cls, rows: Sequence[Row], alpha: float = ALPHA, *, cells: Cells | None = None
    ) -> TaskTables:
        """The cells of ``rows`` and the paired statistics of each of its tasks (``cells``:
        :func:`~armbench.evaluate.run.results.cell_table` of ``rows``, to reuse)."""
        cells = cell_table(rows) if cells is None else cells
        tasks = rows_by_task(rows)
        stats = {t: task_statistics(sel, alpha, cells) for t, sel in tasks.items()}
        return cls(cells, tasks, stats, tuple(leaderboard(rows, cells)))


def leaderboards_by_task(rows: Sequence[Row], tables: TaskTables | None = None) -> str:
    """One leaderboard per task: every controller there ran on the same cases and seeds, so
    the table also has the paired tests' best group and the IQM of the relative score.
    ``tables``: :meth:`TaskTables.build` of ``rows``, to reuse."""
    tables = TaskTables.build(rows) if tables is None else tables
    parts = []
    for task, sel in tables.tasks.items():
        st = tables.statistics[task]
        table = task_leaderboard_markdown(sel, cells=tables.cells, stats=st)
        parts += [f"### {task}", "", table, ""]
        if st.untestable:
            parts += [untestable_note(st), ""]
    return "\n".join(parts).rstrip()


def leaderboard_markdown(
    rows: Sequence[Row], cells: Cells | None = None, board: Sequence[Leader] | None = None
) -> str:
    """The leaderboard as a markdown table (any rows; for one task's rows see
    :func:`task_leaderboard_markdown`; ``board``: :func:`leaderboard` of ``rows``, to
    reuse)."""
    lines = [
        "| controller | position [95 % CI] | mean score rank | cases | episodes "
        "| success [95 % CI] | diverged | errors | tracking | disturbance | robustness |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for ld in leaderboard(rows, cells) if board is None else board:
        cats = " | ".join(_pct(*ld.by_category[c]) for c in CATEGORIES)
        lines.append(
            f"| {ld.controller} | {_position(ld)} | {_fmt(ld.mean_rank)} | {ld.cases} "
            f"| {ld.episodes} | {_pct(ld.successes, ld.episodes)} | {ld.diverged} | {ld.errors} "
            f"| {cats} |"
        )
    return "\n".join(lines)


def untestable_note(st: TaskStatistics) -> str:
    """The line under a task's leaderboard whose paired tests cannot reject."""
    pairs = len(st.tests)
    return (
        f"*Not testable*: too few matched episodes, n = {st.blocks} per pair; the two-sided "
        f"Wilcoxon test with Holm's adjustment over {pairs} pairs needs at least {st.needed} "
        "to separate any controller from the best (more seeds: `--seeds`)."
    )


def _position(ld: Leader) -> str:
    if not ld.position:
        return "–"
    if ld.position_ci is None:  # too few seeds for a bootstrap interval
        return f"{ld.position}"
    return f"{ld.position} [{ld.position_ci[0]}, {ld.position_ci[1]}]"


@dataclass(frozen=True)
class TaskStatistics:
    """The paired comparison of one task's controllers (``untestable``: the controllers whose
    test against the best cannot reject with this many matched episodes; ``blocks``: matched
    episodes per pair; ``needed``: the fewest that can reject, :func:`~armbench.evaluate.spec.stats.
    min_blocks`)."""

    tests: list[PairwiseTest]
    best: str | None
    group: set[str]
    iqm: dict[str, tuple[float, float, float]]  # relative score: (iqm, low, high)
    untestable: frozenset[str] = frozenset()
    blocks: int = 0
    needed: int = 0
    board: tuple[Leader, ...] = ()  # the task's leaderboard lines, best first


def task_statistics(
    rows: Sequence[Row], alpha: float = ALPHA, cells: Cells | None = None
) -> TaskStatistics:
    """Pairwise Wilcoxon tests (Holm), the best group and the IQM of each controller's score
    relative to the best mean score of every case, for the rows of one task (``cells``: as
    :func:`leaderboard`'s)."""
    blocks = score_blocks(rows)
    board = leaderboard(rows, cells)
    best = board[0].controller if board and blocks else None
    tests = pairwise_tests(deduplicate(blocks), success_blocks(rows), alpha)
    group = best_group(best, tests, alpha) if best is not None else set()
    lost = untestable(best, tests) if best is not None else set()
    n = max((t.blocks for t in tests), default=0)
    needed = min_blocks(len(tests), alpha) if tests else 0
    return TaskStatistics(
        tests, best, group - lost, _relative_iqm(blocks), frozenset(lost), n, needed, tuple(board)
    )


def _relative_iqm(
    blocks: dict[str, dict[tuple[str, int], float]],
) -> dict[str, tuple[float, float, float]]:
    """IQM of score / (best controller's mean score on the case), over (seeds, cases)."""
    cases = sorted({c for per in blocks.values() for c, _ in per})
    seeds = sorted({s for per in blocks.values() for _, s in per})
    best: dict[str, float] = {}
    for case in cases:
        means = []
        for per in blocks.values():
            vals = [per.get((case, s), math.nan) for s in seeds]
            if all(math.isfinite(v) for v in vals):
                means.append(float(np.mean(vals)))
        best[case] = min(means) if means else math.nan
    out = {}
    for ctrl, per in blocks.items():
        if any((c, s) not in per for c in cases for s in seeds) or not all(
            math.isfinite(best[c]) and best[c] > 0 for c in cases
        ):
            continue  # not matched on every block, or no finite reference: no IQM
        x = np.array([[_lost_if_nan(per[(c, s)]) / best[c] for c in cases] for s in seeds])
        out[ctrl] = iqm_interval(x, n_resamples=1000)
    return out


def _lost_if_nan(v: float) -> float:
    return math.inf if math.isnan(v) else v


def task_leaderboard_markdown(
    rows: Sequence[Row],
    alpha: float = ALPHA,
    cells: Cells | None = None,
    stats: TaskStatistics | None = None,
) -> str:
    """One task's leaderboard with its statistics (the columns are explained in the report;
    ``cells`` as :func:`leaderboard`'s, ``stats``: :func:`task_statistics` of ``rows`` at
    ``alpha``, to reuse)."""
    st = task_statistics(rows, alpha, cells) if stats is None else stats
    lines = [
        "| controller | position [95 % CI] | ≈ best | mean score rank | score IQM / best "
        "[95 % CI] | cases | episodes | success [95 % CI] | diverged | errors | tracking "
        "| disturbance | robustness |",
        "|---|---:|:---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for ld in st.board:
        cats = " | ".join(_pct(*ld.by_category[c]) for c in CATEGORIES)
        q = st.iqm.get(ld.controller)
        iq = f"{_fmt(q[0])} [{_fmt(q[1])}, {_fmt(q[2])}]" if q else "–"
        mark = (
            "best"
            if ld.controller == st.best
            else "not testable"
            if ld.controller in st.untestable
            else "yes"
            if ld.controller in st.group
            else ""
        )
        lines.append(
            f"| {ld.controller} | {_position(ld)} | {mark} | {_fmt(ld.mean_rank)} | {iq} "
            f"| {ld.cases} | {ld.episodes} | {_pct(ld.successes, ld.episodes)} | {ld.diverged} "
            f"| {ld.errors} | {cats} |"
        )
    return "\n".join(lines)


def pairwise_markdown(rows: Sequence[Row], tables: TaskTables | None = None) -> str:
    """Per task, the Holm-adjusted p-values of every pair (upper triangle; ``tables`` as
    :func:`leaderboards_by_task`'s)."""
    tables = TaskTables.build(rows) if tables is None else tables
    parts = []
    for task in tables.tasks:
        tests = tables.statistics[task].tests
        names = [ld.controller for ld in tables.statistics[task].board]
        if len(names) < 2:
            continue
        p = {(t.a, t.b): t for t in tests} | {(t.b, t.a): t for t in tests}
        blocks = max((t.blocks for t in tests), default=0)
        parts += [
            f"### {task} ({blocks} matched episode{'' if blocks == 1 else 's'} per pair)",
            "",
            "| | " + " | ".join(names[1:]) + " |",
            "|---|" + "---:|" * (len(names) - 1),
        ]
        for i, a in enumerate(names[:-1]):
            cells = [
                "" if j <= i else _fmt(p[(a, b)].p_holm, 2) for j, b in enumerate(names[1:], 1)
            ]
            parts.append(f"| {a} | " + " | ".join(cells) + " |")
        parts.append("")
    return "\n".join(parts).rstrip()


def _units(task: str) -> tuple[str, str]:
    """The output and input units of ``task``'s plant (``output``/``input`` if unknown)."""
    from armbench.envs.params import plant_quantities
    from armbench.envs.tasks import TASKS

    if task not in TASKS:
        return "output", "input"
    q = plant_quantities(TASKS[task].plant)
    return q.output_unit, q.input_unit


def _scenario_tables(rows: Sequence[Row], cells: Cells) -> list[str]:
    groups = index(rows)
    labels = sorted({label for _, label in groups if category(label) != "linear"})
    out = []
    for label in labels:
        base = label.partition("/")[0]
        desc = SCENARIOS[base].description if base in SCENARIOS else ""
        yu, uu = _units(task_of(label))
        out += [
            f"### {label}",
            "",
            desc,
            "",
            "| controller | success | lost | score [95 % CI] | tracking | effort | rate "
            f"| cost [95 % CI] | IAE [{yu} s] | overshoot [%] | settling [s] "
            f"| ss error [{yu}] | peak input [{uu}] | saturated [-] | input TV [{uu}/s] "
            f"| dist. error RMS [{yu}] | recovery [s] |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        ]
        entries = [(c, cells[(c, lb)]) for c, lb in groups if lb == label]
        for ctrl, st in sorted(entries, key=lambda e: (_score_key(e[1]), e[0])):
            m = st.metrics
            terms = " ".join(
                f"| {_fmt(st.score_terms.get(k, math.nan))}"
                for k in ("score_tracking", "score_effort", "score_rate")
            )
            out.append(
                f"| {ctrl} | {st.successes}/{st.episodes} | {st.diverged} "
                f"| {_fmt(st.score_mean)} [{_fmt(st.score_ci[0])}, {_fmt(st.score_ci[1])}] "
                f"{terms} | {_fmt(st.cost_mean)} "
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


def _linear_loop_name(label: str) -> str:
    """The loop a ``*-linear`` scenario's rows are of (discrete at each controller's decision
    period)."""
    from armbench.evaluate.linear.closedloop import EVALUATOR_LOOP

    return f"discrete-time at each controller's decision period T, {EVALUATOR_LOOP}"


#: Digits of the linear table's values: a spectral radius of 0.9996 must not read "1".
LINEAR_DIGITS = {"spectral_radius": 6, "fragility_stable_fraction": 3}


def _linear_tables(rows: Sequence[Row]) -> list[str]:
    groups = index(rows)
    labels = sorted({label for _, label in groups if category(label) == "linear"})
    out = []
    for label in labels:
        out += [
            f"### {label}",
            "",
            f"Loop: {_linear_loop_name(label)}; broken at the plant input. T is the env's "
            "period times the controller's `action_repeat` (an agent that decides every 10th "
            "step is analysed at 10 periods).",
            "",
            "| controller | T [s] | " + " | ".join(h for _, h in LINEAR_COLUMNS) + " |",
            "|---|---:|" + "---:|" * len(LINEAR_COLUMNS),
        ]
        for (ctrl, lb), grp in sorted(groups.items()):
            if lb != label:
                continue
            vals = linear_values(grp)
            if vals.get("error") == 1.0:
                out.append(f"| {ctrl} | – | " + " | ".join("error" for _ in LINEAR_COLUMNS) + " |")
                continue
            cells = " | ".join(
                _fmt(vals.get(k, math.nan), LINEAR_DIGITS.get(k, 3)) for k, _ in LINEAR_COLUMNS
            )
            out.append(f"| {ctrl} | {_fmt(vals.get('decision_period_s', math.nan))} | {cells} |")
        out.append("")
    return out


def _sweep_tables(rows: Sequence[Row], table: Cells) -> list[str]:
    groups = index(rows)
    out = []
    for name, scenario in SCENARIOS.items():
        if not scenario.perturbs_plant:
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
            base = table[(ctrl, nominal)].cost_mean if nominal and nominal_rows else math.nan
            for lb in labels:
                grp = groups.get((ctrl, lb))
                if grp is None:
                    cells.append("–")
                    continue
                st = table[(ctrl, lb)]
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


@dataclass(frozen=True)
class ReportSection:
    """One section of ``report.md``: a name to find it by and its markdown lines (its heading
    included; the ``preamble`` has none)."""

    name: str
    lines: tuple[str, ...]


@dataclass(frozen=True)
class ReportDocument:
    """``report.md`` as its sections, in order."""

    sections: tuple[ReportSection, ...]

    @property
    def text(self) -> str:
        """The whole report, as written to ``report.md``."""
        return "\n".join(line for section in self.sections for line in section.lines)

    @property
    def summary(self) -> str:
        """The preamble and the leaderboards by task (what ``armbench report`` prints without
        ``--full``)."""
        head = [s for s in self.sections if s.name in SUMMARY_SECTIONS]
        return "\n".join(line for s in head for line in s.lines).rstrip()

    def section(self, name: str) -> ReportSection:
        """The section ``name`` (``KeyError`` naming the sections there are)."""
        for s in self.sections:
            if s.name == name:
                return s
        raise KeyError(f"report has no section {name!r}; it has {[s.name for s in self.sections]}")


#: The sections :attr:`ReportDocument.summary` shows.
SUMMARY_SECTIONS = ("preamble", "leaderboard")


def build_report(
    out_dir: Path,
    rows: Sequence[Row],
    meta: dict[str, Any],
    figures: Sequence[Path] | None,
    units: Sequence[dict[str, Any]] | None = None,
    tables: TaskTables | None = None,
    sections: Sequence[str] = (),
) -> ReportDocument:
    """Write ``report.md`` into ``out_dir`` and return it by sections; ``figures`` are the PNGs
    drawn for it (:func:`armbench.evaluate.reporting.figures.write_figures`), None when not drawn.
    ``units``: the run's units as :func:`unit_files` reads them (None: read them);
    ``tables``: :meth:`TaskTables.build` of ``rows`` (None: built here); ``sections``: markdown
    lines inserted before the robustness tables (the residual agents' verdicts,
    :func:`armbench.evaluate.shipping.residual_cards.residual_markdown`)."""
    from armbench.evaluate.reporting.video import videos_markdown

    drawn = list(figures or ())
    units = unit_files(out_dir, meta.get("unit_keys")) if units is None else units
    tables = TaskTables.build(rows) if tables is None else tables
    errors = [(u["key"], u["message"].splitlines()[0]) for u in units if u.get("status") == "error"]
    parts = [
        ("preamble", _preamble(meta, len(errors))),
        ("leaderboard", _by_task_section(rows, tables)),
        ("pooled", _pooled_section(rows, tables, drawn)),
        ("scenarios", _scenarios_section(rows, tables)),
        ("residual", list(sections)),
        ("robustness", _robustness_section(rows, tables)),
        ("decision-time", _decision_time_section(units)),
        ("unversioned", _unversioned_section(meta)),
        ("paired-tests", _paired_section(rows, tables)),
        ("linear", _linear_section(rows)),
        (
            "errors",
            ["## Errors", ""] + [f"- `{k}`: {m}" for k, m in errors] + [""] if errors else [],
        ),
        ("videos", videos_markdown(meta.get("videos") or [])),
        ("figures", _figures_section(drawn, figures is not None)),
        ("share", _SHARE),
    ]
    document = ReportDocument(tuple(ReportSection(n, tuple(lines)) for n, lines in parts if lines))
    write_atomic(out_dir / "report.md", document.text)
    return document


def _preamble(meta: dict[str, Any], n_errors: int) -> list[str]:
    return [
        "# armbench evaluation report",
        "",
        f"- command: `{meta.get('command', '')}`",
        f"- armbench {meta.get('armbench_version', '')}; suite/scenarios: "
        f"{meta.get('selection', '')}; seeds: {meta.get('seeds', '')}",
        f"- units: {meta.get('units', '')} ({n_errors} with an error)",
        *(
            [
                f"- {len(meta['recomputed_invalid'])} stored unit(s) failed their checksum or "
                "schema check and were recomputed"
            ]
            if meta.get("recomputed_invalid")
            else []
        ),
        "",
        "**Score** (lower is better; the ranking): per step, the squared true tracking error "
        "over the task's success band, plus the squared input over the actuator limit, plus "
        "the input's variation per second over the actuator's slew (bandwidth x limit), "
        "averaged over the episode (`armbench.envs.tasks`; a lost episode scores ∞); the "
        "`tracking`, `effort` and `rate` columns are its three terms. `cost` is the task's "
        "older cost (minus the -v0 env return).",
        "",
        "Success: no divergence and every joint's true error within the scenario's band over "
        "the final window (see `armbench scenarios`). Intervals: Wilson 95 % for success "
        "rates, bootstrap 95 % for mean scores and costs. **Success comes first**: on each "
        "case a controller's rank is by its missed episodes first (fewer is better), then by "
        "its mean score, so a controller that misses the band never outranks one that meets "
        "it on the same episodes. Mean rank: the average of these ranks over the cases the "
        "controller ran; position: its place by mean rank, with a 95 % interval from a "
        "stratified bootstrap (seeds resampled within each case; none with fewer than "
        f"{MIN_SEEDS_FOR_INTERVALS} seeds per case, where a bootstrap cannot give one).",
        "",
    ]


def _by_task_section(rows: Sequence[Row], tables: TaskTables) -> list[str]:
    return [
        "## Leaderboard by task",
        "",
        "Within a task every controller listed ran the same cases and seeds, so its episodes "
        f"are matched. `≈ best`: the controllers whose two-sided Wilcoxon signed-rank test "
        f"against the best on the matched episodes is not significant at {ALPHA:g} after "
        "Holm's adjustment over all pairs of the task (`yes`): statistically "
        "indistinguishable from the best. The paired difference is lexicographic too: where "
        "one episode met the band and the other did not, the one that met it is better by "
        "more than any score difference. The test asks whether one controller is "
        "consistently better episode by episode: a controller that wins some cases and loses "
        "others can rank lower and still be `yes`, one that is slightly but always worse is "
        "not. With N matched episodes no two-sided Wilcoxon p-value is below 2 / 2^N, and "
        "Holm multiplies the smallest by the number of pairs: where even the clearest "
        "difference could not be significant the column says `not testable`, never `yes`. "
        "`score IQM / best`: interquartile mean over the "
        "task's episodes of the score relative to the best mean score of each case, with a "
        "95 % stratified bootstrap interval (Agarwal et al. 2021).",
        "",
        leaderboards_by_task(rows, tables),
        "",
    ]


def _pooled_section(rows: Sequence[Row], tables: TaskTables, drawn: Sequence[Path]) -> list[str]:
    return [
        "## All tasks pooled",
        "",
        "Controllers that apply to several tasks ran more (and different) cases than the agents, "
        "which run on their own task only: compare within a task above.",
        "",
        leaderboard_markdown(rows, tables.cells, tables.pooled),
        "",
        *[
            f"![{p.stem}](figures/{p.name})"
            for p in drawn
            if p.stem in ("leaderboard", "cost_heatmap") or p.stem.startswith("pareto_")
        ],
        "",
    ]


def _scenarios_section(rows: Sequence[Row], tables: TaskTables) -> list[str]:
    return [
        "## Scenarios",
        "",
        "Per-joint metrics: mean over the episodes that were not lost of the worst joint "
        "(absolute values); `lost`: episodes that left the safe region or whose controller "
        "diverged (their cost is ∞). Scenarios without sensor noise or random draws "
        "(`block-coulomb-disturbance`) repeat the same episode for every seed.",
        "",
        *_scenario_tables(rows, tables.cells),
    ]


def _robustness_section(rows: Sequence[Row], tables: TaskTables) -> list[str]:
    sweeps = _sweep_tables(rows, tables.cells)
    if not sweeps:
        return []
    return [
        "## Robustness",
        "",
        "Per case: successes/episodes and the mean cost (relative to the nominal case where "
        "the sweep has one). Worst case and CVaR 10 % of the cost over every case and seed; "
        "the CVaR's 95 % interval is a bootstrap over seeds (a seed brings its episode of "
        "every case).",
        "",
        *sweeps,
    ]


def _decision_time_section(units: Sequence[dict[str, Any]]) -> list[str]:
    timing = decision_time_markdown(decision_times(units))
    if not timing:
        return []
    return [
        "## Decision time",
        "",
        "Wall time of the controller's `predict` on one observation, as a real controller "
        "decides for one plant, on this machine (up to 1,000 calls or 0.5 s per unit; also "
        "in `decision_time.csv`). The period is the controller's decision period: the "
        "env's period times its `action_repeat`. A controller whose p99 exceeds it is not "
        "real-time at that period (the simulation holds the plant while it decides); "
        "where the timing process waited for a CPU more than a fifth of the time, the host "
        "was too loaded for that verdict and the table says so.",
        "",
        *timing,
        "",
    ]


def _unversioned_section(meta: dict[str, Any]) -> list[str]:
    if not meta.get("unversioned"):
        return []
    return [
        f"Recomputed on every run (neither a version nor a source file): "
        f"{', '.join(meta['unversioned'])}.",
        "",
    ]


def _paired_section(rows: Sequence[Row], tables: TaskTables) -> list[str]:
    pairwise = pairwise_markdown(rows, tables)
    if not pairwise:
        return []
    return [
        "## Paired tests",
        "",
        "Holm-adjusted p-values of two-sided Wilcoxon signed-rank tests of the per-episode "
        "score differences on matched episodes (same case and seed; a lost episode is worse "
        "than any finished one; cases whose seeds repeat one episode count once).",
        "",
        pairwise,
        "",
    ]


def _linear_section(rows: Sequence[Row]) -> list[str]:
    linear = _linear_tables(rows)
    return ["## Linearised closed loops", "", *linear] if linear else []


def _figures_section(drawn: Sequence[Path], were_drawn: bool) -> list[str]:
    listed = (
        [f"- [{p.name}](figures/{p.name})" for p in drawn]
        if were_drawn
        else [
            "Not drawn (`--no-figures`): `armbench report DIR` draws them from the stored results."
        ]
    )
    return ["## Figures", "", *listed, ""]


_SHARE = [
    "## Share and verify these results",
    "",
    "`armbench submit --results OUT --out BUNDLE` with this run's options packs it into a "
    "self-contained submission bundle (entries, seeds, scenario definitions, results, "
    "provenance, checksums); `armbench verify BUNDLE` re-executes it and compares the rows; "
    "`armbench leaderboard BUNDLE... --html SITE` merges bundles into a static site "
    "(docs/guide/bundles.md).",
    "",
]


def unit_files(out_dir: Path, keys: Sequence[str] | None) -> list[dict[str, Any]]:
    """The stored units of a run (``keys`` from its ``run.json``; None: every stored unit),
    each trace decoded and checked (:func:`~armbench.evaluate.run.storage.decode_trace`; a damaged
    one is dropped, with one notice for all)."""
    units = []
    paths = (
        sorted((out_dir / "units").glob("*.json"))
        if keys is None
        else [out_dir / "units" / f"{k}.json" for k in keys]
    )
    damaged: list[str] = []
    older: list[str] = []
    for path in paths:
        if not path.is_file():
            continue
        try:
            unit = read_unit_file(path)
        except (ValueError, RecursionError, OSError):
            continue  # a damaged file: the runner recomputes it, the report skips it
        if not all(isinstance(unit.get(k), str) for k in ("controller", "scenario", "task")):
            older.append(path.name)  # written before units named what they hold
            continue
        if unit.get("trace") is not None:  # decoded and checked here: arrays from now on
            try:
                unit["trace"] = decode_trace(unit["trace"])
            except ValueError as exc:
                where = f"{unit.get('controller')} on {unit.get('scenario')}"
                damaged.append(f"{where}: {exc}")
                unit["trace"] = None
        units.append(unit)
    if older:
        notify(
            f"{len(older)} stored unit(s) were written by an older armbench and are left out of "
            f"the figures and decision times (e.g. {older[0]}); rerun `armbench evaluate` into "
            "the directory to recompute them"
        )
    if damaged:
        notify(
            f"{len(damaged)} stored trace(s) are damaged and left out of the response figures "
            f"(e.g. {damaged[0]}); rerun `armbench evaluate` into the directory to recompute them"
        )
    return units


def traces(units: Sequence[dict[str, Any]]) -> dict[tuple[str, str], dict[str, Any]]:
    """The first-seed time responses of ``units`` (a run's finished units, or the stored ones
    as :func:`unit_files` reads and checks them), by (controller, scenario label)."""
    out = {}
    for unit in units:
        trace = unit.get("trace")
        if trace is not None:
            out[(str(unit["controller"]), str(unit["scenario"]))] = trace
    return out
