"""Pure, typed design functions (no env, no policy): gains from models and specifications.

Sources: [CS223A] PD and partitioned control, [Bhadra] LQR with integral action (see
``docs/reference/designs.md``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt
import scipy.linalg

from armbench.errors import DesignError

FloatArray = npt.NDArray[np.float64]


def _matrix(a: npt.ArrayLike, name: str) -> FloatArray:
    m = np.atleast_2d(np.asarray(a, dtype=np.float64))
    if m.ndim != 2:
        raise DesignError(f"{name} must be a 2-D matrix, got shape {np.shape(a)}")
    if not np.all(np.isfinite(m)):
        raise DesignError(f"{name} must be finite")
    return m


def check_lqr_problem(
    a: FloatArray,
    b: FloatArray,
    q: FloatArray,
    r: FloatArray,
    time: Literal["continuous", "discrete"] = "continuous",
) -> None:
    """Validate shapes, finiteness, symmetry, definiteness and stabilisability of an LQR
    problem: every mode that is not asymptotically stable (``Re lambda >= 0`` in continuous
    time, ``|lambda| >= 1`` in discrete time) must be controllable (the PBH test).

    Raises
    ------
    DesignError
        Naming the first violated condition.
    """
    n = a.shape[0]
    if a.ndim != 2 or a.shape != (n, n):
        raise DesignError(f"A must be square, got {a.shape}")
    if b.ndim != 2 or b.shape[0] != n:
        raise DesignError(f"B must have {n} rows (like A), got {b.shape}")
    m = b.shape[1]
    if q.shape != (n, n) or r.shape != (m, m):
        raise DesignError(f"Q must be {n}x{n} and R {m}x{m}, got {q.shape} and {r.shape}")
    for name, w in (("A", a), ("B", b), ("Q", q), ("R", r)):
        if not np.all(np.isfinite(w)):
            raise DesignError(f"{name} must be finite")
    for name, w in (("Q", q), ("R", r)):
        if not np.allclose(w, w.T, rtol=1e-10, atol=1e-12):
            raise DesignError(f"{name} must be symmetric")
    if np.min(np.linalg.eigvalsh(q)) < -1e-12 * max(1.0, np.abs(q).max()):
        raise DesignError("Q must be positive semidefinite")
    if np.min(np.linalg.eigvalsh(r)) <= 0.0:
        raise DesignError("R must be positive definite")
    check_stabilisable(a, b, time)


def check_stabilisable(
    a: FloatArray, b: FloatArray, time: Literal["continuous", "discrete"] = "continuous"
) -> None:
    """The PBH test on every mode that is not asymptotically stable.

    Raises
    ------
    DesignError
        An uncontrollable mode with ``Re lambda >= 0`` (continuous) or ``|lambda| >= 1``
        (discrete).
    """
    n = a.shape[0]
    for lam in np.linalg.eigvals(a):
        unstable = lam.real >= 0.0 if time == "continuous" else abs(lam) >= 1.0 - 1e-12
        if unstable:
            pbh = np.hstack([a - lam * np.eye(n), b])
            if np.linalg.matrix_rank(pbh, tol=1e-9 * max(1.0, np.abs(pbh).max())) < n:
                where = "Re lambda >= 0" if time == "continuous" else "|lambda| >= 1"
                raise DesignError(
                    f"(A, B) is not stabilisable: the mode at {lam:.4g} ({where}) is "
                    "uncontrollable; no controller can move it"
                )


def design_lqr(
    a: npt.ArrayLike, b: npt.ArrayLike, q: npt.ArrayLike, r: npt.ArrayLike
) -> FloatArray:
    """Continuous-time LQR gain ``G = R^-1 B^T K`` for ``u = -G x`` (K: stabilising CARE).

    Raises
    ------
    DesignError
        Bad shapes, non-symmetric or indefinite weights, or an unstabilisable pair.
    """
    am, bm, qm, rm = (_matrix(v, nm) for v, nm in ((a, "A"), (b, "B"), (q, "Q"), (r, "R")))
    check_lqr_problem(am, bm, qm, rm)
    try:
        k = scipy.linalg.solve_continuous_are(am, bm, qm, rm)
    except (np.linalg.LinAlgError, ValueError) as e:
        raise DesignError(
            f"the LQR Riccati equation has no stabilising solution ({e}); check that (Q, A) has "
            "no unobservable modes on the imaginary axis"
        ) from e
    return np.asarray(np.linalg.solve(rm, bm.T @ k), dtype=np.float64)


@dataclass(frozen=True)
class ServoLQR:
    """LQR with integral action on the outputs ([Bhadra]), for ``u = u_eq - G [z; y - r; yd]``.

    ``z`` integrates the tracking error ``y - r``; all signals in the design's units
    (``state_scale`` units per SI unit: 180/pi for [Bhadra]'s degree scaling).
    """

    gain: FloatArray  # (m, 3p): [G_z, G_y, G_yd]
    a_aug: FloatArray
    b_aug: FloatArray
    q: FloatArray
    r: FloatArray
    state_scale: float
    closed_loop_poles: npt.NDArray[np.complex128]


def design_servo_lqr(
    a21: npt.ArrayLike,
    b2: npt.ArrayLike,
    q: npt.ArrayLike,
    r: npt.ArrayLike,
    state_scale: float = 1.0,
    a22: npt.ArrayLike | None = None,
) -> ServoLQR:
    """[Bhadra]'s integral-action LQR: ``A_LQ = [[0, I, 0], [0, 0, I], [0, A21, 0]]``.

    Parameters
    ----------
    a21 : (p, p) array
        ``d(qdd)/dq`` of the plant linearisation (1/s^2); ``A`` of the arms is
        ``[[0, I], [A21, 0]]`` at rest (no friction), or with damping use ``a22`` in the caller.
    b2 : (p, m) array
        ``d(qdd)/du`` in SI units (rad/s^2 per input unit).
    q, r : arrays
        Weights on ``(z, y, yd)`` (size 3p) and on ``u`` (size m), in the design's units.
    state_scale : float
        Units of the design per SI unit of angle (``180/pi`` for degrees).
    a22 : (p, p) array, optional
        ``d(qdd)/dqd`` (friction); zero for [Bhadra]'s frictionless arm.
    """
    a21m = _matrix(a21, "A21")
    p = a21m.shape[0]
    b2m = _matrix(b2, "B2") * state_scale
    if a21m.shape != (p, p) or b2m.shape[0] != p:
        raise DesignError(f"A21 must be square and B2 have {p} rows, got {a21m.shape}, {b2m.shape}")
    z, i = np.zeros((p, p)), np.eye(p)
    a22m = z if a22 is None else _matrix(a22, "A22")
    a_aug = np.block([[z, i, z], [z, z, i], [z, a21m, a22m]])
    b_aug = np.vstack([np.zeros((p, b2m.shape[1])), np.zeros((p, b2m.shape[1])), b2m])
    qm, rm = _matrix(q, "Q"), _matrix(r, "R")
    gain = design_lqr(a_aug, b_aug, qm, rm)
    poles = np.asarray(np.linalg.eigvals(a_aug - b_aug @ gain), dtype=np.complex128)
    return ServoLQR(gain, a_aug, b_aug, qm, rm, float(state_scale), poles)


@dataclass(frozen=True)
class PDGains:
    """Per-joint PD(+I) gains for ``u = Kp e + Kd ed + Ki int(e)`` in input units per rad."""

    kp: FloatArray
    kd: FloatArray
    ki: FloatArray


def design_pd(
    inertia: npt.ArrayLike,
    damping: npt.ArrayLike,
    stiffness: npt.ArrayLike,
    closed_loop_stiffness: npt.ArrayLike,
    zeta: float = 1.0,
    integral_time_s: float | None = None,
    allow_overdamped: bool = False,
) -> PDGains:
    """PD gains that give each joint ``J s^2 + (b + Kd) s + (k + Kp)`` the requested stiffness.

    ``Kp = k_cl - k`` and ``Kd = 2 zeta sqrt(J k_cl) - b`` ([CS223A]: the block
    ``4 xdd + 20 xd + 25 x = f`` with ``k_cl = 36`` and ``zeta = 1`` gives ``kp = 11, kv = 4``).
    Optional integral gain ``Ki = Kp / integral_time_s``. With ``allow_overdamped`` a joint whose
    own damping exceeds the requested one gets ``Kd = 0`` instead of an error.

    Raises
    ------
    DesignError
        Non-positive inertia or requested stiffness, or a damping that would need ``Kd < 0``.
    """
    j, b, k, kcl = (
        np.atleast_1d(np.asarray(v, dtype=np.float64))
        for v in (inertia, damping, stiffness, closed_loop_stiffness)
    )
    if np.any(j <= 0) or np.any(kcl <= 0) or not zeta > 0:
        raise DesignError("design_pd needs inertia > 0, closed_loop_stiffness > 0 and zeta > 0")
    kp = kcl - k
    kd = 2.0 * zeta * np.sqrt(j * kcl) - b
    if allow_overdamped:
        kd = np.maximum(kd, 0.0)
    if np.any(kd < 0):
        raise DesignError(
            f"the plant's own damping {b.tolist()} exceeds the requested damping; lower zeta or "
            "raise the closed-loop stiffness"
        )
    ki = np.zeros_like(kp) if integral_time_s is None else kp / float(integral_time_s)
    return PDGains(kp, kd, ki)


def critically_damped_gains(
    omega_n: npt.ArrayLike, zeta: float = 1.0
) -> tuple[FloatArray, FloatArray]:
    """Unit-mass servo gains ``Kp = wn^2``, ``Kv = 2 zeta wn`` (partitioned control).

    [CS223A]: ``wn = (10, 20)`` rad/s gives ``Kp = diag(100, 400)``, ``Kv = diag(20, 40)``.
    """
    wn = np.atleast_1d(np.asarray(omega_n, dtype=np.float64))
    if np.any(wn <= 0) or not zeta > 0:
        raise DesignError("natural frequencies and zeta must be > 0")
    return wn**2, 2.0 * zeta * wn
