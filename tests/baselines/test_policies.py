"""Classical baselines on the nonlinear envs: known answers, closed-loop behaviour, protocol."""

from __future__ import annotations

import control
import gymnasium as gym
import numpy as np
import pytest

import armbench  # noqa: F401
from armbench.baselines import ControllerPolicy, DesignError, Policy, available, make
from armbench.envs import Disturbance, Hold, SensorNoise, Step
from armbench.evaluate.papers.published import value

DEG = np.pi / 180.0
HEADLINE = [
    "armbench/BhadraUpright-v0",
    "armbench/KhanTracking-v0",
    "armbench/MarquesStable-v0",
    "armbench/MarquesInverted-v0",
    "armbench/TextbookRR-v0",
    "armbench/CS223ABlock-v0",
    "armbench/CS223ABlockCoulomb-v0",
]


def rollout(
    env: gym.Env, policy: ControllerPolicy, steps: int, **reset_options: object
) -> tuple[np.ndarray, np.ndarray, bool]:
    """States and applied inputs of one closed-loop episode."""
    obs, _ = env.reset(seed=0, options=reset_options or None)
    state, xs, us, term = None, [], [], False
    for _ in range(steps):
        action, state = policy.predict(obs, state)
        obs, _, term, _, info = env.step(action)
        assert np.all(np.isfinite(obs))
        xs.append(info["state"])
        us.append(info["u_applied"])
        if term:
            break
    return np.asarray(xs), np.asarray(us), bool(term)


# ----------------------------------------------------------------------------- [CS223A]
def test_cs223a_pd_gains_on_the_block() -> None:
    # [CS223A]: closed-loop stiffness 36, critical damping -> kp = 11, kv = 4
    pol = make("pd", gym.make("armbench/CS223ABlock-v0"))
    np.testing.assert_allclose(pol.gains.kp, [value("cs223a/pd_kp")])  # type: ignore[attr-defined]
    np.testing.assert_allclose(pol.gains.kd, [value("cs223a/pd_kv")])  # type: ignore[attr-defined]


def test_cs223a_partitioned_gains() -> None:
    rr = make("computed-torque", gym.make("armbench/TextbookRR-v0"))
    kp = [value("cs223a/rr_kp1"), value("cs223a/rr_kp2")]
    kv = [value("cs223a/rr_kv1"), value("cs223a/rr_kv2")]
    np.testing.assert_allclose(rr.kp, kp)  # type: ignore[attr-defined]
    np.testing.assert_allclose(rr.kv, kv)  # type: ignore[attr-defined]
    block = make("computed-torque", gym.make("armbench/CS223ABlockCoulomb-v0"))
    np.testing.assert_allclose(block.kp, [value("cs223a/block_kp")])  # type: ignore[attr-defined]
    np.testing.assert_allclose(block.kv, [value("cs223a/block_kv")])  # type: ignore[attr-defined]


def test_rr_steady_state_error_under_constant_disturbance() -> None:
    # [CS223A]: the steady state satisfies M(q) Kp e = tau_dist; at q2 = 180 deg
    # M = diag(3, 1), so e = (2 / 300, 4 / 400) for tau_dist = (2, 4) N m
    env = gym.make("armbench/TextbookRR-v0", noise=SensorNoise(), max_episode_steps=2000)
    pol = make("computed-torque", env)
    xs, _, term = rollout(
        env, pol, 600, initial_state=[0.0, np.pi], disturbance=Disturbance(constant=(2.0, 4.0))
    )
    assert not term
    sse = [value("cs223a/rr_sse1"), value("cs223a/rr_sse2")]
    np.testing.assert_allclose(xs[-1, :2] - [0.0, np.pi], sse, rtol=1e-3)


def test_block_coulomb_steady_state_error() -> None:
    # [CS223A]: a constant disturbance force 4 leaves e = 4 / (4 * 9) = 0.111
    env = gym.make("armbench/CS223ABlockCoulomb-v0", noise=SensorNoise())
    pol = make("computed-torque", env)
    xs, _, _ = rollout(env, pol, 3000, initial_state=[0.0], disturbance=Disturbance(constant=4.0))
    assert xs[-1, 0] == pytest.approx(4.0 / 36.0, rel=1e-3)
    assert xs[-1, 0] == pytest.approx(value("cs223a/block_sse"), abs=5e-4)  # printed 0.111


