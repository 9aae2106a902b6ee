"""The run's summary tables as data: ``leaderboard.csv`` and ``decision_time.csv``.

Both are tidy like ``results.csv`` (one row per observation, one column per variable) and hold
what the report's "Leaderboard by task" and "Decision time" sections print, computed from the
same :class:`~armbench.evaluate.reporting.report.TaskTables` and unit files:

- :class:`LeaderboardRow`: one controller on one task: its position (with its bootstrap
  interval), the paired-test verdict against the best (``best``, ``yes``, ``no``,
  ``not testable``), its mean rank, its score IQM relative to the best with the interval, and
  its success counts overall and per category.
- :class:`~armbench.evaluate.reporting.timing.DecisionTime` rows
  (:meth:`~armbench.evaluate.reporting.timing.DecisionTime.as_row`): one controller on one
  task.

:func:`to_pandas` turns any of these lists (or ``results.csv``'s rows) into a
``pandas.DataFrame`` (``pip install "armbench[pandas]"``; pandas is optional).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, fields, is_dataclass
from pathlib import Path
from typing import Any

from armbench.evaluate.reporting.report import TaskTables
from armbench.evaluate.reporting.timing import DecisionTime, decision_times
from armbench.evaluate.spec.scenarios import CATEGORIES
from armbench.files import write_atomic

LEADERBOARD_FILE = "leaderboard.csv"
DECISION_TIME_FILE = "decision_time.csv"


@dataclass(frozen=True)
class LeaderboardRow:
    """One controller on one task's leaderboard (``score_iqm_rel*``: the interquartile mean of
    its score over the best mean score of each case, dimensionless, ``nan`` when not matched on
    every episode; ``position_low``/``high``: the 95 % bootstrap interval, 0 when too few seeds
    gave one; counts are episodes)."""

    task: str
    position: int
    controller: str
    versus_best: str  # best | yes | no | not testable
    mean_rank: float
    score_iqm_rel: float
    score_iqm_rel_low: float
    score_iqm_rel_high: float
    position_low: int
    position_high: int
    cases: int
    episodes: int
    successes: int
    diverged: int
    errors: int
    tracking_successes: int
    tracking_episodes: int
    disturbance_successes: int
    disturbance_episodes: int
    robustness_successes: int
    robustness_episodes: int

    @property
    def success_rate(self) -> float:
        """Successful episodes over episodes (``nan`` without episodes)."""
        return self.successes / self.episodes if self.episodes else math.nan


def leaderboard_rows(tables: TaskTables) -> list[LeaderboardRow]:
    """Every task's leaderboard, best first within each task, in task order."""
    out = []
    for task in tables.tasks:
        st = tables.statistics[task]
        for ld in st.board:
            if ld.controller == st.best:
                verdict = "best"
            elif ld.controller in st.untestable:
                verdict = "not testable"
            else:
                verdict = "yes" if ld.controller in st.group else "no"
            iq = st.iqm.get(ld.controller, (math.nan, math.nan, math.nan))
            ci = ld.position_ci or (0, 0)
            cats = [v for c in CATEGORIES for v in ld.by_category[c]]
            out.append(
                LeaderboardRow(
                    task,
                    ld.position,
                    ld.controller,
                    verdict,
                    ld.mean_rank,
                    *iq,
                    *ci,
                    ld.cases,
                    ld.episodes,
                    ld.successes,
                    ld.diverged,
                    ld.errors,
                    *cats,
                )
            )
    return out


def run_decision_times(units: Iterable[dict[str, Any]]) -> list[DecisionTime]:
    """The decision time of every controller on every task of a run's unit files."""
    return decision_times(units)


def _csv(records: Sequence[dict[str, Any]], columns: Sequence[str]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(columns), lineterminator="\n")
    writer.writeheader()
    for rec in records:
        writer.writerow({k: repr(v) if isinstance(v, float) else v for k, v in rec.items()})
    return buf.getvalue()


def write_summary_tables(
    out_dir: Path, tables: TaskTables, units: Iterable[dict[str, Any]]
) -> tuple[list[LeaderboardRow], list[DecisionTime]]:
    """Write ``leaderboard.csv`` and ``decision_time.csv`` into ``out_dir``; return their rows.
    Floats are written with ``repr`` (they read back bit for bit)."""
    board = leaderboard_rows(tables)
    times = run_decision_times(units)
    write_atomic(
        out_dir / LEADERBOARD_FILE,
        _csv(
            [{**asdict(r), "success_rate": r.success_rate} for r in board],
            [f.name for f in fields(LeaderboardRow)] + ["success_rate"],
        ),
    )
    time_columns = list(DecisionTime("", "", 0.0, 0.0, 1.0, 0).as_row())
    write_atomic(out_dir / DECISION_TIME_FILE, _csv([t.as_row() for t in times], time_columns))
    return board, times


def to_pandas(records: Sequence[Any]) -> Any:
    """A ``pandas.DataFrame`` of tidy records: :class:`LeaderboardRow` or
    :class:`~armbench.evaluate.reporting.timing.DecisionTime` objects, or result rows (dicts).

    Raises
    ------
    ModuleNotFoundError
        pandas is not installed (``pip install "armbench[pandas]"``).
    """
    try:
        import pandas as pd
    except ModuleNotFoundError as exc:
        raise ModuleNotFoundError(
            "to_pandas needs pandas, which armbench does not require: "
            'pip install "armbench[pandas]"'
        ) from exc
    data = [
        r.as_row()
        if isinstance(r, DecisionTime)
        else {**asdict(r), "success_rate": r.success_rate}
        if isinstance(r, LeaderboardRow)
        else asdict(r)
        if is_dataclass(r) and not isinstance(r, type)
        else dict(r)
        for r in records
    ]
    return pd.DataFrame.from_records(data)
