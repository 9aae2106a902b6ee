"""Issue 10 items 6 and 7: bad configurations, reset options and actions are clear errors, and
a non-finite observation is always flagged (single env and native vector env alike)."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import armbench  # noqa: F401
from armbench.envs.signals import (
    Disturbance,
    Hold,
    MultiStep,
    Quintic,
    RandomQuintic,
    SensorNoise,
    Sinusoid,
    SquareWave,
    Step,
)
from armbench.envs.tasks import get_task
from armbench.envs.vector import ArmVectorEnv

NAN = math.nan
INF = math.inf


# --------------------------------------------------------------------------- item 6: TaskConfig
@pytest.mark.parametrize(
    ("overrides", "err", "match"),
    [
        ({"error_scale": NAN}, ValueError, r"error_scale must be finite and > 0.*nan"),
        ({"error_scale": (0.1, -1.0)}, ValueError, r"error_scale must be finite and > 0"),
        ({"integral_clip": NAN}, ValueError, r"integral_clip must be a positive bound.*nan"),
        ({"integral_clip": -1.0}, ValueError, r"integral_clip must be a positive bound.*-1"),
        ({"integral_clip": "10"}, TypeError, r"integral_clip must be a positive bound"),
        ({"termination_cost": INF}, ValueError, r"termination_cost must be >= 0.*inf"),
        ({"effort_weight": NAN}, ValueError, r"effort_weight must be >= 0"),
        ({"precision_bonus": True}, TypeError, r"precision_bonus must be >= 0.*True"),
        ({"dt": True}, TypeError, r"dt must be a positive control period.*True \(bool\)"),
        ({"dt": INF}, ValueError, r"dt must be a positive control period"),
        ({"substeps": True}, TypeError, r"substeps must be an integer in \[1, 1000\], got True"),
        ({"substeps": 2.0}, TypeError, r"substeps must be an integer in \[1, 1000\], got 2.0"),
        ({"max_episode_steps": 0}, ValueError, r"max_episode_steps must be an integer >= 1"),
        ({"reference_derivatives": True}, ValueError, r"reference_derivatives must be 0, 1 or 2"),
        ({"noise": "loud"}, TypeError, r"TaskConfig.noise must be a SensorNoise.*'loud'"),
        ({"disturbance": "x"}, TypeError, r"TaskConfig.disturbance must be a Disturbance.*'x'"),
        ({"initial": (0.0, 0.0)}, TypeError, r"TaskConfig.initial must be an InitialState"),
        ({"output_feedback": "yes"}, TypeError, r"output_feedback must be True or False"),
        ({"integral_error": 1}, TypeError, r"integral_error must be True or False"),
        ({"params": {"m1": NAN}}, ValueError, r"params\['m1'\] must be a finite number"),
        ({"params": [("m1", 1.0)]}, TypeError, r"params must be a dict"),
        ({"action_limit": "big"}, TypeError, r"action_limit must be a number or one number"),
        ({"action_limit": (200.0, NAN)}, ValueError, r"action_limit must be finite and > 0"),
        ({"operating_point": (0.0, INF)}, ValueError, r"operating_point must be finite"),
        ({"qd_max": NAN}, ValueError, r"qd_max must be finite and > 0 rad/s"),
        ({"qd_max": 0.0}, ValueError, r"qd_max must be finite and > 0 rad/s"),
        ({"precision_band": 0.0}, ValueError, r"precision_band must be finite and > 0"),
        ({"success_band": True}, ValueError, r"success_band must be finite and > 0"),
        ({"actuator_bandwidth": (10.0, NAN)}, ValueError, r"actuator_bandwidth must be finite"),
        ({"q_bounds": (("a", 1.0), (0.0, 1.0))}, ValueError, r"q_bounds must be finite"),
        ({"q_bounds": ((0.0, 1.0), (0.0,))}, ValueError, r"q_bounds must be finite"),
        ({"name": 3}, TypeError, r"TaskConfig.name must be a str"),
    ],
)
def test_task_config_rejects_bad_fields(
    overrides: dict[str, Any], err: type[Exception], match: str
) -> None:
    with pytest.raises(err, match=match):
        get_task("khan-tracking", **overrides)


def test_bad_task_fields_are_errors_through_gym_make() -> None:
    # before: noise="loud" was an AttributeError, disturbance="x" a message about encode()
    with pytest.raises(TypeError, match=r"TaskConfig\.noise must be a SensorNoise"):
        gym.make("armbench/KhanTracking-v0", noise="loud")
    with pytest.raises(TypeError, match=r"TaskConfig\.disturbance must be a Disturbance"):
        gym.make("armbench/KhanTracking-v0", disturbance="x")
    with pytest.raises(TypeError, match="dt must be a positive control period"):
        gym.make("armbench/KhanTracking-v0", dt=True)


# --------------------------------------------------------------------------- item 6: reset options
@pytest.mark.parametrize(
    ("reference", "match"),
    [
        (Quintic(end=(NAN, 0.0), duration=1.0), r"Quintic.end must be finite"),
        (Quintic(end=0.0, duration=1.0, start=(0.0, INF)), r"Quintic.start must be finite"),
        (Quintic(end=0.0, duration=INF), r"Quintic.duration must be > 0 s"),
        (Quintic(end=0.0, duration=NAN), r"Quintic.duration must be > 0 s"),
        (Quintic(end=0.0, duration=1.0, t_start=NAN), r"Quintic.t_start must be finite"),
        (Sinusoid(amplitude=NAN, frequency=1.0), r"Sinusoid.amplitude must be finite"),
        (Sinusoid(amplitude=0.1, frequency=INF), r"Sinusoid.frequency must be finite"),
        (SquareWave(amplitude=0.1, period=1.0, offset=NAN), r"SquareWave.offset must be finite"),
        (SquareWave(amplitude=0.1, period=INF), r"SquareWave.period must be > 0 s"),
        (MultiStep(low=0.0, high=0.1, first=NAN), r"MultiStep.first must be finite"),
        (MultiStep(low=0.0, high=0.1, interval=NAN), r"MultiStep.interval must be > 0 s"),
        (RandomQuintic(low=NAN, high=0.0, duration=1.0), r"RandomQuintic.low must be finite"),
        (RandomQuintic(low=1.0, high=0.0, duration=1.0), r"RandomQuintic needs low <= high"),
        (Step(final=0.1, time=NAN), r"Step.time must be finite"),
    ],
)
def test_reset_reference_with_nan_is_rejected(reference: Any, match: str) -> None:
    env = gym.make("armbench/KhanTracking-v0")
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options={"reference": reference})


@pytest.mark.parametrize(
    ("disturbance", "match"),
    [
        (Disturbance(step_time=NAN, step_amplitude=1.0), r"Disturbance.step_time must be"),
        (Disturbance(push_time=NAN, push_amplitude=1.0), r"Disturbance.push_time must be"),
    ],
)
def test_reset_disturbance_with_nan_time_is_rejected(disturbance: Any, match: str) -> None:
    env = gym.make("armbench/KhanTracking-v0")
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options={"disturbance": disturbance})


def test_sensor_noise_nan_quantum_is_rejected() -> None:
    with pytest.raises(ValueError, match=r"SensorNoise.quantum must be a step >= 0"):
        gym.make("armbench/KhanTracking-v0", noise=SensorNoise(quantum=NAN))


def test_a_reference_overflowing_float32_is_rejected() -> None:
    env = gym.make("armbench/KhanTracking-v0")
    with pytest.raises(ValueError, match=r"a reference parameter is 1e\+39, beyond \+-1e\+06"):
        env.reset(seed=0, options={"reference": Hold((1e39, 0.0))})


# --------------------------------------------------------------------------- item 6: divergence
def _diverge_single(steps: int) -> list[tuple[Any, ...]]:
    env = gym.make("armbench/KhanTracking-v0", dt=0.5)
    env.reset(seed=3)
    out = []
    for _ in range(steps):
        obs, reward, terminated, _, info = env.step(np.array([200.0, -200.0], np.float32))
        out.append((obs, reward, terminated, info["nonfinite"], info["diverged"]))
        if terminated:
            break
    return out


def test_forced_divergence_is_flagged_when_the_float32_observation_overflows() -> None:
    # the float64 state stays finite (1e29 rad, 1e58 rad/s) but the float32 observation would
    # be inf: flagged, and its entries clamped to the largest float32 (no inf leaves a step)
    out = _diverge_single(20)
    obs, _, terminated, nonfinite, diverged = out[-1]
    assert np.all(np.isfinite(obs)) and np.max(np.abs(obs)) == np.finfo(np.float32).max
    assert terminated and nonfinite and diverged
    for obs, _, terminated, nonfinite, _ in out[:-1]:  # every earlier step was finite and alive
        assert np.all(np.isfinite(obs)) and not terminated and not nonfinite


def test_forced_divergence_is_flagged_identically_in_the_vector_env() -> None:
    single = _diverge_single(20)
    venv = ArmVectorEnv(2, task="khan-tracking", dt=0.5, autoreset_mode="Disabled")
    venv.reset(seed=[3, 3])  # both rows are the single env's episode
    for k, (obs, reward, terminated, nonfinite, diverged) in enumerate(single):
        vobs, vrew, vterm, _, vinfo = venv.step(np.array([[200.0, -200.0]] * 2))
        for row in range(2):
            np.testing.assert_array_equal(vobs[row], obs, err_msg=f"step {k}")
            assert vrew[row] == reward
            assert (bool(vterm[row]), bool(vinfo["nonfinite"][row])) == (terminated, nonfinite)
            assert bool(vinfo["diverged"][row]) == diverged
    assert vinfo["nonfinite"].all()


def test_non_finite_reward_is_flagged() -> None:
    # a finite state and observation whose cost overflows float64
    env = gym.make("armbench/KhanTracking-v0", error_scale=1e-160, noise=SensorNoise())
    env.reset(seed=0, options={"initial_state": [0.0, 0.0], "reference": Hold((1.0, 0.0))})
    _, reward, terminated, _, info = env.step(np.zeros(2, np.float32))
    assert not np.isfinite(reward)
    assert terminated and info["nonfinite"]


# --------------------------------------------------------------------------- item 7: actions
BAD_TWO_JOINT_ACTIONS = [
    (np.array(["1", "2"]), TypeError, r"dtype <U1"),
    (["1", "2"], TypeError, r"numbers only"),
    ("12", TypeError, r"real \(int or float\) array of shape \(2,\)"),
    (np.array([True, False]), TypeError, r"dtype bool"),
    ([True, 1.0], TypeError, r"numbers only"),
    (np.array([1 + 2j, 0.0]), TypeError, r"dtype complex128"),
    ([1 + 2j, 0.0], TypeError, r"numbers only"),
    (np.array([1.0, 2.0], dtype=object), TypeError, r"dtype object"),
    (None, TypeError, r"real \(int or float\) array of shape \(2,\)"),
    ([[1.0], [2.0, 3.0]], TypeError, r"real \(int or float\) array"),
    (np.zeros((2, 1)), ValueError, r"action must have shape \(2,\).*got \(2, 1\)"),
    (np.zeros((1, 2)), ValueError, r"action must have shape \(2,\).*got \(1, 2\)"),
    (0.5, ValueError, r"action must have shape \(2,\).*got \(\)"),
]


@pytest.mark.parametrize(("action", "err", "match"), BAD_TWO_JOINT_ACTIONS)
def test_bad_actions_are_rejected_not_coerced(
    action: Any, err: type[Exception], match: str
) -> None:
    env = gym.make("armbench/KhanTracking-v0").unwrapped
    env.reset(seed=0)
    before = (env.sim.x.copy(), env.sim.u_cmd.copy())
    with pytest.raises(err, match=match):
        env.step(action)
    np.testing.assert_array_equal(env.sim.x, before[0])  # a rejected action changes nothing
    np.testing.assert_array_equal(env.sim.u_cmd, before[1])


@pytest.mark.parametrize(
    ("action", "err", "match"),
    [
        (None, TypeError, r"real \(int or float\) array of shape \(1,\)"),
        (np.zeros((1, 1)), ValueError, r"action must have shape \(1,\).*got \(1, 1\)"),
        (np.array([True]), TypeError, r"dtype bool"),
        (True, TypeError, r"dtype bool"),
        (1j, TypeError, r"dtype complex"),
        (np.nan, ValueError, r"action of environment 0 is not finite"),
    ],
)
def test_bad_one_joint_actions(action: Any, err: type[Exception], match: str) -> None:
    env = gym.make("armbench/MarquesStable-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(err, match=match):
        env.step(action)


@pytest.mark.parametrize(
    "action", [2.0, 2, np.float32(2.0), np.array(2.0), np.array([2.0]), [2.0], (2,), np.int16([2])]
)
def test_one_joint_env_accepts_a_scalar_or_shape_1(action: Any) -> None:
    env = gym.make("armbench/MarquesStable-v0").unwrapped
    env.reset(seed=0)
    env.step(action)
    assert env.sim.u_applied[0].tolist() == [2.0]


@pytest.mark.parametrize(
    "action", [np.array([3, -4]), [3, -4], (3.0, -4.0), np.array([3, -4], np.float32)]
)
def test_real_numeric_actions_are_applied(action: Any) -> None:
    env = gym.make("armbench/KhanTracking-v0").unwrapped
    env.reset(seed=0)
    env.step(action)
    assert env.sim.u_applied[0].tolist() == [3.0, -4.0]


@pytest.mark.parametrize(
    ("actions", "err", "match"),
    [
        (np.zeros((3, 2), dtype=bool), TypeError, r"dtype bool"),
        (np.zeros((3, 2), dtype=complex), TypeError, r"dtype complex128"),
        (np.full((3, 2), "0"), TypeError, r"dtype <U1"),
        (None, TypeError, r"shape \(3, 2\)"),
        (np.zeros((3, 2, 1)), ValueError, r"actions must have shape \(3, 2\).*got \(3, 2, 1\)"),
        (np.zeros(6), ValueError, r"actions must have shape \(3, 2\)"),
        ([[0.0, 0.0]] * 2 + [[0.0, "x"]], TypeError, r"numbers only"),
        (np.array([[0, 0], [0, np.inf], [0, 0]]), ValueError, "action of environment 1"),
    ],
)
def test_bad_vector_actions(actions: Any, err: type[Exception], match: str) -> None:
    venv = ArmVectorEnv(3, task="khan-tracking")
    venv.reset(seed=0)
    before = venv.sim.u_cmd.copy()
    with pytest.raises(err, match=match):
        venv.step(actions)
    np.testing.assert_array_equal(venv.sim.u_cmd, before)


# --------------------------------------------------------------------------- the action fast path
@pytest.mark.parametrize(
    "action",
    [
        np.ma.masked_array([1.0, 2.0], mask=[False, True]),
        [np.ma.masked_array(1.0, mask=True), 2.0],
        [np.ma.masked, 2.0],
    ],
)
def test_masked_actions_are_refused_not_unmasked(action: Any) -> None:
    """A masked array is an ndarray subclass: it takes the checked path, which refuses masked
    entries (np.asarray would drop the mask and apply the hidden value)."""
    env = gym.make("armbench/KhanTracking-v0").unwrapped
    env.reset(seed=0)
    before = env.sim.u_cmd.copy()
    with pytest.raises(ValueError, match=r"masked array with masked entries.*\.filled\(0\.0\)"):
        env.step(action)
    np.testing.assert_array_equal(env.sim.u_cmd, before)


def test_masked_vector_actions_are_refused() -> None:
    venv = ArmVectorEnv(3, task="khan-tracking")
    venv.reset(seed=0)
    actions = np.ma.masked_array(np.zeros((3, 2)), mask=[[0, 0], [0, 1], [0, 0]])
    with pytest.raises(ValueError, match="masked array with masked entries"):
        venv.step(actions)


def test_a_masked_array_without_masked_entries_is_its_data() -> None:
    env = gym.make("armbench/KhanTracking-v0").unwrapped
    env.reset(seed=0)
    env.step(np.ma.masked_array([3.0, -4.0], mask=[False, False]))
    assert env.sim.u_applied[0].tolist() == [3.0, -4.0]


@pytest.mark.parametrize("dtype", [np.float64, np.float32, np.float16])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_fast_path_non_finite_action_is_rejected_and_changes_nothing(
    dtype: type, bad: float
) -> None:
    """A plain ndarray skips checked_actions; the kernel's check rejects it before any state
    changes, and the inputs held before are put back."""
    env = gym.make("armbench/KhanTracking-v0", normalize_actions=True).unwrapped
    env.reset(seed=0)
    env.step(np.array([0.25, -0.5], dtype=dtype))
    before = {k: getattr(env.sim, k).copy() for k in ("x", "u_cmd", "u_applied", "obs", "steps")}
    with pytest.raises(ValueError, match=r"action of environment 0 is not finite: \[0\.5, "):
        env.step(np.array([0.5, bad], dtype=dtype))
    for k, v in before.items():
        np.testing.assert_array_equal(getattr(env.sim, k), v, err_msg=k)
    env.step(np.array([0.25, -0.5], dtype=dtype))  # and stepping goes on


def test_info_arrays_are_fresh_not_views_of_the_simulator() -> None:
    """info values of one step stay as they were after later steps, and writing into them
    changes neither the simulator nor the next info."""
    env = gym.make("armbench/KhanTracking-v0").unwrapped
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([300.0, -50.0]))
    kept = {k: np.array(v, copy=True) for k, v in info.items()}
    sim_arrays = [v for v in vars(env.sim).values() if isinstance(v, np.ndarray)]
    for k in ("state", "u_applied", "saturation", "disturbance"):
        assert not any(np.shares_memory(info[k], a) for a in sim_arrays), k
    x = env.sim.x.copy()
    for k in ("state", "u_applied", "saturation", "disturbance"):
        info[k][...] = 123.0
    np.testing.assert_array_equal(env.sim.x, x)
    _, _, _, _, info2 = env.step(np.array([10.0, 10.0]))
    assert info2["saturation"].tolist() == [0.0, 0.0]
    assert info2["state"].tolist() != [123.0] * 4
    assert kept["saturation"].tolist() == [100.0, 0.0]  # khan: tau_max 200 N m
    assert kept["time"] == pytest.approx(env.dt) and info2["time"] == pytest.approx(2 * env.dt)


@pytest.mark.parametrize("rows", [[0], [2], [1, 3]])
def test_an_initial_observation_that_overflows_float32_names_its_environment(
    rows: list[int],
) -> None:
    """A measurement beyond float32's range (3.4e38; here an output gain of 1e300 V/rad) is
    refused at reset, naming the first environment of the reset whose observation
    overflowed (the compiled check's row). The quantiser keeps such a value a float: numba's
    ``math.floor`` is an int64, which wrapped it to a finite -6e16."""
    venv = ArmVectorEnv(num_envs=4, task="marques-stable")
    venv.reset(seed=0)
    mask = np.zeros(4, dtype=bool)
    mask[rows] = True
    huge = {"params": {"output_gain": 1e300}, "initial_state": (0.5, 0.0)}
    with pytest.raises(ValueError, match=rf"initial observation of environment {rows[0]} is not"):
        venv.reset(options={"reset_mask": mask, **huge})
    single = gym.make("armbench/MarquesStable-v0")
    with pytest.raises(ValueError, match="initial observation of environment 0 is not finite"):
        single.reset(seed=0, options=huge)
