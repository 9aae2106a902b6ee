"""The tidy table's formats and the report's statistics, on hand-made rows."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.stats

from armbench.evaluate.reporting.report import category, leaderboard, leaderboard_markdown
from armbench.evaluate.run.results import (
    cell_stats,
    from_csv,
    from_json_list,
    json_lines,
    sort_rows,
    sweep_stats,
    to_csv,
    to_json_list,
    wilson,
)
from armbench.evaluate.spec.metrics import bootstrap_ci, cvar


def row(ctrl: str, scen: str, seed: int | None, metric: str, joint: int | None, v: float) -> dict:
    return {
        "controller": ctrl,
        "scenario": scen,
        "seed": seed,
        "metric": metric,
        "joint": joint,
        "value": v,
    }


@pytest.mark.parametrize(
    ("k", "n", "lo", "hi"),
    # Wilson score intervals (z = 1.96), e.g. Brown, Cai & DasGupta (2001), Stat. Sci. 16(2)
    [(0, 10, 0.0, 0.2775), (10, 10, 0.7225, 1.0), (5, 10, 0.2366, 0.7634), (1, 20, 0.0089, 0.2361)],
)
def test_wilson_interval(k: int, n: int, lo: float, hi: float) -> None:
    got = wilson(k, n)
    assert got[0] == pytest.approx(lo, abs=1e-4) and got[1] == pytest.approx(hi, abs=1e-4)


def test_non_finite_values_survive_csv_and_json() -> None:
    rows = [
        row("a", "s", 0, "settling_time_s", 1, math.inf),
        row("a", "s", 0, "overshoot_pct", 2, math.nan),
        row("a", "s", None, "gain_margin_db", None, -math.inf),
        row("a", "s", 0, "iae", 1, 0.125),
    ]
    back = from_csv(to_csv(rows))
    assert back[0]["value"] == math.inf and math.isnan(back[1]["value"])
    assert back[2]["seed"] is None and back[2]["joint"] is None and back[2]["value"] == -math.inf
    data = json.loads(json.dumps(to_json_list(rows), allow_nan=False))  # strict JSON
    assert [d["value"] for d in data] == ["inf", None, "-inf", 0.125]
    assert to_csv(from_json_list(data)) == to_csv(rows)
    with pytest.raises(ValueError, match="not an armbench results table"):
        from_csv("a,b\n1,2\n")


def test_results_json_has_one_row_per_line_and_parses_as_json_dumps_wrote_it() -> None:
    rows = to_json_list(
        [row("a", "s", 0, "iae", 1, 0.1 + 0.2), row("b", "t/1V", None, "cost", None, math.nan)]
    )
    text = json_lines(rows)
    assert json.loads(text) == json.loads(json.dumps(rows, indent=0)) == rows
    assert text.splitlines()[1:-1] == [json.dumps(r) + "," for r in rows[:-1]] + [
        json.dumps(rows[-1])
    ]
    assert json.loads(json_lines([])) == []


def test_sort_is_canonical() -> None:
    rows = [row("b", "s", 1, "iae", 1, 1.0), row("a", "s", None, "x", None, 1.0)]
    rows += [row("a", "s", 0, "iae", 2, 1.0), row("a", "s", 0, "iae", 1, 1.0)]
    keys = [(r["controller"], r["seed"], r["joint"]) for r in sort_rows(rows)]
    assert keys == [("a", None, None), ("a", 0, 1), ("a", 0, 2), ("b", 1, 1)]


def test_cell_stats_worst_joint_and_diverged_seeds() -> None:
    rows = []
    for seed, (ok, cost, o1, o2) in enumerate([(1, 10.0, 5.0, math.nan), (0, 30.0, 7.0, 9.0)]):
        rows += [row("c", "s", seed, "success", None, ok), row("c", "s", seed, "cost", None, cost)]
        rows += [row("c", "s", seed, "diverged", None, 0.0)]
        rows += [
            row("c", "s", seed, "overshoot_pct", 1, o1),
            row("c", "s", seed, "overshoot_pct", 2, o2),
        ]
    st = cell_stats(rows)
    assert (st.episodes, st.successes, st.diverged) == (2, 1, 0)
    assert st.cost_mean == 20.0
    assert st.metrics["overshoot_pct"] == pytest.approx((5.0 + 9.0) / 2)  # nan joint skipped


def test_leaderboard_ranks_by_success_then_score() -> None:
    # missed episodes rank first, then the score: the low score that always fails is last. A
    # lost episode is a miss, and makes the case's mean score inf
    rows = []
    table = [
        ("good", 1, 5.0, 2.0),
        ("low-score-fails", 0, 9.0, 1.0),
        ("ok", 1, 1.0, 3.0),
        ("lost-once", 1, 0.5, 0.5),
    ]
    for ctrl, ok, cost, score in table:
        for seed in range(5):
            lost = ctrl == "lost-once" and seed == 2
            rows += [row(ctrl, "khan-quintic", seed, "success", None, 0 if lost else ok)]
            rows += [row(ctrl, "khan-quintic", seed, "cost", None, math.inf if lost else cost)]
            rows += [row(ctrl, "khan-quintic", seed, "score", None, math.inf if lost else score)]
    board = leaderboard(rows)
    assert [b.controller for b in board] == ["good", "ok", "lost-once", "low-score-fails"]
    assert [b.mean_rank for b in board] == [1.0, 2.0, 3.0, 4.0]
    assert [b.position for b in board] == [1, 2, 3, 4]
    table_md = leaderboard_markdown(rows)
    # without its lost seed ((4/5)^5 = a third of the resamples) lost-once misses nothing and
    # has the lowest score, so it is best: the intervals show it
    assert "| good | 1 [1, 2] | 1 | 1 | 5 | 100 % [57, 100]" in table_md
    assert "| lost-once | 3 [1, 3] | 3 |" in table_md
    assert "| low-score-fails | 4 [4, 4] | 4 |" in table_md
    # with fewer than 5 seeds there is no interval
    few = [r for r in rows if r["seed"] < 4]
    assert "| good | 1 | 1 | 1 | 4 | 100 % [51, 100]" in leaderboard_markdown(few)
    st = cell_stats([r for r in rows if r["controller"] == "lost-once"])
    assert st.score_mean == math.inf and st.score_ci == (math.inf, math.inf)


def test_categories_and_sweep_statistics() -> None:
    assert category("khan-quintic") == "tracking"
    assert category("khan-sine-disturbance") == "disturbance"
    assert category("khan-noise/10x") == "robustness"
    assert category("khan-tracking-linear") == "linear"
    one_seed = sweep_stats({"a": {0: 1.0}, "b": {0: 6.0}})
    assert (one_seed["worst_cost"], one_seed["cvar10_cost"]) == (6.0, 6.0)
    assert math.isnan(one_seed["cvar10_ci_low"]) and math.isnan(one_seed["cvar10_ci_high"])
    costs = {
        "a": dict(enumerate([1.0, 2.0, 3.0, 4.0, 5.0])),
        "b": dict(enumerate([6.0, 7.0, 8.0, 9.0, 10.0])),
    }
    stats = sweep_stats(costs)
    assert (stats["worst_cost"], stats["cvar10_cost"]) == (10.0, 10.0)  # ceil(0.1 * 10) = 1 value
    assert stats["cvar10_ci_low"] <= 10.0 <= stats["cvar10_ci_high"]


def test_sweep_interval_with_a_lost_episode() -> None:
    # one lost seed out of 40: the point CVaR is inf, but (39/40)^40 = 36 % of the resamples
    # leave that seed out, so the interval's lower end stays finite and its upper end is inf
    costs = {"a": {s: 1.0 + s for s in range(40)}, "b": {s: 2.0 + s for s in range(40)}}
    costs["a"][7] = math.inf
    stats = sweep_stats(costs, n_resamples=2000)
    assert stats["worst_cost"] == stats["cvar10_cost"] == stats["cvar10_ci_high"] == math.inf
    assert math.isfinite(stats["cvar10_ci_low"])


def test_sweep_cvar_interval_matches_scipy_bootstrap_over_seeds() -> None:
    # independent oracle: scipy's percentile bootstrap resampling seed indices, each seed
    # carrying its costs in all three cases. Each seed has an effect shared by its cases (as
    # a seed's noise is), so resampling episodes instead of seeds gives a narrower interval:
    # the test tells the two apart
    rng = np.random.default_rng(7)
    n = 40
    seed_effect = rng.lognormal(0.0, 0.8, n)
    costs = {
        lb: {s: float(seed_effect[s] * scale * rng.lognormal(0.0, 0.1)) for s in range(n)}
        for lb, scale in (("m-", 1.0), ("nominal", 1.1), ("m+", 1.2))
    }
    ours = sweep_stats(costs, n_resamples=10000)

    def stat(idx: np.ndarray) -> float:
        return cvar([costs[lb][int(i)] for i in idx for lb in costs], 0.1)

    ref = scipy.stats.bootstrap(
        (np.arange(n),),
        stat,
        vectorized=False,
        n_resamples=10000,
        method="percentile",
        random_state=np.random.default_rng(1),
    ).confidence_interval
    assert ours["cvar10_ci_low"] == pytest.approx(ref.low, rel=0.03)
    assert ours["cvar10_ci_high"] == pytest.approx(ref.high, rel=0.03)
    assert ours["cvar10_ci_low"] < ours["cvar10_cost"] < ours["cvar10_ci_high"]
    episodes = [c for cs in costs.values() for c in cs.values()]
    lo_e, hi_e = bootstrap_ci(episodes, stat=lambda v: cvar(v, 0.1), n_resamples=2000)
    assert ours["cvar10_ci_high"] - ours["cvar10_ci_low"] > 1.3 * (hi_e - lo_e)


def test_pareto_front_and_figure(tmp_path: Path) -> None:
    from armbench.evaluate.reporting.figures import (
        is_learned,
        pareto_figure,
        pareto_front,
        pareto_points,
    )

    # a dominates c (both lower); b trades tracking for rate; d is worse than b on both
    pts = {"a": (1.0, 10.0), "b": (5.0, 1.0), "c": (2.0, 20.0), "d": (6.0, 2.0)}
    assert pareto_front(pts) == ["a", "b"]
    rows = []
    for ctrl, (trk, rate) in [("lqr", (1.0, 0.1)), ("sac-khan-tracking", (0.1, 4.0))]:
        for seed in range(2):
            rows += [row(ctrl, "khan-quintic", seed, "score_tracking", None, trk)]
            rows += [row(ctrl, "khan-quintic", seed, "score_rate", None, rate)]
            rows += [row(ctrl, "khan-noise/10x", seed, "success", None, float(seed == 0))]
            rows += [row(ctrl, "khan-noise/10x", seed, "score_tracking", None, math.inf)]
    got = pareto_points(rows)
    assert got["lqr"] == (1.0, 0.1, 0.5)  # the lost episode's inf is left out of the mean
    assert is_learned("sac-khan-tracking") and not is_learned("lqr")
    path = pareto_figure(tmp_path / "p.png", "khan-tracking", rows)
    assert path is not None and path.stat().st_size > 1000
    assert pareto_figure(tmp_path / "q.png", "khan-tracking", []) is None


def test_sweep_interval_resamples_all_seeds_at_once_bit_for_bit() -> None:
    """The CVaR of every resample of seeds, computed at once, equals the CVaR of each
    resample's concatenated costs, exactly (lost episodes included); unequal seeds (a failed
    unit) take the per-resample path and give the same statistics."""
    from armbench.evaluate.run.results import _cvar10, _resampled_cvar10

    rng = np.random.default_rng(3)
    by_seed = rng.lognormal(0.0, 3.0, (12, 23))
    by_seed[4, 7] = math.inf
    idx = rng.integers(0, 12, (500, 12))
    batched = _resampled_cvar10(by_seed)(idx, axis=-1)
    one_by_one = [_cvar10(np.concatenate([by_seed[i] for i in row])) for row in idx]
    assert batched.tolist() == one_by_one
    assert math.isinf(max(one_by_one)) and math.isfinite(min(one_by_one))
    by_seed[4, 7] = 5e3  # finite intervals below
    costs = {f"c{j}": {s: float(by_seed[s, j]) for s in range(12)} for j in range(23)}
    ragged = {**costs, "extra": {0: 1e4}}  # seed 0 has one more cost than the others
    for case_costs in (costs, ragged):
        groups = [np.array([cs[s] for cs in case_costs.values() if s in cs]) for s in range(12)]
        draws = np.random.default_rng(0).integers(0, 12, (500, 12))  # bootstrap_ci's draws
        stats = [_cvar10(np.concatenate([groups[i] for i in row])) for row in draws]
        lo, hi = np.quantile(stats, [0.025, 0.975], method="inverted_cdf")
        ours = sweep_stats(case_costs)
        assert (ours["cvar10_ci_low"], ours["cvar10_ci_high"]) == (lo, hi)
    assert sweep_stats(costs) != sweep_stats(ragged)
