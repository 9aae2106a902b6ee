"""Statistics for comparing controllers on matched episodes: paired tests, groups, ranks, IQM.

Within a task every controller runs the same cases with the same seeds, so the episodes are
*matched*: seed ``s`` of case ``c`` has the same noise, setpoints and perturbation for every
controller. The unit of comparison is such a matched episode ``(case, seed)``, a *block*.

- :func:`pairwise_tests`: for every pair of controllers, the two-sided Wilcoxon signed-rank test
  (``scipy.stats.wilcoxon``) of their per-block score differences, with Holm's step-down
  adjustment over all pairs of the task (:func:`holm`).
- :func:`best_group`: the controllers that are statistically indistinguishable from the best
  one (Holm-adjusted ``p >= alpha`` against it).
- :func:`rank_intervals`: percentile intervals of each controller's leaderboard position under a
  stratified bootstrap (seeds resampled within each case).
- :func:`iqm_interval`: the interquartile mean with a stratified bootstrap interval, after
  Agarwal et al., *Deep Reinforcement Learning at the Edge of the Statistical Precipice*
  (NeurIPS 2021). Their ``rliable`` package is not a dependency: its release 1.2.0 needs
  ``arch < 8``, which does not import with pandas 3; the computation here is
  ``scipy.stats.trim_mean`` and a resampling loop, and a test checks it against ``rliable``
  (the test extra ``armbench[stats-oracles]`` installs it with pandas < 3).

Conventions: scores are "lower is better"; a lost episode scores ``inf`` and a unit that failed
(no score, ``nan``) counts as ``inf`` too: worse than any finished episode, tied with other
losses. Cases whose episodes are the same for every seed (no noise, no random draws) count as
one block, not as as many blocks as seeds: identical replicates are no evidence.

**Success comes first** (given ``successes``, ``{controller: {(case, seed): bool}}``, whether
the episode met the task's success band). The comparison is lexicographic:

- in a block, an episode that met the band beats one that missed it, whatever the scores (the
  paired difference is ``-inf`` or ``+inf``, the largest in magnitude); between two episodes
  with the same outcome the scores decide;
- on a case, controllers are ranked by their number of missed episodes first, then by mean
  score (:func:`lexicographic_case_ranks`).

So a controller that misses the band never outranks one that meets it on the same episodes,
and the paired test can separate an always-failing controller from the best however close its
score is.

**Testability.** With ``n`` matched blocks the smallest two-sided exact Wilcoxon p-value is
``2 / 2**n`` (every difference of one sign); Holm over ``m`` pairs multiplies the smallest by
``m``. A pair whose smallest attainable adjusted p-value is not below ``alpha`` cannot be
separated whatever the data: :attr:`PairwiseTest.testable` is false and the report prints
"not testable" rather than "indistinguishable". :func:`min_blocks` gives the ``n`` needed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy import stats

FloatArray = npt.NDArray[np.float64]
#: ``{controller: {(case label, seed): score}}``
Blocks = Mapping[str, Mapping[tuple[str, int], float]]
#: ``{controller: {(case label, seed): met the task's success band}}``
Successes = Mapping[str, Mapping[tuple[str, int], bool]]


def min_blocks(pairs: int, alpha: float = 0.05) -> int:
    """The fewest matched blocks ``n`` with which a two-sided exact Wilcoxon test, Holm-adjusted
    over ``pairs`` pairs, can reject at ``alpha``: the least ``n`` with
    ``pairs * 2 / 2**n < alpha``.

    Examples
    --------
    >>> min_blocks(1), min_blocks(55), min_blocks(78)
    (6, 12, 12)
    """
    if pairs < 1:
        raise ValueError(f"pairs must be at least 1, got {pairs}")
    if not 0 < alpha < 1:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    n = 1
    while pairs * 2.0 ** (1 - n) >= alpha:
        n += 1
    return n


def holm(pvalues: Sequence[float] | FloatArray) -> FloatArray:
    """Holm's step-down adjusted p-values (family-wise error control), in the input order.

    With the ``m`` p-values sorted ascending, ``p_(1) <= ... <= p_(m)``, the adjusted value of
    ``p_(i)`` is ``max_{k <= i} min(1, (m - k + 1) p_(k))``; rejecting where the adjusted value
    is below ``alpha`` controls the family-wise error rate at ``alpha`` (Holm 1979). The same
    as ``statsmodels.stats.multitest.multipletests(p, method="holm")[1]``.

    Examples
    --------
    >>> holm([0.01, 0.04, 0.03, 0.005]).round(3).tolist()
    [0.03, 0.06, 0.06, 0.02]
    """
    p = np.asarray(pvalues, dtype=np.float64)
    if p.ndim != 1 or not np.all((p >= 0) & (p <= 1)):
        raise ValueError(f"pvalues must be a 1-D sequence of values in [0, 1], got {pvalues!r}")
    m = p.size
    order = np.argsort(p, kind="stable")
    scaled = np.minimum(1.0, (m - np.arange(m)) * p[order])
    adjusted = np.empty(m)
    adjusted[order] = np.maximum.accumulate(scaled)
    return adjusted


def _matched(
    a: Mapping[tuple[str, int], float],
    b: Mapping[tuple[str, int], float],
    sa: Mapping[tuple[str, int], bool] | None = None,
    sb: Mapping[tuple[str, int], bool] | None = None,
) -> FloatArray:
    """Score differences ``a - b`` over the blocks both have; two losses are a tie (0). Given
    the successes ``sa``/``sb``: where one met the band and the other did not, the difference
    is ``-inf`` (``a`` met it) or ``+inf`` (``b`` met it), whatever the scores."""
    keys = sorted(set(a) & set(b))
    x = np.array([_worst_if_nan(a[k]) for k in keys], dtype=np.float64)
    y = np.array([_worst_if_nan(b[k]) for k in keys], dtype=np.float64)
    both_lost = np.isinf(x) & np.isinf(y)
    d = np.where(both_lost, 0.0, x - np.where(both_lost, 0.0, y))
    if sa is not None and sb is not None:
        ok_a = np.array([bool(sa.get(k, False)) for k in keys], dtype=bool)
        ok_b = np.array([bool(sb.get(k, False)) for k in keys], dtype=bool)
        d = np.where(ok_a & ~ok_b, -math.inf, np.where(ok_b & ~ok_a, math.inf, d))
    return np.asarray(d, dtype=np.float64)


def paired_differences(
    a: Mapping[tuple[str, int], float],
    b: Mapping[tuple[str, int], float],
    sa: Mapping[tuple[str, int], bool] | None = None,
    sb: Mapping[tuple[str, int], bool] | None = None,
) -> FloatArray:
    """The matched differences ``a - b`` the pairwise tests use (success first when the
    successes are given; see :func:`pairwise_tests`), in sorted block order."""
    return _matched(a, b, sa, sb)


def signed_rank_sum(differences: Sequence[float] | FloatArray) -> float:
    """Wilcoxon's signed-rank sum ``R+ - R-`` of paired differences (zeros dropped, ties
    averaged, ``inf`` ranked largest): its sign is the direction the test found (negative:
    the first of the pair lower), which the median need not share when infinite differences
    (episodes only one met the band) carry the largest ranks."""
    d = np.asarray(differences, dtype=np.float64)
    d = d[d != 0]
    if d.size == 0:
        return 0.0
    ranks = stats.rankdata(np.abs(d))
    return float(np.sum(np.sign(d) * ranks))


def _worst_if_nan(v: float) -> float:
    return math.inf if math.isnan(v) else float(v)


def wilcoxon_p(differences: Sequence[float] | FloatArray) -> float:
    """Two-sided Wilcoxon signed-rank p-value of paired differences (zeros dropped).

    ``scipy.stats.wilcoxon`` (exact distribution for small samples, normal approximation
    otherwise); ``inf`` differences (one controller lost the episode) rank largest. No nonzero
    difference (or none at all) gives ``p = 1``: no evidence of a difference.
    """
    d = np.asarray(differences, dtype=np.float64)
    if np.any(np.isnan(d)):
        raise ValueError("differences must not be NaN (a lost episode is +-inf)")
    if not np.any(d != 0):
        return 1.0
    return float(stats.wilcoxon(d, zero_method="wilcox", alternative="two-sided").pvalue)


@dataclass(frozen=True)
class PairwiseTest:
    """One pair of controllers on matched blocks (``median_difference``: of ``a - b``;
    ``testable``: the smallest attainable Holm-adjusted p-value with this many blocks is below
    the ``alpha`` the tests were made for, see :func:`min_blocks`)."""

    a: str
    b: str
    blocks: int
    median_difference: float
    p_value: float
    p_holm: float
    testable: bool = True


def deduplicate(blocks: Blocks) -> dict[str, dict[tuple[str, int], float]]:
    """Keep one seed of every case where each controller scored the same on all its seeds."""
    cases: dict[str, set[int]] = {}
    for per in blocks.values():
        for case, seed in per:
            cases.setdefault(case, set()).add(seed)
    out = {c: dict(per) for c, per in blocks.items()}
    for case, seeds in cases.items():
        constant = all(
            len({repr(per[(case, s)]) for s in seeds if (case, s) in per}) <= 1
            for per in blocks.values()
        )
        if constant and len(seeds) > 1:
            for per in out.values():
                for s in sorted(seeds)[1:]:
                    per.pop((case, s), None)
    return out


def pairwise_tests(
    blocks: Blocks, successes: Successes | None = None, alpha: float = 0.05
) -> list[PairwiseTest]:
    """Wilcoxon signed-rank tests of every pair of controllers, Holm-adjusted over the pairs.

    Parameters
    ----------
    blocks : mapping
        ``{controller: {(case, seed): score}}`` of one task (run through
        :func:`deduplicate` first).
    successes : mapping, optional
        ``{controller: {(case, seed): bool}}``: with it the comparison is lexicographic, success
        first (module docstring).
    alpha : float
        The level the tests will be read at: it decides :attr:`PairwiseTest.testable`.
    """
    names = sorted(blocks)
    pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1 :]]
    ok = successes or {}
    diffs = [
        _matched(blocks[a], blocks[b], ok.get(a), ok.get(b))
        if successes is not None
        else _matched(blocks[a], blocks[b])
        for a, b in pairs
    ]
    raw = [wilcoxon_p(d) for d in diffs]
    adjusted = holm(raw) if raw else np.array([])
    needed = min_blocks(len(pairs), alpha) if pairs else 0
    return [
        PairwiseTest(
            a,
            b,
            d.size,
            float(np.median(d)) if d.size else math.nan,
            p,
            float(q),
            d.size >= needed,
        )
        for (a, b), d, p, q in zip(pairs, diffs, raw, adjusted, strict=True)
    ]


def best_group(best: str, tests: Sequence[PairwiseTest], alpha: float = 0.05) -> set[str]:
    """``best`` and every controller whose Holm-adjusted test against it has ``p >= alpha``
    (an untestable pair is in the group too: nothing separates it; see :func:`untestable`)."""
    if not 0 < alpha < 1:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    group = {best}
    for t in tests:
        if best in (t.a, t.b) and t.p_holm >= alpha:
            group.add(t.b if t.a == best else t.a)
    return group


def untestable(best: str, tests: Sequence[PairwiseTest]) -> set[str]:
    """The controllers whose test against ``best`` has too few blocks to reject at all."""
    return {t.b if t.a == best else t.a for t in tests if best in (t.a, t.b) and not t.testable}


def _case_arrays(
    blocks: Blocks, names: Sequence[str], successes: Successes | None = None
) -> dict[str, tuple[FloatArray, FloatArray]]:
    """Per case, (controllers, seeds) arrays of scores (``inf`` for a lost episode or a failed
    unit) and of misses (1 where the episode missed the success band, 0 where it met it; all 0
    without ``successes``); ``nan`` in both for a controller that did not run the case."""
    seeds_of: dict[str, set[int]] = {}
    for per in blocks.values():
        for case, s in per:
            seeds_of.setdefault(case, set()).add(s)
    out = {}
    for case in sorted(seeds_of):
        seeds = sorted(seeds_of[case])
        arr = np.full((len(names), len(seeds)), math.nan)
        miss = np.full((len(names), len(seeds)), math.nan)
        for i, name in enumerate(names):
            per = blocks[name]
            ok = (successes or {}).get(name, {})
            if any((case, s) in per for s in seeds):
                arr[i] = [_worst_if_nan(per.get((case, s), math.nan)) for s in seeds]
                miss[i] = [
                    0.0 if successes is None or ok.get((case, s), False) else 1.0 for s in seeds
                ]
        out[case] = (arr, miss)
    return out


def mean_ranks(case_means: FloatArray, case_misses: FloatArray | None = None) -> FloatArray:
    """Mean over cases of each controller's rank on the case (1 = best; ties share the mean
    rank; ``inf`` ranks last and ties with other ``inf``).

    ``case_means`` has shape (controllers, cases) or (..., controllers, cases); ``nan`` marks a
    controller that did not run a case: it is left out of that case's ranking. With
    ``case_misses`` (the same shape: missed episodes per case) the rank on a case is
    lexicographic (:func:`lexicographic_case_ranks`), else by mean score alone.
    """
    if case_misses is None:
        ranks = stats.rankdata(case_means, axis=-2, nan_policy="omit")
    else:
        ranks = lexicographic_case_ranks(case_misses, case_means)
    return np.asarray(np.nanmean(ranks, axis=-1), dtype=np.float64)


def lexicographic_case_ranks(misses: FloatArray, means: FloatArray) -> FloatArray:
    """Ranks along axis -2 (controllers) by fewer missed episodes first, then lower mean score.

    ``misses`` holds whole counts (``nan``: did not run). The score rank ``r`` lies in
    ``[1, n]`` for ``n`` controllers, so the key ``misses * (n + 1) + r`` orders by misses
    first (one miss more outweighs any score rank) and keeps the score order within equal
    misses; ties in both share the mean rank.
    """
    n = means.shape[-2]
    score_rank = stats.rankdata(means, axis=-2, nan_policy="omit")
    return np.asarray(
        stats.rankdata(misses * (n + 1) + score_rank, axis=-2, nan_policy="omit"),
        dtype=np.float64,
    )


def _positions(mean_rank: FloatArray) -> FloatArray:
    """Leaderboard position of each controller (1 = best; tied controllers share the best),
    along the last axis."""
    return np.asarray(stats.rankdata(mean_rank, method="min", axis=-1), dtype=np.float64)


@dataclass(frozen=True)
class RankSummary:
    """A controller's mean rank over cases, its position and a bootstrap interval of it."""

    controller: str
    mean_rank: float
    position: int
    position_ci: tuple[int, int] | None  # None: too few seeds for an interval