# ----------------------------------------------------------------------------- [Bhadra]
@pytest.mark.parametrize(
    ("joint", "overshoot", "settling"),
    [
        (0, value("bhadra/lqr_overshoot_q1"), value("bhadra/lqr_settling_q1")),
        (1, value("bhadra/lqr_overshoot_q2"), value("bhadra/lqr_settling_q2")),
    ],
)
def test_bhadra_lqr_reproduces_the_documents_step_responses(
    joint: int, overshoot: float, settling: float
) -> None:
    # [Bhadra]: a 1 deg step on theta1 gives about 30 % overshoot and about 3 s settling,
    # on theta2 about 20 % and 2.5 s (nonlinear arm, no noise)
    env = gym.make("armbench/BhadraUpright-v0", noise=SensorNoise(), max_episode_steps=1000)
    pol = make("lqr", env)
    op = np.array([90 * DEG, 0.0])
    final = op.copy()
    final[joint] += 1 * DEG
    xs, _, term = rollout(
        env,
        pol,
        1000,
        initial_state=[*op, 0.0, 0.0],
        reference=Step(final=tuple(final), initial=tuple(op)),
    )
    assert not term
    y = (xs[:, :2] - op) / DEG
    t = np.arange(1, len(y) + 1) * env.unwrapped.dt
    info = control.step_info(y[:, joint], T=t, SettlingTimeThreshold=0.02)
    assert info["Overshoot"] == pytest.approx(overshoot, abs=5.0)
    assert info["SettlingTime"] == pytest.approx(settling, abs=1.0)
    assert np.max(np.abs(y[:, 1 - joint])) < 0.15  # coupling into the other joint, deg


def test_bhadra_lqr_prefilter_cuts_overshoot() -> None:
    env = gym.make("armbench/BhadraUpright-v0", noise=SensorNoise(), max_episode_steps=1500)
    pol = make("lqr", env, prefilter_rad_s=0.5)
    op = np.array([90 * DEG, 0.0])
    xs, _, _ = rollout(
        env,
        pol,
        1500,
        initial_state=[*op, 0.0, 0.0],
        reference=Step(final=(91 * DEG, 0.0), initial=tuple(op)),
    )
    y = (xs[:, 0] - op[0]) / DEG
    assert y.max() < 1.05 and y[-1] == pytest.approx(1.0, abs=0.02)


# ----------------------------------------------------------------------------- every design
# nmpc solves an NLP per step (about 3 min for these holds): slow; test_nmpc.py covers it
CASES = [
    pytest.param(env_id, name, marks=pytest.mark.slow) if name == "nmpc" else (env_id, name)
    for env_id in HEADLINE
    for name in available(gym.make(env_id))
]


@pytest.mark.parametrize(("env_id", "name"), CASES)
def test_every_design_stabilises_its_env_from_rest(env_id: str, name: str) -> None:
    """From rest at the operating point, default noise, hold the operating point for 3 s."""
    env = gym.make(env_id)
    base = env.unwrapped
    op = base.sim.q_op
    pol = make(name, env)
    steps = round(3.0 / base.dt)
    ref = Hold(tuple(op * base.model.output_gain))
    xs, us, term = rollout(env, pol, steps, initial_state=list(op), reference=ref)
    assert not term, f"{name} lost {env_id}"
    assert np.all(np.abs(us) <= base.sim.umax + 1e-9)  # limits respected
    err = np.abs(xs[-int(0.5 / base.dt) :, : base.sim.n] - op)
    tol = 0.05 if name == "pd" and "Coulomb" in env_id else 0.01  # PD sticks under Coulomb
    assert err.max() < tol


def test_marques_output_feedback_pid_uses_estimated_velocity() -> None:
    env = gym.make("armbench/MarquesInverted-v0", output_feedback=True)
    pol = make("pid", env)
    xs, _, term = rollout(
        env,
        pol,
        3000,
        initial_state=[np.pi],
        reference=Hold(np.pi * env.unwrapped.model.output_gain),
    )
    assert not term and abs(xs[-1, 0] - np.pi) < 0.02


# ----------------------------------------------------------------------------- protocol
def test_policy_protocol_and_sb3_evaluate_policy() -> None:
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    env = Monitor(gym.make("armbench/KhanTracking-v0", normalize_actions=True))
    pol = make("lqr", env)
    assert isinstance(pol, Policy)
    mean, _ = evaluate_policy(pol, env, n_eval_episodes=3)  # type: ignore[arg-type]
    assert np.isfinite(mean) and mean > -500.0 * 10


def test_evaluate_policy_on_the_native_vector_env_carries_batched_state() -> None:
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import VecMonitor

    from armbench.envs.sb3 import ArmSB3VecEnv

    venv = VecMonitor(ArmSB3VecEnv(4, task="bhadra-upright", max_episode_steps=100))
    single = gym.make("armbench/BhadraUpright-v0")
    pol = make("pid", single)  # a dynamic controller: integrators in `state`
    rewards, lengths = evaluate_policy(pol, venv, n_eval_episodes=8, return_episode_rewards=True)
    assert len(rewards) == 8 and all(length == 100 for length in lengths)


