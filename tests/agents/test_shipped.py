"""The agents shipped in the package: integrity, interface, and the claims of their cards."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest

import armbench  # noqa: F401
from armbench.agents import load, pretrained_dir, shipped_agents
from armbench.evaluate.cards import evaluate_card

SHIPPED = shipped_agents()


def test_agents_are_shipped_for_the_headline_tasks() -> None:
    tasks = {name.split("-", 1)[1] for name in SHIPPED}
    assert {"bhadra-upright", "khan-tracking"} <= tasks


def test_every_headline_task_has_ppo_and_sac_agents_that_meet_the_bar() -> None:
    # issue 4 / README: >= 90 % of 20 seeds on the nominal scenario; each card's verdict is
    # checked against a re-run of its seeds by test_card_reports_what_the_agent_does
    for task in ("bhadra-upright", "khan-tracking", "marques-stable", "marques-inverted"):
        for algo in ("ppo", "sac"):
            card = (pretrained_dir() / f"{algo}-{task}" / "card.md").read_text()
            assert "The agent meets the shipping bar" in card, f"{algo}-{task}"


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_agent_loads_and_runs_under_evaluate_policy(name: str) -> None:
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    from armbench.baselines import make

    agent = load(name)
    env = Monitor(gym.make(agent.meta["env_id"], max_episode_steps=200))
    agent.for_env(env)
    for policy in (agent, make("lqr", env)):  # the same env and the same SB3 loop for both
        mean, _ = evaluate_policy(policy, env, n_eval_episodes=2)  # type: ignore[arg-type]
        assert np.isfinite(mean)


@pytest.mark.parametrize("name", SHIPPED)
def test_card_reports_what_the_agent_does(name: str) -> None:
    """The success rate in card.md is reproduced by re-running its 20 evaluation seeds."""
    card = (pretrained_dir() / name / "card.md").read_text()
    match = re.search(r"\| this agent \| (\d+)% \|", card)
    assert match, "card.md has no success line"
    agent = load(name)
    result = evaluate_card(agent, agent.meta["env_id"], seeds=20)
    assert round(100 * result.success_rate) == int(match.group(1))
    verdict = "meets" if result.success_rate >= 0.9 else "does NOT meet"
    assert f"The agent {verdict} the shipping bar" in card
    assert (pretrained_dir() / name / "curve.png").stat().st_size > 1000
