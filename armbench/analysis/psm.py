"""ℓ2 parametric stability margin of a SISO controller, and a controller-fragility check.

Unity feedback, plant ``G = Gn/Gd``, controller ``K = Kn/Kd``, coefficient vector
``c0 = (q_n … q_0, p_n … p_0)`` (numerator highest power first, then denominator), taken as stored
by :class:`control.TransferFunction` (which strips leading zeros). ``δ(s, c) = Gn Kn + Gd Kd =
Σ_k c_k φ_k(s)`` is linear in ``c``, so each boundary condition is linear in ``Δc``: two real
equations for ``s* = jω`` (ω > 0), one for ``s* = 0``, and the degree drop (the coefficient of
``s^N``, ``N = max(deg Gn + deg Kn, deg Gd + deg Kd)``, vanishes; ρ = 0 if it vanishes nominally).
The minimum-norm solution of each is ``Aᵀ (A Aᵀ)⁻¹ b`` (pseudo-inverse if rank deficient, none if
inconsistent); ρ is the smallest norm over the boundary, and every ``‖Δc‖₂ < ρ`` keeps the loop
stable [Keel & Bhattacharyya 1997, as applied by [Marques]; ``docs/reference/designs.md``,
"The parametric stability margin"].
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any, Literal, get_args

import control
import numpy as np
import numpy.typing as npt
from scipy.optimize import minimize_scalar

from armbench.errors import DesignError

__all__ = [
    "FragilityResult",
    "PSMResult",
    "characteristic_basis",
    "fragility_check",
    "parametric_stability_margin",
    "psm_sweep",
]

FloatArray = npt.NDArray[np.float64]
ComplexArray = npt.NDArray[np.complex128]
Boundary = Literal["j-omega", "zero", "degree-drop"]
_BOUNDARIES: tuple[Boundary, ...] = get_args(Boundary)

_RANK_TOL = 1e-12  # rank decision: Gram det ≤ tol·a·d, i.e. singular-value ratio ≤ √tol
_GRID_DECADES = 3  # default grid: 3 decades below/above the closed-loop root magnitudes
_N_REFINE = 8  # number of sampled minima refined by bounded scalar minimisation


def _jsonable(value: Any) -> Any:
    """Lists and floats for JSON; non-finite floats → None, complex → [re, im]."""
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        if np.iscomplexobj(value):
            return [[_jsonable(z.real), _jsonable(z.imag)] for z in value]
        return [_jsonable(v) for v in value]
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    return value


class _ToDict:
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict: lists and floats, non-finite numbers as None, poles as [re, im]."""
        return {f.name: _jsonable(getattr(self, f.name)) for f in fields(self)}  # type: ignore[arg-type]


@dataclass(frozen=True)
class PSMResult(_ToDict):
    """ℓ2 parametric stability margin (coefficient units).

    Attributes
    ----------
    rho : float
        ρ = ‖Δc‖₂ of the smallest destabilising perturbation.
    omega : float
        Boundary frequency in rad/s: the jω minimiser, ``0.0`` for ``"zero"``, ``math.inf`` for
        ``"degree-drop"`` (``None`` in :meth:`to_dict`).
    boundary : {"j-omega", "zero", "degree-drop"}
        Closest part of the stability boundary.
    perturbation : ndarray
        Δc, numerator highest power first, then denominator.
    relative_perturbation : ndarray
        ``Δc_k / c0_k`` (1.0 = 100 %); ``nan`` where ``c0_k == 0``.
    coefficients : ndarray
        Nominal c0; ``c0[:numerator_size]`` is the numerator.
    numerator_size : int
        Number of controller numerator coefficients.
    rho_relative : float
        ρ / ‖c0‖₂ (dimensionless).
    destabilised_poles : ndarray
        Roots (rad/s) of ``δ(s, c0 + Δc)``, one on the boundary (``±jω`` or 0); for a degree
        drop, the roots of the reduced-degree polynomial.
    boundary_margins : dict
        Smallest ‖Δc‖₂ per examined boundary part (``inf`` if unreachable).
    """

    rho: float
    omega: float
    boundary: Boundary
    perturbation: FloatArray
    relative_perturbation: FloatArray
    coefficients: FloatArray
    numerator_size: int
    rho_relative: float
    destabilised_poles: ComplexArray
    boundary_margins: dict[str, float]


