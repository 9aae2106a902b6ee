"""Success comes first: a controller that misses the task's band never outranks one that meets
it on the same episodes, and a verdict the paired test cannot reach reads "not testable".

The rows are synthetic (every metric the report reads, on real scenario labels of the quick
suite), so each case of the issue is reproduced exactly: a failing controller with the lower
score, and too few matched episodes for the test.
"""

from __future__ import annotations

import math

import pytest

from armbench.evaluate.reporting.report import (
    leaderboard,
    task_leaderboard_markdown,
    task_statistics,
)
from armbench.evaluate.spec.stats import min_blocks, pairwise_tests, rank_intervals

CASE = "khan-quintic"  # a khan-tracking case of the quick suite


def _rows(table: dict[str, list[tuple[float, bool]]], case: str = CASE) -> list[dict]:
    """Episode rows ``{controller: [(score, success) per seed]}`` with the metrics the
    leaderboard and the cell statistics read."""
    rows = []
    for ctrl, episodes in table.items():
        for seed, (score, ok) in enumerate(episodes, start=1000):
            for metric, value in (
                ("score", score),
                ("cost", score),
                ("success", 1.0 if ok else 0.0),
                ("diverged", 0.0),
                ("error", 0.0),
            ):
                rows.append(
                    {
                        "controller": ctrl,
                        "scenario": case,
                        "seed": seed,
                        "metric": metric,
                        "joint": None,
                        "value": value,
                    }
                )
    return rows


def _order(rows: list[dict]) -> list[str]:
    return [ld.controller for ld in leaderboard(rows)]


def test_min_blocks_is_the_exact_wilcoxon_bound() -> None:
    """The smallest two-sided exact p-value with n one-signed differences is 2 / 2**n (scipy's
    exact distribution as the oracle), so one pair needs 6 blocks, 66 pairs 12."""
    import numpy as np
    import scipy.stats

    for n in range(3, 12):
        p = scipy.stats.wilcoxon(np.arange(1.0, n + 1), method="exact").pvalue
        assert p == pytest.approx(2.0 / 2**n, rel=1e-12)
    assert min_blocks(1) == 6 and min_blocks(66) == 12 and min_blocks(3) == 7
    with pytest.raises(ValueError, match="pairs"):
        min_blocks(0)


def test_a_failing_controller_with_the_better_score_ranks_below_a_successful_one() -> None:
    """The issue's cases: ``pid`` (0 %) above ``pd`` on khan-tracking, ``ppo-marques-inverted``
    (0 %) above ``lqr`` (100 %): the lower score no longer wins when it misses the band."""
    rows = _rows(
        {
            "pd": [(1170.0, True), (1171.0, True)],
            "pid": [(646.0, False), (647.0, False)],
            "computed-torque": [(1.0, True), (1.01, True)],
        }
    )
    assert _order(rows) == ["computed-torque", "pd", "pid"]
    # among equal outcomes the score decides
    both_fail = _rows({"a": [(2.0, False), (2.0, False)], "b": [(1.0, False), (1.0, False)]})
    assert _order(both_fail) == ["b", "a"]


def test_one_miss_outweighs_any_score_rank_but_equal_misses_keep_the_score_order() -> None:
    table = {
        "fast-but-misses-once": [(0.1, True), (0.1, False), (0.1, True)],
        "slow-never-misses": [(9.0, True), (9.0, True), (9.0, True)],
        "mid-never-misses": [(5.0, True), (5.0, True), (5.0, True)],
        "misses-all": [(0.01, False), (0.01, False), (0.01, False)],
    }
    blocks = {c: {(CASE, s): v[0] for s, v in enumerate(ep)} for c, ep in table.items()}
    ok = {c: {(CASE, s): v[1] for s, v in enumerate(ep)} for c, ep in table.items()}
    ranked = [r.controller for r in rank_intervals(blocks, successes=ok, n_resamples=50)]
    assert ranked == ["mid-never-misses", "slow-never-misses", "fast-but-misses-once", "misses-all"]
    # without the successes, the old order (score alone) comes back: the test can fail
    by_score = [r.controller for r in rank_intervals(blocks, n_resamples=50)]
    assert by_score[0] == "misses-all"


