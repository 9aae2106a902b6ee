"""Tests of armbench.evaluate.spec.metrics against analytic signals, closed forms and
python-control.

Integration rule under test: trapezoid on the recorded samples, so a window of M samples spans
T = (M - 1) dt and constant / linear integrands are integrated exactly.
"""

from __future__ import annotations

import math
import re

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armbench.evaluate.spec.metrics import (
    METRIC_NAMES,
    STEP_METRICS,
    TRACKING_METRICS,
    WHOLE_LOOP_METRICS,
    Trajectory,
    bootstrap_ci,
    cvar,
    disturbance_attenuation,
    disturbance_error_rms,
    recovery_time,
    tracking_metrics,
    trajectory_step_metrics,
    worst_case,
)

DT = 1e-3


def make_traj(t, y, r, u=None, u_max=None, **kw) -> Trajectory:
    y = np.asarray(y, dtype=float).reshape(len(t), -1)
    r = np.asarray(r, dtype=float)
    r = np.broadcast_to(r[:, None] if r.shape == (len(t),) else r, y.shape)
    u = np.zeros_like(y) if u is None else u
    u_max = np.ones(y.shape[1]) if u_max is None else u_max
    return Trajectory(t=t, y=y, r=r, u=u, u_max=u_max, dt=kw.pop("dt", DT), **kw)


def grid(n: int, start: float = DT) -> np.ndarray:
    return start + DT * np.arange(n)


def second_order(t: np.ndarray, zeta: float, wn: float) -> np.ndarray:
    """Unit step response of wn² / (s² + 2 ζ wn s + wn²), ζ < 1."""
    wd = wn * math.sqrt(1 - zeta**2)
    phi = math.acos(zeta)
    return 1 - np.exp(-zeta * wn * t) / math.sqrt(1 - zeta**2) * np.sin(wd * t + phi)


# --------------------------------------------------------------------------- tracking


def test_constant_error_integrals_exact():
    n = 1001
    t = grid(n)  # first sample at dt after reset; T = (n - 1) dt = 1 s
    e = np.array([-0.3, 0.5])
    traj = make_traj(t, np.tile(-e, (n, 1)), np.zeros(2))
    m = tracking_metrics(traj)
    T = (n - 1) * DT
    np.testing.assert_allclose(m["iae"], np.abs(e) * T, rtol=1e-12)
    np.testing.assert_allclose(m["ise"], e**2 * T, rtol=1e-12)
    np.testing.assert_allclose(m["itae"], np.abs(e) * T**2 / 2, rtol=1e-12)
    np.testing.assert_allclose(m["rms_error"], np.abs(e), rtol=1e-12)
    np.testing.assert_allclose(m["max_error"], np.abs(e), rtol=1e-12)
    assert set(m) == set(TRACKING_METRICS)
    assert all(v.shape == (2,) and v.dtype == np.float64 for v in m.values())


def test_linear_error_integrals():
    t = grid(2001, start=0.0)
    a, T = 0.7, 2.0
    traj = make_traj(t, -a * t, 0.0)
    m = tracking_metrics(traj)
    np.testing.assert_allclose(m["iae"], a * T**2 / 2, rtol=1e-12)  # trapezoid: exact if linear
    np.testing.assert_allclose(m["ise"], a**2 * T**3 / 3, rtol=1e-6)  # O(dt²) error
    np.testing.assert_allclose(m["itae"], a * T**3 / 3, rtol=1e-6)
    np.testing.assert_allclose(m["rms_error"], np.sqrt(np.mean((a * t) ** 2)), rtol=1e-12)