@dataclass(frozen=True)
class FragilityResult(_ToDict):
    """Closed-loop stability under one controller-coefficient perturbation.

    Attributes
    ----------
    stable : bool
        All closed-loop poles strictly in the open left half plane.
    closed_loop_poles : ndarray
        Roots (rad/s) of the perturbed characteristic polynomial.
    perturbation : ndarray
        Absolute Δc applied (numerator highest power first, then denominator).
    perturbation_norm : float
        ‖Δc‖₂ (coefficient units).
    rho : float
        Nominal parametric stability margin ρ.
    exceeds_rho : bool
        ``perturbation_norm > rho``; the loop may still be stable (ρ is only sufficient).
    max_real_pole : float
        Largest real part of the closed-loop poles in 1/s (``-inf`` without poles).
    """

    stable: bool
    closed_loop_poles: ComplexArray
    perturbation: FloatArray
    perturbation_norm: float
    rho: float
    exceeds_rho: bool
    max_real_pole: float


def _siso(sys: object, name: str) -> tuple[FloatArray, FloatArray]:
    if not isinstance(sys, control.TransferFunction):
        raise DesignError(f"{name} must be a control.TransferFunction, got {type(sys).__name__}")
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise DesignError(
            f"{name} has {sys.noutputs} outputs and {sys.ninputs} inputs; the parametric stability "
            "margin is defined for SISO loops: pass a single-input single-output system"
        )
    if not control.isctime(sys):
        raise DesignError(f"{name} is discrete-time (dt={sys.dt}); pass a continuous-time system")
    num = np.asarray(sys.num[0][0], dtype=float).ravel()
    den = np.asarray(sys.den[0][0], dtype=float).ravel()
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise DesignError(f"{name} has non-finite coefficients (num={num}, den={den}); fix them")
    if not np.any(den):
        raise DesignError(f"{name} has a zero denominator; pass a proper transfer function")
    return num, den


def characteristic_basis(
    plant_num: npt.ArrayLike, plant_den: npt.ArrayLike, n_num: int, n_den: int
) -> FloatArray:
    """Polynomials φ_k with ``δ(s, c) = Σ_k c_k φ_k(s)``.

    Parameters
    ----------
    plant_num, plant_den : array_like
        Plant ``Gn`` and ``Gd``, highest power first.
    n_num, n_den : int
        Number of controller numerator / denominator coefficients.

    Returns
    -------
    ndarray, shape (n_num + n_den, N + 1)
        Row k holds φ_k (highest power first): ``s^i Gn`` for ``q_i``, ``s^i Gd`` for ``p_i``.
    """
    gn, gd = (np.atleast_1d(np.asarray(x, float)) for x in (plant_num, plant_den))
    rows = [np.append(gn, np.zeros(n_num - 1 - k)) for k in range(n_num)]
    rows += [np.append(gd, np.zeros(n_den - 1 - k)) for k in range(n_den)]
    width = max(r.size for r in rows)
    return np.array([np.pad(r, (width - r.size, 0)) for r in rows])