def test_state_resets_on_episode_start_and_is_validated() -> None:
    env = gym.make("armbench/BhadraUpright-v0")
    pol = make("pid", env)
    obs, _ = env.reset(seed=0)
    batch = np.stack([obs, obs])
    _, s1 = pol.predict(batch)
    _, s2 = pol.predict(batch, s1, episode_start=np.array([False, False]))
    assert not np.array_equal(s1, s2)
    _, s3 = pol.predict(batch, s2, episode_start=np.array([True, False]))
    np.testing.assert_array_equal(s3[0], s1[0])  # row 0 restarted
    with pytest.raises(ValueError, match=r"state must have shape \(2, 7\)"):
        pol.predict(batch, np.zeros((3, 7)))
    with pytest.raises(ValueError, match="observation batch must have shape"):
        pol.predict(np.zeros((2, 3)))
    single_action, _ = pol.predict(obs)
    assert single_action.shape == (2,)


def test_actions_respect_normalised_action_spaces() -> None:
    env = gym.make("armbench/MarquesStable-v0", normalize_actions=True)
    pol = make("marques-hinf", env)
    obs, _ = env.reset(seed=0, options={"reference": Hold(4.0)})
    for _ in range(50):
        action, _ = pol.predict(obs)
        assert env.action_space.contains(action)
        obs, *_ = env.step(action)


@pytest.mark.parametrize(
    ("name", "env_id", "kwargs", "match"),
    [
        (
            "lqq",
            "armbench/KhanTracking-v0",
            {},
            r"unknown controller 'lqq' \(did you mean 'lqr'\?\)",
        ),
        ("marques-hinf", "armbench/KhanTracking-v0", {}, "published controller of the marques"),
        (
            "marques-hinf",
            "armbench/MarquesStable-v0",
            {"variant": "discrete-20ms"},
            "runs at T = 20 ms",
        ),
        ("computed-torque", "armbench/KhanTracking-v0", {"gain": 3}, "unknown design options"),
    ],
)
def test_bad_designs(name: str, env_id: str, kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make(name, gym.make(env_id), **kwargs)


def test_output_feedback_envs_reject_state_feedback_designs() -> None:
    env = gym.make("armbench/KhanTracking-v0", output_feedback=True)
    for name in ("lqr", "computed-torque"):
        with pytest.raises(DesignError, match="needs measured velocities"):
            make(name, env)


def test_khan_loop_shaping_design_is_slow_like_the_papers() -> None:
    """Khan's weights give a slow loop (the paper's disturbance errors decay over 30-90 s):
    a 0.1 rad move is tracked without loss but has not converged 8 s after its start."""
    from armbench.envs import Quintic

    env = gym.make("armbench/KhanTracking-v0", max_episode_steps=1000, noise=SensorNoise())
    pol = make("hinf-loopshaping", env)
    design = pol.design  # type: ignore[attr-defined]
    assert design.gamma_min == pytest.approx(2.666, abs=1e-3)  # Khan's weights, see loopshaping
    assert design.epsilon_max > 0.25 and design.weights_ok
    xs, _, term = rollout(
        env, pol, 1000, initial_state=[0.0, 0.0], reference=Quintic(end=(0.1, 0.1), duration=2.0)
    )
    assert not term
    assert np.all(xs[-1, :2] > 0.05) and np.all(np.abs(xs[-1, :2] - 0.1) < 0.06)
    assert np.all(np.abs(xs[249, :2]) < 0.06)  # 2.5 s: far from the 0.1 rad target


def test_loop_shaping_with_automatic_pd_weights() -> None:
    env = gym.make("armbench/KhanTracking-v0")
    pol = make("hinf-loopshaping", env, weights="auto-pd", min_bandwidth=10.0)
    assert pol.design.weights_ok  # type: ignore[attr-defined]
    xs, _, term = rollout(env, pol, 300, initial_state=[0.0, 0.0], reference=Hold((0.2, -0.1)))
    assert not term
    np.testing.assert_allclose(xs[-1, :2], [0.2, -0.1], atol=0.01)


OUTPUT_FEEDBACK = [
    ("armbench/BhadraUpright-v0", n) for n in ("pid", "lqg-ltr", "hinf-loopshaping", "hinf-mixsyn")
]
OUTPUT_FEEDBACK += [
    ("armbench/MarquesInverted-v0", n) for n in ("pid", "lqg-ltr", "hinf-mixsyn", "marques-hinf")
]


@pytest.mark.parametrize(("env_id", "name"), OUTPUT_FEEDBACK)
def test_output_feedback_designs_work_without_velocities(env_id: str, name: str) -> None:
    env = gym.make(env_id, output_feedback=True)
    base = env.unwrapped
    assert not any(nm.startswith(("qd", "yd")) for nm in base.obs_names)
    pol = make(name, env)
    op = base.sim.q_op
    xs, _, term = rollout(
        env,
        pol,
        round(3.0 / base.dt),
        initial_state=list(op),
        reference=Hold(tuple(op * base.model.output_gain)),
    )
    assert not term
    assert np.max(np.abs(xs[-50:, : base.sim.n] - op)) < 0.01
