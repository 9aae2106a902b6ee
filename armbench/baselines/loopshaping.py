"""H-infinity loop shaping, McFarlane–Glover [Khan] (``docs/reference/designs.md``).

Shaped plant ``Gs = W2 G W1``, the two normalised-coprime-factor AREs, the optimal stability
margin ``ε_max = 1 / sqrt(1 + λmax(X Z))`` and the central controller. Pure functions.

Sign convention. The spec's central controller ``K∞`` (as in Skogestad & Postlethwaite §9.4 and
MATLAB ``ncfsyn``) is a *positive*-feedback controller: ``u_s = K∞ y_s`` stabilises ``Gs`` with
``‖[I; K∞] (I − Gs K∞)⁻¹ M̃⁻¹‖∞ ≤ γ``. :attr:`LoopShapingDesign.k_inf` is that formula as is;
:attr:`LoopShapingDesign.controller` is for the standard *negative*-feedback loop ``u = −K y``,
``K = −W1 K∞ W2`` (the spec's ``K = W1 K∞ W2`` with the sign flipped).

Automatic PD weights (:func:`auto_pd_weights`). The paper decouples the plant first with ``U``,
``V`` built from ``f(s)``, but does not say where they are applied ([Khan];
``docs/reference/designs.md``); a guessed placement would change the plant the weights are designed
for, so each channel is the diagonal entry ``G_ii`` of the plant itself and ``W1`` is diagonal. The
PD ``k = Kp + Kd s / (1 + ζ Kd s)`` has high-frequency gain ``Kp + 1/ζ``; [Khan]'s published ``W1``
is exactly this PD times ``1/s`` with ``(Kp, Kd, ζ) = (545.7, 22.57, 0.0100)`` and ``(1089, 45.69,
0.0101)``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any, TypeAlias

import control
import numpy as np
import numpy.typing as npt
import scipy.linalg

from armbench.errors import DesignError, SynthesisError

FloatArray = npt.NDArray[np.float64]
System: TypeAlias = control.StateSpace | control.TransferFunction

#: ``ε_max`` below this means the weights failed ([Khan]; ``docs/reference/designs.md``).
EPSILON_FAIL = 0.25
_ARE_RTOL = 1e-7  # accepted ARE residual, relative to the size of its terms
_PBH_RTOL = 1e-8  # relative PBH rank tolerance for hidden modes


class WeightsWarning(UserWarning):
    """The loop-shaping weights give ``ε_max < 0.25`` (``γ_min > 4``)."""


def _as_ss(sys: System | npt.ArrayLike, name: str) -> control.StateSpace:
    """A continuous-time StateSpace from a StateSpace, TransferFunction or static gain matrix."""
    if isinstance(sys, control.StateSpace | control.TransferFunction):
        if sys.isdtime(strict=True):
            raise DesignError(f"{name} must be continuous-time (dt = 0), got dt = {sys.dt}")
        ss = control.ss(sys)
    else:
        d = np.atleast_2d(np.asarray(sys, dtype=np.float64))
        if d.ndim != 2:
            raise DesignError(f"{name} as a static gain must be a 2-D matrix, got {d.shape}")
        ss = control.ss([], [], [], d)
    if not all(np.all(np.isfinite(m)) for m in _abcd(ss)):
        raise DesignError(f"{name} must have finite state-space matrices")
    return ss


def _abcd(sys: control.StateSpace) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    A, B, C, D = (np.asarray(m, dtype=np.float64) for m in (sys.A, sys.B, sys.C, sys.D))
    return A, B, C, D


def _hidden_unstable_modes(sys: control.StateSpace) -> list[str]:
    """PBH test of the eigenvalues on or right of the jω axis: the hidden ones, described."""
    A, B, C, _ = _abcd(sys)
    n = A.shape[0]
    found: list[str] = []
    for lam in np.linalg.eigvals(A):
        if lam.real < -1e-9 * max(1.0, float(np.linalg.norm(A, 2))):
            continue
        shifted = A - lam * np.eye(n)
        for kind, pbh in (
            ("uncontrollable", np.hstack([shifted, B])),
            ("unobservable", np.vstack([shifted, C])),
        ):
            sv = np.linalg.svd(pbh, compute_uv=False)
            where = f"{lam.real + 0.0:.4g}" if lam.imag == 0 else f"{complex(lam):.4g}"
            if sv[n - 1] <= _PBH_RTOL * max(1.0, float(sv[0])):
                found.append(f"{kind} mode at {where}")
    return list(dict.fromkeys(found))


def shape_plant(G: System, W1: System, W2: System | None = None) -> control.StateSpace:
    """Minimal realisation of ``Gs = W2 G W1`` (``W2`` defaults to the identity).

    Raises DesignError if the dimensions do not chain or the series connection hides a mode on
    or right of the jω axis (a weight cancels a plant pole or zero there).
    """
    g = _as_ss(G, "G")
    w1 = _as_ss(W1, "W1")
    w2 = _as_ss(np.eye(g.noutputs) if W2 is None else W2, "W2")
    for name, have, want, what in (
        ("W1", w1.noutputs, g.ninputs, "outputs as G has inputs"),
        ("W2", w2.ninputs, g.noutputs, "inputs as G has outputs"),
    ):
        if have != want:
            raise DesignError(f"{name} must have as many {what} ({want}), got {have}")
    series = control.series(w1, g, w2)
    hidden = _hidden_unstable_modes(series)
    if hidden:
        raise DesignError(
            f"the shaped plant W2 G W1 has {', '.join(hidden)}: an unstable pole-zero "
            "cancellation between the weights and G; change W1/W2 so they do not cancel plant "
            "poles or zeros on or right of the jω axis"
        )
    return control.minreal(series, verbose=False)


def _check_are(
    name: str, P: FloatArray, res: FloatArray, scale: float, a_cl: FloatArray
) -> FloatArray:
    """Symmetric PSD, small residual, stabilising, else SynthesisError; returns ``P`` symmetric."""
    size = max(1.0, float(np.linalg.norm(P, 2)))
    if not np.all(np.isfinite(P)) or np.linalg.norm(P - P.T, 2) > 1e-8 * size:
        raise SynthesisError(f"the {name} ARE solution is not finite and symmetric; rescale W1/W2")
    P = 0.5 * (P + P.T)
    if np.min(np.linalg.eigvalsh(P)) < -1e-9 * size:
        raise SynthesisError(f"the {name} ARE solution is not positive semidefinite")
    if np.linalg.norm(res, 2) > _ARE_RTOL * max(1.0, scale):
        raise SynthesisError(
            f"the {name} ARE residual {np.linalg.norm(res, 2):.3g} exceeds "
            f"{_ARE_RTOL:g} x {scale:.3g}; rescale W1/W2"
        )
    worst = float(np.max(np.linalg.eigvals(a_cl).real))
    if worst >= 0.0:
        raise SynthesisError(
            f"the {name} ARE solution is not stabilising (closed-loop pole "
            f"with real part {worst:.3g}); the shaped plant must be minimal"
        )
    return P


def ncf_riccati(Gs: control.StateSpace) -> tuple[FloatArray, FloatArray]:
    """Stabilising solutions ``(X, Z)`` of [Khan]'s two generalised Riccati equations.

    With ``R = I + D Dᵀ``, ``S = I + Dᵀ D``::

        (A − B S⁻¹ Dᵀ C)ᵀ X + X (A − B S⁻¹ Dᵀ C) − X B S⁻¹ Bᵀ X + Cᵀ R⁻¹ C = 0
        (A − B Dᵀ R⁻¹ C) Z + Z (A − B Dᵀ R⁻¹ C)ᵀ − Z Cᵀ R⁻¹ C Z + B S⁻¹ Bᵀ = 0

    solved by ``scipy.linalg.solve_continuous_are`` (``aᵀP + P a − P b r⁻¹ bᵀ P + q = 0``) with
    ``(a, b, q, r) = (A − B S⁻¹ Dᵀ C, B, Cᵀ R⁻¹ C, S)`` and, dually,
    ``((A − B Dᵀ R⁻¹ C)ᵀ, Cᵀ, B S⁻¹ Bᵀ, R)``. Square and non-square plants are allowed.

    Raises DesignError if ``Gs`` is static, discrete, or has an uncontrollable/unobservable mode
    on or right of the jω axis; SynthesisError if a solution is not symmetric PSD, not
    stabilising or has a large residual.
    """
    A, B, C, D = _abcd(_as_ss(Gs, "Gs"))
    if A.shape[0] == 0:
        raise DesignError("the shaped plant has no states; give W1 or G some dynamics")
    hidden = _hidden_unstable_modes(Gs)
    if hidden:
        raise DesignError(
            f"the shaped plant is not stabilisable/detectable: it has "
            f"{', '.join(hidden)}; use a realisation without these modes"
        )
    R = np.eye(D.shape[0]) + D @ D.T
    S = np.eye(D.shape[1]) + D.T @ D
    Ax, Qx = A - B @ np.linalg.solve(S, D.T @ C), C.T @ np.linalg.solve(R, C)
    Az, Qz = A - B @ D.T @ np.linalg.solve(R, C), B @ np.linalg.solve(S, B.T)
    try:
        X = scipy.linalg.solve_continuous_are(Ax, B, Qx, S)
        Z = scipy.linalg.solve_continuous_are(Az.T, C.T, Qz, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise SynthesisError(f"the NCF AREs have no stabilising solution ({exc})") from exc
    XB, ZC = X @ B, Z @ C.T
    res_x = Ax.T @ X + X @ Ax - XB @ np.linalg.solve(S, XB.T) + Qx
    res_z = Az @ Z + Z @ Az.T - ZC @ np.linalg.solve(R, ZC.T) + Qz
    scale_x = float(2 * np.linalg.norm(Ax.T @ X, 2) + np.linalg.norm(Qx, 2))
    scale_z = float(2 * np.linalg.norm(Az @ Z, 2) + np.linalg.norm(Qz, 2))
    X = _check_are("control (X)", X, res_x, scale_x, Ax - B @ np.linalg.solve(S, XB.T))
    Z = _check_are("filter (Z)", Z, res_z, scale_z, Az - np.linalg.solve(R, ZC.T).T @ C)
    return X, Z


def max_stability_margin(X: FloatArray, Z: FloatArray) -> float:
    """``ε_max = 1 / sqrt(1 + λmax(X Z))`` (``X Z`` has real nonnegative eigenvalues)."""
    lam = max(0.0, float(np.max(np.linalg.eigvals(X @ Z).real)))
    return float(1.0 / np.sqrt(1.0 + lam))


def central_controller(
    Gs: control.StateSpace, X: FloatArray, Z: FloatArray, gamma: float
) -> control.StateSpace:
    """The spec's central ``K∞`` for ``γ > γ_min``, for positive feedback ``u = K∞ y``.

    ``K∞ = [[A + B F + γ² (Lᵀ)⁻¹ Z Cᵀ (C + D F), γ² (Lᵀ)⁻¹ Z Cᵀ], [Bᵀ X, −Dᵀ]]``,
    ``F = −S⁻¹ (Dᵀ C + Bᵀ X)``, ``L = (1 − γ²) I + X Z``.
    """
    A, B, C, D = _abcd(Gs)
    F = -np.linalg.solve(np.eye(D.shape[1]) + D.T @ D, D.T @ C + B.T @ X)
    L = (1.0 - gamma**2) * np.eye(A.shape[0]) + X @ Z
    if np.linalg.cond(L) > 1e12:
        raise SynthesisError(
            f"L = (1 − γ²) I + X Z is singular at γ = {gamma:.6g} (γ too close "
            "to γ_min); increase gamma_factor"
        )
    H = gamma**2 * np.linalg.solve(L.T, Z @ C.T)
    return control.ss(A + B @ F + H @ (C + D @ F), H, B.T @ X, -D.T)


@dataclass(frozen=True)
class LoopShapingDesign:
    """Result of :func:`loop_shaping_synthesis`.

    ``shaped_plant``: minimal ``Gs = W2 G W1``. ``controller``: ``K = −W1 K∞ W2`` for ``u = −K y``
    on ``G`` (states of W1, K∞, W2). ``k_inf``: the spec's central controller, positive feedback
    on ``Gs``. ``gamma_min = 1/epsilon_max = sqrt(1 + λmax(X Z))``; ``gamma`` the value used in
    ``k_inf``. ``X``, ``Z``: the ARE solutions. ``weights``: ``(W1, W2)``. ``weights_ok``:
    ``ε_max ≥ 0.25`` ([Khan]: below, the weights failed), explained in ``message``.
    """

    shaped_plant: control.StateSpace
    controller: control.StateSpace
    k_inf: control.StateSpace
    gamma_min: float
    epsilon_max: float
    gamma: float
    X: FloatArray
    Z: FloatArray
    weights: tuple[control.StateSpace, control.StateSpace]
    weights_ok: bool
    message: str


def _check_stable(cl: control.StateSpace, what: str) -> None:
    worst = float(np.max(np.linalg.eigvals(_abcd(cl)[0]).real, initial=-np.inf))
    if worst >= 0.0:
        raise SynthesisError(
            f"{what} is not stable (pole with real part {worst:.3g}); the "
            "shaped plant is numerically ill-conditioned, rescale W1/W2"
        )


def loop_shaping_synthesis(
    G: System,
    W1: System | npt.ArrayLike,
    W2: System | npt.ArrayLike | None = None,
    *,
    gamma_factor: float = 1.1,
) -> LoopShapingDesign:
    """McFarlane–Glover loop-shaping design of [Khan] (see the module docstring).

    ``G`` is ``p × m``; ``W1`` has ``m`` outputs, ``W2`` (default ``I_p``) ``p`` inputs; static
    weights may be given as matrices. ``γ = gamma_factor · γ_min`` with ``gamma_factor > 1``.
    Warns :class:`WeightsWarning` if ``ε_max < 0.25`` (the design is returned with
    ``weights_ok = False``). Checks that ``K∞`` stabilises ``Gs`` and ``K`` stabilises ``G``.
    """
    if not (np.isfinite(gamma_factor) and gamma_factor > 1.0):
        raise DesignError(
            f"gamma_factor must be finite and > 1 (γ > γ_min makes L = (1 − γ²) I "
            f"+ X Z invertible), got {gamma_factor!r}; use e.g. 1.1"
        )
    g = _as_ss(G, "G")
    w1 = _as_ss(W1, "W1")
    w2 = _as_ss(np.eye(g.noutputs) if W2 is None else W2, "W2")
    Gs = shape_plant(g, w1, w2)
    X, Z = ncf_riccati(Gs)
    eps = max_stability_margin(X, Z)
    gamma = float(gamma_factor / eps)
    k_inf = central_controller(Gs, X, Z, gamma)
    _check_stable(control.feedback(Gs, k_inf, sign=1), "the loop of Gs with K∞ (positive feedback)")
    controller = -control.series(w2, k_inf, w1)
    _check_stable(control.feedback(g, controller, sign=-1), "the loop of G with K (u = −K y)")
    ok = eps >= EPSILON_FAIL
    message = f"ε_max = {eps:.4g}, γ_min = {1 / eps:.4g}: " + (
        "the weights are compatible with robust stabilisation (ε_max ≥ 0.25)"
        if ok
        else "ε_max < 0.25 (γ_min > 4), the loop-shaping weights failed [Khan]; reshape W1/W2 "
        "(e.g. lower the crossover frequency or add phase lead around it)"
    )
    if not ok:
        warnings.warn(message, WeightsWarning, stacklevel=2)
    return LoopShapingDesign(
        Gs, controller, k_inf, 1 / eps, eps, gamma, X, Z, (w1, w2), ok, message
    )


def pd_integrator_weight(kp: float, kd: float, zeta: float) -> control.TransferFunction:
    """``(Kp + Kd s / (1 + ζ Kd s)) / s = (Kp + Kd (1 + ζ Kp) s) / (s (ζ Kd s + 1))``."""
    return control.tf([kd * (1.0 + zeta * kp), kp], [zeta * kd, 1.0, 0.0])


#: [Khan]'s printed W1 entries ``(a1 s + a0) / (s (tau s + 1))`` as ``(a1, a0, tau)`` per channel
KHAN_W1: tuple[tuple[float, float, float], ...] = ((145.9, 545.7, 0.226), (546.3, 1089.0, 0.4597))
#: [Khan]'s printed output weight ``W2 = KHAN_W2 I2``
KHAN_W2 = 0.01


def khan_weights() -> tuple[control.StateSpace, control.StateSpace]:
    """[Khan]'s weights (docs/reference/designs.md), ``W2 = 0.01 I2`` and the integrating, diagonal
    ``W1 = diag((145.9 s + 545.7) / (s (0.226 s + 1)), (546.3 s + 1089) / (s (0.4597 s + 1)))``
    (4 states, minimal: no pole-zero cancellation)."""
    (a11, a10, t1), (a21, a20, t2) = KHAN_W1
    w11 = control.tf([a11, a10], [t1, 1.0, 0.0])
    w22 = control.tf([a21, a20], [t2, 1.0, 0.0])
    return control.append(control.ss(w11), control.ss(w22)), control.ss(
        [], [], [], KHAN_W2 * np.eye(2)
    )


@dataclass(frozen=True)
class AutoPDReport:
    """Outcome of :func:`auto_pd_weights`, one entry per channel.

    ``peak_t``: ``max |T|`` over ``omega``, ``T = L/(1+L)``, ``L = G_ii k_i``; ``bandwidth``: the
    first grid frequency with ``|T| < 1/√2`` (``inf`` if none); ``hf_gain``: ``Kp + 1/ζ``;
    ``n_admissible``: grid pairs meeting every requirement.
    """

    kp: tuple[float, ...]
    kd: tuple[float, ...]
    zeta: float
    m_t: float
    min_bandwidth: float
    peak_t: tuple[float, ...]
    bandwidth: tuple[float, ...]
    hf_gain: tuple[float, ...]
    n_admissible: tuple[int, ...]
    closed_loop_poles: tuple[npt.NDArray[np.complex128], ...] = field(repr=False)
    omega: FloatArray = field(repr=False)
    note: str = (
        "channels are the diagonal entries G_ii of the plant: the paper's decoupling "
        "compensators U, V are not applied (their placement is not stated)"
    )


@dataclass(frozen=True)
class _PDProblem:
    kp: FloatArray
    kd: FloatArray
    zeta: float
    omega: FloatArray
    m_t: float
    min_bandwidth: float


def _grid(values: npt.ArrayLike, name: str) -> FloatArray:
    v = np.atleast_1d(np.asarray(values, dtype=np.float64))
    if v.ndim != 1 or v.size == 0 or not np.all(np.isfinite(v)) or np.any(v <= 0.0):
        raise DesignError(f"{name} must be a non-empty 1-D array of finite positive values")
    return v


def _pd_problem(
    m_t: float,
    kp_grid: npt.ArrayLike | None,
    kd_grid: npt.ArrayLike | None,
    zeta: float,
    omega: npt.ArrayLike | None,
    min_bandwidth: float,
) -> _PDProblem:
    if not (np.isfinite(m_t) and m_t > 0.0):
        raise DesignError(f"m_t (the bound M_T on |T|) must be finite and > 0, got {m_t!r}")
    if not (np.isfinite(zeta) and 0.0 < zeta <= 0.01):
        raise DesignError(f"zeta must lie in (0, 0.01] (ζ < 0.01 in [Khan]), got {zeta!r}")
    w = _grid(np.logspace(-3, 4, 700) if omega is None else omega, "omega")
    if not (0.0 <= min_bandwidth <= w.max()):
        raise DesignError(
            f"min_bandwidth must lie in [0, max(omega)] = [0, {w.max():g}] rad/s, "
            f"got {min_bandwidth!r}; extend omega or lower min_bandwidth"
        )
    kp = _grid(np.logspace(0, 4, 41) if kp_grid is None else kp_grid, "kp_grid")
    kd = _grid(np.logspace(-1, 3, 41) if kd_grid is None else kd_grid, "kd_grid")
    return _PDProblem(kp, kd, float(zeta), w, float(m_t), float(min_bandwidth))


def _pd_closed_loop_a(g: control.StateSpace, pb: _PDProblem) -> FloatArray:
    """Closed-loop A of ``G_ii`` with ``u = −k y`` for every (Kp, Kd), ``(nkp, nkd, n+1, n+1)``.

    PD realisation ``k = Dk + Ck / (s − ak)``: ``ak = −1/(ζ Kd)``, ``Ck = −1/(ζ² Kd)``,
    ``Dk = Kp + 1/ζ``.
    """
    A, B, C, D = _abcd(g)
    n, z, dg = A.shape[0], pb.zeta, float(D[0, 0])
    ak = (-1.0 / (z * pb.kd))[None, :, None, None]
    ck = (-1.0 / (z**2 * pb.kd))[None, :, None, None]
    dk = (pb.kp + 1.0 / z)[:, None, None, None]
    h = 1.0 / (1.0 + dk * dg)  # algebraic loop: u = −h (Dk C x + Ck xk)
    out = np.empty((pb.kp.size, pb.kd.size, n + 1, n + 1))
    out[..., :n, :n] = A - h * dk * (B @ C)
    out[..., :n, n:] = -h * ck * B
    out[..., n:, :n] = (1.0 - h * dg * dk) * C
    out[..., n:, n:] = ak - h * dg * ck
    return out


def _pick_pd(g: control.StateSpace, pb: _PDProblem) -> dict[str, Any]:
    """Admissible pair with the lowest ``Kp + 1/ζ`` (ties: lowest ``Kd``: lower gain everywhere)."""
    gjw = np.asarray(g(1j * pb.omega), dtype=np.complex128).reshape(-1)
    s, kd = 1j * pb.omega[None, None, :], pb.kd[None, :, None]
    loop = gjw * (pb.kp[:, None, None] + kd * s / (1.0 + pb.zeta * kd * s))
    mag_t = np.abs(loop / (1.0 + loop))
    peak = mag_t.max(axis=-1)
    below = mag_t < 1.0 / np.sqrt(2.0)
    bw = np.where(below.any(axis=-1), pb.omega[np.argmax(below, axis=-1)], np.inf)
    poles = np.linalg.eigvals(_pd_closed_loop_a(g, pb))
    stable = np.all(poles.real < 0.0, axis=-1)
    ii, jj = np.nonzero(stable & (peak <= pb.m_t) & (bw >= pb.min_bandwidth))
    if ii.size == 0:
        return {"count": 0, "best_peak": float(np.min(np.where(stable, peak, np.inf)))}
    best = np.lexsort((pb.kd[jj], pb.kp[ii]))[0]
    i, j = int(ii[best]), int(jj[best])
    return {
        "count": int(ii.size),
        "kp": float(pb.kp[i]),
        "kd": float(pb.kd[j]),
        "peak": float(peak[i, j]),
        "bw": float(bw[i, j]),
        "poles": poles[i, j],
    }


def auto_pd_weights(
    G: System,
    m_t: float = 1.3,
    kp_grid: npt.ArrayLike | None = None,
    kd_grid: npt.ArrayLike | None = None,
    zeta: float = 0.005,
    omega: npt.ArrayLike | None = None,
    *,
    min_bandwidth: float = 0.0,
) -> tuple[control.StateSpace, control.StateSpace, AutoPDReport]:
    """[Khan]'s automatic weight selection, channel by channel (see the module docstring).

    For each diagonal channel ``G_ii`` (minimal SISO realisation) keep the grid pairs whose loop
    ``L = G_ii k``, ``k = Kp + Kd s / (1 + ζ Kd s)``, negative feedback, the integrator of ``W1``
    not included, is stable (closed-loop poles) with ``|L/(1 + L)| ≤ M_T`` on ``omega``; take the
    lowest high-frequency gain ``Kp + 1/ζ`` (ties: lowest ``Kd``, which lowers ``|k(jω)|`` at
    every frequency). The spec's criterion has no bandwidth requirement, so it picks the low end
    of ``kp_grid``; ``min_bandwidth`` [rad/s] (an addition; 0 = the spec) also requires
    ``|T| ≥ 1/√2`` on the grid below it. Defaults: ``kp_grid = logspace(0, 4, 41)``,
    ``kd_grid = logspace(-1, 3, 41)``, ``omega = logspace(-3, 4, 700)`` rad/s.

    Returns ``W1 = diag(k_i / s)`` (StateSpace, 2 states per channel), ``W2 = I`` and the report.
    Raises DesignError on bad arguments (non-square ``G``, ``ζ ∉ (0, 0.01]``, ``M_T ≤ 0``, bad
    grids) or when a channel has no admissible pair (the message names M_T and the grids).
    """
    g = _as_ss(G, "G")
    if g.ninputs != g.noutputs:
        raise DesignError(f"G must be square (diagonal channels), got {g.noutputs}x{g.ninputs}")
    pb = _pd_problem(m_t, kp_grid, kd_grid, zeta, omega, min_bandwidth)
    A, B, C, D = _abcd(g)
    picks = []
    for i in range(g.ninputs):
        channel = control.minreal(control.ss(A, B[:, [i]], C[[i], :], D[[i], [i]]), verbose=False)
        pick = _pick_pd(channel, pb)
        if pick["count"] == 0:
            raise DesignError(
                f"channel {i}: no (Kp, Kd) on the grid gives a stable loop with |T| ≤ M_T = "
                f"{pb.m_t:g} and bandwidth ≥ {pb.min_bandwidth:g} rad/s (smallest stable peak "
                f"|T| {pick['best_peak']:.4g}; Kp in [{pb.kp.min():g}, {pb.kp.max():g}], Kd in "
                f"[{pb.kd.min():g}, {pb.kd.max():g}], {pb.omega.size} frequencies in "
                f"[{pb.omega.min():g}, {pb.omega.max():g}] rad/s); raise M_T, lower "
                "min_bandwidth or widen the grids"
            )
        picks.append(pick)
    W1 = control.append(*(control.ss(pd_integrator_weight(p["kp"], p["kd"], zeta)) for p in picks))

    def col(key: str) -> tuple[Any, ...]:
        return tuple(p[key] for p in picks)

    report = AutoPDReport(
        kp=col("kp"),
        kd=col("kd"),
        zeta=pb.zeta,
        m_t=pb.m_t,
        min_bandwidth=pb.min_bandwidth,
        peak_t=col("peak"),
        bandwidth=col("bw"),
        hf_gain=tuple(k + 1 / zeta for k in col("kp")),
        n_admissible=col("count"),
        closed_loop_poles=col("poles"),
        omega=pb.omega,
    )
    return W1, control.ss([], [], [], np.eye(g.noutputs)), report


__all__ = [
    "EPSILON_FAIL",
    "AutoPDReport",
    "LoopShapingDesign",
    "WeightsWarning",
    "auto_pd_weights",
    "central_controller",
    "khan_weights",
    "loop_shaping_synthesis",
    "max_stability_margin",
    "ncf_riccati",
    "pd_integrator_weight",
    "shape_plant",
]
