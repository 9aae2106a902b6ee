"""Tests of the ℓ2 parametric stability margin and the fragility check.

Known answers and loops from [Marques] and Keel & Bhattacharyya (1997), read from the published
table (:mod:`armbench.evaluate.papers.published`, which ``armbench reproduce`` reads too).
"""

from __future__ import annotations

import itertools
import json
import math

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armbench.analysis.psm import (
    FragilityResult,
    PSMResult,
    _min_norm_solution,
    characteristic_basis,
    fragility_check,
    parametric_stability_margin,
    psm_sweep,
)
from armbench.errors import DesignError
from armbench.evaluate.papers.published import KEEL_EXAMPLE_1, MARQUES_PSM_LOOP, value

# Keel & Bhattacharyya's example 1 (powers 6 … 0): ρ = 0.158139031 at ω ≈ 14.2717 rad/s.
KB_PLANT = (list(KEEL_EXAMPLE_1.plant_num), list(KEEL_EXAMPLE_1.plant_den))
KB_Q, KB_P = list(KEEL_EXAMPLE_1.controller_num), list(KEEL_EXAMPLE_1.controller_den)
KB_RHO, KB_OMEGA = value("keel/rho"), value("keel/omega")

# The second test loop from [Marques] (powers 5 … 0), H-infinity controller.
M_PLANT = (list(MARQUES_PSM_LOOP.plant_num), list(MARQUES_PSM_LOOP.plant_den))
M_Q, M_P = list(MARQUES_PSM_LOOP.controller_num), list(MARQUES_PSM_LOOP.controller_den)

LOOPS = {"keel-bhattacharyya": (KB_PLANT, KB_Q, KB_P), "marques": (M_PLANT, M_Q, M_P)}


def _tf(num: list[float], den: list[float]) -> control.TransferFunction:
    return control.tf(num, den)


def _kb() -> tuple[control.TransferFunction, control.TransferFunction]:
    return _tf(*KB_PLANT), _tf(KB_Q, KB_P)


def _marques() -> tuple[control.TransferFunction, control.TransferFunction]:
    return _tf(*M_PLANT), _tf(M_Q, M_P)


def _delta(plant: tuple[list[float], list[float]], c: np.ndarray, n_num: int) -> np.ndarray:
    """δ = Gn Kn + Gd Kd from numpy polynomial products (independent of the module)."""
    gn, gd = plant
    return np.polyadd(np.polymul(gn, c[:n_num]), np.polymul(gd, c[n_num:]))


def _is_stable(plant: tuple[list[float], list[float]], c: np.ndarray, n_num: int) -> bool:
    delta = np.trim_zeros(_delta(plant, c, n_num), "f")
    return bool(delta.size <= 1 or np.max(np.roots(delta).real) < 0.0)


def _critical_t(plant, c0: np.ndarray, n_num: int, d: np.ndarray, t_max: float) -> float:
    """Smallest t with δ(c0 + t d) not stable: ray scan, then bisection (an independent oracle)."""
    ts = np.linspace(0.0, t_max, 101)
    for lo, hi in itertools.pairwise(ts):
        if not _is_stable(plant, c0 + hi * d, n_num):
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if _is_stable(plant, c0 + mid * d, n_num) else (lo, mid)
            return hi
    return math.inf


def _jw_lstsq_norms(plant, c0: np.ndarray, n_num: int, omega: np.ndarray) -> np.ndarray:
    """Minimum-norm Δc per ω via numpy.linalg.lstsq on A = [Re φ(jω); Im φ(jω)], built directly."""
    gn, gd = plant
    n_den = c0.size - n_num
    out = np.empty(omega.size)
    for i, w in enumerate(omega):
        s = 1j * w
        phi = np.array(
            [np.polyval(gn, s) * s ** (n_num - 1 - k) for k in range(n_num)]
            + [np.polyval(gd, s) * s ** (n_den - 1 - k) for k in range(n_den)]
        )
        delta0 = np.polyval(_delta(plant, c0, n_num), s)
        A = np.vstack([phi.real, phi.imag])
        x = np.linalg.lstsq(A, -np.array([delta0.real, delta0.imag]), rcond=None)[0]
        out[i] = np.linalg.norm(x)
    return out


# --- known answer 1: Keel & Bhattacharyya example 1 (designs.md) -------------------------


