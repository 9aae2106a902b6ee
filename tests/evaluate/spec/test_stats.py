"""Paired tests, Holm's adjustment, the best group, rank intervals and the IQM."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats

from armbench.evaluate.spec.stats import (
    best_group,
    deduplicate,
    holm,
    iqm,
    iqm_interval,
    mean_ranks,
    pairwise_tests,
    rank_intervals,
    wilcoxon_p,
)


def test_holm_against_a_hand_worked_example() -> None:
    # p = (0.010, 0.040, 0.030, 0.005, 0.200), m = 5. Sorted: 0.005 * 5 = 0.025,
    # 0.010 * 4 = 0.040, 0.030 * 3 = 0.090, 0.040 * 2 = 0.080 -> max(0.090, 0.080) = 0.090,
    # 0.200 * 1 = 0.200. At alpha = 0.05 Holm rejects the first two only (Bonferroni,
    # 0.05 / 5 = 0.01, would also reject those two; the third needs p < 0.05 / 3).
    got = holm([0.010, 0.040, 0.030, 0.005, 0.200])
    np.testing.assert_allclose(got, [0.040, 0.090, 0.090, 0.025, 0.200])
    assert (got < 0.05).tolist() == [True, False, False, True, False]
    np.testing.assert_allclose(holm([0.5, 0.9]), [1.0, 1.0])  # capped at 1
    with pytest.raises(ValueError, match=r"values in \[0, 1\]"):
        holm([0.1, 1.5])


def test_holm_matches_statsmodels() -> None:
    from statsmodels.stats import multitest  # the test extra (armbench[stats-oracles])

    p = np.random.default_rng(3).uniform(0, 0.2, size=12)
    np.testing.assert_allclose(holm(p), multitest.multipletests(p, method="holm")[1])


def _blocks(table: dict[str, list[float]], cases: int = 1) -> dict:
    n = len(next(iter(table.values()))) // cases
    return {
        c: {(f"case{i // n}", i % n): v for i, v in enumerate(vals)} for c, vals in table.items()
    }


def test_pairwise_tests_against_scipy_on_fixed_data() -> None:
    a = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]
    b = [1.5, 2.9, 3.2, 4.8, 5.1, 7.4, 7.6, 9.9]  # worse than a on every seed
    c = [1.2, 1.7, 3.5, 3.6, 5.3, 5.5, 7.1, 8.4]  # mixed against a
    tests = {(t.a, t.b): t for t in pairwise_tests(_blocks({"a": a, "b": b, "c": c}))}
    raw = {
        ("a", "b"): scipy.stats.wilcoxon(np.subtract(a, b)).pvalue,
        ("a", "c"): scipy.stats.wilcoxon(np.subtract(a, c)).pvalue,
        ("b", "c"): scipy.stats.wilcoxon(np.subtract(b, c)).pvalue,
    }
    adjusted = holm(list(raw.values()))
    for (pair, p), q in zip(raw.items(), adjusted, strict=True):
        assert tests[pair].p_value == pytest.approx(p, rel=1e-12)
        assert tests[pair].p_holm == pytest.approx(q, rel=1e-12)
        assert tests[pair].blocks == 8
    assert tests[("a", "b")].p_value == pytest.approx(2 / 2**8)  # exact: all 8 signs agree
    assert tests[("a", "b")].median_difference < 0


def test_lost_episodes_rank_worst_and_two_losses_tie() -> None:
    # inf - finite is +inf (ranked largest); inf vs inf is a zero difference (dropped)
    a = [1.0, 2.0, math.inf, math.inf, 3.0, 4.0]
    b = [2.0, 3.0, 1.0, math.inf, 5.0, 6.0]
    (t,) = pairwise_tests(_blocks({"a": a, "b": b}))
    d = np.array([-1.0, -1.0, 1e9, -2.0, -2.0])  # the same ranks and signs, finite
    assert t.p_value == pytest.approx(scipy.stats.wilcoxon(d).pvalue, rel=1e-12)
    assert t.blocks == 6
    assert wilcoxon_p([0.0, 0.0]) == 1.0 and wilcoxon_p([]) == 1.0
    with pytest.raises(ValueError, match="must not be NaN"):
        wilcoxon_p([1.0, math.nan])


def test_deterministic_cases_count_once() -> None:
    blocks = {
        "a": {("det", 0): 1.0, ("det", 1): 1.0, ("noisy", 0): 1.0, ("noisy", 1): 2.0},
        "b": {("det", 0): 3.0, ("det", 1): 3.0, ("noisy", 0): 1.5, ("noisy", 1): 2.5},
    }
    out = deduplicate(blocks)
    assert sorted(out["a"]) == [("det", 0), ("noisy", 0), ("noisy", 1)]
    (t,) = pairwise_tests(out)
    assert t.blocks == 3


def test_best_group_against_a_hand_worked_example() -> None:
    # Four controllers on 10 matched episodes, six pairs. Exact two-sided Wilcoxon p-values
    # for n = 10 are 2 C(w) / 2^10, C(w) = number of subsets of the ranks 1..10 summing to at
    # most the smaller signed-rank sum w: C(0) = 1, C(3) = 5, C(5) = 10.
    # - far is 5 worse than best on every episode, and worse than mid and near on every
    #   episode: w = 0, p = 2 / 1024 for best-far, far-mid, far-near;
    # - mid is worse than best by 0.1 ... 0.9 on nine episodes and better by 0.45 on one,
    #   whose |difference| has rank 5: w = 5, p = 20 / 1024 = 0.0195;
    # - mid - near = (-0.2, 0.4, 0.2, 0.8, 0.3, 0.7, 0.2, 1.1, 0.85, 0.15): the one negative
    #   difference has the mean rank 3 of the three tied 0.2s: w = 3, p = 10 / 1024;
    # - near differs from best by small offsets of both signs: p far above 0.05.
    # Holm, p sorted: three of 2/1024 (x 6, 5, 4 -> 12/1024 each after the running max),
    # 10/1024 x 3 = 30/1024, 20/1024 x 2 = 40/1024 = 0.039, then best-near x 1.
    # So best-mid (raw 0.0195, adjusted 0.039) is significantly worse than best at 0.05 and
    # best-far too; best-near is not: the group of the best is {best, near}.
    base = np.arange(1.0, 11.0)
    near = base + np.array([0.3, -0.2, 0.1, -0.4, 0.2, -0.1, 0.5, -0.3, 0.05, -0.6])
    mid = base + np.array([1, 2, 3, 4, 5, 6, 7, 8, 9, -4.5]) * 0.1
    far = base + 5.0
    tests = pairwise_tests(_blocks({"best": base, "near": near, "mid": mid, "far": far}))
    p = {(t.a, t.b): t.p_value for t in tests}
    q = {(t.a, t.b): t.p_holm for t in tests}
    for pair in [("best", "far"), ("far", "mid"), ("far", "near")]:
        assert p[pair] == pytest.approx(2 / 1024) and q[pair] == pytest.approx(12 / 1024)
    assert p[("best", "mid")] == pytest.approx(20 / 1024)
    assert q[("best", "mid")] == pytest.approx(40 / 1024)
    assert p[("mid", "near")] == pytest.approx(10 / 1024)
    assert q[("mid", "near")] == pytest.approx(30 / 1024)
    assert p[("best", "near")] > 0.5
    assert best_group("best", tests, alpha=0.05) == {"best", "near"}
    # at alpha = 0.02 only far (adjusted 0.0117) is distinguishable from the best; at 0.01
    # nothing is
    assert best_group("best", tests, alpha=0.02) == {"best", "near", "mid"}
    assert best_group("best", tests, alpha=0.01) == {"best", "near", "mid", "far"}
    with pytest.raises(ValueError, match="alpha must be in"):
        best_group("best", tests, alpha=1.5)


def test_mean_ranks_share_ties_and_put_losses_last() -> None:
    means = np.array([[1.0, 5.0], [2.0, math.inf], [2.0, math.inf]])
    np.testing.assert_allclose(mean_ranks(means), [(1 + 1) / 2, (2.5 + 2.5) / 2, 2.5])


def test_rank_intervals_separate_clear_gaps_only() -> None:
    rng = np.random.default_rng(0)
    table = {
        "a": 1.0 + 0.01 * rng.random(20),
        "b": 1.0 + 0.01 * rng.random(20),  # indistinguishable from a
        "c": 3.0 + 0.01 * rng.random(20),  # clearly last
    }
    summary = {r.controller: r for r in rank_intervals(_blocks(table, cases=2), n_resamples=300)}
    assert summary["c"].position == 3 and summary["c"].position_ci == (3, 3)
    assert summary["a"].position_ci[0] == 1 and summary["b"].position_ci[0] == 1
    assert max(summary["a"].position_ci[1], summary["b"].position_ci[1]) == 2
    assert rank_intervals(_blocks(table, 2), n_resamples=50) == rank_intervals(
        _blocks(table, 2), n_resamples=50
    )  # seeded
    few = {c: v[:8] for c, v in table.items()}  # 2 cases of 4 seeds: too few for intervals
    assert all(r.position_ci is None for r in rank_intervals(_blocks(few, cases=2)))


def test_iqm_by_hand_and_its_interval() -> None:
    # 8 values: cut 2 at each end -> mean(3, 4, 5, 6) = 4.5 (inf in the cut tail is harmless)
    assert iqm(np.array([[1.0, 2.0, 3.0, 4.0], [5.0, 6.0, 100.0, math.inf]])) == 4.5
    x = np.random.default_rng(1).normal(10.0, 1.0, size=(30, 4))
    point, lo, hi = iqm_interval(x, n_resamples=500)
    assert lo < point < hi and hi - lo < 1.0
    with pytest.raises(ValueError, match="without NaN"):
        iqm_interval(np.array([[1.0, math.nan]]))


def test_iqm_interval_agrees_with_rliable() -> None:
    # rliable from the test extra (armbench[stats-oracles], which pins pandas < 3 for its
    # arch < 8): the same point estimate and, up to Monte-Carlo error, the same stratified
    # percentile interval
    from rliable import library as rly
    from rliable import metrics

    x = np.random.default_rng(2).gamma(2.0, 1.0, size=(25, 3))
    np.random.seed(0)  # noqa: NPY002 (rliable's StratifiedBootstrap draws from the global generator)
    point, interval = rly.get_interval_estimates(
        {"x": x},
        lambda s: np.array([metrics.aggregate_iqm(s)]),
        reps=4000,
        random_state=np.random.RandomState(0),
    )
    ours = iqm_interval(x, n_resamples=4000)
    assert ours[0] == pytest.approx(float(point["x"][0]), rel=1e-12)
    assert ours[1] == pytest.approx(float(interval["x"][0, 0]), abs=0.05)
    assert ours[2] == pytest.approx(float(interval["x"][1, 0]), abs=0.05)


def test_iqm_ratio_interval_agrees_with_rliable() -> None:
    # rliable's independent stratified bootstrap of a pair of score matrices (the one its
    # probability of improvement uses) with the ratio of the two IQMs as the statistic
    from rliable import library as rly
    from rliable import metrics

    from armbench.evaluate.spec.stats import iqm_ratio_interval

    rng = np.random.default_rng(5)
    x, y = rng.gamma(2.0, 1.0, size=(20, 4)), rng.gamma(2.0, 1.5, size=(20, 4))
    np.random.seed(0)  # noqa: NPY002 (rliable's bootstrap draws from the global generator)
    point, interval = rly.get_interval_estimates(
        {"pair": [x, y]},
        lambda a, b: np.array([metrics.aggregate_iqm(a) / metrics.aggregate_iqm(b)]),
        reps=4000,
        random_state=np.random.RandomState(0),
    )
    ours = iqm_ratio_interval(x, y, n_resamples=4000)
    assert ours[0] == pytest.approx(float(point["pair"][0]), rel=1e-12)
    assert ours[1] == pytest.approx(float(interval["pair"][0, 0]), abs=0.03)
    assert ours[2] == pytest.approx(float(interval["pair"][1, 0]), abs=0.03)


def test_iqm_ratio_interval_of_a_scaled_matrix_is_the_scale() -> None:
    from armbench.evaluate.spec.stats import iqm_ratio_interval

    y = np.random.default_rng(1).gamma(2.0, 1.0, size=(12, 3))
    ratio, lo, hi = iqm_ratio_interval(0.5 * y, y)
    assert ratio == pytest.approx(0.5, rel=1e-12)
    assert lo < 0.5 < hi  # independent resampling: the interval has width
    with pytest.raises(ValueError, match="same tasks"):
        iqm_ratio_interval(y, y[:, :2])
