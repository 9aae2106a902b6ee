"""LQG/LTR ([Bhadra]'s procedure) on the linear and nonlinear upright arm."""

from __future__ import annotations

import control
import gymnasium as gym
import numpy as np
import pytest

import armbench  # noqa: F401
from armbench.analysis.loops import make_loop, singular_values, step_metrics
from armbench.baselines import DesignError, make
from armbench.baselines.lqg import design_lqg_ltr
from armbench.envs import SensorNoise, Step, make_model
from armbench.evaluate.papers.published import published, value

DEG = np.pi / 180.0


@pytest.fixture(scope="module")
def plant_deg() -> control.StateSpace:
    lin = make_model("bhadra").linearize([90 * DEG, 0.0])
    return control.ss(lin.A, lin.B * 180 / np.pi, lin.C, lin.D)  # [Bhadra]'s degree scaling


@pytest.mark.parametrize("mu", [0.1, 10.0, 0.01])
def test_target_loop_poles_and_bandwidth(plant_deg: control.StateSpace, mu: float) -> None:
    d = design_lqg_ltr(plant_deg, mu=mu)
    # the fictitious noise makes C (sI - A)^-1 L = I / s exactly, so the filter puts the
    # integrator channels' poles at -1/sqrt(mu) and mirrors the plant's unstable poles
    fast, slow = value("bhadra/pole_fast"), value("bhadra/pole_slow")
    expected = np.sort(np.concatenate([[-1 / np.sqrt(mu)] * 2, [-fast, -fast, -slow, -slow]]))
    np.testing.assert_allclose(np.sort(d.target_poles.real), expected, atol=2e-3)
    np.testing.assert_allclose(d.target_poles.imag, 0.0, atol=1e-4)
    # low-frequency loop gain of the target: sigma(G_KF(jw)) ~ 1 / (sqrt(mu) w)
    w = 1e-3
    np.testing.assert_allclose(
        singular_values(d.target_loop, [w])[0] * w, 1 / np.sqrt(mu), rtol=0.01
    )


def test_recovery_converges_to_the_target_as_rho_goes_to_zero(
    plant_deg: control.StateSpace,
) -> None:
    target = design_lqg_ltr(plant_deg, mu=0.1).target_loop
    gaps = []
    for rho in (1e-4, 1e-8, 1e-12):
        d = design_lqg_ltr(plant_deg, mu=0.1, rho=rho)
        loop = make_loop(plant_deg, d.controller)
        w = [0.1, 1.0, 3.0]
        gaps.append(
            np.max(
                np.abs(np.log(singular_values(loop.loop_output, w) / singular_values(target, w)))
            )
        )
    assert gaps[0] > gaps[1] > gaps[2]
    assert gaps[2] < 0.3


def test_linear_design_matches_the_documented_discrepancy(plant_deg: control.StateSpace) -> None:
    # see armbench/baselines/lqg.py: the target loop overshoots ~37 % / 30 % (not < 10 %)
    d = design_lqg_ltr(plant_deg, mu=0.1)
    target = make_loop(control.ss(d.target_loop.A, d.target_loop.B, d.target_loop.C, 0), np.eye(2))
    assert step_metrics(target, 0, 10.0).overshoot_pct == pytest.approx(37.0, abs=2.0)
    assert step_metrics(target, 1, 10.0).overshoot_pct == pytest.approx(30.3, abs=2.0)
    # [Bhadra]'s "less than 10 %" is not met, and the table says why
    pub = published("bhadra/ltr_overshoot_q1")
    assert not pub.agrees(step_metrics(target, 0, 10.0).overshoot_pct) and pub.reason
    fast = design_lqg_ltr(plant_deg, mu=0.001)
    fast_target = make_loop(
        control.ss(fast.target_loop.A, fast.target_loop.B, fast.target_loop.C, 0), np.eye(2)
    )
    assert pub.agrees(step_metrics(fast_target, 0, 10.0).overshoot_pct)


def test_lqg_ltr_on_the_nonlinear_arm_with_output_feedback_only() -> None:
    env = gym.make(
        "armbench/BhadraUpright-v0",
        output_feedback=True,
        noise=SensorNoise(),
        max_episode_steps=800,
    )
    pol = make("lqg-ltr", env)
    obs, _ = env.reset(
        seed=0,
        options={
            "initial_state": [90 * DEG, 0.0],
            "reference": Step(final=(91 * DEG, 0.0), initial=(90 * DEG, 0.0)),
        },
    )
    state, qs = None, []
    for _ in range(800):
        action, state = pol.predict(obs, state)
        obs, _, term, _, info = env.step(action)
        assert not term
        qs.append(info["state"][:2])
    y = (np.asarray(qs)[:, 0] - 90 * DEG) / DEG
    assert y[-100:] == pytest.approx(1.0, abs=0.02)  # integral action: no steady-state error


def test_lqg_validation(plant_deg: control.StateSpace) -> None:
    with pytest.raises(DesignError, match="mu and rho must be > 0"):
        design_lqg_ltr(plant_deg, mu=0.0)
    with pytest.raises(DesignError, match="square, strictly proper"):
        design_lqg_ltr(control.ss(plant_deg.A, plant_deg.B[:, :1], plant_deg.C, 0))