def test_keel_bhattacharyya_rho_and_omega() -> None:
    res = parametric_stability_margin(*_kb())
    assert isinstance(res, PSMResult)
    assert res.boundary == "j-omega"
    assert float(f"{res.rho:.6g}") == float(f"{KB_RHO:.6g}")
    assert res.rho == pytest.approx(KB_RHO, rel=1e-8)
    assert res.omega == pytest.approx(KB_OMEGA, abs=1e-4)
    assert res.rho == pytest.approx(np.linalg.norm(res.perturbation), rel=1e-12)
    c0 = np.array(KB_Q + KB_P, float)
    np.testing.assert_array_equal(res.coefficients, c0)
    assert res.numerator_size == 7
    assert res.rho_relative == pytest.approx(res.rho / np.linalg.norm(c0))
    np.testing.assert_allclose(res.relative_perturbation, res.perturbation / c0)


def test_keel_bhattacharyya_perturbed_polynomial_has_root_on_jw_axis() -> None:
    res = parametric_stability_margin(*_kb())
    delta = _delta(KB_PLANT, res.coefficients + res.perturbation, 7)
    scale = np.sum(np.abs(delta) * res.omega ** np.arange(delta.size - 1, -1, -1))
    assert abs(np.polyval(delta, 1j * res.omega)) < 1e-12 * scale
    for target in (1j * res.omega, -1j * res.omega):
        assert np.min(np.abs(np.roots(delta) - target)) < 1e-6 * res.omega
        assert np.min(np.abs(res.destabilised_poles - target)) < 1e-6 * res.omega
    # the other roots stay in the open left half plane: the loop sits exactly on the boundary
    assert np.sum(res.destabilised_poles.real > -1e-6) == 2


def test_keel_bhattacharyya_boundary_parts() -> None:
    res = parametric_stability_margin(*_kb())
    m = res.boundary_margins
    assert set(m) == {"j-omega", "zero", "degree-drop"}
    assert m["j-omega"] == pytest.approx(res.rho)
    assert m["degree-drop"] == pytest.approx(3.0)  # leading coefficient of δ is p6 · 1 = 3
    assert m["zero"] == pytest.approx(abs(-1 * 38582 - 2 * -67626) / math.hypot(1, 2))


# --- known answer 3: independent dense brute-force cross-check of the sweep -------------------


def test_dense_grid_and_lstsq_cross_check() -> None:
    res = parametric_stability_margin(*_kb())
    c0 = res.coefficients
    basis = characteristic_basis(*KB_PLANT, 7, 7)
    # global dense log grid: the minimiser is the known one; the valley is narrow (ρ(ω) rises by
    # ~1e-4 relative at ω(1 ± 5e-5)), so the grid minimum is only close to ρ
    omega = np.logspace(-3, 5, 200_000)
    norms = psm_sweep(basis, c0, omega)
    assert np.min(norms) >= res.rho * (1 - 1e-9)  # ρ is the minimum over the jω-axis
    assert np.min(norms) == pytest.approx(res.rho, rel=2e-4)
    assert omega[np.argmin(norms)] == pytest.approx(KB_OMEGA, abs=2e-3)
    # local dense linear grid around the valley
    local = np.linspace(10.0, 20.0, 200_000)
    local_norms = psm_sweep(basis, c0, local)
    assert np.min(local_norms) == pytest.approx(res.rho, rel=1e-6)
    # independent pseudo-inverse (numpy.linalg.lstsq) on a subset of both grids
    rng = np.random.default_rng(0)
    i_min = int(np.argmin(local_norms))
    w_sub = np.concatenate([local[i_min - 500 : i_min + 500], omega[rng.choice(omega.size, 500)]])
    ref = _jw_lstsq_norms(KB_PLANT, c0, 7, w_sub)
    np.testing.assert_allclose(psm_sweep(basis, c0, w_sub), ref, rtol=1e-6)
    assert np.min(ref) == pytest.approx(res.rho, rel=1e-6)
    assert w_sub[np.argmin(ref)] == pytest.approx(KB_OMEGA, abs=1e-4)


def test_coarse_grid_without_refinement_is_close_and_refinement_is_not_worse() -> None:
    coarse = parametric_stability_margin(*_kb(), n_omega=300, refine=False)
    fine = parametric_stability_margin(*_kb(), n_omega=300)
    assert fine.rho <= coarse.rho
    assert fine.rho == pytest.approx(KB_RHO, rel=1e-8)
    grid = parametric_stability_margin(*_kb(), omega=np.linspace(10.0, 20.0, 50))
    assert grid.rho == pytest.approx(KB_RHO, rel=1e-8)


