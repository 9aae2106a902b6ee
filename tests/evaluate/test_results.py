"""The tidy table's formats and the report's statistics, on hand-made rows."""

from __future__ import annotations

import json
import math

import pytest

from armbench.evaluate.report import category, leaderboard, leaderboard_markdown
from armbench.evaluate.results import (
    cell_stats,
    from_csv,
    from_json_list,
    sort_rows,
    sweep_stats,
    to_csv,
    to_json_list,
    wilson,
)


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


def test_leaderboard_ranks_by_success_then_cost() -> None:
    rows = []
    for ctrl, ok, cost in [("good", 1, 5.0), ("cheap-but-fails", 0, 1.0), ("ok", 1, 9.0)]:
        for seed in range(4):
            rows += [row(ctrl, "khan-quintic", seed, "success", None, ok)]
            rows += [row(ctrl, "khan-quintic", seed, "cost", None, cost)]
    board = leaderboard(rows)
    assert [b.controller for b in board] == ["good", "ok", "cheap-but-fails"]
    assert [b.mean_rank for b in board] == [1.0, 2.0, 3.0]
    assert "| good | 1 | 4 | 100 % [51, 100]" in leaderboard_markdown(rows)


def test_categories_and_sweep_statistics() -> None:
    assert category("khan-quintic") == "tracking"
    assert category("khan-sine-disturbance") == "disturbance"
    assert category("khan-noise/10x") == "robustness"
    assert category("khan-tracking-linear") == "linear"
    stats = sweep_stats({"a": [1.0, 2.0, 3.0, 4.0, 5.0], "b": [6.0, 7.0, 8.0, 9.0, 10.0]})
    assert stats == {"worst_cost": 10.0, "cvar10_cost": 10.0}
