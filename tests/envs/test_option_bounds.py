"""Issue 3/6, finding 11: every env option is bounded by what the plant and the kernel can
represent, with the range in the message; a fuzz of the options finds no raw traceback, no
hang and no non-finite observation (``FUZZ_EXAMPLES`` by default, more under ``slow``)."""

from __future__ import annotations

import signal
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import armbench  # noqa: F401  (registers the ids)
from armbench.envs.signals import Quintic, SensorNoise

ENV = "armbench/KhanTracking-v1"
FUZZ_EXAMPLES = 40
FUZZ_EXAMPLES_SLOW = 1000


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"substeps": 10**9}, ValueError, r"substeps must be an integer in \[1, 1000\]"),
        ({"substeps": 2**70}, ValueError, r"substeps must be an integer in \[1, 1000\]"),
        ({"dt": 1e6}, ValueError, r"dt must be a control period in \(0, 1000\] s"),
        ({"noise": SensorNoise(quantum=1e300)}, ValueError, r"quantum must be within \[0, 1\]"),
        ({"noise": SensorNoise(position_std=1e30)}, ValueError, r"position_std must be within"),
        ({"normalize_actions": "yes"}, TypeError, "normalize_actions must be True or False"),
        ({"normalize_actions": 2}, TypeError, "normalize_actions must be True or False"),
        (
            {"reference": Quintic(end=(1e300, 1e300), duration=1.0)},
            ValueError,
            r"a reference parameter is 1e\+300, beyond \+-1e\+06",
        ),
    ],
)
def test_out_of_range_options_are_refused_with_their_range(
    kwargs: dict[str, Any], error: type[Exception], match: str
) -> None:
    with pytest.raises(error, match=match):
        env = gym.make(ENV, **kwargs)
        env.reset(seed=0)


def test_a_nested_initial_state_is_refused() -> None:
    env = gym.make(ENV)
    with pytest.raises(ValueError, match=r"must be a flat sequence of 2 \(q\) or 4"):
        env.reset(seed=0, options={"initial_state": [[0, 0]]})
    env.reset(seed=0, options={"initial_state": [0.1, 0.2]})  # still fine


values = st.one_of(
    st.integers(-(2**80), 2**80),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([None, "yes", True, 2, [[0, 0]], (1.0, 1.0), ()]),
)
OPTIONS = ("dt", "substeps", "max_episode_steps", "integral_clip", "effort_weight", "qd_max")


@st.composite
def option_sets(draw: st.DrawFn) -> dict[str, Any]:
    kwargs: dict[str, Any] = {}
    for name in draw(st.lists(st.sampled_from(OPTIONS), max_size=3, unique=True)):
        kwargs[name] = draw(values)
    if draw(st.booleans()):
        kwargs["normalize_actions"] = draw(values)
    if draw(st.booleans()):
        q = draw(st.floats(-1e307, 1e307) | st.sampled_from([1e300, 3e38, 1e6]))
        kwargs["noise"] = SensorNoise(quantum=abs(q))
    if draw(st.booleans()):
        e = draw(st.floats(-1e307, 1e307) | st.sampled_from([1e300, 3e38, 1e6]))
        kwargs["reference"] = Quintic(end=(e, e), duration=1.0)
    return kwargs


def _fuzz(kwargs: dict[str, Any]) -> None:
    if isinstance(kwargs.get("substeps"), int) and 0 < kwargs["substeps"] <= 1000:
        kwargs["max_episode_steps"] = 3  # keep an accepted config short
    try:
        env = gym.make(ENV, **kwargs)
        obs, _ = env.reset(seed=0)
    except (TypeError, ValueError):
        return  # refused, with a message (an armbench error subclasses a builtin)
    assert np.all(np.isfinite(obs))
    for _ in range(3):
        obs, reward, terminated, truncated, _ = env.step(np.zeros(2, dtype=np.float32))
        assert np.all(np.isfinite(obs)) and np.isfinite(reward)
        if terminated or truncated:
            break


#: Each example's limit [s]: a hang is a failure. Hypothesis' own deadline is off: the first
#: example of a worker may compile the numba kernels on a cold cache (25 s seen in CI), and
#: hypothesis calls a slow first run flaky rather than slow.
EXAMPLE_TIMEOUT_S = 120
FUZZ = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _expired(signum: int, frame: Any) -> None:
    raise TimeoutError(f"an example ran longer than {EXAMPLE_TIMEOUT_S} s (a hang)")


def _fuzz_with_limit(kwargs: dict[str, Any]) -> None:
    previous = signal.signal(signal.SIGALRM, _expired)
    signal.alarm(EXAMPLE_TIMEOUT_S)
    try:
        _fuzz(kwargs)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


@settings(FUZZ, max_examples=FUZZ_EXAMPLES)
@given(option_sets())
def test_fuzz_env_options(kwargs: dict[str, Any]) -> None:
    _fuzz_with_limit(kwargs)


@pytest.mark.slow
@settings(FUZZ, max_examples=FUZZ_EXAMPLES_SLOW)
@given(option_sets())
def test_fuzz_env_options_many(kwargs: dict[str, Any]) -> None:
    _fuzz_with_limit(kwargs)
