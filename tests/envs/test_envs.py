"""Single environments: API checks, determinism, signals, limits and error paths."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import armbench  # noqa: F401  (registers the ids)
from armbench.envs import (
    Disturbance,
    Hold,
    MultiStep,
    Quintic,
    Randomization,
    SensorNoise,
    Sinusoid,
    SquareWave,
    Step,
    env_entries,
)
from armbench.envs.kernels import D_SENSOR_SCALE

ENV_IDS = [e.id for e in env_entries()]
DEG = np.pi / 180.0


@pytest.mark.filterwarnings("ignore:.*Box observation space (maximum|minimum) value is")
@pytest.mark.filterwarnings("ignore:.*we recommend using a symmetric and normalized space")
@pytest.mark.parametrize("normalize", [False, True])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_check_env(env_id: str, normalize: bool) -> None:
    # Observations are unbounded (Gaussian sensor noise), as in Gymnasium's MuJoCo envs; the
    # physical action space is deliberately not normalised (normalize_actions=True is).
    env = gym.make(env_id, normalize_actions=normalize)
    gym_check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sb3_check_env(env_id: str) -> None:
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    sb3_checker.check_env(gym.make(env_id, normalize_actions=True).unwrapped, warn=True)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_bit_identical(env_id: str) -> None:
    def rollout(seed: int) -> tuple[np.ndarray, np.ndarray]:
        env = gym.make(env_id)
        env.action_space.seed(seed)
        obs, _ = env.reset(seed=seed)
        out, rew = [obs], []
        for _ in range(300):
            obs, r, term, trunc, _ = env.step(env.action_space.sample())
            out.append(obs)
            rew.append(r)
            if term or trunc:
                obs, _ = env.reset()
                out.append(obs)
        return np.asarray(out), np.asarray(rew)

    a, b, c = rollout(3), rollout(3), rollout(4)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_pickle_roundtrip(env_id: str) -> None:
    env = gym.make(env_id)
    env.reset(seed=0)
    clone = pickle.loads(pickle.dumps(env))
    a = env.action_space.sample()
    np.testing.assert_array_equal(env.step(a)[0], clone.step(a)[0])


def test_observation_layout_and_units() -> None:
    env = gym.make("armbench/BhadraUpright-v0", noise=SensorNoise())
    obs, info = env.reset(
        seed=0,
        options={
            "initial_state": [91 * DEG, -1 * DEG, 0.1, 0.2],
            "reference": Hold((90 * DEG, 0.0)),
        },
    )
    names = env.unwrapped.obs_names
    o = dict(zip(names, obs.astype(np.float64), strict=True))
    assert o["q1"] == pytest.approx(91 * DEG, abs=1e-6)
    assert o["q2"] == pytest.approx(-1 * DEG, abs=1e-6)
    assert (o["qd1"], o["qd2"]) == pytest.approx((0.1, 0.2), abs=1e-6)
    assert o["r1"] == pytest.approx(90 * DEG, abs=1e-6)
    assert o["e1"] == pytest.approx(-1 * DEG, abs=1e-6)
    assert o["e2"] == pytest.approx(1 * DEG, abs=1e-6)
    assert o["ie1"] == 0.0
    np.testing.assert_array_equal(info["state"], [91 * DEG, -1 * DEG, 0.1, 0.2])
    obs, *_ = env.step(np.zeros(2, np.float32))
    o = dict(zip(names, obs.astype(np.float64), strict=True))
    assert o["ie1"] == pytest.approx(o["e1"] * 0.01, rel=1e-5)  # integral of the error, rad s


def test_output_feedback_and_sincos_layouts() -> None:
    env = gym.make(
        "armbench/TwoLinkArm-v0",
        arm="khan",
        output_feedback=True,
        angle_encoding="sincos",
        reference_derivatives=0,
        integral_error=False,
    )
    assert env.unwrapped.obs_names == (
        "sin_q1",
        "cos_q1",
        "sin_q2",
        "cos_q2",
        "r1",
        "r2",
        "e1",
        "e2",
    )
    obs, _ = env.reset(seed=0, options={"initial_state": [0.3, -0.2]})
    assert obs.shape == (8,)
    np.testing.assert_allclose(
        obs[:4], np.array([np.sin(0.3), np.cos(0.3), np.sin(-0.2), np.cos(-0.2)]), atol=2e-2
    )  # noisy
    marques = gym.make("armbench/MarquesStable-v0", output_feedback=True)
    assert marques.unwrapped.obs_names == ("y1", "r1", "rd1", "rdd1", "e1", "ie1")


def test_marques_adc_quantisation_and_volts() -> None:
    env = gym.make("armbench/MarquesStable-v0")
    obs, _ = env.reset(seed=0, options={"initial_state": [0.5]})
    quantum = 6.96 / 1024
    y = float(obs[0])
    assert abs(y / quantum - round(y / quantum)) < 1e-3  # measured volts are ADC codes
    assert y == pytest.approx(0.5 * 6.96 / (2 * np.pi), abs=0.02)  # 2 mV noise + 1 LSB


def test_saturation_is_reported_and_applied() -> None:
    env = gym.make("armbench/KhanTracking-v0")
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([500.0, -50.0], np.float32))
    np.testing.assert_allclose(info["u_applied"], [200.0, -50.0])
    np.testing.assert_allclose(info["saturation"], [300.0, 0.0])


def test_normalized_actions_scale_to_limits() -> None:
    env = gym.make("armbench/MarquesStable-v0", normalize_actions=True)
    assert env.action_space.low[0] == -1.0 and env.action_space.high[0] == 1.0
    env.reset(seed=0)
    info = env.step(np.array([0.5], np.float32))[-1]
    np.testing.assert_allclose(info["u_applied"], [5.0])  # volts


def test_gymnasium_rescale_wrapper_is_equivalent() -> None:
    from gymnasium.wrappers import RescaleAction

    one = np.ones(2, np.float32)
    a = RescaleAction(gym.make("armbench/KhanTracking-v0"), -one, one)
    b = gym.make("armbench/KhanTracking-v0", normalize_actions=True)
    a.reset(seed=5)
    b.reset(seed=5)
    act = np.array([0.3, -0.7], np.float32)
    np.testing.assert_allclose(a.step(act)[0], b.step(act)[0], rtol=1e-6)


@pytest.mark.parametrize(
    ("action", "err", "match"),
    [
        (np.array([np.nan, 0.0]), ValueError, "not finite"),
        (np.array([np.inf, 0.0]), ValueError, "not finite"),
        (np.zeros(3), ValueError, r"action must have shape \(2,\)"),
        (np.zeros((2, 2)), ValueError, r"action must have shape \(2,\)"),
    ],
)
def test_bad_actions(action: np.ndarray, err: type[Exception], match: str) -> None:
    env = gym.make("armbench/KhanTracking-v0").unwrapped
    env.reset(seed=0)
    before = env.sim.x.copy()
    with pytest.raises(err, match=match):
        env.step(action)
    np.testing.assert_array_equal(env.sim.x, before)  # a rejected action changes nothing


@pytest.mark.parametrize(
    ("options", "err", "match"),
    [
        ({"initial": [0, 0]}, ValueError, "unknown reset option"),
        ({"initial_state": [0, 0, 0]}, ValueError, "must have 2 .q. or 4"),
        ({"initial_state": [np.nan, 0]}, ValueError, "must be finite"),
        ({"initial_state": [0.0, 4.0]}, ValueError, "outside the task's safe region"),
        ({"initial_state": [0, 0, 100.0, 0]}, ValueError, "outside the task's safe region"),
        ({"reference": (0.1, 0.2)}, TypeError, "must be a Reference"),
        ({"reference": Step(final=(0.1, 0.2, 0.3))}, ValueError, "one per joint"),
        ({"reference": Hold((np.nan, 0.0))}, ValueError, "finite"),
        ({"reference": MultiStep(low=1.0, high=0.0)}, ValueError, "low <= high"),
        ({"reference": Quintic(end=0.0, duration=0.0)}, ValueError, "duration must be > 0"),
        ({"disturbance": 3.0}, TypeError, "must be a Disturbance"),
        ({"disturbance": Disturbance(noise_std=-1.0)}, ValueError, "noise_std must be >= 0"),
        ({"params": {"mass": 2.0}}, ValueError, "no field 'mass'"),
        ({"params": {"m1": -2.0}}, ValueError, r"m1 must be > 0"),
    ],
)
def test_bad_reset_options(options: dict, err: type[Exception], match: str) -> None:
    env = gym.make("armbench/KhanTracking-v0")
    with pytest.raises(err, match=match):
        env.reset(seed=0, options=options)


@pytest.mark.filterwarnings("ignore:.*render_mode='window' that is not in the possible")
@pytest.mark.parametrize(
    ("kwargs", "err", "match"),
    [
        ({"arm": "kahn"}, ValueError, r"unknown arm 'kahn' \(did you mean 'khan'\?\)"),
        ({"arm": "marques"}, ValueError, "use armbench/OneLinkArm-v0"),
        ({"dt": -0.01}, ValueError, "dt must be a positive control period"),
        ({"substeps": 0}, ValueError, r"substeps must be an integer in \[1, 1000\]"),
        ({"angle_encoding": "deg"}, ValueError, "angle_encoding must be"),
        ({"action_limit": (10.0, 0.0)}, ValueError, "action_limit must be finite and > 0"),
        ({"noise": SensorNoise(position_std=-1.0)}, ValueError, "SensorNoise"),
        ({"dtt": 0.01}, ValueError, r"unknown task option 'dtt' \(did you mean 'dt'\?\)"),
        ({"render_mode": "window"}, ValueError, "render_mode must be one of"),
        ({"task": "khan-tracking", "arm": "bhadra"}, ValueError, "contradicts task"),
    ],
)
def test_bad_constructor_arguments(kwargs: dict, err: type[Exception], match: str) -> None:
    with pytest.raises(err, match=match):
        gym.make("armbench/TwoLinkArm-v0", **kwargs)


def test_reference_generators_match_their_definitions() -> None:
    env = gym.make("armbench/TwoLinkArm-v0", arm="khan", noise=SensorNoise()).unwrapped
    i_r = env.obs_names.index("r1")

    def refs(reference, steps: int = 300) -> np.ndarray:  # type: ignore[no-untyped-def]
        obs, _ = env.reset(seed=0, options={"reference": reference, "initial_state": [0.0, 0.0]})
        out = [obs[i_r : i_r + 6]]
        for _ in range(steps):
            obs, *_ = env.step(np.zeros(2, np.float32))
            out.append(obs[i_r : i_r + 6])
        return np.asarray(out, dtype=np.float64)  # r1, r2, rd1, rd2, rdd1, rdd2

    t = np.arange(301) * env.dt
    # quintic: zero velocity and acceleration at both ends, exact end points, then hold
    q = refs(Quintic(end=(np.pi / 4, np.pi / 2), duration=2.0, t_start=0.5))
    assert q[0, 0] == 0.0 and q[-1, 0] == pytest.approx(np.pi / 4, abs=1e-6)
    assert q[-1, 1] == pytest.approx(np.pi / 2, abs=1e-6)
    np.testing.assert_allclose(q[[0, 50, 250, 300], 2:], 0.0, atol=1e-6)
    # velocity is the derivative of position (central differences)
    np.testing.assert_allclose(np.gradient(q[:, 0], env.dt)[60:240], q[60:240, 2], atol=2e-3)
    np.testing.assert_allclose(np.gradient(q[:, 2], env.dt)[60:240], q[60:240, 4], atol=2e-2)
    # sinusoid
    s = refs(Sinusoid(amplitude=0.2, frequency=3.0, offset=0.1, phase=0.5))
    np.testing.assert_allclose(s[:, 0], 0.1 + 0.2 * np.sin(3.0 * t + 0.5), atol=1e-6)
    np.testing.assert_allclose(s[:, 2], 0.6 * np.cos(3.0 * t + 0.5), atol=1e-5)
    np.testing.assert_allclose(s[:, 4], -1.8 * np.sin(3.0 * t + 0.5), atol=1e-5)
    # square wave, period 1 s
    w = refs(SquareWave(amplitude=0.3, period=1.0))
    np.testing.assert_allclose(w[:, 0], np.where((t % 1.0) < 0.5, 0.3, -0.3), atol=1e-6)
    # step at 1 s
    st = refs(Step(final=(0.2, -0.1), time=1.0, initial=(0.0, 0.0)))
    np.testing.assert_allclose(st[:, 0], np.where(t >= 1.0 - 1e-9, 0.2, 0.0), atol=1e-6)
    # multi-step: piecewise constant, within bounds, reproducible per seed
    m = refs(MultiStep(low=-0.5, high=0.5, interval=0.5))
    seg = np.floor(t / 0.5 + 1e-9).astype(int)
    for k in np.unique(seg):
        vals = m[seg == k, 0]
        assert np.all(vals == vals[0]) and -0.5 <= vals[0] <= 0.5
    assert len(np.unique(m[:, 0])) == len(np.unique(seg))
    np.testing.assert_array_equal(m, refs(MultiStep(low=-0.5, high=0.5, interval=0.5)))


def test_constant_disturbance_equals_input_offset() -> None:
    """A constant input disturbance d is indistinguishable from adding d to the action."""
    kw = {"noise": SensorNoise()}
    a = gym.make("armbench/KhanTracking-v0", **kw)
    b = gym.make("armbench/KhanTracking-v0", **kw)
    a.reset(seed=1, options={"disturbance": Disturbance(constant=(3.0, -2.0))})
    b.reset(seed=1)
    for _ in range(50):
        oa, *_, ia = a.step(np.array([1.0, 1.0], np.float32))
        ob, *_ = b.step(np.array([4.0, -1.0], np.float32))
    np.testing.assert_allclose(oa, ob, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(ia["disturbance"], [3.0, -2.0])


def test_push_and_sinusoid_and_band_limited_disturbance() -> None:
    env = gym.make("armbench/KhanTracking-v0", max_episode_steps=2000).unwrapped
    dist = Disturbance(push_amplitude=50.0, push_time=0.1, push_duration=0.045)
    env.reset(seed=0, options={"disturbance": dist})
    d = np.array([env.step(np.zeros(2))[-1]["disturbance"][0] for _ in range(30)])
    t = np.arange(30) * env.dt
    np.testing.assert_allclose(d, np.where((t >= 0.1 - 1e-9) & (t < 0.145), 50.0, 0.0))
    env.reset(
        seed=0, options={"disturbance": Disturbance(sin_amplitude=100.0, sin_frequency=100.0)}
    )
    d = np.array([env.step(np.zeros(2))[-1]["disturbance"][1] for _ in range(30)])
    np.testing.assert_allclose(d, 100.0 * np.sin(100.0 * t), atol=1e-9)
    # band-limited noise: stationary std and a correlation time 1/bandwidth
    env.reset(seed=0, options={"disturbance": Disturbance(noise_std=2.0, noise_bandwidth=5.0)})
    d = np.array([env.step(np.zeros(2))[-1]["disturbance"] for _ in range(2000)])[200:, 0]
    assert np.std(d) == pytest.approx(2.0, rel=0.35)
    lag = int(0.2 / env.dt)  # exp(-5 * 0.2) = 0.37
    rho = np.corrcoef(d[:-lag], d[lag:])[0, 1]
    assert 0.15 < rho < 0.6


def test_sensor_noise_statistics() -> None:
    env = gym.make(
        "armbench/KhanTracking-v0",
        noise=SensorNoise(position_std=0.01, velocity_std=0.1),
        max_episode_steps=5000,
    ).unwrapped
    obs, _ = env.reset(seed=0, options={"reference": Hold((0.0, 0.0))})
    rows = []
    for _ in range(1000):
        obs, _, _, _, info = env.step(env.model.equilibrium_input(info_q := env.sim.x[0, :2]))
        rows.append(np.concatenate([obs[:4] - info["state"], info_q]))
    err = np.asarray(rows)[:, :4]
    np.testing.assert_allclose(err.std(axis=0), [0.01, 0.01, 0.1, 0.1], rtol=0.1)
    assert abs(np.corrcoef(err[:, 0], err[:, 2])[0, 1]) < 0.1  # independent channels


def test_domain_randomization_is_per_episode_and_seeded() -> None:
    rnd = Randomization(scale={"m2": (0.5, 1.5)}, absolute={"m3": (0.0, 1.0)})
    env = gym.make("armbench/KhanTracking-v0", randomization=rnd).unwrapped
    env.reset(seed=0)
    p1 = env.sim.params[0].copy()
    env.reset()
    p2 = env.sim.params[0].copy()
    assert not np.array_equal(p1, p2)
    env.reset(seed=0)
    np.testing.assert_array_equal(env.sim.params[0], p1)
    nominal = env.model.lumped
    assert not np.array_equal(p1, nominal)
    env.reset(seed=0, options={"params": {"m3": 0.25, "m2": 1.0}})  # explicit values win
    from armbench.envs import make_model

    expected = make_model("khan", m3=0.25).lumped
    np.testing.assert_array_equal(env.sim.params[0], expected)
    env2 = gym.make("armbench/KhanTracking-v0").unwrapped
    env2.reset(seed=0, options={"params": {"m3": 0.7}})

    np.testing.assert_array_equal(env2.sim.params[0], make_model("khan", m3=0.7).lumped)


def test_noise_randomization_scales_the_sensor_noise_per_episode() -> None:
    # Oracle: a fixed factor f must give, bit for bit, the episode of a task whose sensor-noise
    # stds are f times the task's (same key, same draws): the factor multiplies the stds only.
    task_noise = SensorNoise(position_std=0.01 * DEG, velocity_std=0.1 * DEG)
    f = 7.0
    fixed = gym.make(
        "armbench/BhadraUpright-v0", randomization=Randomization(noise=(f, f))
    ).unwrapped
    louder = gym.make(
        "armbench/BhadraUpright-v0",
        noise=SensorNoise(position_std=0.01 * DEG * f, velocity_std=0.1 * DEG * f),
    ).unwrapped
    quiet = gym.make("armbench/BhadraUpright-v0", noise=task_noise).unwrapped
    o_fixed, _ = fixed.reset(seed=3)
    o_louder, _ = louder.reset(seed=3)
    o_quiet, _ = quiet.reset(seed=3)
    np.testing.assert_array_equal(o_fixed, o_louder)
    assert not np.array_equal(o_fixed, o_quiet)
    u = np.zeros(2, dtype=np.float32)
    for _ in range(20):
        a, b = fixed.step(u)[0], louder.step(u)[0]
        np.testing.assert_array_equal(a, b)
    # A range: one log-uniform factor per episode, within the range, reproducible by seed.
    env = gym.make(
        "armbench/BhadraUpright-v0", randomization=Randomization(noise=(1.0, 100.0))
    ).unwrapped
    factors = []
    for k in range(400):
        env.reset(seed=k)
        factors.append(env.sim.dist_par[0, 0, D_SENSOR_SCALE])
    logs = np.log10(factors)
    assert logs.min() >= 0.0 and logs.max() <= 2.0
    assert abs(np.median(logs) - 1.0) < 0.15  # log-uniform: half the episodes below 10x
    env.reset(seed=5)
    again = env.sim.dist_par[0, 0, D_SENSOR_SCALE]
    np.testing.assert_equal(again, factors[5])
    # A single value is that value exactly and draws nothing: the plant draws of later
    # episodes are those of the same randomisation without noise.
    plant = {"scale": {"m2": (0.5, 1.5)}}
    quiet_rnd = gym.make("armbench/BhadraUpright-v0", randomization=Randomization(**plant))
    fixed_rnd = gym.make(
        "armbench/BhadraUpright-v0", randomization=Randomization(**plant, noise=(3.3, 3.3))
    )
    quiet_rnd.reset(seed=1)
    fixed_rnd.reset(seed=1)
    for _ in range(3):
        quiet_rnd.reset()
        fixed_rnd.reset()
        np.testing.assert_array_equal(
            quiet_rnd.unwrapped.sim.params, fixed_rnd.unwrapped.sim.params
        )
        assert fixed_rnd.unwrapped.sim.dist_par[0, 0, D_SENSOR_SCALE] == 3.3


@pytest.mark.parametrize("bad", [(0.0, 2.0), (3.0, 2.0), (1.0, float("inf")), [1.0, 2.0]])
def test_noise_randomization_rejects_bad_ranges(bad: object) -> None:
    with pytest.raises(ValueError, match=r"Randomization\.noise must be a"):
        Randomization(noise=bad)  # type: ignore[arg-type]


def test_leaving_safe_region_terminates() -> None:
    env = gym.make("armbench/BhadraUpright-v0")
    env.reset(seed=0)
    for k in range(1000):  # noqa: B007 (k is checked after the loop)
        obs, reward, terminated, _, info = env.step(np.array([2000.0, 600.0], np.float32))
        assert np.all(np.isfinite(obs))
        if terminated:
            break
    assert terminated and info["diverged"] and not info["nonfinite"]
    assert reward < -1000.0 + 1e-9  # the termination cost is charged
    assert k < 200


def test_non_finite_state_terminates_without_nan() -> None:
    # an absurd control period makes RK4 blow up to inf within a step
    env = gym.make("armbench/KhanTracking-v0", dt=1e3)
    env.reset(seed=0)
    obs, reward, terminated, _, info = env.step(np.array([200.0, 200.0], np.float32))
    assert terminated and info["nonfinite"] and info["diverged"]
    assert np.all(np.isfinite(obs)) and np.isfinite(reward)
    np.testing.assert_array_equal(info["state"], env.unwrapped.sim.x[0])


def test_reward_is_the_documented_quadratic_cost() -> None:
    env = gym.make("armbench/KhanTracking-v0", noise=SensorNoise()).unwrapped
    env.reset(seed=0, options={"initial_state": [0.0, 0.0], "reference": Hold((0.05, -0.02))})
    u = np.array([20.0, -10.0])
    _, reward, _, _, info = env.step(u)
    e = np.array([0.05, -0.02]) - info["state"][:2]
    expected = -(np.sum((e / 0.1) ** 2) + 0.01 * np.sum((u / 200.0) ** 2))
    assert reward == pytest.approx(expected, rel=1e-12)


def test_precision_bonus_shapes_the_reward() -> None:
    kw = {"noise": SensorNoise(), "precision_bonus": 2.0, "precision_band": (0.05, 0.1)}
    env = gym.make("armbench/KhanTracking-v0", **kw).unwrapped
    env.reset(seed=0, options={"initial_state": [0.0, 0.0], "reference": Hold((0.05, -0.02))})
    u = np.array([20.0, -10.0])
    _, reward, _, _, info = env.step(u)
    e = np.array([0.05, -0.02]) - info["state"][:2]
    cost = np.sum((e / 0.1) ** 2) + 0.01 * np.sum((u / 200.0) ** 2)
    bonus = 2.0 * 0.5 * (np.exp(-((e[0] / 0.05) ** 2)) + np.exp(-((e[1] / 0.1) ** 2)))
    assert reward == pytest.approx(-cost + bonus, rel=1e-12)
    with pytest.raises(ValueError, match="precision_bonus must be >= 0"):
        gym.make("armbench/KhanTracking-v0", precision_bonus=-1.0)


def test_render_human_with_dummy_display() -> None:
    pytest.importorskip("pygame")
    env = gym.make("armbench/MarquesStable-v0", render_mode="human")
    env.reset(seed=0)
    for _ in range(45):  # 1 ms steps, drawn every 20th
        assert env.step(np.array([5.0], np.float32))[0] is not None
    assert env.render() is None
    assert env.unwrapped.metadata["render_fps"] == 50
    env.close()


def test_render_rgb_array() -> None:
    pytest.importorskip("pygame")
    env = gym.make("armbench/KhanTracking-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (500, 500, 3) and frame.dtype == np.uint8
    env.step(np.array([200.0, 0.0], np.float32))
    for _ in range(20):
        env.step(np.array([200.0, 0.0], np.float32))
    assert not np.array_equal(frame, env.render())
    env.close()
    one = gym.make("armbench/MarquesInverted-v0", render_mode="rgb_array")
    one.reset(seed=0)
    assert one.render().shape == (500, 500, 3)
    one.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_default_randomization_preset_applies(env_id: str) -> None:
    env = gym.make(env_id, randomization="default").unwrapped
    env.reset(seed=0)
    first = env.sim.params[0].copy()
    env.reset()
    assert not np.array_equal(first, env.sim.params[0])
    assert np.all(np.isfinite(env.sim.params[0]))


def test_marques_preset_is_the_identified_interval_model() -> None:
    """plants.md: G = (0.4127 ± 0.0373) / ((0.0138 ± 0.0075) s² + (0.0402 ± 0.0276) s + 1)."""
    from armbench.envs import make_model
    from armbench.envs.tasks import RANDOMIZATION_PRESETS

    rnd = RANDOMIZATION_PRESETS["marques"]
    p = make_model("marques").params
    a = 6.96 / (2 * np.pi)
    lo, hi = rnd.scale["Km"]
    np.testing.assert_allclose([a * p.Km * lo, a * p.Km * hi], [0.4127 - 0.0373, 0.4127 + 0.0373])
    np.testing.assert_allclose(np.multiply(rnd.scale["J"], p.J), [0.0138 - 0.0075, 0.0138 + 0.0075])
    np.testing.assert_allclose(np.multiply(rnd.scale["B"], p.B), [0.0402 - 0.0276, 0.0402 + 0.0276])


def test_bad_randomization_and_region() -> None:
    with pytest.raises(TypeError, match="randomization must be a Randomization, 'default' or None"):
        gym.make("armbench/KhanTracking-v0", randomization="wide")
    with pytest.raises(ValueError, match="low <= high"):
        Randomization(scale={"m1": (1.2, 0.8)})
    with pytest.raises(ValueError, match="cannot scale unknown field 'mass'"):
        gym.make(
            "armbench/KhanTracking-v0", randomization=Randomization(scale={"mass": (1, 2)})
        ).reset(seed=0)
    with pytest.raises(ValueError, match="q_bounds must be finite"):
        gym.make("armbench/KhanTracking-v0", q_bounds=((-np.inf, np.inf), (-1.0, 1.0)))
    with pytest.raises(ValueError, match="leaves the safe region"):
        gym.make("armbench/KhanTracking-v0", q_bounds=((0.5, 1.0), (-1.0, 1.0)))