def test_input_variation_of_a_sinusoid_a_chatter_and_a_held_input():
    # analytic: a sine A sin(w t) over whole periods varies by 4 A per period, i.e. 2 A w / pi
    # per second; +-A alternating every sample varies by 2 A per dt; a 10-sample hold of the
    # same alternation by 2 A per 10 dt
    t = grid(20001, start=0.0)  # 20 s at 1 ms
    A, w = 3.0, 2 * math.pi  # 1 Hz
    alt = A * (-1.0) ** np.arange(t.size)
    held = A * (-1.0) ** (np.arange(t.size) // 10)
    u = np.column_stack([A * np.sin(w * t), alt, held])
    m = tracking_metrics(make_traj(t, np.zeros((t.size, 3)), 0.0, u=u, u_max=np.full(3, A)))
    np.testing.assert_allclose(m["input_variation_per_s"][0], 2 * A * w / math.pi, rtol=1e-4)
    np.testing.assert_allclose(m["input_variation_per_s"][1], 2 * A / DT, rtol=1e-3)
    np.testing.assert_allclose(m["input_variation_per_s"][2], 2 * A / (10 * DT), rtol=1e-3)


def test_window_selects_samples_and_restarts_itae_clock():
    t = grid(1000)  # 0.001 .. 1.0
    err = np.where(t < 0.5, 1.0, 2.0)
    traj = make_traj(t, -err, 0.0)
    m = tracking_metrics(traj, window=(0.6, 0.9))
    np.testing.assert_allclose(m["iae"], [2.0 * 0.3], rtol=1e-9)
    np.testing.assert_allclose(m["itae"], [2.0 * 0.3**2 / 2], rtol=1e-9)
    np.testing.assert_allclose(m["max_error"], [2.0])
    with pytest.raises(ValueError, match="holds < 2 samples"):
        tracking_metrics(traj, window=(2.0, 3.0))
    with pytest.raises(ValueError, match="settling_band"):
        tracking_metrics(traj, settling_band=0.0)


def test_saturation_energy_and_peak():
    t = grid(5)
    u = np.array([[1.0, 2.0], [-1.0, 0.0], [0.5, 0.0], [1 - 1e-12, 1.9], [0.9, -2.0]])
    traj = make_traj(t, np.zeros((5, 2)), 0.0, u=u, u_max=np.array([1.0, 2.0]))
    m = tracking_metrics(traj)
    np.testing.assert_allclose(m["saturated_fraction"], [3 / 5, 2 / 5])
    np.testing.assert_allclose(m["peak_input"], [1.0, 2.0])
    u2 = u**2
    np.testing.assert_allclose(m["control_energy"], DT * (u2.sum(0) - (u2[0] + u2[-1]) / 2))
    unlimited = make_traj(t, np.zeros((5, 2)), 0.0, u=u, u_max=np.array([np.inf, np.inf]))
    np.testing.assert_array_equal(tracking_metrics(unlimited)["saturated_fraction"], [0.0, 0.0])


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-5, 5), min_size=2, max_size=40))
def test_tracking_invariants(errs):
    e = np.array(errs)
    m = tracking_metrics(make_traj(grid(e.size), -e, 0.0))
    assert m["iae"][0] >= 0 and m["ise"][0] >= 0 and m["itae"][0] >= 0
    assert m["rms_error"][0] <= m["max_error"][0] + 1e-12
    assert m["iae"][0] <= m["max_error"][0] * (e.size - 1) * DT + 1e-12


# --------------------------------------------------------------------------- step metrics


@pytest.mark.parametrize("zeta", [0.2, 0.5, 0.7])
def test_second_order_overshoot_closed_form(zeta):
    t = grid(30_000, start=0.0)
    y_init, r_f = 0.5, -1.0  # a negative step of -1.5: overshoot is measured below r_f
    traj = make_traj(t, y_init + (r_f - y_init) * second_order(t, zeta, 2.0), r_f)
    m = trajectory_step_metrics(traj)
    expected = 100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert m["overshoot_pct"][0] == pytest.approx(expected, abs=1e-3)  # peak sampled to O(dt²)
    assert abs(m["steady_state_error"][0]) < 1e-4  # ζ = 0.2 envelope at 27 s: 2e-5 · 1.5


def test_first_order_rise_settling_closed_form():
    tau, n = 0.4, 6000
    t = grid(n)  # record starts at dt; y0 supplies the output at the step (t = 0)
    y = 1 - np.exp(-t / tau)
    traj = make_traj(t, y, 1.0, y0=np.zeros(1))
    m = trajectory_step_metrics(traj)
    assert m["rise_time_s"][0] == pytest.approx(math.log(9) * tau, abs=1e-6)  # interpolated
    ts = tau * math.log(50)  # |y - 1| = exp(-t/τ) <= 0.02
    assert ts <= m["settling_time_s"][0] < ts + DT  # first sample inside the band
    assert m["overshoot_pct"][0] == 0.0
    k = math.ceil(n / 10)
    assert m["steady_state_error"][0] == pytest.approx(np.mean(1 - y[-k:]), rel=1e-12)
    with pytest.raises(ValueError, match="y0"):
        trajectory_step_metrics(make_traj(t, y, 1.0))


def test_delayed_step():
    tau, t = 0.2, grid(4000)
    r = np.where(t > 1.0 + DT / 2, 2.0, 0.0)
    y = np.where(t > 1.0, 2 * (1 - np.exp(-(t - 1.0) / tau)), 0.0)
    m = trajectory_step_metrics(make_traj(t, y, r), step_time=1.0)
    assert m["rise_time_s"][0] == pytest.approx(math.log(9) * tau, abs=1e-6)
    assert m["settling_time_s"][0] == pytest.approx(tau * math.log(50), abs=DT)
    with pytest.raises(ValueError, match="not constant"):
        trajectory_step_metrics(make_traj(t, y, r), step_time=0.5)


