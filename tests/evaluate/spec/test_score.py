"""The benchmark score: its definition, the -v1 envs' reward, and what it ranks."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import armbench  # noqa: F401  (registers the ids)
from armbench.envs.signals import InitialState, SensorNoise
from armbench.envs.tasks import TASKS, ScoreScales, get_task
from armbench.evaluate.run.episodes import score as score_rows
from armbench.evaluate.run.episodes import simulate
from armbench.evaluate.spec.metrics import Trajectory, episode_score, tracking_metrics
from armbench.evaluate.spec.scenarios import NOMINAL, Scenario

HEADLINE_V1 = {
    "armbench/BhadraUpright-v1": "bhadra-upright",
    "armbench/KhanTracking-v1": "khan-tracking",
    "armbench/MarquesStable-v1": "marques-stable",
    "armbench/MarquesInverted-v1": "marques-inverted",
}


def _traj(e: np.ndarray, u: np.ndarray, dt: float = 0.01, umax: float = 10.0) -> Trajectory:
    n = e.shape[0]
    return Trajectory(
        t=dt * np.arange(1, n + 1),
        y=-e[:, None],
        r=np.zeros((n, 1)),
        u=u[:, None],
        u_max=[umax],
        dt=dt,
    )


def test_score_terms_by_hand() -> None:
    # 4 steps: error 0.1, 0.2, 0, 0 against a band 0.1; input 0, 5, 5, -5 against a 10 limit;
    # rate scale 100 / s at dt = 0.01 s: |du| / (100 * 0.01) = 5, 0, 10 on steps 2..4
    traj = _traj(np.array([0.1, 0.2, 0.0, 0.0]), np.array([0.0, 5.0, 5.0, -5.0]))
    one = np.ones(1)
    s = episode_score(traj, ScoreScales(tracking=0.1 * one, effort=10 * one, rate=100 * one))
    assert s["score_tracking"] == pytest.approx((1 + 4) / 4)
    assert s["score_effort"] == pytest.approx((0 + 0.25 * 3) / 4)
    assert s["score_rate"] == pytest.approx((5 + 0 + 10) / 4)
    assert s["score"] == pytest.approx(5 / 4 + 0.75 / 4 + 15 / 4)
    # the rate term is the input-variation metric over the rate scale, per step instead of
    # per interval
    tv = tracking_metrics(traj)["input_variation_per_s"][0]
    assert s["score_rate"] == pytest.approx(tv / 100 * 3 / 4)


def test_score_scales_are_validated() -> None:
    traj = _traj(np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match=r"ScoreScales.rate must be finite, > 0 and of shape"):
        episode_score(traj, ScoreScales(np.ones(1), np.ones(1), np.zeros(1)))
    with pytest.raises(ValueError, match="actuator_bandwidth must be finite and > 0"):
        get_task("khan-tracking", actuator_bandwidth=0.0)
    with pytest.raises(ValueError, match="success_band must be finite and > 0"):
        get_task("khan-tracking", success_band=-1.0)
    with pytest.raises(ValueError, match="reward must be 'cost' or 'score'"):
        get_task("khan-tracking", reward="return")


def test_scales_come_from_the_task() -> None:
    sc = TASKS["bhadra-upright"].score_scales()
    np.testing.assert_allclose(sc.tracking, [0.2 * math.pi / 180] * 2)
    np.testing.assert_allclose(sc.effort, [2000.0, 600.0])
    np.testing.assert_allclose(sc.rate, [20.0 * 2000.0, 20.0 * 600.0])


class _Chatter:
    """Bang-bang on the sign of the error: hits the band hard, chatters between the limits."""

    def __init__(self, gain: float, limit: float, index: int) -> None:
        self.gain, self.limit, self.index = gain, limit, index

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        e = np.asarray(obs)[:, self.index : self.index + 1]
        return np.clip(self.gain * e, -self.limit, self.limit).astype(np.float32), state


class _Smooth:
    """A slow PI controller on the measured error and its integral."""

    def __init__(self, kp: float, ki: float, e_index: int, ie_index: int) -> None:
        self.kp, self.ki, self.e, self.ie = kp, ki, e_index, ie_index

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        o = np.asarray(obs, dtype=np.float64)
        u = self.kp * o[:, self.e : self.e + 1] + self.ki * o[:, self.ie : self.ie + 1]
        return u.astype(np.float32), state


def test_a_chattering_controller_has_the_lower_cost_but_the_higher_score() -> None:
    # the [CS223A] block held at 0 from a 0.05 m offset under 1 mm sensor noise. A bang-bang
    # law on the measured error's sign (+-20 N) holds the block tighter than a moderate PI,
    # but the noise flips its sign: it chatters between +-20 N nearly every millisecond
    # (several thousand N/s of input variation). The task cost, blind to the input's rate,
    # ranks it first; the score charges the chatter (rate term about |du| / (30 rad/s
    # * 100 N * 1 ms) = 13 per chattering step) and ranks the smooth PI first
    scenario = Scenario(
        "test-block-hold",
        "cs223a-block",
        "hold from 0.05 m under 1 mm noise",
        "test",
        {
            "initial": InitialState(q=0.05),
            "noise": SensorNoise(position_std=1e-3),
            "max_episode_steps": 2000,
        },
        success_band=0.05,
    )
    cfg = scenario.config(NOMINAL)
    names = gym.make("armbench/CS223ABlock-v0").unwrapped.obs_names
    e_i, ie_i = names.index("e1"), names.index("ie1")
    out = {}
    for name, policy in {
        "chatter": _Chatter(1e6, 20.0, e_i),
        "smooth": _Smooth(60.0, 40.0, e_i, ie_i),
    }.items():
        eps = simulate(policy, cfg, [0, 1, 2])
        scores = [v for _, m, j, v in score_rows(scenario, NOMINAL, eps, None) if m == "score"]
        tv = np.mean([tracking_metrics(t)["input_variation_per_s"][0] for t in eps.trajectories])
        out[name] = (float(np.mean(eps.cost)), float(np.mean(scores)), float(tv))
    (chatter_cost, chatter_score, chatter_tv), (smooth_cost, smooth_score, smooth_tv) = (
        out["chatter"],
        out["smooth"],
    )
    assert chatter_tv > 5e3 and smooth_tv < 100.0  # N/s: one chatters, the other does not
    assert chatter_cost < 0.6 * smooth_cost
    assert chatter_score > 5 * smooth_score


@pytest.mark.parametrize("env_id", sorted(HEADLINE_V1))
def test_v1_return_is_minus_n_times_the_evaluators_score(env_id: str) -> None:
    # LQR keeps every episode inside the safe region, where the equality is exact: the env's
    # compiled reward and the evaluator's numpy score of the recorded trajectory
    from armbench.baselines import make

    task = HEADLINE_V1[env_id]
    env = gym.make(env_id)
    assert env.unwrapped.task.reward == "score"
    policy = make("lqr", env.unwrapped)
    steps = 300 if task.startswith("marques") else env.spec.max_episode_steps
    env = gym.make(env_id, max_episode_steps=steps)
    obs, _ = env.reset(seed=5)
    ret, state, start = 0.0, None, True
    for _ in range(steps):
        action, state = policy.predict(obs[None], state, episode_start=np.array([start]))
        start = False
        obs, reward, terminated, truncated, _ = env.step(action[0])
        ret += reward
        assert not terminated
        if truncated:
            break
    # the evaluator's score of the same episode (same seed: the same noise and setpoints)
    cfg = get_task(task, max_episode_steps=steps)
    policy = make("lqr", env.unwrapped)
    eps = simulate(policy, cfg, [5])
    traj = eps.trajectories[0]
    assert traj.t.size == steps and not traj.diverged
    s = episode_score(traj, cfg.score_scales())
    assert ret == pytest.approx(-steps * s["score"], rel=1e-9)
    # and the v0 env's return is still the task cost, which differs
    assert eps.cost[0] != pytest.approx(-ret, rel=1e-3)


@pytest.mark.parametrize("env_id", sorted(HEADLINE_V1))
def test_v1_ids_are_the_v0_tasks_with_the_score_reward(env_id: str) -> None:
    v1 = gym.make(env_id).unwrapped.task
    v0 = gym.make(env_id.replace("-v1", "-v0")).unwrapped.task
    assert v0.reward == "cost" and v1.reward == "score"
    assert v1 == v0.replace(reward="score")


def test_leaving_the_safe_region_costs_the_last_step_for_every_remaining_step() -> None:
    # zero torque: the upright arm falls out of its safe region. The terminal reward is
    # -(c_K (1 + remaining steps) + termination_cost), with c_K recomputed here from the true
    # state and the applied inputs
    env = gym.make("armbench/BhadraUpright-v1")
    env.reset(seed=0)
    sim = env.unwrapped.sim
    sc = TASKS["bhadra-upright"].score_scales()
    u_prev, k, terminated = np.zeros(2), 0, False
    while not terminated:
        _, r, terminated, truncated, info = env.step(np.full(2, 1.0, dtype=np.float32))
        k += 1
        assert not truncated
        if not terminated:
            u_prev = info["u_applied"]
    y, ref = sim.true_output_and_reference()
    e = ref[0] - y[0]
    u = info["u_applied"]
    c = np.sum((e / sc.tracking) ** 2) + np.sum((u / sc.effort) ** 2)
    c += np.sum(np.abs(u - u_prev) / (sc.rate * 0.01))
    expected = c * (1 + 500 - k) + TASKS["bhadra-upright"].termination_cost
    assert r == pytest.approx(-expected, rel=1e-9)
    # the -v0 reward of the same fall charges the termination cost once
    v0 = gym.make("armbench/BhadraUpright-v0")
    v0.reset(seed=0)
    for _ in range(k):
        _, r0, done, _, _ = v0.step(np.full(2, 1.0, dtype=np.float32))
    assert done and -1000.0 - 1e5 < r0 < -1000.0


def test_training_on_a_v1_id_trains_on_the_score() -> None:
    pytest.importorskip("stable_baselines3")
    from armbench.agents import TrainConfig
    from armbench.agents.training import make_train_env

    for cfg, reward in [
        (TrainConfig(algo="ppo", task="armbench/KhanTracking-v1"), "score"),
        (TrainConfig(algo="ppo", task="armbench/KhanTracking-v0"), "cost"),
        (TrainConfig(algo="ppo", task="khan-tracking"), "score"),  # a headline task's default
        (TrainConfig(algo="ppo", task="khan-tracking", reward="cost"), "cost"),
    ]:
        venv = make_train_env(cfg, n_envs=2, seed=0)
        assert venv.venv.venv.sim.task.reward == reward
