"""Loop analysis against analytic answers and python-control."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from armbench.analysis.loops import _osborne_bound as osborne_bound
from armbench.analysis.loops import (
    make_loop,
    margins,
    osborne_bounds,
    pole_info,
    robust_stability_input_multiplicative,
    sensitivity_peaks,
    step_metrics,
)
from armbench.errors import DesignError

s = control.tf("s")


def test_gain_margin_of_a_stable_third_order_loop() -> None:
    # L = 4 / ((s+1)(s+2)(s+3)): phase crossover at w^2 = 11, |den| = 60 -> GM = 15 exactly
    loop = make_loop(4 / ((s + 1) * (s + 2) * (s + 3)), 1.0)
    m = margins(loop)
    assert m.gain_margin_upper == pytest.approx(15.0, rel=1e-6)
    gm, pm, *_ = control.stability_margins(loop.loop_output)  # valid: open loop stable
    assert m.gain_margin_upper == pytest.approx(gm, rel=1e-4)
    assert m.phase_margin_deg == pytest.approx(pm, abs=1e-3)
    assert m.gain_margin_lower == 0.0  # the gain can drop to zero


def test_margins_of_an_open_loop_unstable_plant_are_nyquist_correct() -> None:
    # L = 2 / (s - 1): closed loop s - 1 + 2k stable iff k > 1/2 -> lower GM = 0.5, upper inf;
    # |L(jw)| = 1 at w = sqrt(3), angle L = -120 deg -> PM = 60 deg
    loop = make_loop(1 / (s - 1), 2.0)
    m = margins(loop)
    assert m.gain_margin_lower == pytest.approx(0.5, rel=1e-6)
    assert math.isinf(m.gain_margin_upper)
    assert m.phase_margin_deg == pytest.approx(60.0, abs=1e-3)
    assert m.gain_margin_lower_db == pytest.approx(20 * math.log10(0.5), rel=1e-6)


def test_unstable_closed_loop_is_refused() -> None:
    with pytest.raises(DesignError, match="nominal closed loop is unstable"):
        margins(make_loop(1 / (s - 1), 0.5))


def test_disk_margin_matches_python_control() -> None:
    loop = make_loop(4 / ((s + 1) * (s + 2) * (s + 3)), 1.0)
    omega = np.logspace(-3, 3, 20001)
    dm, dgm, dpm = control.disk_margins(loop.loop_output, omega, skew=0.0)
    m = margins(loop)
    assert m.disk_margin == pytest.approx(dm, rel=1e-3)
    assert m.disk_gain_margin_db == pytest.approx(dgm, rel=1e-3)  # python-control: dB
    assert m.disk_phase_margin_deg == pytest.approx(dpm, rel=1e-3)


def test_mimo_loop_at_a_time_and_multivariable_disk_margins() -> None:
    # python-control's disk_margins example (a classic spinning-body MIMO loop)
    p = control.ss([[0, 10], [-10, 0]], np.eye(2), [[1, 10], [-10, 1]], 0)
    k = control.ss([], [], [], [[1, -2], [0, 1]])
    loop = make_loop(p, k)
    omega = np.logspace(-1, 3, 20001)
    dm, _, _ = control.disk_margins(loop.loop_input, omega, skew=0.0)
    m_all = margins(loop)
    assert m_all.disk_margin == pytest.approx(dm, rel=5e-3)
    m0 = margins(loop, channel=0)
    assert m0.disk_margin >= m_all.disk_margin - 1e-9  # one loop at a time is less demanding


def test_pole_info_second_order() -> None:
    wn, zeta = 4.0, 0.3
    loop = make_loop(
        wn**2 / (s * (s + 2 * zeta * wn)), 1.0
    )  # T = wn^2 / (s^2 + 2 zeta wn s + wn^2)
    info = pole_info(loop)
    np.testing.assert_allclose(info.damping, [zeta, zeta], rtol=1e-9)
    np.testing.assert_allclose(info.natural_frequency_rad_s, [wn, wn], rtol=1e-9)
    np.testing.assert_allclose(info.time_constant_s, [1 / (zeta * wn)] * 2, rtol=1e-9)
    step = step_metrics(loop)
    expected = 100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert step.overshoot_pct == pytest.approx(expected, rel=1e-3)
    assert abs(step.steady_state_error) < 1e-3


def test_discrete_loop_poles_and_margins() -> None:
    p = control.c2d(control.ss(1 / (s + 1)), 0.01)
    loop = make_loop(p, control.ss([], [], [], [[2.0]], 0.01))
    info = pole_info(loop)
    assert np.all(np.abs(info.poles) < 1)
    # continuous equivalent pole near s = -3 (1 + 2 feedback)
    assert info.natural_frequency_rad_s[0] == pytest.approx(3.0, rel=0.02)
    m = margins(loop)
    assert m.gain_margin_upper > 10  # only the sampling limits the gain


def test_sensitivity_peaks() -> None:
    loop = make_loop(4 / ((s + 1) * (s + 2) * (s + 3)), 1.0)
    ms, mt = sensitivity_peaks(loop)
    w = np.logspace(-3, 3, 200001)
    lw = 4 / ((1j * w + 1) * (1j * w + 2) * (1j * w + 3))
    assert ms.value == pytest.approx(np.max(np.abs(1 / (1 + lw))), rel=1e-3)
    assert mt.value == pytest.approx(np.max(np.abs(lw / (1 + lw))), rel=1e-3)


def test_osborne_bound_is_exact_for_rank_one_matrices() -> None:
    # for M = a b^H the diagonal-structured mu is sum_i |a_i b_i| (independent formula)
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = rng.normal(size=2) + 1j * rng.normal(size=2)
        b = rng.normal(size=2) + 1j * rng.normal(size=2)
        m = np.outer(a, b.conj())
        mu = float(np.sum(np.abs(a) * np.abs(b)))
        bound = osborne_bound(m)
        assert bound == pytest.approx(mu, rel=1e-6)
        assert bound <= np.linalg.norm(m, 2) + 1e-12


def test_osborne_bounds_of_a_stack_are_exact_for_rank_one_matrices() -> None:
    # the stacked form (one balancing over all frequencies) against the same formula per matrix
    rng = np.random.default_rng(1)
    a = rng.normal(size=(50, 3)) + 1j * rng.normal(size=(50, 3))
    b = rng.normal(size=(50, 3)) + 1j * rng.normal(size=(50, 3))
    m = np.einsum("ki,kj->kij", a, b.conj())
    mu = np.sum(np.abs(a) * np.abs(b), axis=1)
    np.testing.assert_allclose(osborne_bounds(m), mu, rtol=1e-6)


def test_robust_stability_input_multiplicative() -> None:
    loop = make_loop(4 / ((s + 1) * (s + 2) * (s + 3)), 1.0)
    rs = robust_stability_input_multiplicative(loop, 0.1, structure="full")
    assert rs.robustly_stable and rs.mu_upper_bound < 1
    rs2 = robust_stability_input_multiplicative(loop, 20.0, structure="full")
    assert not rs2.robustly_stable


def test_make_loop_validation() -> None:
    with pytest.raises(DesignError, match="controller must map"):
        make_loop(control.ss(np.eye(2), np.eye(2), np.eye(2), 0), 1.0)