@pytest.mark.parametrize("band", [0.02, 0.05])
def test_against_control_step_info(band):
    T = np.arange(0, 20, DT)
    zetas = [0.3, 0.6]
    ys = [control.step_response(control.tf([4.0], [1, 4 * z, 4.0]), T).outputs for z in zetas]
    traj = make_traj(T, np.column_stack(ys), np.ones(2))
    m = trajectory_step_metrics(traj, settling_band=band)
    for j, y in enumerate(ys):
        info = control.step_info(y, T, yfinal=1.0, SettlingTimeThreshold=band)
        assert m["overshoot_pct"][j] == pytest.approx(info["Overshoot"], rel=1e-9)
        # step_info: first samples at 10 %/90 % (no interpolation) -> within 2 dt
        assert m["rise_time_s"][j] == pytest.approx(info["RiseTime"], abs=2 * DT)
        # both sample-based; step_info counts |e| == band as outside -> within one sample
        assert m["settling_time_s"][j] == pytest.approx(info["SettlingTime"], abs=DT)


def test_non_settling_oscillation_is_inf():
    t = grid(10_000, start=0.0)
    m = trajectory_step_metrics(make_traj(t, 1 - np.cos(2 * t), 1.0))
    assert m["settling_time_s"][0] == math.inf
    assert m["overshoot_pct"][0] == pytest.approx(100.0, abs=1e-3)


def test_never_rising_is_inf_and_zero_step_is_nan():
    t = grid(1000, start=0.0)
    y = np.column_stack([0.5 * (1 - np.exp(-t / 0.1)), np.full(t.size, 0.3)])
    m = trajectory_step_metrics(make_traj(t, y, np.array([1.0, 0.3])))
    assert m["rise_time_s"][0] == math.inf and m["settling_time_s"][0] == math.inf
    assert all(math.isnan(m[k][1]) for k in ("overshoot_pct", "rise_time_s", "settling_time_s"))
    assert m["steady_state_error"][1] == pytest.approx(0.0, abs=1e-15)
    assert set(m) == set(STEP_METRICS)


# --------------------------------------------------------------------------- disturbances


def test_disturbance_attenuation():
    t = grid(500)
    e = np.column_stack([np.sin(5 * t), np.zeros_like(t), np.zeros_like(t)])
    e_d = np.column_stack([2 * np.sin(5 * t), 0.1 * np.ones_like(t), np.zeros_like(t)])
    ratio = disturbance_attenuation(
        make_traj(t, -e_d, np.zeros(3), u_max=np.ones(3)),
        make_traj(t, -e, np.zeros(3), u_max=np.ones(3)),
    )
    assert ratio[0] == pytest.approx(2.0, rel=1e-12)
    assert ratio[1] == math.inf and math.isnan(ratio[2])
    with pytest.raises(ValueError, match="share t"):
        disturbance_attenuation(make_traj(t, e[:, :1], 0.0), make_traj(t, e[:, :2], 0.0))


def test_disturbance_error_rms_is_the_rms_of_the_added_error():
    t = grid(500)
    e = np.column_stack([np.sin(5 * t), np.zeros_like(t)])
    e_d = np.column_stack([np.sin(5 * t) + 0.5, 0.1 * np.cos(3 * t)])
    rms = disturbance_error_rms(make_traj(t, -e_d, np.zeros(2)), make_traj(t, -e, np.zeros(2)))
    assert rms[0] == pytest.approx(0.5, rel=1e-12)  # a constant offset of 0.5
    assert rms[1] == pytest.approx(0.1 * np.sqrt(np.mean(np.cos(3 * t) ** 2)), rel=1e-12)


def test_flat_response_has_infinite_rise_time():
    t = grid(200, start=0.0)
    m = trajectory_step_metrics(make_traj(t, np.zeros(t.size), 1.0))
    assert m["rise_time_s"][0] == math.inf  # neither 10 % nor 90 % is reached (not nan)