#: Fewer seeds than this in a case leave the rank intervals out: a bootstrap over 2 seeds has
#: 3 distinct resamples and gives intervals far narrower than the truth.
MIN_SEEDS_FOR_INTERVALS = 5


def rank_intervals(
    blocks: Blocks,
    confidence: float = 0.95,
    n_resamples: int = 1000,
    seed: int = 0,
    successes: Successes | None = None,
) -> list[RankSummary]:
    """Positions by mean rank over cases, with stratified-bootstrap intervals.

    A controller's rank on a case is by its mean score over the case's seeds, among the
    controllers that ran the case; with ``successes``, by its missed episodes first
    (lexicographic, module docstring). Each resample draws, within every case, as many seeds
    as it has, with replacement (``np.random.default_rng(seed)``); a drawn seed brings every
    controller's episode (the episodes are matched). The interval is the percentile interval of
    the position (no interpolation); none if a case has fewer than
    :data:`MIN_SEEDS_FOR_INTERVALS` seeds. Returned best first.
    """
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    names = sorted(blocks)
    arrays = _case_arrays(blocks, names, successes)
    if not names or not arrays:
        return []
    rng = np.random.default_rng(seed)
    point = np.stack([a.mean(axis=1) for a, _ in arrays.values()], axis=-1)  # (ctrl, cases)
    point_miss = np.stack([m.sum(axis=1) for _, m in arrays.values()], axis=-1)
    boot = np.empty((n_resamples, len(names), len(arrays)))
    boot_miss = np.empty((n_resamples, len(names), len(arrays)))
    for j, (a, m) in enumerate(arrays.values()):
        idx = rng.integers(0, a.shape[1], size=(n_resamples, a.shape[1]))
        boot[:, :, j] = a[:, idx].mean(axis=2).T  # (resamples, ctrl)
        boot_miss[:, :, j] = m[:, idx].sum(axis=2).T
    lexicographic = successes is not None
    mean_rank = mean_ranks(point, point_miss if lexicographic else None)
    draws = _positions(mean_ranks(boot, boot_miss if lexicographic else None))
    q = [(1 - confidence) / 2, (1 + confidence) / 2]
    lo, hi = np.quantile(draws, q, axis=0, method="inverted_cdf")
    pos = _positions(mean_rank)
    enough = min(a.shape[1] for a, _ in arrays.values()) >= MIN_SEEDS_FOR_INTERVALS
    out = [
        RankSummary(
            n, float(mean_rank[i]), int(pos[i]), (int(lo[i]), int(hi[i])) if enough else None
        )
        for i, n in enumerate(names)
    ]
    return sorted(out, key=lambda r: (r.mean_rank, r.controller))