# --- known answer 2: the Marques loop (designs.md): structure + brute-force oracle -------


def test_marques_loop_tiny_relative_margin_and_huge_relative_perturbation() -> None:
    res = parametric_stability_margin(*_marques())
    c0 = np.array(M_Q + M_P, float)
    assert res.rho_relative < 1e-9  # ρ is tiny relative to ‖c0‖ ≈ 2e10
    assert res.rho_relative == pytest.approx(res.rho / np.linalg.norm(c0))
    # the closest boundary is the degree drop: p5 = 1 → 0 (−100 % of the leading coefficient)
    assert res.boundary == "degree-drop" and math.isinf(res.omega)
    assert res.rho == pytest.approx(1.0)
    assert res.relative_perturbation[6] == pytest.approx(-1.0)
    # the jω-axis part alone: thousands of percent of the leading coefficients q5 and p5
    jw = parametric_stability_margin(*_marques(), boundaries=("j-omega",))
    assert jw.boundary == "j-omega" and jw.rho == pytest.approx(res.boundary_margins["j-omega"])
    assert jw.rho_relative < 1e-7
    assert abs(jw.relative_perturbation[0]) > 1e3  # q5: more than 100 000 %
    assert abs(jw.relative_perturbation[6]) > 10.0  # p5: more than 1000 %
    delta = _delta(M_PLANT, c0 + jw.perturbation, 6)
    assert np.min(np.abs(np.roots(delta) - 1j * jw.omega)) < 1e-6 * jw.omega


@pytest.mark.parametrize("name", sorted(LOOPS))
def test_brute_force_rays_never_destabilise_below_rho(name: str) -> None:
    plant, q, p = LOOPS[name]
    res = parametric_stability_margin(_tf(*plant), _tf(q, p))
    c0, n_num = res.coefficients, len(q)
    rng = np.random.default_rng(1)
    for _ in range(200):
        d = rng.standard_normal(c0.size)
        d /= np.linalg.norm(d)
        assert _critical_t(plant, c0, n_num, d, 5.0 * res.rho) >= res.rho * (1 - 1e-6)
    # along the critical direction the bound is attained
    d_star = res.perturbation / res.rho
    assert _critical_t(plant, c0, n_num, d_star, 5.0 * res.rho) == pytest.approx(res.rho, rel=1e-5)


# --- analytic loops: each branch of the boundary -------------------------------------------------


def test_double_integrator_pd_jw_branch() -> None:
    # δ = 1·s² + q1 s + q0: the jω minimum puts q1 → 0 at ω = √(q0/p0) = 2 rad/s, ρ = |q1|
    res = parametric_stability_margin(_tf([1], [1, 0, 0]), _tf([0.5, 4.0], [1.0]))
    assert res.boundary == "j-omega"
    assert res.rho == pytest.approx(0.5, rel=1e-9)
    assert res.omega == pytest.approx(2.0, rel=1e-5)
    np.testing.assert_allclose(res.perturbation, [-0.5, 0.0, 0.0], atol=1e-6)


@pytest.mark.parametrize(
    ("k", "boundary", "rho", "omega"),
    [(0.2, "zero", 1.2 / math.sqrt(2), 0.0), (2.0, "degree-drop", 1.0, math.inf)],
)
def test_first_order_loop_zero_and_degree_drop(
    k: float, boundary: str, rho: float, omega: float
) -> None:
    # plant 1/(s + 1), controller k/1: δ = p0 s + (p0 + q0)
    res = parametric_stability_margin(_tf([1], [1, 1]), _tf([k], [1]))
    assert res.boundary == boundary
    assert res.rho == pytest.approx(rho)
    assert res.omega == omega
    assert res.boundary_margins["j-omega"] == pytest.approx(math.hypot(k, 1.0), rel=1e-6)
    if boundary == "zero":
        assert np.min(np.abs(res.destabilised_poles)) < 1e-12
    payload = json.loads(json.dumps(res.to_dict(), allow_nan=False))
    assert payload["boundary"] == boundary
    assert payload["omega"] == (None if math.isinf(omega) else 0.0)


