"""The rate action: the agent moves its input at up to the actuator's slew rate."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import armbench  # noqa: F401
from armbench.agents import RatePolicy, TrainConfig, load, train
from armbench.agents.rate import RateAction, rate_vec_env_class
from armbench.envs.tasks import get_task

TINY_SAC = {"learning_starts": 100, "gradient_steps": 1, "batch_size": 64}


def test_a_rate_action_moves_the_input_by_at_most_one_slew_step() -> None:
    # khan: 200 N m limits, 10 rad/s actuator bandwidth (2000 N m/s), 10 ms period
    task = get_task("khan-tracking")
    rate = RateAction.for_task(task.score_scales().rate, [200.0, 200.0], task.dt)
    np.testing.assert_allclose(rate.step, [2000.0 * 0.01 / 200.0] * 2)  # 0.1 of u_max per step
    u = rate.apply(np.array([[0.0, 0.95]]), [[0.5, 1.0]])
    np.testing.assert_allclose(u, [[0.05, 1.0]])  # +0.05, and clipped at the limit
    np.testing.assert_allclose(rate.apply(u, [[-3.0, -1.0]]), [[-0.05, 0.9]])  # |a| <= 1
    with pytest.raises(ValueError, match="> 0"):
        RateAction.for_task([1.0], [0.0], 0.01)


def test_the_training_wrapper_applies_and_observes_the_input() -> None:
    from armbench.envs.sb3 import ArmSB3VecEnv

    base = ArmSB3VecEnv(3, task="khan-tracking", normalize_actions=True)
    rate = RateAction(step=np.array([0.1, 0.2]))
    venv = rate_vec_env_class()(base, rate)
    venv.seed(0)
    obs = venv.reset()
    assert obs.shape == (3, base.observation_space.shape[0] + 2)
    np.testing.assert_array_equal(obs[:, -2:], 0.0)
    expected = np.zeros((3, 2))
    rng = np.random.default_rng(1)
    for _ in range(20):
        a = rng.uniform(-1.5, 1.5, (3, 2))
        expected = np.clip(expected + np.clip(a, -1, 1) * [0.1, 0.2], -1, 1)
        obs, _, dones, _ = venv.step(a)
        # the plant got the input (N m) and the agent sees it (normalised)
        np.testing.assert_allclose(base.venv.sim.u_cmd, expected * 200.0, rtol=1e-6)
        np.testing.assert_allclose(obs[:, -2:], expected, rtol=1e-6)
        assert not dones.any()


def test_a_rate_agent_ends_an_episode_with_its_input_in_the_terminal_observation() -> None:
    from armbench.envs.sb3 import ArmSB3VecEnv

    base = ArmSB3VecEnv(2, task="khan-tracking", normalize_actions=True, max_episode_steps=3)
    venv = rate_vec_env_class()(base, RateAction(step=np.array([0.1, 0.1])))
    venv.reset()
    for _ in range(3):
        obs, _, dones, infos = venv.step(np.ones((2, 2)))
    assert dones.all()
    np.testing.assert_allclose(infos[0]["terminal_observation"][-2:], [0.3, 0.3], rtol=1e-6)
    np.testing.assert_array_equal(obs[:, -2:], 0.0)  # the next episode starts at zero


@pytest.fixture(scope="module")
def rate_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    cfg = TrainConfig(
        algo="sac",
        task="khan-tracking",
        action_mode="rate",
        timesteps=512,
        n_envs=4,
        seed=0,
        out=str(tmp_path_factory.mktemp("runs")),
        eval_freq=256,
        n_eval_episodes=2,
        overrides=TINY_SAC,
    )
    return train(cfg)


def test_the_deployed_rate_agent_acts_as_the_trained_model(rate_run: Path) -> None:
    """RatePolicy on the env's own observations, its state carrying the input, commands what
    the SB3 model commands through the training wrapper (normalised observations)."""
    from stable_baselines3 import SAC
    from stable_baselines3.common.vec_env import VecNormalize

    from armbench.envs.sb3 import ArmSB3VecEnv

    env = gym.make("armbench/KhanTracking-v1", normalize_actions=True)
    agent = load(rate_run, env=env)
    assert isinstance(agent, RatePolicy)
    assert agent.obs_names[-2:] == ("u_prev1", "u_prev2")
    model = SAC.load(rate_run / "model.zip", device="cpu")
    base = ArmSB3VecEnv(2, task="khan-tracking", normalize_actions=True)
    wrapped = rate_vec_env_class()(base, agent.rate)
    vecnorm = VecNormalize.load(str(rate_run / "vecnormalize.pkl"), wrapped)
    vecnorm.training = False
    wrapped.seed(4)
    obs = wrapped.reset()
    state = None
    for k in range(30):
        raw = obs[:, :-2]  # the env's own entries; the agent keeps its input itself
        ours, state = agent.predict(raw, state, episode_start=np.array([k == 0] * 2))
        sb3, _ = model.predict(vecnorm.normalize_obs(obs), deterministic=True)
        obs, _, _, _ = wrapped.step(sb3)
        np.testing.assert_allclose(ours, wrapped.u, rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(state, wrapped.u, rtol=1e-5, atol=1e-5)


def _hand_made_rate_agent(env: gym.Env) -> RatePolicy:
    """A rate agent with one tanh layer: ``a_j = tanh(2 e_j + ie_j - 0.2 qd_j - 0.5 u_j)``
    (``u_j`` its previous input / u_max), 0.1 u_max per step on khan."""
    from armbench.agents.artifact import Layer

    names = [*env.unwrapped.obs_names, "u_prev1", "u_prev2"]
    w = np.zeros((2, len(names)))
    for j in range(2):
        for name, gain in (("e", 2.0), ("ie", 1.0), ("qd", -0.2), ("u_prev", -0.5)):
            w[j, names.index(f"{name}{j + 1}")] = gain
    meta = {
        "name": "hand-made-rate",
        "obs_names": names,
        "u_max": [200.0, 200.0],
        "squash": "tanh",
        "action_mode": "rate",
        "rate_step": [0.1, 0.1],
    }
    return RatePolicy(meta, [Layer("linear", w, np.zeros(2))]).for_env(env)


def test_a_rate_agent_is_evaluated_and_linearised_with_its_input_as_a_state() -> None:
    from armbench.evaluate.linear.closedloop import linearize_loop
    from armbench.evaluate.run.episodes import simulate

    env = gym.make("armbench/KhanTracking-v0")
    agent = _hand_made_rate_agent(env)
    episodes = simulate(agent, get_task("khan-tracking"), [0])
    inputs = episodes.trajectories[0].u  # N m, one row per step
    # at most one slew step (2000 N m/s * 10 ms = 20 N m) per period, from zero
    assert np.max(np.abs(np.diff(np.vstack([np.zeros(2), inputs]), axis=0))) <= 20.0 + 1e-6
    lin = linearize_loop(agent, env)
    assert len(lin.controller_states) == 2  # the previous input, per joint
    # at rest the rate is zero, tanh(x*) = 0: u = 200 (c + 0.1 tanh(... - 0.5 c)) [N m] has
    # du/dc = 200 (1 - 0.1 * 0.5) = 190 N m per unit of the normalised previous input
    np.testing.assert_allclose(lin.jacobian.du_dc, 190.0 * np.eye(2), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(lin.jacobian.dc_dc * 200.0, lin.jacobian.du_dc, rtol=1e-6)


def test_a_rate_agent_decides_every_period() -> None:
    with pytest.raises(ValueError, match="action_repeat 10"):
        TrainConfig(algo="sac", task="marques-stable", action_mode="rate")
    TrainConfig(algo="sac", task="marques-stable", action_mode="rate", action_repeat=1)
    with pytest.raises(ValueError, match="'input' or 'rate'"):
        TrainConfig(algo="sac", task="khan-tracking", action_mode="slew")  # type: ignore[arg-type]
