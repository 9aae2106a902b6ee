"""The published [Marques] H-infinity controllers on the nonlinear one-link arm."""

from __future__ import annotations

from typing import Any

import control
import gymnasium as gym
import numpy as np
import pytest

import armbench  # noqa: F401
from armbench.baselines import ControllerDivergedError, make
from armbench.baselines.marques import continuous_controller, marques_controller
from armbench.envs import Step
from armbench.evaluate.papers.published import marques_table, value

A = 6.96 / (2 * np.pi)  # potentiometer V/rad ([Marques]: 0-360 deg to 0-6.96 V)
PERTURBED = {"numerator_scale": [3, 3, 1, 1, 1, 1, 1], "denominator_scale": [4, 1, 1, 1, 1, 1, 1]}


# [Marques] design 2 as printed, highest power first, from the published table (which
# `armbench reproduce` reads too)
PUBLISHED_CONTINUOUS_NUM, PUBLISHED_CONTINUOUS_DEN = marques_table("continuous")
PUBLISHED_1MS_NUM, PUBLISHED_1MS_DEN = marques_table("1ms")
PUBLISHED_20MS_NUM, PUBLISHED_20MS_DEN = marques_table("20ms")


def _normalised(tf: control.TransferFunction) -> tuple[np.ndarray, np.ndarray]:
    num, den = np.asarray(tf.num[0][0], float), np.asarray(tf.den[0][0], float)
    return num / den[0], den / den[0]


@pytest.mark.parametrize(
    ("variant", "dt", "num", "den"),
    [
        ("discrete-1ms", 0.001, PUBLISHED_1MS_NUM, PUBLISHED_1MS_DEN),
        ("discrete-20ms", 0.02, PUBLISHED_20MS_NUM, PUBLISHED_20MS_DEN),
    ],
)
def test_the_built_controllers_are_the_published_ones(
    variant: str, dt: float, num: list[float], den: list[float]
) -> None:
    ctl = marques_controller(variant, dt=dt)  # type: ignore[arg-type]
    got_num, got_den = _normalised(ctl.transfer_function)
    np.testing.assert_allclose(got_num, num, rtol=1e-12)
    np.testing.assert_allclose(got_den, den, rtol=1e-12)
    assert ctl.transfer_function.dt == dt


def test_the_built_continuous_controller_is_the_published_one() -> None:
    got_num, got_den = _normalised(continuous_controller())
    np.testing.assert_allclose(got_num, PUBLISHED_CONTINUOUS_NUM, rtol=1e-12)
    np.testing.assert_allclose(got_den, PUBLISHED_CONTINUOUS_DEN, rtol=1e-12)


def test_published_1ms_controller_is_the_tustin_transform_of_the_published_continuous_one() -> None:
    # the document's own consistency (python-control's Tustin on the literal coefficients),
    # and armbench's continuous variant at 1 ms reproduces it
    published = control.tf(PUBLISHED_CONTINUOUS_NUM, PUBLISHED_CONTINUOUS_DEN)
    num, den = _normalised(control.c2d(published, 0.001, method="tustin"))
    np.testing.assert_allclose(num, PUBLISHED_1MS_NUM, rtol=2e-6)
    np.testing.assert_allclose(den, PUBLISHED_1MS_DEN, rtol=2e-6, atol=1e-8)
    ours = _normalised(marques_controller("continuous", dt=0.001).transfer_function)
    np.testing.assert_allclose(ours[0], PUBLISHED_1MS_NUM, rtol=2e-6)
    np.testing.assert_allclose(ours[1], PUBLISHED_1MS_DEN, rtol=2e-6, atol=1e-8)


def test_20ms_controller_has_a_pole_outside_the_unit_circle() -> None:
    poles = np.roots(PUBLISHED_20MS_DEN)
    assert np.max(np.abs(poles)) == pytest.approx(1.0238, abs=1e-3)
    assert np.all(np.abs(np.roots(PUBLISHED_1MS_DEN)) < 1.0)


def closed_loop(
    task: str,
    step_v: float,
    seconds: float = 3.0,
    dt: float | None = None,
    raw: list[float] | None = None,
    **design: object,
) -> tuple[bool, np.ndarray, np.ndarray]:
    """Step of ``step_v`` volts from the operating point; returns (lost, y [V], u [V]).

    ``u`` is the applied (saturated) input; ``raw``, if given, receives the controller's own
    output before the policy clips it to the action space.
    """
    env = gym.make(task, max_episode_steps=100_000, **({} if dt is None else {"dt": dt}))
    pol = make("marques-hinf", env, **design)
    if raw is not None:
        control = pol.control

        def recording(m: Any, state: Any) -> Any:
            u, state_next = control(m, state)
            raw.append(float(np.asarray(u).reshape(-1)[0]))
            return u, state_next

        pol.control = recording  # type: ignore[method-assign]
    op = float(env.unwrapped.sim.q_op[0])
    obs, _ = env.reset(
        seed=0,
        options={"initial_state": [op], "reference": Step(final=A * op + step_v, initial=A * op)},
    )
    state, ys, us = None, [], []
    for _ in range(round(seconds / env.unwrapped.dt)):
        action, state = pol.predict(obs, state)
        obs, _, term, _, info = env.step(action)
        ys.append(A * (info["state"][0] - op))
        us.append(info["u_applied"][0])
        if term:
            return True, np.asarray(ys), np.asarray(us)
    return False, np.asarray(ys), np.asarray(us)