def _jw_rows(basis: FloatArray, omega: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Re φ(jω), Im φ(jω), each (n_ω, m); row i scaled by 1/max(1, ω_i)^N (overflow-safe)."""
    degree = basis.shape[1] - 1
    powers = np.arange(degree, -1, -1)
    logw = np.log(omega)[:, None]
    mag = np.exp(powers * logw - degree * np.maximum(logw, 0.0))
    jp = np.array([1, 1j, -1, -1j])[powers % 4]  # j^p
    both = mag @ np.hstack([(basis * jp.real).T, (basis * jp.imag).T])
    return both[:, : basis.shape[0]], both[:, basis.shape[0] :]


def _min_norm_solution(A: FloatArray, b: FloatArray) -> FloatArray | None:
    """Minimum-norm x with ``A x = b``; None for rank 0 or inconsistency (rank [A, b] > rank A)."""
    sv = np.linalg.svd(A, compute_uv=False)
    if sv.size == 0 or sv[0] == 0.0:
        return None
    x: FloatArray = np.linalg.pinv(A, rcond=math.sqrt(_RANK_TOL)) @ b
    rank_deficient = np.sum(sv > math.sqrt(_RANK_TOL) * sv[0]) < A.shape[0]
    scale = np.linalg.norm(b) + sv[0] * np.linalg.norm(x)
    if rank_deficient and np.linalg.norm(A @ x - b) > 1e-9 * scale:
        return None
    return x


def psm_sweep(basis: FloatArray, coefficients: npt.ArrayLike, omega: npt.ArrayLike) -> FloatArray:
    """Minimum ‖Δc‖₂ that puts a root of δ at ``jω``, vectorised over ω.

    Closed-form 2×2 normal equations, ``‖Δc‖² = bᵀ (A Aᵀ)⁻¹ b`` with ``A = [Re φ(jω); Im φ(jω)]``
    and ``b = -A c0``; rank-deficient frequencies use the pseudo-inverse (``inf`` if inconsistent).

    Parameters
    ----------
    basis : ndarray, shape (m, N + 1)
        From :func:`characteristic_basis`.
    coefficients : array_like, shape (m,)
        Nominal controller coefficients c0.
    omega : array_like
        Frequencies in rad/s (> 0).

    Returns
    -------
    ndarray
        ‖Δc‖₂ per frequency (coefficient units).
    """
    c0 = np.asarray(coefficients, float)
    Re, Im = _jw_rows(basis, np.atleast_1d(np.asarray(omega, float)))
    b1, b2 = -(Re @ c0), -(Im @ c0)
    a, d = np.einsum("ij,ij->i", Re, Re), np.einsum("ij,ij->i", Im, Im)
    c = np.einsum("ij,ij->i", Re, Im)
    det = a * d - c * c
    full = det > _RANK_TOL * a * d
    num = d * b1 * b1 - 2.0 * c * b1 * b2 + a * b2 * b2
    out = np.sqrt(np.maximum(np.divide(num, det, out=np.full_like(det, np.inf), where=full), 0.0))
    for i in np.flatnonzero(~full):  # rare rank-deficient frequencies
        x = _min_norm_solution(np.vstack([Re[i], Im[i]]), np.array([b1[i], b2[i]]))
        out[i] = np.inf if x is None else float(np.linalg.norm(x))
    return out


#: Most frequencies of the default grid (each costs a few vectors of the coefficients' size).
MAX_N_OMEGA = 1_000_000


def _grid(
    poles: ComplexArray, omega: npt.ArrayLike | None, n_omega: int, omega_max: float | None
) -> FloatArray:
    if omega is not None:
        if omega_max is not None:
            raise DesignError("pass either an explicit omega grid or omega_max, not both")
        w = np.sort(np.asarray(omega, dtype=float).ravel())
        if w.size == 0 or not np.all(np.isfinite(w)) or w[0] <= 0.0:
            raise DesignError("omega must be a non-empty array of finite frequencies > 0 rad/s")
        return w
    if isinstance(n_omega, bool) or not isinstance(n_omega, int) or n_omega < 3:
        raise DesignError(f"n_omega={n_omega!r} is too small; use at least 3 frequencies")
    if n_omega > MAX_N_OMEGA:
        raise DesignError(
            f"n_omega={n_omega} is above the limit of {MAX_N_OMEGA} frequencies (memory grows "
            "with it); the default grid plus the refinement finds the minimum to 1e-9"
        )
    mags = np.abs(poles[np.abs(poles) > 0]) if poles.size else np.array([1.0])
    lo = math.floor(math.log10(mags.min())) - _GRID_DECADES
    hi = float(math.ceil(math.log10(mags.max())) + _GRID_DECADES)
    if omega_max is not None:
        if not (math.isfinite(omega_max) and omega_max > 10.0**lo):
            raise DesignError(f"omega_max={omega_max} must be finite and above {10.0**lo:g} rad/s")
        hi = math.log10(omega_max)
    extra = np.concatenate([np.abs(poles), np.abs(poles.imag)])  # lightly damped poles' valleys
    return np.union1d(np.logspace(lo, hi, n_omega), extra[(extra > 0) & (extra <= 10.0**hi)])


def _refine(basis: FloatArray, c0: FloatArray, w: FloatArray, norms: FloatArray) -> float:
    """Bounded minimisation in log ω around the lowest local minima of the sampled sweep."""
    padded = np.concatenate([[np.inf], norms, [np.inf]])
    is_min = (padded[1:-1] <= padded[:-2]) & (padded[1:-1] <= padded[2:]) & np.isfinite(norms)
    candidates = np.flatnonzero(is_min)
    best_w, best = float(w[np.argmin(norms)]), float(np.min(norms))
    for i in candidates[np.argsort(norms[candidates])][:_N_REFINE]:
        lo, hi = math.log(w[max(i - 1, 0)]), math.log(w[min(i + 1, w.size - 1)])
        if hi > lo:
            res = minimize_scalar(
                lambda x: float(psm_sweep(basis, c0, [math.exp(x)])[0]),
                bounds=(lo, hi),
                method="bounded",
                options={"xatol": 1e-12},
            )
            if float(res.fun) < best:
                best, best_w = float(res.fun), math.exp(float(res.x))
    return best_w


def _boundary_solutions(
    basis: FloatArray, c0: FloatArray, omega_star: float | None, kinds: Sequence[Boundary]
) -> dict[Boundary, tuple[float, FloatArray | None]]:
    """(boundary frequency, minimum-norm Δc or None) for each requested boundary part."""
    systems: dict[Boundary, tuple[float, FloatArray]] = {
        "zero": (0.0, basis[:, -1:].T),
        "degree-drop": (math.inf, basis[:, :1].T),
    }
    if omega_star is not None:
        systems["j-omega"] = (omega_star, np.vstack(_jw_rows(basis, np.array([omega_star]))))
    out: dict[Boundary, tuple[float, FloatArray | None]] = {"j-omega": (math.nan, None)}
    for kind, (w, A) in systems.items():
        out[kind] = (w, _min_norm_solution(A, -(A @ c0)))
    return {k: out[k] for k in kinds}


def _poles(delta: FloatArray) -> ComplexArray:
    nz = np.flatnonzero(delta)
    roots = np.roots(delta[nz[0] :]) if nz.size else np.array([])
    return np.sort_complex(np.asarray(roots, dtype=np.complex128))


def _loop(plant: object, controller: object) -> tuple[FloatArray, FloatArray, int, ComplexArray]:
    """Basis, c0, numerator size and nominal closed-loop poles (DesignError if not stable)."""
    gn, gd = _siso(plant, "plant")
    kn, kd = _siso(controller, "controller")
    basis, c0 = characteristic_basis(gn, gd, kn.size, kd.size), np.concatenate([kn, kd])
    delta0 = basis.T @ c0
    if not np.any(delta0):
        raise DesignError("the characteristic polynomial Gn Kn + Gd Kd is identically zero")
    poles = _poles(delta0)
    if poles.size and np.max(poles.real) >= 0.0:
        raise DesignError(
            f"nominal closed loop is unstable (max Re pole = {np.max(poles.real):.6g}); ρ is "
            "defined for a stable nominal loop: stabilise it first"
        )
    return basis, c0, kn.size, poles


def parametric_stability_margin(
    plant: control.TransferFunction,
    controller: control.TransferFunction,
    omega: npt.ArrayLike | None = None,
    *,
    n_omega: int = 20000,
    omega_max: float | None = None,
    refine: bool = True,
    boundaries: Sequence[Boundary] | None = None,
) -> PSMResult:
    """ℓ2 parametric stability margin ρ of the controller coefficients.

    Parameters
    ----------
    plant, controller : control.TransferFunction
        Continuous-time SISO ``Gn/Gd`` and ``Kn/Kd`` in unity negative feedback.
    omega : array_like, optional
        Sweep frequencies in rad/s (> 0). Default: ``n_omega`` log-spaced points from
        ``10^(⌊log10 min|r|⌋ − 3)`` to ``10^(⌈log10 max|r|⌉ + 3)``, plus ``|r|`` and
        ``|Im r|``, r the nominal closed-loop poles (the minima can be narrow valleys near
        lightly damped poles).
    n_omega : int
        Points of the default grid (3 to :data:`MAX_N_OMEGA`).
    omega_max : float, optional
        Upper end of the default grid in rad/s (not with ``omega``).
    refine : bool
        Refine the lowest sampled minima by bounded minimisation in log ω.
    boundaries : sequence of {"j-omega", "zero", "degree-drop"}, optional
        Boundary parts to examine; default all three (ρ proper). A subset gives, e.g., the
        jω-axis-only margin of degree-invariant analyses.

    Returns
    -------
    PSMResult

    Raises
    ------
    DesignError
        Non-SISO, discrete-time or non-finite systems, an unstable nominal loop, a bad grid or
        boundary list, or no reachable boundary.
    """
    basis, c0, n_num, poles = _loop(plant, controller)
    if boundaries is not None and (not boundaries or set(boundaries) - set(_BOUNDARIES)):
        raise DesignError(f"boundaries={boundaries!r}: choose a non-empty subset of {_BOUNDARIES}")
    kinds = _BOUNDARIES if boundaries is None else tuple(b for b in _BOUNDARIES if b in boundaries)
    w_star = None
    if "j-omega" in kinds:
        w = _grid(poles, omega, n_omega, omega_max)
        norms = psm_sweep(basis, c0, w)
        if np.any(np.isfinite(norms)):
            w_star = _refine(basis, c0, w, norms) if refine else float(w[np.argmin(norms)])
    found = _boundary_solutions(basis, c0, w_star, kinds)
    margins = {k: math.inf if x is None else math.hypot(*x) for k, (_, x) in found.items()}
    kind = min(found, key=lambda k: margins[k])
    w_best, dc = found[kind]
    if dc is None:
        raise DesignError(f"no destabilising perturbation exists on the boundaries {kinds}")
    perturbed = basis.T @ (c0 + dc)
    rho = math.hypot(*dc)
    return PSMResult(
        rho=rho,
        omega=w_best,
        boundary=kind,
        perturbation=dc,
        relative_perturbation=_ratio(dc, c0),
        coefficients=c0,
        numerator_size=n_num,
        rho_relative=rho / math.hypot(*c0),
        destabilised_poles=_poles(perturbed[1:] if kind == "degree-drop" else perturbed),
        boundary_margins={str(k): v for k, v in margins.items()},
    )


def _ratio(dc: FloatArray, c0: FloatArray) -> FloatArray:
    with np.errstate(over="ignore"):  # a subnormal c0_k gives ±inf, not a warning
        return np.divide(dc, c0, out=np.full_like(dc, np.nan), where=c0 != 0)


def _perturbation(values: npt.ArrayLike | None, size: int, name: str) -> FloatArray:
    arr = np.zeros(size) if values is None else np.asarray(values, dtype=float).ravel()
    if arr.size != size:
        raise DesignError(
            f"{name} has {arr.size} entries but the controller has {size} such coefficients; "
            "pass one value per coefficient, highest power first"
        )
    if not np.all(np.isfinite(arr)):
        raise DesignError(f"{name} has non-finite entries ({arr}); pass finite values")
    return arr


def fragility_check(
    plant: control.TransferFunction,
    controller: control.TransferFunction,
    numerator_perturbation: npt.ArrayLike | None = None,
    denominator_perturbation: npt.ArrayLike | None = None,
    *,
    relative: bool = False,
) -> FragilityResult:
    """Perturb the controller coefficients; report closed-loop stability and compare with ρ.

    Parameters
    ----------
    plant, controller : control.TransferFunction
        As in :func:`parametric_stability_margin`; the nominal loop must be stable.
    numerator_perturbation, denominator_perturbation : array_like, optional
        One entry per controller numerator / denominator coefficient, highest power first
        (default zeros): absolute changes, or fractions of each coefficient if ``relative``
        (``2.0`` = +200 %).
    relative : bool
        Interpret the perturbations as fractions of the nominal coefficients.

    Returns
    -------
    FragilityResult
        Stability from the roots of the perturbed ``δ`` (an exactly vanishing leading
        coefficient lowers its degree).

    Raises
    ------
    DesignError
        Invalid systems, an unstable nominal loop, or perturbations of the wrong length.
    """
    basis, c0, n_num, _ = _loop(plant, controller)
    dq = _perturbation(numerator_perturbation, n_num, "numerator_perturbation")
    dp = _perturbation(denominator_perturbation, c0.size - n_num, "denominator_perturbation")
    dc = np.concatenate([dq, dp]) * (c0 if relative else 1.0)
    rho = parametric_stability_margin(plant, controller).rho
    poles = _poles(basis.T @ (c0 + dc))
    max_real = float(np.max(poles.real)) if poles.size else -math.inf
    norm = math.hypot(*dc)
    return FragilityResult(
        stable=max_real < 0.0,
        closed_loop_poles=poles,
        perturbation=dc,
        perturbation_norm=norm,
        rho=rho,
        exceeds_rho=norm > rho,
        max_real_pole=max_real,
    )
