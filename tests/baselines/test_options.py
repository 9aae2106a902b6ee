"""Typed design options of the shipped baselines (armbench.baselines.options)."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import armbench  # noqa: F401
from armbench.baselines import make
from armbench.baselines.options import PDOptions, options_from_kwargs
from armbench.baselines.registry import BUILDERS, OPTIONS
from armbench.errors import DesignError


def test_every_baseline_has_typed_options() -> None:
    assert set(OPTIONS) == set(BUILDERS)
    for name, cls in OPTIONS.items():
        assert dataclasses.is_dataclass(cls) and cls.__dataclass_params__.frozen, name
        assert cls.__doc__ and "Attributes" in cls.__doc__, name
        for f in dataclasses.fields(cls):  # every option is documented
            assert f.name in cls.__doc__ or f.name in str(cls.__mro__[1].__doc__), (name, f.name)


def test_unknown_option_names_the_options() -> None:
    env = gym.make("armbench/KhanTracking-v0")
    with pytest.raises(DesignError, match=r"lqr got unknown design options \['q'\]; its options"):
        make("lqr", env, q=np.eye(6))
    with pytest.raises(DesignError, match=r"\['integral_time_s'\].*PDOptions"):
        make("pd", env, integral_time_s=1.0)  # pd has no integral: that is pid
    with pytest.raises(TypeError, match="dataclass instance"):
        options_from_kwargs("x", PDOptions, {})


def test_options_that_do_not_apply_are_errors() -> None:
    khan = gym.make("armbench/KhanTracking-v0")
    with pytest.raises(DesignError, match="both kp and kv"):
        make("computed-torque", khan, kp=100.0)
    with pytest.raises(DesignError, match=r"\['crossover_rad_s'\] do not apply to \[Khan\]"):
        make("hinf-loopshaping", khan, crossover_rad_s=10.0)
    marques = gym.make("armbench/MarquesStable-v0")
    with pytest.raises(DesignError, match=r"\['bandwidth_rad_s'\] do not apply to marques"):
        make("hinf-mixsyn", marques, bandwidth_rad_s=10.0)


def test_an_option_changes_the_design_and_its_default_does_not() -> None:
    env = gym.make("armbench/KhanTracking-v0")
    base = make("lqr", env).design.gain
    assert np.array_equal(make("lqr", env, Q=None, prefilter_rad_s=None).design.gain, base)
    q = np.diag([1e3, 1e3, 1e4, 1e4, 1.0, 1.0]) * 10.0
    assert not np.allclose(make("lqr", env, Q=q).design.gain, base)
    # [CS223A]'s block (4 xdd + 20 xd + 25 x = f): closed-loop stiffness 36 -> kp = 11, kv = 4;
    # an explicit omega_n = 4 rad/s asks for 4 * 4^2 = 64 -> kp = 64 - 25 = 39
    block = gym.make("armbench/CS223ABlock-v0")
    assert np.allclose(make("pd", block).gains.kp, 11.0)
    assert np.allclose(make("pd", block, omega_n=4.0).gains.kp, 39.0)