def test_recovery_time():
    t = grid(5000)  # push ends at 1 s, error decays as exp(-(t - 1))
    e = np.where(t < 1.0, 1.0, np.exp(-(t - 1.0)))
    y = -np.column_stack([e, 0.001 * np.ones_like(t), np.sin(20 * t)])
    traj = make_traj(t, y, np.zeros(3), u_max=np.ones(3))
    rec = recovery_time(traj, push_end_time=1.0, band=np.array([0.1, 0.01, 0.1]))
    assert math.log(10) <= rec[0] < math.log(10) + DT
    assert rec[1] == 0.0 and rec[2] == math.inf
    with pytest.raises(ValueError, match="band"):
        recovery_time(traj, 1.0, band=-0.1)
    with pytest.raises(ValueError, match="push_end_time"):
        recovery_time(traj, 10.0, band=0.1)


# --------------------------------------------------------------------------- risk statistics


def test_cvar_and_worst_case():
    v = np.arange(1.0, 11.0)
    assert cvar(v, alpha=0.1) == 10.0
    assert cvar(v, alpha=0.3) == 9.0
    assert cvar(v, alpha=0.25) == 9.0  # ceil(2.5) = 3 worst values
    assert cvar(v, alpha=0.2, worst="low") == 1.5
    assert cvar(v, alpha=1.0) == pytest.approx(v.mean())
    assert cvar(np.arange(30.0), alpha=0.1) == 28.0  # 0.1 * 30 counts as exactly 3
    assert cvar([4.0], alpha=0.01) == 4.0
    assert worst_case(v) == 10.0 and worst_case(v, worst="low") == 1.0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"values": [1.0, 2.0], "alpha": 0.0}, "alpha"),
        ({"values": [1.0, 2.0], "alpha": 1.5}, "alpha"),
        ({"values": [1.0, 2.0], "alpha": math.nan}, "alpha"),
        ({"values": []}, "non-empty"),
        ({"values": [1.0, 2.0, math.nan]}, re.escape("values[2] is nan")),
        ({"values": [math.inf]}, re.escape("values[0] is inf")),
        ({"values": [1.0], "worst": "mid"}, "worst"),
    ],
)
def test_cvar_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        cvar(**kwargs)


def test_bootstrap_ci():
    x = np.random.default_rng(1).normal(3.0, 1.0, size=200)
    lo, hi = bootstrap_ci(x, n_resamples=500)
    assert lo < x.mean() < hi
    assert hi - lo == pytest.approx(2 * 1.96 / math.sqrt(200), rel=0.25)
    assert bootstrap_ci(x, n_resamples=500) == (lo, hi)
    assert bootstrap_ci(x, n_resamples=500, seed=7) != (lo, hi)
    mlo, mhi = bootstrap_ci(x, stat=np.median, confidence=0.9, n_resamples=300)
    assert mlo < np.median(x) < mhi
    assert bootstrap_ci([2.0, 2.0, 2.0], n_resamples=50) == (2.0, 2.0)
    with pytest.raises(ValueError, match="confidence"):
        bootstrap_ci(x, confidence=1.0)
    with pytest.raises(ValueError, match="n_resamples"):
        bootstrap_ci(x, n_resamples=0)
    with pytest.raises(ValueError, match=re.escape("values[1]")):
        bootstrap_ci([1.0, math.nan])
    with pytest.raises(ValueError, match="scalar"):
        bootstrap_ci(x, stat=lambda s: s[:2], n_resamples=5)


def test_bootstrap_ci_vectorized_equals_one_call_per_resample():
    x = np.random.default_rng(2).lognormal(0.0, 1.0, size=37)  # odd N, skewed
    for stat in (np.mean, np.median):
        fast = bootstrap_ci(x, stat=stat, n_resamples=400, seed=3)
        slow = bootstrap_ci(x, stat=lambda v, f=stat: f(v), n_resamples=400, seed=3)
        assert fast == pytest.approx(slow, rel=1e-12, abs=0)
    # an independent resampling: the same index matrix drawn by hand
    idx = np.random.default_rng(3).integers(0, x.size, size=(400, x.size))
    ref = np.quantile(x[idx].mean(axis=1), [0.025, 0.975])
    assert bootstrap_ci(x, n_resamples=400, seed=3) == pytest.approx(tuple(ref), rel=1e-12)
    with pytest.raises(ValueError, match="vectorized stat"):
        bootstrap_ci(x, stat=lambda v, axis: v, n_resamples=5, vectorized=True)


# --------------------------------------------------------------------------- Trajectory


