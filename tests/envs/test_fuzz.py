"""Issue 10 item 9: property tests over task fields, reset options and actions.

Any input either works, with a finite observation and reward or the step flagged
(``info["nonfinite"]``, terminated), or raises ``ValueError``/``TypeError``. Nothing else escapes
(no AttributeError, no numpy RuntimeWarning: ``pyproject.toml`` turns those into errors).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from armbench.envs.arm_env import ArmEnv
from armbench.envs.signals import (
    Disturbance,
    Hold,
    MultiStep,
    Quintic,
    RandomQuintic,
    RandomWalk,
    Sinusoid,
    SquareWave,
    Step,
)
from armbench.envs.tasks import TASKS, TaskConfig

FAST = settings(max_examples=80, deadline=None)
FLOATS = st.floats(allow_nan=True, allow_infinity=True)
SMALL_FLOATS = st.one_of(st.floats(-3.0, 3.0), st.sampled_from([0.0, np.nan, np.inf, -np.inf]))
ANY_VALUE = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-3, 300),
    FLOATS,
    st.text(max_size=3),
    st.tuples(FLOATS, FLOATS),
    st.lists(SMALL_FLOATS, max_size=3),
    st.builds(Hold, SMALL_FLOATS),
    st.builds(Disturbance, constant=SMALL_FLOATS),
)
FIELDS = [f.name for f in dataclasses.fields(TaskConfig)]
BASES = ["khan-tracking", "marques-stable"]


def run_and_check(env: ArmEnv, actions: list[Any], seed: int = 0) -> None:
    """Reset and step; every output is finite or flagged as non-finite and terminal."""
    obs, _ = env.reset(seed=seed)
    assert np.all(np.isfinite(obs))
    for a in actions:
        obs, reward, terminated, _, info = env.step(a)
        if not (np.all(np.isfinite(obs)) and np.isfinite(reward)):
            assert info["nonfinite"] and terminated, (obs, reward, info)
        if info["nonfinite"]:
            assert terminated and info["diverged"]
        if terminated:
            return


def _try(fn: Any, *args: Any, **kwargs: Any) -> Any:
    """Call ``fn``; a ValueError/TypeError (the documented failures) returns None."""
    try:
        return fn(*args, **kwargs)
    except (ValueError, TypeError):
        return None


@FAST
@given(
    base=st.sampled_from(BASES),
    overrides=st.dictionaries(st.sampled_from(FIELDS), ANY_VALUE, min_size=1, max_size=2),
)
def test_task_fields_work_or_raise_documented_errors(base: str, overrides: dict) -> None:
    cfg = _try(TASKS[base].replace, **overrides)
    if cfg is None:
        return
    env = _try(ArmEnv, task=cfg)
    if env is None:
        return
    limit = env.sim.umax
    run_and_check(env, [limit, -limit, limit * 0.5])


REFERENCES = st.one_of(
    st.builds(Hold, st.one_of(st.none(), SMALL_FLOATS)),
    st.builds(Step, final=SMALL_FLOATS, time=SMALL_FLOATS),
    st.builds(MultiStep, low=SMALL_FLOATS, high=SMALL_FLOATS, interval=FLOATS),
    st.builds(RandomWalk, step=SMALL_FLOATS, interval=FLOATS, low=SMALL_FLOATS, high=FLOATS),
    st.builds(SquareWave, amplitude=SMALL_FLOATS, period=FLOATS, delay=FLOATS),
    st.builds(Sinusoid, amplitude=SMALL_FLOATS, frequency=FLOATS, phase=SMALL_FLOATS),
    st.builds(Quintic, end=st.tuples(FLOATS, FLOATS), duration=FLOATS, t_start=FLOATS),
    st.builds(RandomQuintic, low=SMALL_FLOATS, high=SMALL_FLOATS, duration=FLOATS),
    ANY_VALUE,
)
DISTURBANCES = st.one_of(
    st.builds(
        Disturbance,
        constant=SMALL_FLOATS,
        step_amplitude=FLOATS,
        step_time=FLOATS,
        sin_amplitude=SMALL_FLOATS,
        sin_frequency=FLOATS,
        push_time=FLOATS,
        push_duration=FLOATS,
        noise_std=SMALL_FLOATS,
        noise_bandwidth=FLOATS,
    ),
    ANY_VALUE,
)
OPTIONS = st.fixed_dictionaries(
    {},
    optional={
        "initial_state": st.one_of(st.lists(SMALL_FLOATS, max_size=5), ANY_VALUE),
        "reference": REFERENCES,
        "disturbance": DISTURBANCES,
        "params": st.one_of(
            st.dictionaries(st.sampled_from(["m1", "fv1", "m3"]), FLOATS), ANY_VALUE
        ),
    },
)
KHAN = ArmEnv(task="khan-tracking")


@FAST
@given(options=OPTIONS, seed=st.integers(0, 2**32 - 1))
def test_reset_options_work_or_raise_documented_errors(options: dict, seed: int) -> None:
    if _try(KHAN.reset, seed=seed, options=options) is None:
        return
    for a in ([200.0, -200.0], [0.0, 0.0], [-200.0, 200.0]):
        obs, reward, terminated, _, info = KHAN.step(np.array(a))
        assert (np.all(np.isfinite(obs)) and np.isfinite(reward)) or info["nonfinite"]
        if info["nonfinite"]:
            assert terminated
        if terminated:
            break


DTYPES = [np.float32, np.float64, np.float16, np.int8, np.uint16, bool, complex, object, str]
ACTIONS = st.one_of(
    ANY_VALUE,
    st.lists(st.one_of(FLOATS, st.booleans(), st.text(max_size=1), st.integers()), max_size=3),
    st.builds(  # arrays of the action shape, of every dtype
        lambda v, dtype: np.full((2,), v).astype(dtype), SMALL_FLOATS, st.sampled_from(DTYPES)
    ),
    st.builds(  # arrays of other shapes
        lambda v, dtype, shape: np.full(shape, v).astype(dtype),
        SMALL_FLOATS,
        st.sampled_from(DTYPES),
        st.sampled_from([(), (1,), (2, 1), (1, 2), (3,), (0,), (2, 2)]),
    ),
)


@FAST
@given(action=ACTIONS)
def test_actions_work_or_raise_documented_errors(action: Any) -> None:
    KHAN.reset(seed=0)
    before = KHAN.sim.x.copy()
    try:
        obs, reward, *_ = KHAN.step(action)
    except (ValueError, TypeError):
        np.testing.assert_array_equal(KHAN.sim.x, before)  # a refused action changes nothing
        return
    a = np.asarray(action)
    assert a.dtype.kind in "iuf" and a.shape == (2,)  # only real arrays of the action shape
    assert np.all(np.isfinite(obs)) and np.isfinite(reward)


WIDE = {"q_bounds": ((-1e300, 1e300),) * 2, "qd_max": 1e300, "integral_clip": 1e300}


@settings(max_examples=40, deadline=None)
@given(
    dt=st.floats(0.01, 5.0),
    substeps=st.integers(1, 3),
    actions=st.lists(st.tuples(st.floats(-200, 200), st.floats(-200, 200)), min_size=1, max_size=8),
)
def test_divergence_is_flagged_identically_in_the_single_and_vector_env(
    dt: float, substeps: int, actions: list[tuple[float, float]]
) -> None:
    # only a non-finite state, observation or reward can end these episodes (no safe region)
    from armbench.envs.vector import ArmVectorEnv

    env = ArmEnv(task="khan-tracking", dt=dt, substeps=substeps, **WIDE)
    venv = ArmVectorEnv(1, task="khan-tracking", dt=dt, substeps=substeps, **WIDE)
    env.reset(seed=1)
    venv.reset(seed=1)
    for a in actions:
        obs, reward, terminated, _, info = env.step(np.array(a))
        vobs, vreward, vterm, _, vinfo = venv.step(np.array([a]))
        np.testing.assert_array_equal(vobs[0], obs)
        assert (vreward[0], bool(vterm[0]), bool(vinfo["nonfinite"][0])) == (
            reward,
            terminated,
            info["nonfinite"],
        )
        # a non-finite state keeps the last finite one (finite obs), but is flagged all the same
        finite = bool(np.all(np.isfinite(obs)) and np.isfinite(reward))
        assert finite or info["nonfinite"], (obs, reward, info)
        assert terminated == (info["nonfinite"] or bool(np.any(np.abs(info["state"]) > 1e300)))
        if terminated:
            break