@pytest.mark.parametrize(
    ("task", "step_v"),
    [("armbench/MarquesStable-v0", s) for s in (1.0, 2.0, 3.0, 4.0)]
    + [("armbench/MarquesInverted-v0", s) for s in (1.0, 1.5, 1.7)],
)  # experiments.md: the document's step sizes in each region
def test_1ms_controller_holds_both_regions_within_10_volts(task: str, step_v: float) -> None:
    raw: list[float] = []
    lost, y, u = closed_loop(task, step_v, raw=raw)
    c = np.asarray(raw)
    assert not lost and c.shape == u.shape
    # the applied input is what the +-10 V amplifier makes of the controller's output
    np.testing.assert_allclose(u, np.clip(c, -10.0, 10.0), rtol=0, atol=1e-5)
    # the controller's first output is D e: q6 / p6 of the printed 1 ms controller
    # (3.644823913 V/V) times the step (the first error, noise-free enough)
    assert c[0] == pytest.approx(value("marques/1ms_q6") * step_v, rel=1e-3)
    assert np.max(np.abs(c)) > 10.0  # then it asks for more than the amplifier gives...
    saturated = np.flatnonzero(np.abs(c) > 10.0)
    assert saturated[-1] < 200  # ... only in the first 0.2 s of the step (0.2 s at 1 ms)
    assert np.max(np.abs(c[1500:])) < 5.0  # and holds the step within the limit afterwards
    assert y[-1] == pytest.approx(step_v, abs=0.01)


def test_large_inverted_steps_are_lost() -> None:
    # experiments.md: larger steps about the inverted pose are lost (+-10 V cannot bring it back);
    # the simulated threshold lies between 2.0 and 2.5 V (the document: about 1.7 V)
    assert closed_loop("armbench/MarquesInverted-v0", 2.5)[0]


@pytest.mark.parametrize("task", ["armbench/MarquesStable-v0", "armbench/MarquesInverted-v0"])
def test_20ms_controller_as_printed_loses_the_arm(task: str) -> None:
    # documented in armbench/baselines/marques.py: the printed 20 ms controller is itself
    # unstable (pole at 1.024) and loses the simulated arm in both regions within a second
    lost, _, u = closed_loop(task, 0.0, seconds=2.0, dt=0.02, variant="discrete-20ms")
    assert lost and np.max(np.abs(u)) == 10.0


@pytest.mark.parametrize("task", ["armbench/MarquesStable-v0", "armbench/MarquesInverted-v0"])
def test_perturbed_controller_behaves_like_the_nominal_one(task: str) -> None:
    # experiments.md: q6, q5 +200 % and p6 +300 % (continuous coefficients), run at 1 ms
    lost_n, y_n, _ = closed_loop(task, 1.0, variant="continuous")
    lost_p, y_p, _ = closed_loop(task, 1.0, variant="continuous", **PERTURBED)
    assert not lost_n and not lost_p
    assert np.max(np.abs(y_p - y_n)) < 0.05  # volts, over the whole 3 s response


def test_unstable_controller_state_raises_a_clear_error() -> None:
    from armbench.baselines.policies import DiscreteLTIPolicy
    from armbench.baselines.protocol import ObservationMap

    env = gym.make("armbench/MarquesStable-v0")
    obs, _ = env.reset(seed=0)
    pol = DiscreteLTIPolicy(ObservationMap.from_env(env), [[10.0]], [[1.0]], [[1.0]], [[0.0]])
    state = None
    with pytest.raises(ControllerDivergedError, match="not finite"):
        for _ in range(1000):  # the state grows tenfold per step
            _, state = pol.predict(obs + 1.0, state)


def test_variant_validation() -> None:
    with pytest.raises(ValueError, match="unknown marques-hinf variant"):
        marques_controller("discrete-5ms")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="needs the control period"):
        marques_controller("continuous")
    with pytest.raises(ValueError, match="7 entries"):
        marques_controller("discrete-1ms", numerator_scale=[1, 2])


@pytest.mark.parametrize("den", [[0.0138, 0.0402, 1.0], [0.0138, 0.0402, -1.0]])
def test_fragility_check_reports_the_perturbed_controller_stable(den: list[float]) -> None:
    """designs.md: +200 % on q6 and q5, +300 % on p6 keeps the loop stable although the
    perturbation's norm exceeds the parametric stability margin rho (both linear models)."""
    from armbench.analysis.psm import fragility_check, parametric_stability_margin

    plant = control.tf([0.4127], den)
    ctrl = continuous_controller()
    rho = parametric_stability_margin(plant, ctrl).rho
    frag = fragility_check(plant, ctrl, [2, 2, 0, 0, 0, 0, 0], [3, 0, 0, 0, 0, 0, 0], relative=True)
    assert frag.stable and frag.exceeds_rho
    assert frag.perturbation_norm > 100 * rho