def test_trajectory_copies_and_freezes():
    t, y = grid(3), np.zeros((3, 1))
    traj = make_traj(t, y, 0.0, diverged=np.bool_(True), success=1)
    y[0, 0] = 5.0
    assert traj.y[0, 0] == 0.0 and traj.y.dtype == np.float64
    assert traj.diverged is True and traj.success is True
    with pytest.raises(ValueError, match="read-only"):
        traj.y[0, 0] = 1.0
    np.testing.assert_array_equal(traj.error, np.zeros((3, 1)))


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"y": np.zeros((4, 2))}, re.escape("Trajectory.y must have shape (3, n), got (4, 2)")),
        ({"r": np.zeros((3, 1))}, re.escape("Trajectory.r must have shape (3, 2), got (3, 1)")),
        ({"u": np.zeros(3)}, re.escape("Trajectory.u must have shape (3, 2), got (3,)")),
        ({"u_max": np.ones(3)}, re.escape("Trajectory.u_max must have shape (2,), got (3,)")),
        ({"u_max": np.array([1.0, 0.0])}, "u_max must be > 0"),
        ({"y0": np.zeros(1)}, re.escape("Trajectory.y0 must have shape (2,), got (1,)")),
        (
            {"y": np.array([[0, 0], [np.nan, 0], [0, 0]])},
            re.escape("y is not finite at index (1, 0)"),
        ),
        ({"t": np.array([0.0, DT, 3 * DT])}, "not dt"),
        ({"t": np.array([0.0, np.inf, 3 * DT])}, "Trajectory.t is not finite"),
        ({"dt": 0.0}, "dt must be finite and > 0"),
        ({"t": np.zeros(0), "y": np.zeros((0, 2))}, "at least one sample"),
    ],
)
def test_trajectory_validation(change, match):
    fields = {
        "t": grid(3),
        "y": np.zeros((3, 2)),
        "r": np.zeros((3, 2)),
        "u": np.zeros((3, 2)),
        "u_max": np.ones(2),
        "dt": DT,
    }
    with pytest.raises(ValueError, match=match):
        Trajectory(**(fields | change))


def test_metric_names():
    assert len(set(METRIC_NAMES)) == len(METRIC_NAMES)
    assert set(TRACKING_METRICS) | set(STEP_METRICS) < set(METRIC_NAMES)
    assert {"disturbance_attenuation", "recovery_time_s"} < set(METRIC_NAMES)
    assert all(re.fullmatch(r"[a-z][a-z0-9_]*", n) for n in METRIC_NAMES)
    assert WHOLE_LOOP_METRICS == ("success", "diverged")


def test_the_steady_state_is_the_last_tenth_rounded_up() -> None:
    import math

    from armbench.evaluate.spec.metrics import steady_state_samples

    for n in (1, 9, 10, 11, 99, 500, 6001):
        assert steady_state_samples(n) == math.ceil(n / 10)


def test_every_row_an_evaluation_writes_is_in_the_metric_catalogue(tmp_path) -> None:
    """The catalogue is the one list of episode metrics: a step, a disturbance and a tracking
    case's rows name only catalogued metrics, per joint exactly where the catalogue says, and
    every catalogued metric appears."""
    from armbench.evaluate import evaluate
    from armbench.evaluate.spec.metrics import METRIC_INFO, METRICS

    result = evaluate(
        scenarios=["bhadra-step-q1", "khan-sine-disturbance", "marques-push"],
        controllers=["pd"],
        seeds=1,
        out_dir=tmp_path,
        jobs=1,
    )
    seen = set()
    for row in result.rows:
        if row["seed"] is None:  # the linear analysis' rows
            continue
        info = METRIC_INFO[row["metric"]]
        assert (row["joint"] is not None) == info.per_joint, row
        seen.add(info.name)
    assert seen == {m.name for m in METRICS}
    assert len(METRIC_INFO) == len(METRICS)


@pytest.mark.parametrize(
    ("metric", "value", "problem"),
    [
        ("success", 0.5, "not a 0/1 flag"),
        ("error", 2.0, "not a 0/1 flag"),
        ("score", -1.0, "is negative"),
        ("solver_failures", -3.0, "is negative"),
        ("iae", -1e-9, "is negative"),
        ("saturated_fraction", 1.5, "above 1"),
    ],
)
def test_a_stored_value_is_checked_by_its_catalogued_kind(
    metric: str, value: float, problem: str
) -> None:
    from armbench.evaluate.run.storage import validate_rows

    row = {"controller": "c", "scenario": "s", "seed": 1, "metric": metric, "value": value}
    assert problem in (validate_rows([{**row, "joint": None}], "c", "s", None) or "")
    assert validate_rows([{**row, "value": 0.0, "joint": None}], "c", "s", None) is None
    signed = {**row, "metric": "overshoot_pct", "value": -5.0, "joint": 1}
    assert validate_rows([signed], "c", "s", None) is None