def test_the_paired_difference_is_infinite_where_one_met_the_band() -> None:
    blocks = {"a": {(CASE, s): 1.0 for s in range(8)}, "b": {(CASE, s): 0.5 for s in range(8)}}
    ok = {"a": {(CASE, s): True for s in range(8)}, "b": {(CASE, s): False for s in range(8)}}
    (t,) = pairwise_tests(blocks, ok)
    assert t.median_difference == -math.inf and t.p_value == pytest.approx(2.0 / 2**8)
    (plain,) = pairwise_tests(blocks)
    assert plain.median_difference == pytest.approx(0.5)


def test_too_few_matched_episodes_read_not_testable() -> None:
    """The quick suite's old 2 seeds: no verdict, a "not testable" mark and a note naming n
    and the number needed, never "yes"."""
    rows = _rows(
        {
            "lqr": [(1.0, True), (1.1, True)],
            "pid": [(5.0, False), (5.1, False)],
            "pd": [(2.0, True), (2.1, True)],
        }
    )
    st = task_statistics(rows)
    assert st.best == "lqr" and st.untestable == {"pid", "pd"} and st.group == {"lqr"}
    assert (st.blocks, st.needed) == (2, min_blocks(3))
    table = task_leaderboard_markdown(rows, stats=st)
    marks = {
        line.split("|")[1].strip(): line.split("|")[3].strip() for line in table.splitlines()[2:]
    }
    assert marks == {"lqr": "best", "pd": "not testable", "pid": "not testable"}


def test_with_enough_seeds_a_failing_controller_is_separated_from_the_best() -> None:
    """Scores within 1 % of the best but every episode out of the band: separated (Holm over
    the 3 pairs) with min_blocks(3) = 7 seeds; a successful near-tie stays in the best group."""
    n = min_blocks(3)
    rows = _rows(
        {
            "best": [(1.0 + 0.01 * k, True) for k in range(n)],
            "near-but-failing": [(1.001 + 0.01 * k, False) for k in range(n)],
            "near-and-successful": [
                (1.0 + 0.01 * k + (0.002 if k % 2 else -0.001), True) for k in range(n)
            ],
        }
    )
    st = task_statistics(rows)
    assert st.best == "best" and not st.untestable
    assert "near-but-failing" not in st.group and "near-and-successful" in st.group
    table = task_leaderboard_markdown(rows, stats=st)
    marks = {
        line.split("|")[1].strip(): line.split("|")[3].strip() for line in table.splitlines()[2:]
    }
    assert marks == {"best": "best", "near-and-successful": "yes", "near-but-failing": ""}


def test_the_linear_table_prints_each_controllers_decision_period() -> None:
    """An agent deciding every 10th step of the 1 ms [Marques] task is analysed at 10 ms: the
    table says so per controller (it said the env's 1 ms for every loop), and a spectral
    radius of 0.9996 is not rounded to 1."""
    from armbench.evaluate.reporting.report import _linear_tables

    def lin(ctrl: str, period: float, rho: float) -> list[dict]:
        metrics = {"error": 0.0, "decision_period_s": period, "spectral_radius": rho}
        return [
            {"controller": ctrl, "scenario": "marques-inverted-linear", "seed": None,
             "metric": m, "joint": None, "value": v}
            for m, v in metrics.items()
        ]  # fmt: skip

    text = "\n".join(
        _linear_tables(lin("sac-marques-inverted", 0.01, 0.9996) + lin("lqr", 0.001, 0.5))
    )
    agent = next(x for x in text.splitlines() if x.startswith("| sac-marques-inverted |"))
    lqr = next(x for x in text.splitlines() if x.startswith("| lqr |"))
    assert agent.split("|")[2].strip() == "0.01" and lqr.split("|")[2].strip() == "0.001"
    assert "0.9996" in agent