def test_rank_deficient_cases() -> None:
    # only even powers: Im φ(jω) ≡ 0, rank 1 and consistent, δ0 = s² + 2
    basis = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]])
    omega = np.array([0.5, 1.0, 3.0, math.sqrt(2.0)])
    expected = np.abs(2 - omega**2) / np.sqrt(1 + (1 - omega**2) ** 2)
    np.testing.assert_allclose(psm_sweep(basis, [1.0, 1.0], omega), expected, atol=1e-12)
    A = np.array([[1.0, 2.0], [2.0, 4.0]])
    np.testing.assert_allclose(_min_norm_solution(A, np.array([1.0, 2.0])), [0.2, 0.4])
    assert _min_norm_solution(A, np.array([1.0, 3.0])) is None  # rank [A, b] = 2 > rank A
    assert _min_norm_solution(np.zeros((2, 2)), np.zeros(2)) is None  # rank 0


def test_sweep_is_vectorised_over_1e5_frequencies() -> None:
    basis = characteristic_basis(*KB_PLANT, 7, 7)
    norms = psm_sweep(basis, KB_Q + KB_P, np.logspace(-4, 8, 100_000))
    assert norms.shape == (100_000,) and np.all(np.isfinite(norms))


# --- known answer 4: fragility (designs.md) --------------------------------------------------


def test_fragility_below_rho_is_always_stable() -> None:
    plant, controller = _kb()
    rho = parametric_stability_margin(plant, controller).rho
    rng = np.random.default_rng(2)
    for _ in range(100):
        d = rng.standard_normal(14)
        d *= 0.9 * rho / np.linalg.norm(d)
        res = fragility_check(plant, controller, d[:7], d[7:])
        assert isinstance(res, FragilityResult)
        assert res.stable and not res.exceeds_rho
        assert res.perturbation_norm == pytest.approx(0.9 * rho)


def test_fragility_scaled_critical_perturbation_destabilises() -> None:
    plant, controller = _kb()
    psm = parametric_stability_margin(plant, controller)
    dc = 1.001 * psm.perturbation
    res = fragility_check(plant, controller, dc[:7], dc[7:])
    assert not res.stable and res.exceeds_rho
    assert res.max_real_pole > 0.0
    assert res.rho == pytest.approx(psm.rho)


def test_fragility_beyond_rho_can_stay_stable() -> None:
    plant, controller = _kb()
    psm = parametric_stability_margin(plant, controller)
    u = psm.perturbation / psm.rho
    d = np.zeros(14)
    d[6] = 1.0  # q0, orthogonalised against the critical direction
    d -= (d @ u) * u
    dc = 10.0 * psm.rho * d / np.linalg.norm(d)
    res = fragility_check(plant, controller, dc[:7], dc[7:])
    assert res.exceeds_rho and res.stable
    assert res.perturbation_norm == pytest.approx(10.0 * psm.rho)
    json.dumps(res.to_dict(), allow_nan=False)


def test_fragility_relative_mode_marques_large_leading_changes() -> None:
    # +200 % on q5 and q4 and +300 % on p5 (in the spirit of the document's experiment)
    plant, controller = _marques()
    res = fragility_check(plant, controller, [2, 2, 0, 0, 0, 0], [3, 0, 0, 0, 0, 0], relative=True)
    c0 = np.array(M_Q + M_P)
    np.testing.assert_allclose(res.perturbation[[0, 1, 6]], [2 * c0[0], 2 * c0[1], 3 * c0[6]])
    assert res.exceeds_rho and res.stable
    assert res.max_real_pole < 0.0


@settings(max_examples=40, deadline=None)
@given(
    a=st.floats(0.1, 5.0),
    b=st.floats(0.1, 5.0),
    k1=st.floats(-0.05, 5.0),
    k0=st.floats(-0.005, 5.0),
    seed=st.integers(0, 2**31 - 1),
)
def test_theorem_on_random_second_order_loops(
    a: float, b: float, k1: float, k0: float, seed: int
) -> None:
    # plant 1/(s + a), controller (k1 s + k0)/(s + b): δ = s² + (a + b + k1) s + (ab + k0), stable
    plant, controller = _tf([1], [1, a]), _tf([k1, k0], [1, b])
    psm = parametric_stability_margin(plant, controller)
    c0, n_num = psm.coefficients, psm.numerator_size  # python-control strips a zero k1
    rng = np.random.default_rng(seed)
    for _ in range(20):
        d = rng.standard_normal(c0.size)
        assert _is_stable(([1], [1, a]), c0 + 0.99 * psm.rho * d / np.linalg.norm(d), n_num)
    beyond = fragility_check(plant, controller, *np.split(1.01 * psm.perturbation, [n_num]))
    assert not beyond.stable or beyond.max_real_pole > -1e-6