def iqm(scores: FloatArray) -> float:
    """Interquartile mean: the mean of the middle 50 % of all values (``scipy.stats.trim_mean``
    cutting 25 % at each end, as ``rliable.metrics.aggregate_iqm``)."""
    return float(stats.trim_mean(np.asarray(scores, dtype=np.float64), 0.25, axis=None))


def iqm_interval(
    scores: FloatArray, confidence: float = 0.95, n_resamples: int = 2000, seed: int = 0
) -> tuple[float, float, float]:
    """IQM of a ``(runs, tasks)`` score matrix and its stratified-bootstrap interval.

    As ``rliable.library.get_interval_estimates`` (percentile method, ``task_bootstrap=False``):
    each resample draws, independently for every task (column), ``runs`` rows with replacement,
    then takes the IQM of the whole resampled matrix. Runs are training seeds times evaluation
    episodes; tasks are the cases. Quantiles without interpolation, so that ``inf`` (lost
    episodes) stays ordered. Returns ``(iqm, low, high)``.
    """
    x = np.asarray(scores, dtype=np.float64)
    if x.ndim != 2 or x.size == 0 or np.any(np.isnan(x)):
        raise ValueError(f"scores must be a non-empty (runs, tasks) matrix without NaN, got {x!r}")
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    runs, tasks = x.shape
    rng = np.random.default_rng(seed)
    rows = rng.integers(0, runs, size=(n_resamples, runs, tasks))
    resampled = x[rows, np.arange(tasks)].reshape(n_resamples, runs * tasks)
    draws = stats.trim_mean(resampled, 0.25, axis=1)
    lo, hi = np.quantile(draws, [(1 - confidence) / 2, (1 + confidence) / 2], method="inverted_cdf")
    return iqm(x), float(lo), float(hi)


