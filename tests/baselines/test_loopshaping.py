"""McFarlane–Glover loop shaping (designs.md, "H-infinity loop shaping, McFarlane–Glover
[Khan]"; plant: plants.md, [Khan] linearisation about q = (0, 0)).

Independent oracles for ε_max = 1/γ_min:
1. Hankel norm of the normalised right coprime factors [N; M] (built from python-control's own
   CARE with the cross-term form, Hankel singular values from control.hankel_singular_values):
   ε_max = sqrt(1 − ‖[N; M]‖_H²) (Glover & McFarlane 1989; equivalently
   γ_min = sqrt(1 + λmax(X Z))).
2. The robust-stability margin b(Gs, K) = ‖[I; K](I − Gs K)⁻¹[I, Gs]‖∞⁻¹ (positive feedback) on a
   dense frequency grid: 1/γ ≤ b(Gs, K∞) ≤ ε_max for the central controller, b → ε_max as
   γ → γ_min, and b(Gs, K) ≤ ε_max for any other stabilising K (here an LQG controller).
3. Closed forms: G = 1/s gives ε_max = 1/√2; G = b/(s − a) has scalar AREs with
   X = (a + r)/b², Z = a + r, r = sqrt(a² + b²); MATLAB's ncfsyn documentation example
   ("Loop Shaping Using the Glover-McFarlane Method": P = 16/(s² + 0.16 s + 16),
   W = (1 + 0.8/s)/(s/20 + 1)) reports γ = 1.9885.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from armbench.baselines.loopshaping import (
    LoopShapingDesign,
    WeightsWarning,
    auto_pd_weights,
    central_controller,
    khan_weights,
    loop_shaping_synthesis,
    max_stability_margin,
    ncf_riccati,
    pd_integrator_weight,
    shape_plant,
)
from armbench.envs import make_model
from armbench.errors import DesignError, SynthesisError
from armbench.evaluate.papers.published import value

s = control.tf("s")
# Random plants often have ε_max < 0.25; the flag is tested in test_failed_weights_are_flagged.
pytestmark = pytest.mark.filterwarnings("ignore::armbench.baselines.loopshaping.WeightsWarning")


def _khan_plant() -> control.StateSpace:
    return make_model("khan").linearize([0.0, 0.0])


def _random_plant(rng: np.random.Generator, n: int, p: int, m: int, stable: bool, with_d: bool):
    A = rng.normal(size=(n, n))
    shift = -0.5 if stable else 0.5  # rightmost pole at -0.5 (stable) or +0.5 (unstable)
    A += (shift - np.max(np.linalg.eigvals(A).real)) * np.eye(n)
    B, C = rng.normal(size=(n, m)), rng.normal(size=(p, n))
    D = rng.normal(size=(p, m)) if with_d else np.zeros((p, m))
    return control.ss(A, B, C, D)


def _random_plants() -> list[control.StateSpace]:
    rng = np.random.default_rng(20240611)
    cases = [(2, 1, 1), (3, 2, 2), (4, 2, 1), (3, 1, 2)]
    return [
        _random_plant(rng, n, p, m, stable, with_d)
        for n, p, m in cases
        for stable in (True, False)
        for with_d in (False, True)
    ]


PLANTS = _random_plants()


def _eps_hankel_oracle(G: control.StateSpace) -> float:
    """ε_max = sqrt(1 − ‖[N; M]‖_H²) from the normalised right coprime factors of G."""
    A, B, C, D = (np.asarray(x, dtype=float) for x in (G.A, G.B, G.C, G.D))
    m = B.shape[1]
    S = np.eye(m) + D.T @ D
    X, _, _ = control.care(A, B, C.T @ C, S, C.T @ D)  # aᵀX + X a − (XB + CᵀD)S⁻¹(..)ᵀ + CᵀC
    F = -np.linalg.solve(S, D.T @ C + B.T @ X)
    w, v = np.linalg.eigh(S)
    s_inv_half = v @ np.diag(w**-0.5) @ v.T
    nm = control.ss(A + B @ F, B @ s_inv_half, np.vstack([C + D @ F, F]),
                    np.vstack([D @ s_inv_half, s_inv_half]))  # fmt: skip
    hankel = float(np.max(control.hankel_singular_values(nm)))
    return float(np.sqrt(1.0 - hankel**2))


def _freq(sys: control.StateSpace, w: np.ndarray) -> np.ndarray:
    """Frequency response as an array of shape (nw, p, m)."""
    resp = sys(1j * w, squeeze=False)
    return np.moveaxis(np.asarray(resp), -1, 0)


def _b_margin(G: control.StateSpace, K: control.StateSpace) -> float:
    """b(G, K) = ‖[I; K](I − G K)⁻¹[I, G]‖∞⁻¹ for the positive-feedback loop u = K y."""
    cl_poles = control.feedback(G, K, sign=1).poles()
    w = np.unique(np.concatenate([np.logspace(-4, 4, 6000), np.abs(cl_poles.imag) + 1e-9]))
    g, k = _freq(G, w), _freq(K, w)
    p = G.noutputs
    eye = np.broadcast_to(np.eye(p), (w.size, p, p))
    inner = np.linalg.inv(eye - g @ k)
    left = np.concatenate([eye, k], axis=1)  # [I; K]
    right = np.concatenate([eye, g], axis=2)  # [I, G]
    sv = np.linalg.svd(left @ inner @ right, compute_uv=False)
    return float(1.0 / np.max(sv[:, 0]))


def _lqg_positive(G: control.StateSpace) -> control.StateSpace:
    """An observer-based LQG controller, returned for positive feedback u = K y."""
    A, B, C, D = (np.asarray(x, dtype=float) for x in (G.A, G.B, G.C, G.D))
    n = A.shape[0]
    Kf, _, _ = control.lqr(A, B, np.eye(n), np.eye(B.shape[1]))
    L = control.lqr(A.T, C.T, np.eye(n), np.eye(C.shape[0]))[0].T
    return -control.ss(A - B @ Kf - L @ C + L @ D @ Kf, L, Kf, 0 * D.T)


def _max_real_pole(sys: control.StateSpace) -> float:
    return float(np.max(np.linalg.eigvals(np.asarray(sys.A)).real))


# ---------------------------------------------------------------- AREs and ε_max oracles


@pytest.mark.parametrize("G", PLANTS)
def test_are_residuals_and_solutions(G: control.StateSpace) -> None:
    # The two generalised AREs of designs.md, written out independently of the module.
    X, Z = ncf_riccati(G)
    A, B, C, D = (np.asarray(x, dtype=float) for x in (G.A, G.B, G.C, G.D))
    R = np.eye(D.shape[0]) + D @ D.T
    S = np.eye(D.shape[1]) + D.T @ D
    Ri, Si = np.linalg.inv(R), np.linalg.inv(S)
    Ax = A - B @ Si @ D.T @ C
    Az = A - B @ D.T @ Ri @ C
    res_x = Ax.T @ X + X @ Ax - X @ B @ Si @ B.T @ X + C.T @ Ri @ C
    res_z = Az @ Z + Z @ Az.T - Z @ C.T @ Ri @ C @ Z + B @ Si @ B.T
    for P, res in ((X, res_x), (Z, res_z)):
        assert np.linalg.norm(res) <= 1e-9 * max(1.0, np.linalg.norm(P) ** 2)
        np.testing.assert_allclose(P, P.T, atol=1e-12)
        assert np.min(np.linalg.eigvalsh(P)) >= -1e-10
    assert np.max(np.linalg.eigvals(A - B @ Si @ (D.T @ C + B.T @ X)).real) < 0
    assert np.max(np.linalg.eigvals(A - (B @ D.T + Z @ C.T) @ Ri @ C).real) < 0


@pytest.mark.parametrize("G", PLANTS)
def test_epsilon_max_matches_hankel_norm_of_normalised_coprime_factors(G) -> None:
    design = loop_shaping_synthesis(G, np.eye(G.ninputs))
    eps = _eps_hankel_oracle(G)
    assert design.epsilon_max == pytest.approx(eps, rel=1e-7)
    assert design.gamma_min == pytest.approx(1.0 / eps, rel=1e-7)
    assert design.gamma == pytest.approx(1.1 * design.gamma_min)


@pytest.mark.parametrize("G", PLANTS)
def test_central_controller_achieves_margin_bracket(G) -> None:
    # 1/γ ≤ b(Gs, K∞) ≤ b_opt = ε_max; K∞ is a positive-feedback controller (module docstring).
    design = loop_shaping_synthesis(G, np.eye(G.ninputs))
    assert _max_real_pole(control.feedback(design.shaped_plant, design.k_inf, sign=1)) < 0
    b = _b_margin(design.shaped_plant, design.k_inf)
    assert 1.0 / design.gamma - 1e-9 <= b <= design.epsilon_max * (1 + 1e-6)


@pytest.mark.parametrize("G", PLANTS[:8])
def test_near_optimal_controller_attains_epsilon_max(G) -> None:
    design = loop_shaping_synthesis(G, np.eye(G.ninputs), gamma_factor=1.001)
    b = _b_margin(design.shaped_plant, design.k_inf)
    assert b == pytest.approx(design.epsilon_max, rel=2e-3)


@pytest.mark.parametrize("G", PLANTS)
def test_any_stabilising_controller_has_margin_below_epsilon_max(G) -> None:
    K = _lqg_positive(G)
    assert _max_real_pole(control.feedback(G, K, sign=1)) < 0
    X, Z = ncf_riccati(G)
    assert _b_margin(G, K) <= max_stability_margin(X, Z) * (1 + 1e-6)


# ---------------------------------------------------------------- closed forms


def test_integrator_has_margin_one_over_sqrt2() -> None:
    X, Z = ncf_riccati(control.ss(1 / s))
    assert X[0, 0] == pytest.approx(1.0) and Z[0, 0] == pytest.approx(1.0)
    assert max_stability_margin(X, Z) == pytest.approx(1 / np.sqrt(2))


@pytest.mark.parametrize(("a", "b"), [(1.0, 1.0), (-2.0, 0.5), (3.0, 2.0), (0.0, 4.0)])
def test_first_order_plant_closed_form(a: float, b: float) -> None:
    r = np.hypot(a, b)
    x, z = (a + r) / b**2, a + r
    X, Z = ncf_riccati(control.ss([[a]], [[b]], [[1.0]], [[0.0]]))
    assert X[0, 0] == pytest.approx(x) and Z[0, 0] == pytest.approx(z)
    design = loop_shaping_synthesis(control.tf(b, [1.0, -a]), 1.0)  # another realisation
    assert design.gamma_min == pytest.approx(np.sqrt(1 + x * z))


def test_matlab_ncfsyn_documentation_example() -> None:
    # MathWorks "Loop Shaping Using the Glover-McFarlane Method" reports gamma = 1.9885 from
    # ncfsyn (a near-optimal γ, so γ_min is at most that and within 0.1 %).
    P = control.tf(16, [1, 0.16, 16])
    W = (1 + 0.8 / s) * control.tf(1, [1 / 20, 1])
    design = loop_shaping_synthesis(P, -W)
    assert 1.9885 * 0.999 <= design.gamma_min <= 1.9885 + 1e-4
    assert _max_real_pole(control.feedback(control.ss(P), design.controller)) < 0


# ---------------------------------------------------------------- sign convention


def test_controller_is_for_negative_feedback() -> None:
    # controller = −W1 K∞ W2 stabilises G with u = −K y; flipping the sign destabilises it.
    G = control.ss(control.tf(1, [1, -1]) * control.tf(1, [1, 3]))
    design = loop_shaping_synthesis(G, 2 * (s + 1) / s)
    assert _max_real_pole(control.feedback(G, design.controller, sign=-1)) < 0
    assert _max_real_pole(control.feedback(G, design.controller, sign=+1)) > 0
    W1, W2 = design.weights
    w = np.logspace(-2, 2, 50)
    paper_k = control.series(W2, design.k_inf, W1)  # designs.md: K = W1 K∞ W2
    np.testing.assert_allclose(_freq(design.controller, w), -_freq(paper_k, w), rtol=1e-9)


# ---------------------------------------------------------------- [Khan]


def test_khan_weights_realisation() -> None:
    W1, W2 = khan_weights()
    assert (W1.nstates, W1.ninputs, W1.noutputs) == (4, 2, 2)
    assert control.minreal(W1, verbose=False).nstates == 4
    w = np.array([0.3, 2.0, 40.0])
    jw = 1j * w
    expected = [
        (value("khan/W1[0,0].a1") * jw + value("khan/W1[0,0].a0"))
        / (jw * (value("khan/W1[0,0].tau") * jw + 1)),
        (value("khan/W1[1,1].a1") * jw + value("khan/W1[1,1].a0"))
        / (jw * (value("khan/W1[1,1].tau") * jw + 1)),
    ]
    resp = _freq(W1, w)
    np.testing.assert_allclose(resp[:, 0, 0], expected[0], rtol=1e-12)
    np.testing.assert_allclose(resp[:, 1, 1], expected[1], rtol=1e-12)
    np.testing.assert_allclose(resp[:, 0, 1], 0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(W2.D), value("khan/W2") * np.eye(2))


@pytest.mark.parametrize(
    ("num", "den"),
    [
        ((value("khan/W1[0,0].a1"), value("khan/W1[0,0].a0")), value("khan/W1[0,0].tau")),
        ((value("khan/W1[1,1].a1"), value("khan/W1[1,1].a0")), value("khan/W1[1,1].tau")),
    ],
)
def test_khan_w1_is_pd_times_integrator(num, den) -> None:
    # Khan's W1 entries (a1 s + a0)/(s (t s + 1)) are (Kp + Kd s/(1 + ζ Kd s))/s with Kp = a0,
    # ζ Kd = t, Kd (1 + ζ Kp) = a1: ζ ≈ 0.01 in both channels (module docstring).
    kp = num[1]
    kd = num[0] - den * kp
    zeta = den / kd
    assert zeta == pytest.approx(0.01, rel=0.01)
    tf = pd_integrator_weight(kp, kd, zeta)
    np.testing.assert_allclose(np.ravel(tf.num[0][0]), num, rtol=1e-12)
    np.testing.assert_allclose(np.ravel(tf.den[0][0]), (den, 1.0, 0.0), rtol=1e-12)


def test_khan_design() -> None:
    G = _khan_plant()
    design = loop_shaping_synthesis(G, *khan_weights())
    assert isinstance(design, LoopShapingDesign)
    assert design.shaped_plant.nstates == 8  # 4 plant + 4 weight states: minimal
    # Recorded: γ_min = 2.6659, ε_max = 0.3751 (the paper does not publish ε) -> weights pass.
    assert design.gamma_min == pytest.approx(2.6659, abs=1e-3)
    assert design.epsilon_max > value("khan/epsilon_ok") and design.weights_ok
    assert design.epsilon_max == pytest.approx(_eps_hankel_oracle(design.shaped_plant), rel=1e-6)
    assert _max_real_pole(control.feedback(G, design.controller, sign=-1)) < 0
    assert 1 / design.gamma <= _b_margin(design.shaped_plant, design.k_inf) <= design.epsilon_max


def test_failed_weights_are_flagged() -> None:
    G = control.tf([1, -1], [1, -1.2]) * control.tf(1, [1, 1])  # near RHP pole-zero cancellation
    with pytest.warns(WeightsWarning, match="weights failed"):
        design = loop_shaping_synthesis(G, 1.0)
    assert not design.weights_ok and design.epsilon_max < 0.25
    assert "ε_max" in design.message


# ---------------------------------------------------------------- validation


def test_unstable_uncontrollable_mode_rejected() -> None:
    G = control.ss(np.diag([1.0, -1.0]), [[0.0], [1.0]], [[1.0, 1.0]], [[0.0]])
    with pytest.raises(DesignError, match="uncontrollable mode at 1"):
        ncf_riccati(G)


def test_unstable_cancellation_between_weight_and_plant_rejected() -> None:
    G = control.tf([1, -1], [1, 3, 2])  # RHP zero at 1
    with pytest.raises(DesignError, match="unstable pole-zero cancellation"):
        shape_plant(G, control.tf(1, [1, -1]))
    with pytest.raises(DesignError, match="unstable pole-zero cancellation"):
        loop_shaping_synthesis(G, control.tf(1, [1, -1]))


def test_stable_hidden_modes_are_removed() -> None:
    G = control.tf([1, 2], [1, 3, 2])  # (s + 2)/((s + 1)(s + 2))
    assert shape_plant(G, 1 / s).nstates == 2


@pytest.mark.parametrize(("W1", "W2", "match"), [
    (np.eye(3), None, "W1 must have as many outputs as G has inputs"),
    (np.eye(2), np.eye(3), "W2 must have as many inputs as G has outputs"),
])  # fmt: skip
def test_wrong_weight_dimensions(W1, W2, match) -> None:
    with pytest.raises(DesignError, match=match):
        loop_shaping_synthesis(_khan_plant(), W1, W2)


@pytest.mark.parametrize("factor", [1.0, 0.5, float("nan"), float("inf")])
def test_gamma_factor_must_exceed_one(factor: float) -> None:
    with pytest.raises(DesignError, match="gamma_factor must be finite and > 1"):
        loop_shaping_synthesis(1 / s, 1.0, gamma_factor=factor)


def test_gamma_at_gamma_min_is_singular() -> None:
    Gs = control.ss(1 / s)
    X, Z = ncf_riccati(Gs)
    with pytest.raises(SynthesisError, match="increase gamma_factor"):
        central_controller(Gs, X, Z, 1 / max_stability_margin(X, Z))


def test_other_invalid_inputs() -> None:
    with pytest.raises(DesignError, match="continuous-time"):
        ncf_riccati(control.ss(control.tf(1, [1, -0.5], 0.1)))
    with pytest.raises(DesignError, match="no states"):
        ncf_riccati(control.ss([], [], [], [[2.0]]))


# ---------------------------------------------------------------- automatic PD weights


def _siso(G: control.StateSpace, i: int) -> control.TransferFunction:
    return control.minreal(control.tf(G[i, i]), verbose=False)


def _pd_check(g, kp, kd, zeta, w) -> tuple[bool, float]:
    """Brute force with python-control: closed-loop stability and max |T| of L = g k."""
    T = control.feedback(g * (kp + kd * s / (1 + zeta * kd * s)), 1)
    return bool(np.all(T.poles().real < 0)), float(np.max(np.abs(T(1j * w))))


def test_auto_pd_meets_mt_and_is_stable_on_khan() -> None:
    G = _khan_plant()
    W1, W2, rep = auto_pd_weights(G, m_t=1.3, zeta=0.01, min_bandwidth=20.0)
    for ch in range(2):
        stable, peak = _pd_check(_siso(G, ch), rep.kp[ch], rep.kd[ch], rep.zeta, rep.omega)
        assert stable and peak <= 1.3 and rep.peak_t[ch] == pytest.approx(peak, rel=1e-6)
        assert rep.bandwidth[ch] >= 20.0
        assert rep.hf_gain[ch] == pytest.approx(rep.kp[ch] + 100.0)
    assert (W1.nstates, W1.ninputs) == (4, 2) and np.allclose(W2.D, np.eye(2))
    design = loop_shaping_synthesis(G, W1, W2)
    assert _max_real_pole(control.feedback(G, design.controller)) < 0


def test_auto_pd_selection_matches_brute_force() -> None:
    G = _khan_plant()
    kp_grid, kd_grid = np.array([1.0, 30.0, 300.0, 3000.0]), np.array([0.3, 3.0, 30.0])
    w = np.logspace(-2, 4, 400)
    m_t = 1.05
    _, _, rep = auto_pd_weights(G, m_t, kp_grid, kd_grid, zeta=0.005, omega=w)
    for ch in range(2):
        g = _siso(G, ch)
        ok = [(kp, kd) for kp in kp_grid for kd in kd_grid
              if (r := _pd_check(g, kp, kd, 0.005, w))[0] and r[1] <= m_t]  # fmt: skip
        assert len(ok) == rep.n_admissible[ch]
        assert (rep.kp[ch], rep.kd[ch]) == min(ok)  # lowest Kp + 1/ζ, then lowest Kd


def test_auto_pd_default_grid_on_khan() -> None:
    G = _khan_plant()
    _, _, rep = auto_pd_weights(G)
    assert rep.kp == (1.0, 1.0) and rep.kd == pytest.approx((0.1, 0.1))  # spec: no bandwidth
    assert max(rep.peak_t) <= 1.3
    assert all(np.all(p.real < 0) for p in rep.closed_loop_poles)


def test_auto_pd_impossible_mt() -> None:
    # A type-1 loop (G_ii has an integrator) has |T(0)| = 1, so M_T = 0.5 is impossible.
    with pytest.raises(DesignError, match=r"M_T = 0\.5.*Kp in \[1, 10000\]"):
        auto_pd_weights(_khan_plant(), m_t=0.5)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"zeta": 0.02}, "zeta must lie in"),
    ({"m_t": -1.0}, "m_t"),
    ({"kd_grid": [0.0, 1.0]}, "kd_grid"),
    ({"min_bandwidth": 1e6}, "min_bandwidth"),
])  # fmt: skip
def test_auto_pd_invalid_arguments(kwargs, match) -> None:
    with pytest.raises(DesignError, match=match):
        auto_pd_weights(_khan_plant(), **kwargs)


def test_auto_pd_requires_square_plant() -> None:
    G = _khan_plant()
    with pytest.raises(DesignError, match="square"):
        auto_pd_weights(G[0, :])