# --- validation (known answer 6) -----------------------------------------------------------------


def test_mimo_is_rejected() -> None:
    mimo = control.tf([[[1], [1]]], [[[1, 1], [1, 2]]])
    with pytest.raises(DesignError, match="SISO"):
        parametric_stability_margin(mimo, _tf([1], [1]))
    with pytest.raises(DesignError, match="SISO"):
        fragility_check(_tf([1], [1, 1]), mimo)


def test_unstable_nominal_loop_is_rejected() -> None:
    with pytest.raises(DesignError, match=r"nominal closed loop is unstable.*stable nominal loop"):
        parametric_stability_margin(_tf([1], [1, -1]), _tf([0.5], [1]))
    with pytest.raises(DesignError, match="unstable"):
        fragility_check(_tf([1], [1, -1]), _tf([0.5], [1]))


def test_non_finite_coefficients_are_rejected() -> None:
    with pytest.raises(DesignError, match="non-finite"):
        parametric_stability_margin(_tf(*KB_PLANT), control.tf([np.nan, 1.0], [1.0, 2.0]))
    with pytest.raises(DesignError, match="non-finite"):
        parametric_stability_margin(control.tf([np.inf], [1.0, 2.0]), _tf([1], [1]))
    with pytest.raises(DesignError, match="non-finite"):
        fragility_check(*_kb(), [np.nan] + [0.0] * 6)


def test_wrong_perturbation_length_is_rejected() -> None:
    with pytest.raises(DesignError, match=r"numerator_perturbation has 3 entries.*7"):
        fragility_check(*_kb(), [0.0, 0.0, 0.0])
    with pytest.raises(DesignError, match=r"denominator_perturbation has 8 entries.*7"):
        fragility_check(*_kb(), None, np.zeros(8))


def test_other_invalid_inputs() -> None:
    plant, controller = _kb()
    with pytest.raises(DesignError, match="TransferFunction"):
        parametric_stability_margin(control.ss(-1, 1, 1, 0), controller)
    with pytest.raises(DesignError, match="discrete-time"):
        parametric_stability_margin(control.tf([1], [1, 0.5], 0.1), _tf([0.1], [1]))
    with pytest.raises(DesignError, match="frequencies > 0"):
        parametric_stability_margin(plant, controller, omega=[-1.0, 2.0])
    with pytest.raises(DesignError, match="not both"):
        parametric_stability_margin(plant, controller, omega=[1.0, 2.0], omega_max=10.0)
    with pytest.raises(DesignError, match="n_omega"):
        parametric_stability_margin(plant, controller, n_omega=2)
    with pytest.raises(DesignError, match="omega_max"):
        parametric_stability_margin(plant, controller, omega_max=math.nan)
    with pytest.raises(DesignError, match="boundaries"):
        parametric_stability_margin(plant, controller, boundaries=("imaginary",))  # type: ignore[arg-type]
    with pytest.raises(DesignError, match="boundaries"):
        parametric_stability_margin(plant, controller, boundaries=())


def test_to_dict_is_strict_json() -> None:
    res = parametric_stability_margin(*_kb())
    payload = json.loads(json.dumps(res.to_dict(), allow_nan=False))
    assert payload["rho"] == pytest.approx(KB_RHO, rel=1e-8)
    assert payload["boundary"] == "j-omega"
    assert len(payload["perturbation"]) == 14 and len(payload["destabilised_poles"]) == 8
    assert all(len(z) == 2 for z in payload["destabilised_poles"])
    # integral controller 2/s on 1/(s + 1): c0 = (2, 1, 0), δ = s² + s + 2
    zero_coeff = parametric_stability_margin(_tf([1], [1, 1]), _tf([2.0], [1.0, 0.0]))
    assert math.isnan(zero_coeff.relative_perturbation[2])  # c0_k = 0 → nan
    assert zero_coeff.to_dict()["relative_perturbation"][2] is None