def iqm_ratio_interval(
    x: FloatArray,
    y: FloatArray,
    confidence: float = 0.95,
    n_resamples: int = 2000,
    seed: int = 0,
) -> tuple[float, float, float]:
    """``IQM(x) / IQM(y)`` of two ``(runs, tasks)`` score matrices and its stratified-bootstrap
    interval.

    As ``rliable.library.get_interval_estimates`` on the pair ``(x, y)`` (its
    ``StratifiedIndependentBootstrap``, percentile method): each resample draws, for every task
    (column) and independently for ``x`` and ``y``, as many rows with replacement, and takes the
    ratio of the two IQMs. The tasks are the cases, the runs their episodes. Quantiles without
    interpolation (``inf`` stays ordered); a ratio with a zero or infinite IQM is ``inf`` or
    ``nan`` as numpy divides. Returns ``(ratio, low, high)``.
    """
    a, b = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    for name, m in (("x", a), ("y", b)):
        if m.ndim != 2 or m.size == 0 or np.any(np.isnan(m)):
            raise ValueError(
                f"{name} must be a non-empty (runs, tasks) matrix without NaN, got {m!r}"
            )
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"x and y must have the same tasks (columns), got {a.shape}, {b.shape}")
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    rng = np.random.default_rng(seed)

    def draws(m: FloatArray) -> FloatArray:
        runs, tasks = m.shape
        rows = rng.integers(0, runs, size=(n_resamples, runs, tasks))
        return np.asarray(
            stats.trim_mean(m[rows, np.arange(tasks)].reshape(n_resamples, -1), 0.25, axis=1)
        )

    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = draws(a) / draws(b)
        point = np.float64(iqm(a)) / np.float64(iqm(b))
    finite = ratios[~np.isnan(ratios)]
    if finite.size == 0:
        return float(point), math.nan, math.nan
    lo, hi = np.quantile(
        finite, [(1 - confidence) / 2, (1 + confidence) / 2], method="inverted_cdf"
    )
    return float(point), float(lo), float(hi)
