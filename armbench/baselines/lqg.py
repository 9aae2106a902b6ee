"""LQG/LTR with input integrators ([Bhadra]; ``docs/reference/designs.md``).

Design plant (integrators at the plant input): ``A = [[0, 0], [Bp, Ap]]``, ``B = [[I], [0]]``,
``C = [0, Cp]``. Target loop from a Kalman filter with the fictitious noise input
``L = [L_L; L_H]``, ``L_L = [Cp (-Ap)^-1 Bp]^-1``, ``L_H = (-Ap)^-1 Bp L_L`` (so that
``C (sI - A)^-1 L`` has equal singular values at low and high frequency), filter ARE
``A X + X A^T + L L^T - X C^T Θ^-1 C X = 0`` with ``Θ = μ I`` and gain ``H_f = X C^T Θ^-1``:
the target loop ``C (sI - A)^-1 H_f`` crosses over near ``1/√μ`` rad/s. Recovery at the plant
output with a cheap-control LQR (``Q = C^T C``, ``R = ρ I``, ``ρ → 0``); the compensator is the
model-based compensator ``G_c (sI - A + B G_c + H_f C)^-1 H_f`` followed by the input
integrators.

What the simulation shows against [Bhadra]'s report (documented, and asserted in
``tests/baselines/test_lqg.py``): the document reports < 10 % overshoot and about 2 s settling
for a 1 deg step on theta1 (2.5 s on theta2) with mu = 0.1. Reproduced exactly as specified,
the target loop itself overshoots 37 % (theta1) / 30 % (theta2) with 2.6 / 3.3 s settling, and
the recovered loop more (rho = 1e-8: about 88 % / 54 %, settling about 3.0 / 3.7 s), because
recovery on this relative-degree-3 design plant converges slowly as rho -> 0. Some overshoot is
unavoidable: the upright arm has real open-loop poles at +2.04 and +1.28 rad/s, and for a
unity-feedback loop around an unstable real pole p the tracking error satisfies
``∫ e(t) exp(-p t) dt = 0``, so it must change sign. Smaller mu (higher bandwidth) reduces it:
mu = 0.001 gives a 9 % / 6.5 % target-loop overshoot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
import numpy.typing as npt
import scipy.linalg

from armbench.baselines.design import design_lqr
from armbench.errors import DesignError

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class LQGLTRDesign:
    """Result of :func:`design_lqg_ltr` (continuous time, the design's units)."""

    controller: control.StateSpace  # error -> plant input, including the input integrators
    target_loop: control.StateSpace  # C (sI - A)^-1 H_f
    target_poles: npt.NDArray[np.complex128]  # eig(A - H_f C): the Kalman filter's poles
    design_plant: control.StateSpace
    filter_gain: FloatArray  # H_f
    regulator_gain: FloatArray  # G_c
    mu: float
    rho: float
    shift: float


def _low_frequency_inverse(ap: FloatArray, bp: FloatArray, cp: FloatArray, shift: float
                           ) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    n = ap.shape[0]
    m_inv = np.linalg.inv(shift * np.eye(n) - ap)
    dc = cp @ m_inv @ bp
    if np.linalg.matrix_rank(dc) < dc.shape[0]:
        raise DesignError(
            "Cp (s0 I - Ap)^-1 Bp is singular at the matching frequency: the plant has a "
            "transmission zero there; choose another `shift`"
        )
    l_low = np.asarray(np.linalg.inv(dc), dtype=np.float64)
    return l_low, np.asarray(m_inv @ bp @ l_low, dtype=np.float64)


def design_lqg_ltr(
    plant: control.StateSpace, mu: float = 0.1, rho: float = 1e-8, shift: float | None = None
) -> LQGLTRDesign:
    """[Bhadra]'s LQG/LTR design on a square, strictly proper plant.

    Parameters
    ----------
    plant : control.StateSpace
        ``(Ap, Bp, Cp, 0)``, continuous time, square.
    mu : float
        Bandwidth parameter ``Θ = μ I`` (smaller μ, higher bandwidth; [Bhadra] nominal 0.1).
    rho : float
        Cheap-control weight of the recovery LQR (``ρ → 0``).
    shift : float, optional
        Match the low-frequency singular values at ``s0 = shift`` instead of ``s = 0``; needed
        when ``Ap`` is singular (e.g. the ``khan`` arm at horizontal, where the gravity Jacobian
        vanishes). Default: 0 when ``Ap`` is invertible, else ``0.1 / sqrt(mu)``, a decade
        below the target crossover (matching much lower, e.g. at ``1e-3`` rad/s, leaves a
        closed-loop pole near ``-shift`` that a constant input disturbance excites: the
        ``textbook-rr`` arm then drifts for minutes).

    Raises
    ------
    DesignError
        Non-square or improper plant, non-positive μ or ρ, a zero at the matching frequency.
    """
    ap, bp, cp, dp = (np.asarray(m, dtype=float) for m in (plant.A, plant.B, plant.C, plant.D))
    p, m = cp.shape[0], bp.shape[1]
    if p != m or np.any(dp != 0) or plant.dt not in (0, None):
        raise DesignError("LQG/LTR needs a square, strictly proper, continuous-time plant")
    if not (mu > 0 and rho > 0):
        raise DesignError(f"mu and rho must be > 0, got mu={mu}, rho={rho}")
    n = ap.shape[0]
    if shift is None:
        shift = 0.0 if np.linalg.matrix_rank(ap) == n else 0.1 / math.sqrt(mu)
    l_low, l_high = _low_frequency_inverse(ap, bp, cp, shift)
    a = np.block([[np.zeros((m, m)), np.zeros((m, n))], [bp, ap]])
    b = np.vstack([np.eye(m), np.zeros((n, m))])
    c = np.hstack([np.zeros((p, m)), cp])
    ell = np.vstack([l_low, l_high])
    theta = mu * np.eye(p)
    try:
        x = scipy.linalg.solve_continuous_are(a.T, c.T, ell @ ell.T, theta)
    except (np.linalg.LinAlgError, ValueError) as e:
        raise DesignError(f"the Kalman-filter ARE has no stabilising solution ({e})") from e
    h_f = x @ c.T / mu
    g_c = design_lqr(a, b, c.T @ c, rho * np.eye(m))
    a_k = a - b @ g_c - h_f @ c
    model_based = control.ss(a_k, h_f, g_c, np.zeros((m, p)))
    integrators = control.ss(np.zeros((m, m)), np.eye(m), np.eye(m), np.zeros((m, m)))
    return LQGLTRDesign(
        controller=integrators * model_based,
        target_loop=control.ss(a, h_f, c, np.zeros((p, p))),
        target_poles=np.asarray(np.linalg.eigvals(a - h_f @ c), dtype=np.complex128),
        design_plant=control.ss(a, b, c, np.zeros((p, m))),
        filter_gain=h_f,
        regulator_gain=g_c,
        mu=float(mu),
        rho=float(rho),
        shift=float(shift),
    )


def observer_antiwindup_gain(a: FloatArray, c: FloatArray) -> FloatArray:
    """A gain ``L`` with ``A - L C`` stable (discrete time), for observer-form anti-windup.

    Dual discrete LQR with identity weights; the controller then runs as
    ``x+ = A x + B e + L (u_sat - u)`` and its state follows the saturated input.
    """
    from armbench.errors import DesignError as _DesignError

    try:
        k, _, _ = control.dlqr(a.T, c.T, np.eye(a.shape[0]), np.eye(c.shape[0]))
    except (ValueError, np.linalg.LinAlgError) as e:
        raise _DesignError(f"no stabilising anti-windup gain for this controller ({e})") from e
    return np.asarray(k, dtype=np.float64).T
