"""The tidy results table: storage formats and the statistics the report is built from.

One row per controller x scenario x seed x metric x joint, columns
``controller, scenario, seed, metric, joint, value`` (``joint`` empty for whole-loop metrics,
``seed`` empty for seed-independent ones such as linear margins). Files in ``OUT/``:
``results.csv`` (``nan`` and ``inf`` spelled so), ``results.json`` (a list of row objects; ``nan``
as null, infinities as the strings ``"inf"``/``"-inf"``). Rows are sorted, so the same run
gives byte-identical files.

Statistics: success rates with Wilson score intervals (95 %) over episodes; means of costs and
scores with percentile-bootstrap intervals (:func:`armbench.evaluate.spec.metrics.bootstrap_ci`,
fixed seed); worst case and CVaR (10 %) over a sweep's perturbation set.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from armbench.evaluate.run.runner import COLUMNS, Row
from armbench.evaluate.run.storage import decode_value, encode_value
from armbench.evaluate.spec.metrics import (
    SCORE_METRICS,
    SUMMARY_METRICS,
    bootstrap_ci,
    cvar,
    cvar_count,
    worst_case,
)

Z95 = 1.959963984540054


def sort_rows(rows: Iterable[Row]) -> list[Row]:
    """Rows in a canonical order (controller, scenario, seed, metric, joint)."""

    def key(r: Row) -> tuple[Any, ...]:
        seed = -1 if r["seed"] is None else int(r["seed"])
        joint = 0 if r["joint"] is None else int(r["joint"])
        return (r["controller"], r["scenario"], seed, r["metric"], joint)

    return sorted(rows, key=key)


def to_csv(rows: Sequence[Row]) -> str:
    """CSV text of the rows (header first)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(COLUMNS)
    for r in rows:
        writer.writerow(
            [
                r["controller"],
                r["scenario"],
                "" if r["seed"] is None else r["seed"],
                r["metric"],
                "" if r["joint"] is None else r["joint"],
                repr(float(r["value"])),
            ]
        )
    return buf.getvalue()


def from_csv(text: str) -> list[Row]:
    """Inverse of :func:`to_csv`."""
    reader = csv.DictReader(io.StringIO(text))
    if tuple(reader.fieldnames or ()) != COLUMNS:
        raise ValueError(f"not an armbench results table: columns {reader.fieldnames}")
    return [
        {
            "controller": r["controller"],
            "scenario": r["scenario"],
            "seed": int(r["seed"]) if r["seed"] else None,
            "metric": r["metric"],
            "joint": int(r["joint"]) if r["joint"] else None,
            "value": float(r["value"]),
        }
        for r in reader
    ]


def to_json_list(rows: Sequence[Row]) -> list[dict[str, Any]]:
    """JSON-ready row objects (non-finite values encoded, see the module docstring)."""
    return [{**r, "value": encode_value(float(r["value"]))} for r in rows]


def from_json_list(data: list[dict[str, Any]]) -> list[Row]:
    """Inverse of :func:`to_json_list`."""
    return [{**r, "value": decode_value(r["value"])} for r in data]


def write_tables(rows: Sequence[Row], out_dir: Path) -> None:
    """``results.csv`` and ``results.json`` in ``out_dir``."""
    from armbench.files import write_atomic

    write_atomic(out_dir / "results.csv", to_csv(rows))
    write_atomic(out_dir / "results.json", json_lines(to_json_list(rows)))


def json_lines(items: Sequence[Any]) -> str:
    """A JSON array with one item per line (what ``json.dumps(items, indent=0)`` gives for flat
    items, less the line breaks inside them; written by json's C encoder, which ``indent``
    turns off)."""
    if not items:
        return "[]\n"
    return "[\n" + ",\n".join(map(json.dumps, items)) + "\n]\n"


def read_tables(out_dir: str | Path) -> list[Row]:
    """The rows stored in ``out_dir`` (``results.json``, else ``results.csv``)."""
    out_dir = Path(out_dir)
    js, cs = out_dir / "results.json", out_dir / "results.csv"
    if js.is_file():
        return from_json_list(json.loads(js.read_text()))
    if cs.is_file():
        return from_csv(cs.read_text())
    raise ValueError(
        f"{out_dir} holds no results.json or results.csv; run `armbench evaluate --out {out_dir}`"
    )


