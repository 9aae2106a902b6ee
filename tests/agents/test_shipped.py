"""The agents shipped in the package: integrity, interface, and the claims of their cards."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest

import armbench  # noqa: F401
from armbench.agents import is_residual_name, load, pretrained_dir, shipped_agents
from armbench.evaluate.shipping.cards import evaluate_card

#: the shipped agents that act on their own (the residual agents' networks are corrections,
#: tested with their bases in tests/evaluate/run/test_residual.py)
SHIPPED = [n for n in shipped_agents() if not is_residual_name(n)]
#: the v0 agents (trained on the -v0 task cost, nominal plant); the v2 ones end in -v2
V0 = [name for name in SHIPPED if not name.endswith("-v2")]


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
    steps = round(2.0 / gym.make(agent.meta["env_id"]).unwrapped.dt)  # 2 s episodes
    env = Monitor(gym.make(agent.meta["env_id"], max_episode_steps=steps))
    agent.for_env(env)
    means = {}
    for key, policy in (("agent", agent), ("lqr", make("lqr", env)), ("zero", _Zero(env))):
        env.reset(seed=0)  # the same two episodes for each policy (the resets continue the seed)
        means[key], _ = evaluate_policy(policy, env, n_eval_episodes=2)  # type: ignore[arg-type]
    # the -v0 reward is minus a cost (<= 0); an arm left without input falls or drifts off its
    # reference (on these episodes: 0.5 to 35000 cost units), a working controller costs under
    # 10 % of that (measured: at most 2.7 %, sac-marques-stable)
    assert means["zero"] < 0.0
    for key in ("agent", "lqr"):
        assert 0.1 * means["zero"] < means[key] <= 0.0, (key, means)


class _Zero:
    """The policy that applies no input."""

    def __init__(self, env: gym.Env) -> None:
        self.shape = env.action_space.shape

    def predict(self, obs: np.ndarray, *args: object, **kwargs: object) -> tuple[np.ndarray, None]:
        return np.zeros((np.asarray(obs).shape[0], *self.shape), np.float32), None


@pytest.mark.parametrize("name", V0)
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


V2 = [name for name in SHIPPED if name.endswith("-v2")]


def _shipped_rows(card: str) -> dict[str, list[str]]:
    section = card.split("## The shipped agent", 1)[1].split("\n- success bar", 1)[0]
    rows = [line.strip("|").split("|") for line in section.splitlines() if line.startswith("| ")]
    return {cells[0].strip(): [c.strip() for c in cells[1:]] for cells in rows[1:]}


@pytest.mark.parametrize("name", V2)
def test_v2_card_verdicts_are_what_the_agent_does(name: str) -> None:
    """The v2 card's per-case success, score and input variation, its ratios to LQR and its
    tangent-loop spectral radius are reproduced by re-measuring them (issue 11)."""
    from armbench.evaluate.shipping.verdicts import agent_verdicts

    card = (pretrained_dir() / name / "card.md").read_text()
    task = load(name).meta["task"]
    v = agent_verdicts(lambda env: load(name, env=env), task)
    rows = _shipped_rows(card)
    assert list(rows) == [c.case for c in v.cases]
    for c in v.cases:
        success, _, score, _, variation, lqr_variation, ratio = rows[c.case]
        assert success == f"{c.success:.0%}", c.case
        assert score == f"{c.score:.4g}" and variation == f"{c.input_variation:.4g}", c.case
        assert lqr_variation == f"{c.lqr_input_variation:.4g}", c.case
        if c.case != task:
            assert ratio == f"{c.input_variation_ratio:.3g}", c.case
    yes = {True: "yes", False: "**no**"}
    assert f"- success bar: {yes[v.succeeds]}" in card
    assert f"- input-variation bar: {yes[v.smooth]}" in card
    assert (
        f"- tangent loop stable: {yes[v.stable]} (spectral radius {v.spectral_radius:.4f})" in card
    )
