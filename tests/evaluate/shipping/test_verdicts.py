"""The v2 agents' shipping bars (armbench.evaluate.shipping.verdicts) and the seed choice of
their cards."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest

import armbench  # noqa: F401
from armbench.baselines import make
from armbench.evaluate.shipping.cards import SeedResult, median_seed
from armbench.evaluate.shipping.verdicts import AgentVerdicts, CaseVerdict, agent_verdicts

SEEDS = (1000, 1001, 1002)


class _Dithered:
    """LQR plus a +-``amplitude`` square wave flipping every step (a chattering input)."""

    def __init__(self, env: Any, amplitude: float) -> None:
        self.lqr, self.amplitude, self.sign = make("lqr", env), amplitude, 1.0

    def predict(
        self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> Any:
        action, _ = self.lqr.predict(obs, deterministic=True)
        self.sign = -self.sign
        return action + self.sign * self.amplitude, None


def test_lqr_against_itself_meets_every_bar() -> None:
    v = agent_verdicts(lambda env: make("lqr", env), "khan-tracking", seeds=SEEDS)
    assert [c.case for c in v.cases] == ["khan-tracking", "khan-quintic"]
    for c in v.cases:
        assert (c.success, c.score, c.input_variation) == (
            c.lqr_success,
            c.lqr_score,
            c.lqr_input_variation,
        )
    assert v.max_input_variation_ratio == 1.0 and v.seeds == 3
    assert v.succeeds and v.smooth and v.stable and v.passes
    assert 0.0 < v.spectral_radius < 1.0


def test_a_chattering_policy_fails_the_input_variation_bar() -> None:
    # a 2 N m square wave every 10 ms adds 2 * 2 N m / 10 ms = 400 N m/s per joint to LQR's
    # ~315 N m/s: a ratio near 2.3; 5 N m adds 1000 N m/s (ratio near 4.2)
    small = agent_verdicts(lambda env: _Dithered(env, 2.0), "khan-tracking", seeds=SEEDS)
    large = agent_verdicts(lambda env: _Dithered(env, 5.0), "khan-tracking", seeds=SEEDS)
    assert 1.5 < small.max_input_variation_ratio < 3.0 and small.smooth
    assert large.max_input_variation_ratio > 3.0 and not large.smooth and not large.passes


def test_unknown_task() -> None:
    with pytest.raises(ValueError, match="no shipping bars for task 'textbook-rr'"):
        agent_verdicts(lambda env: make("lqr", env), "textbook-rr")


def _case(name: str, score: float, ratio: float) -> CaseVerdict:
    return CaseVerdict(name, 1.0, 1.0, score, 1.0, ratio * 10.0, 10.0)


def _seed(seed: int, scores: tuple[float, float]) -> SeedResult:
    cases = (_case("task", scores[0], 1.0), _case("move", scores[1], 2.0))
    return SeedResult(seed, 10, 20, 60.0, AgentVerdicts("khan-tracking", cases, 0.5, 20))


def test_the_median_seed_ships_not_the_best() -> None:
    seeds = [_seed(0, (3.0, 3.0)), _seed(1, (1.0, 1.0)), _seed(2, (2.0, 4.0))]
    # mean scores 3, 1, 3: sorted (1, seed 1), (3, seed 0), (3, seed 2): the middle is seed 0
    assert median_seed(seeds).seed == 0
    assert median_seed(seeds[1:]).seed == 1  # two seeds: the lower middle
    assert median_seed([_seed(5, (math.inf, 1.0)), *seeds[1:]]).seed == 2  # inf ranks last


def test_a_nan_ratio_fails_the_bar() -> None:
    cases = (_case("task", 1.0, 1.0), _case("a", 1.0, 1.0), _case("b", 1.0, math.nan))
    v = AgentVerdicts("khan-tracking", cases, 0.5, 20)
    assert math.isnan(v.max_input_variation_ratio) and not v.smooth
    assert AgentVerdicts("khan-tracking", cases[:2], np.nan, 20).stable is False


def test_a_cloned_rate_agents_card_says_how_it_was_trained() -> None:
    from armbench.evaluate.shipping.cards import model_card_v2

    imitation = {
        "expert": "lqr", "samples": 200_000, "noise": 0.1, "epochs": 30,
        "initial_action_rmse": 0.25, "action_rmse": 0.0047,
    }  # fmt: skip
    meta = {
        "name": "ppo-khan-tracking-v2", "task": "khan-tracking",
        "env_id": "armbench/KhanTracking-v1",
        "algo": "ppo", "layers": [{"kind": "linear", "shape": [64, 8]}],
        "action_mode": "rate", "rate_step": [0.1, 0.1], "imitation": imitation,
    }  # fmt: skip
    clone = _seed(1, (2.0, 2.0)).verdicts
    rl = _seed(1, (1.0, 1.0)).verdicts
    seeds = [_seed(0, (1.0, 1.0)), dataclasses.replace(_seed(1, (1.0, 1.0)), clone=clone, rl=rl)]
    card = model_card_v2(meta, seeds, seeds[1], ["cmd0", "cmd1"], "median")
    assert "moves the normalised input by at most 0.1, 0.1" in card
    assert "behaviour clone of `lqr`" in card and "action RMSE 0.25 -> 0.0047" in card
    assert "- shipped: seed 1. median" in card and "critic warm-up" not in card
    warm = model_card_v2(
        {**meta, "imitation": {**imitation, "critic_warmup": 20000}}, seeds, seeds[1], ["c"], "m"
    )
    assert "the actor was frozen for the first 20000 env steps" in warm
    assert "behaviour-cloning term" not in warm
    bc = model_card_v2(
        {**meta, "imitation": {**imitation, "bc_weight": 0.4}}, seeds, seeds[1], ["c"], "m"
    )
    assert "behaviour-cloning term (`--bc-weight 0.4`, TD3+BC" in bc
    same = model_card_v2(meta, seeds, seeds[1], ["c"], "m", {"v2": 0.76, "v0": 0.76})
    assert "- standard-suite success: 76% (the v0 agent: 76%; raised: **no**)" in same
    up = model_card_v2(meta, seeds, seeds[1], ["c"], "m", {"v2": 0.81, "v0": 0.68})
    assert "- standard-suite success: 81% (the v0 agent: 68%; raised: yes)" in up
    table = card.split("## Before and after reinforcement learning")[1]
    rows = [line.split("|")[1:-1] for line in table.splitlines() if line.startswith("| 1 |")]
    # seed 1 only (seed 0 has no clone): its clone (mean score 2) and its agent after RL (1)
    assert [[c.strip() for c in row[1:3]] for row in rows] == [
        ["clone", "100%"],
        ["after RL", "100%"],
    ]
    assert [row[3].strip() for row in rows] == ["2", "1"]
    shipped_clone = dataclasses.replace(seeds[1], verdicts=clone)
    card = model_card_v2(meta, seeds, shipped_clone, ["cmd0", "cmd1"], "the clone")
    assert "- shipped: seed 1 (its behaviour clone, before reinforcement learning)." in card
    plain = model_card_v2(
        {**meta, "action_mode": "input", "imitation": None}, seeds[:1], seeds[0], ["c"], "m"
    )
    assert "clone" not in plain.split("## Training seeds")[1].split("## The shipped")[0].lower()


def test_the_card_takes_the_iqm_over_training_seeds_and_episodes_relative_to_lqr() -> None:
    from scipy import stats

    from armbench.evaluate.shipping.cards import model_card_v2, relative_scores

    def seed(n: int, task: tuple[float, ...], move: tuple[float, ...]) -> SeedResult:
        cases = (
            CaseVerdict("task", 1.0, 1.0, 0.0, 2.0, 1.0, 1.0, task, (1.0, 3.0)),  # LQR mean 2
            CaseVerdict("move", 1.0, 1.0, 0.0, 10.0, 1.0, 1.0, move, (10.0, 10.0)),  # LQR 10
        )
        return SeedResult(n, 10, 20, 60.0, AgentVerdicts("khan-tracking", cases, 0.5, 2))

    seeds = [seed(0, (1.0, 2.0), (5.0, 20.0)), seed(1, (4.0, 2.0), (10.0, 10.0))]
    agent, lqr = relative_scores(seeds)  # type: ignore[misc]
    # rows: (seed 0, episode 0), (seed 0, episode 1), (seed 1, ...); columns: task, move
    np.testing.assert_allclose(agent, [[0.5, 0.5], [1.0, 2.0], [2.0, 1.0], [1.0, 1.0]])
    np.testing.assert_allclose(lqr, [[0.5, 1.0], [1.5, 1.0]])
    meta = {"name": "x-v2", "task": "khan-tracking", "env_id": "e", "algo": "ppo", "layers": []}
    card = model_card_v2(meta, seeds, seeds[0], ["c0", "c1"], "median")
    iqm = stats.trim_mean(agent, 0.25, axis=None)  # the middle 4 of the 8 values: all 1s
    assert iqm == 1.0
    assert "2 training seeds x 2 episodes of each of the 2 cases" in card
    assert f"- this agent's 2 training seeds: **{iqm:.3g}** [" in card
    assert f"- LQR (the same episodes): {stats.trim_mean(lqr, 0.25, axis=None):.3g} [" in card
    without = [dataclasses.replace(s, verdicts=AgentVerdicts("khan-tracking", (
        CaseVerdict("task", 1.0, 1.0, 0.0, 2.0, 1.0, 1.0),), 0.5, 2)) for s in seeds]  # fmt: skip
    assert relative_scores(without) is None