# ----------------------------------------------------------------------------- statistics
def wilson(successes: int, n: int) -> tuple[float, float]:
    """95 % Wilson score interval of a proportion ``successes / n``."""
    if n == 0:
        return (math.nan, math.nan)
    p = successes / n
    den = 1 + Z95**2 / n
    centre = (p + Z95**2 / (2 * n)) / den
    half = Z95 * math.sqrt(p * (1 - p) / n + Z95**2 / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


@dataclass(frozen=True)
class CellStats:
    """One controller on one scenario case, over its seeds."""

    episodes: int
    successes: int
    diverged: int
    errors: int
    cost_mean: float
    cost_ci: tuple[float, float]
    metrics: dict[str, float]  # per-joint metrics: mean over seeds of the worst joint
    score_mean: float = math.nan
    score_ci: tuple[float, float] = (math.nan, math.nan)
    score_terms: dict[str, float] = field(default_factory=dict)  # mean over finished episodes

    @property
    def success_rate(self) -> float:
        """Fraction of successful episodes."""
        return self.successes / self.episodes if self.episodes else math.nan


def index(rows: Iterable[Row]) -> dict[tuple[str, str], list[Row]]:
    """Rows grouped by (controller, scenario)."""
    out: dict[tuple[str, str], list[Row]] = defaultdict(list)
    for r in rows:
        out[(r["controller"], r["scenario"])].append(r)
    return out


def cell_table(rows: Iterable[Row]) -> dict[tuple[str, str], CellStats]:
    """:func:`cell_stats` of every (controller, scenario) group of ``rows``, computed once for a
    report's tables and figures."""
    return {k: cell_stats(v) for k, v in index(rows).items()}


def cell_stats(rows: Sequence[Row]) -> CellStats:
    """Statistics of one (controller, scenario) group of rows."""
    by_seed: dict[int, dict[tuple[str, int | None], float]] = defaultdict(dict)
    for r in rows:
        if r["seed"] is not None:
            by_seed[int(r["seed"])][(r["metric"], r["joint"])] = float(r["value"])
    seeds = sorted(by_seed)
    succ = sum(by_seed[s].get(("success", None), 0.0) == 1.0 for s in seeds)
    div = sum(by_seed[s].get(("diverged", None), 0.0) == 1.0 for s in seeds)
    err = sum(by_seed[s].get(("error", None), 0.0) == 1.0 for s in seeds)
    cost_mean, ci = _mean_ci([by_seed[s].get(("cost", None), math.nan) for s in seeds])
    score_mean, score_ci = _mean_ci([by_seed[s].get(("score", None), math.nan) for s in seeds])
    terms = {}
    for name in SCORE_METRICS[1:]:
        vals = [by_seed[s].get((name, None), math.nan) for s in seeds]
        finished = [v for v in vals if not math.isnan(v)]  # nan: lost episode or failed unit
        if finished:
            terms[name] = float(np.mean(finished))
    metrics = {}
    for name in SUMMARY_METRICS:
        worst = []
        for s in seeds:
            vals = [abs(v) for (m, j), v in by_seed[s].items() if m == name and j is not None]
            defined = [v for v in vals if not math.isnan(v)]  # nan: joint without a step
            if defined:
                worst.append(max(defined))
        if worst:
            metrics[name] = float(np.mean(worst))
    return CellStats(
        len(seeds), succ, div, err, cost_mean, ci, metrics, score_mean, score_ci, terms
    )


def _mean_ci(values: Sequence[float]) -> tuple[float, tuple[float, float]]:
    """Mean over seeds with a bootstrap 95 % interval; ``nan`` values (failed units) are left
    out, and a lost episode (``inf``) makes the mean and interval ``inf``."""
    arr = np.asarray(values, dtype=np.float64)
    known = arr[~np.isnan(arr)]
    if known.size == 0:
        return math.nan, (math.nan, math.nan)
    if not np.all(np.isfinite(known)):
        return math.inf, (math.inf, math.inf)
    mean = float(np.mean(known))
    return mean, bootstrap_ci(known, n_resamples=500) if known.size > 1 else (mean, mean)


def linear_values(rows: Sequence[Row]) -> dict[str, float]:
    """Seed-independent whole-loop values of a group (the linear analysis)."""
    return {
        r["metric"]: float(r["value"]) for r in rows if r["seed"] is None and r["joint"] is None
    }


def sweep_stats(
    costs_by_case: dict[str, dict[int, float]], n_resamples: int = 500
) -> dict[str, float]:
    """Worst case and CVaR (10 %) of the cost over every (case, seed) of a sweep, with a 95 %
    interval of the CVaR over seeds.

    The interval is a percentile bootstrap over seeds (``np.random.default_rng(0)``,
    ``n_resamples`` draws, quantiles without interpolation so that lost episodes stay
    ordered): a resampled seed brings its episode of every case, because a seed fixes the
    noise and draws of all the sweep's cases, so seeds, not episodes, are the independent
    units. Lost episodes (``inf``) count: one makes the worst case and the CVaR ``inf`` (it is
    in the worst 10 %), and the interval's upper end ``inf`` unless resamples without it are
    rarer than 2.5 %. With a single seed there is no interval (``nan``). Failed units (``nan``)
    are left out.

    Parameters
    ----------
    costs_by_case : dict
        ``{case label: {seed: cost}}``.
    n_resamples : int
        Bootstrap draws.
    """
    per_seed: dict[int, list[float]] = defaultdict(list)
    for costs in costs_by_case.values():
        for seed, c in costs.items():
            if not math.isnan(c):
                per_seed[seed].append(c)
    allc = np.array([c for cs in per_seed.values() for c in cs])
    keys = ("worst_cost", "cvar10_cost", "cvar10_ci_low", "cvar10_ci_high")
    if allc.size == 0:
        return dict.fromkeys(keys, math.nan)
    groups = [np.array(per_seed[s]) for s in sorted(per_seed)]
    lo, hi = math.nan, math.nan
    if len(groups) > 1:  # resample seed indices; each brings its costs in every case
        same = len({g.size for g in groups}) == 1
        lo, hi = bootstrap_ci(
            np.arange(len(groups)),
            stat=(
                _resampled_cvar10(np.stack(groups))
                if same
                else lambda idx: _cvar10(np.concatenate([groups[int(i)] for i in idx]))
            ),
            n_resamples=n_resamples,
            quantile_method="inverted_cdf",
            vectorized=same,
        )
    worst = worst_case(allc) if np.all(np.isfinite(allc)) else math.inf
    return dict(zip(keys, (worst, _cvar10(allc), lo, hi), strict=True))


#: The tail of a sweep's CVaR: the worst 10 % of its episodes
SWEEP_CVAR_ALPHA = 0.1


def _cvar10(costs: np.ndarray) -> float:
    """CVaR 10 % of costs that may hold lost episodes (``inf`` is always in the worst tail)."""
    return cvar(costs, SWEEP_CVAR_ALPHA) if np.all(np.isfinite(costs)) else math.inf


def _resampled_cvar10(by_seed: np.ndarray) -> Callable[..., np.ndarray]:
    """:func:`_cvar10` of resampled seeds, all resamples at once.

    ``stat(idx, axis=-1)`` takes seed indices ``(R, S)`` into the rows of ``by_seed`` (S
    seeds x the same number of costs; integers, or floats holding them as
    :func:`~armbench.evaluate.spec.metrics.bootstrap_ci` passes them) and returns ``(R,)``, each
    equal to :func:`_cvar10` of its seeds' costs bit for bit (the same descending top ``k``,
    summed in the same order)."""

    def stat(idx: np.ndarray, axis: int = -1) -> np.ndarray:
        if axis not in (-1, 1):
            raise ValueError(f"the resampled CVaR reduces the last axis, got axis={axis}")
        costs = by_seed[np.asarray(idx, dtype=np.intp)].reshape(len(idx), -1)
        k = cvar_count(costs.shape[1], SWEEP_CVAR_ALPHA)
        out = np.full(idx.shape[0], math.inf)
        finite = np.all(np.isfinite(costs), axis=1)
        worst = np.ascontiguousarray(np.sort(costs[finite], axis=1)[:, ::-1][:, :k])
        out[finite] = np.mean(worst, axis=1)
        return out

    return stat
