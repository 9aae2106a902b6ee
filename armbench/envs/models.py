"""Public plant models: mass matrix, forward dynamics, equilibria and exact linearisation.

Every method evaluates the compiled kernel of :mod:`armbench.envs.kernels`, the same code the
environments integrate, so the linearisation is the linearisation of the simulated plant.
"""

from __future__ import annotations

import types
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from armbench.envs import kernels as K
from armbench.envs.params import (
    KIND_SINGLE_AXIS,
    KIND_TWO_LINK,
    N_LUMPED,
    PARAMETER_SETS,
    S_J,
    S_KM,
    Params,
    SingleAxisParams,
    get_params,
)

if TYPE_CHECKING:  # python-control costs seconds to import; only linearize needs it
    import control

FloatArray = npt.NDArray[np.float64]

#: Step of the complex-step derivative: exact to machine precision for analytic functions.
_COMPLEX_STEP = 1e-30


@dataclass(frozen=True)
class ArmModel:
    """A plant of at most two joints with its parameter set.

    Use :func:`make_model` to build one by name. Arrays are batched over leading axes: ``q`` and
    ``qd`` have shape ``(..., n)`` with ``n = n_joints``.

    Attributes
    ----------
    name : str
        Parameter-set name (``"bhadra"``, ``"khan"``, ``"textbook-rr"``, ``"marques"``, ...).
    params : Params
        The physical parameters (frozen dataclass, SI units).
    """

    name: str
    params: Params

    @property
    def kind(self) -> int:
        """Kernel plant index (two-link or single-axis)."""
        return KIND_SINGLE_AXIS if isinstance(self.params, SingleAxisParams) else KIND_TWO_LINK

    @property
    def n_joints(self) -> int:
        """Number of joints (degrees of freedom)."""
        return 1 if self.kind == KIND_SINGLE_AXIS else 2

    @property
    def output_gain(self) -> float:
        """Sensor gain from joint angle [rad or m] to the measured output (V/rad for marques)."""
        return self.params.output_gain if isinstance(self.params, SingleAxisParams) else 1.0

    @property
    def actuator_gain(self) -> float:
        """Torque per unit input ``Km`` (N m/V for ``marques``; 1 for torque- or force-driven)."""
        return float(self.lumped[S_KM]) if self.kind == KIND_SINGLE_AXIS else 1.0

    @property
    def lumped(self) -> FloatArray:
        """Lumped coefficient vector read by the kernel."""
        return self.params.lumped()

    # ------------------------------------------------------------------ helpers
    def _as_batch(self, a: npt.ArrayLike, what: str) -> npt.NDArray[np.generic]:
        arr = np.asarray(a)
        if arr.dtype.kind not in "fiuc":
            raise TypeError(f"{what} must be numeric, got dtype {arr.dtype}")
        if arr.ndim == 0 and self.n_joints == 1:
            arr = arr.reshape(1)
        if arr.shape[-1:] != (self.n_joints,):
            raise ValueError(
                f"{what} must have shape (..., {self.n_joints}) for {self.name!r}, got {arr.shape}"
            )
        return arr

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q: npt.ArrayLike) -> FloatArray:
        """Joint-space inertia ``M(q)``, shape ``(..., n, n)`` [kg m^2]."""
        qa = np.asarray(self._as_batch(q, "q"), dtype=np.float64)
        p = self.lumped
        if self.kind == KIND_SINGLE_AXIS:
            return np.broadcast_to(np.full((1, 1), p[S_J]), (*qa.shape[:-1], 1, 1)).copy()
        m11, m12, m22 = K.mass_two_link.py_func(np.cos(qa[..., 1]), p)
        m = np.empty((*qa.shape[:-1], 2, 2))
        m[..., 0, 0] = m11
        m[..., 0, 1] = m[..., 1, 0] = m12
        m[..., 1, 1] = m22
        return m

    def forward_dynamics(
        self,
        q: npt.ArrayLike,
        qd: npt.ArrayLike,
        u: npt.ArrayLike,
        disturbance: npt.ArrayLike | None = None,
    ) -> npt.NDArray[np.generic]:
        """Joint accelerations ``qdd`` [rad/s^2] for actuator input ``u`` (N m, N or V).

        ``disturbance`` is added to the input in the same units (``tau_dist`` for the arms).
        Shapes ``(..., n)`` broadcast together; complex inputs are supported (complex step).
        """
        arrays: list[npt.NDArray[Any]] = [
            self._as_batch(q, "q"),
            self._as_batch(qd, "qd"),
            self._as_batch(u, "u"),
        ]
        if disturbance is not None:
            arrays[2] = np.add(arrays[2], self._as_batch(disturbance, "disturbance"))
        dtype = np.result_type(*arrays, np.float64)
        shape = np.broadcast_shapes(*(a.shape for a in arrays))
        flat = [
            np.ascontiguousarray(np.broadcast_to(a, shape).reshape(-1, shape[-1]), dtype=dtype)
            for a in arrays
        ]
        if dtype == np.complex128:
            flat[2] = flat[2].astype(np.complex128)
        params = np.broadcast_to(self.lumped, (flat[0].shape[0], N_LUMPED)).copy()
        out = np.empty_like(flat[0])
        K.accel_batch(self.kind, flat[0], flat[1], flat[2], params, out)
        return out.reshape(shape)

    def gravity(self, q: npt.ArrayLike) -> FloatArray:
        """Static input that holds the plant at ``q`` (gravity and spring), input units."""
        qa = np.asarray(self._as_batch(q, "q"), dtype=np.float64)
        zero = np.zeros_like(qa)
        # qdd(q, 0, 0) = -M^-1 g(q)/Km  ->  g/Km = -M qdd / Km
        qdd = np.asarray(self.forward_dynamics(qa, zero, zero), dtype=np.float64)
        m = self.mass_matrix(qa)
        km = self.lumped[S_KM] if self.kind == KIND_SINGLE_AXIS else 1.0
        return np.asarray(-np.einsum("...ij,...j->...i", m, qdd) / km, dtype=np.float64)

    def equilibrium_input(self, q: npt.ArrayLike) -> FloatArray:
        """Input ``u`` with ``qdd = 0`` at rest at ``q`` (gravity/spring torque), shape (..., n).

        Every configuration of these plants is an equilibrium for the right constant input.
        """
        return self.gravity(q)

    def linearize(
        self,
        q: npt.ArrayLike,
        qd: npt.ArrayLike | None = None,
        u: npt.ArrayLike | None = None,
    ) -> control.StateSpace:
        """Exact Jacobian linearisation ``dx/dt = A dx + B du``, ``dy = C dx``.

        Parameters
        ----------
        q : array_like, shape (n,)
            Joint angles [rad] (or position [m]) of the operating point.
        qd : array_like, shape (n,), optional
            Joint velocities [rad/s]; default zero.
        u : array_like, shape (n,), optional
            Actuator input; default :meth:`equilibrium_input` at ``q``.

        Returns
        -------
        control.StateSpace
            State ``(q, qd)`` in SI units, input the actuator input (N m, N or V), output the
            measured positions (``output_gain * q``: rad for the arms, V for ``marques``).
            Derivatives by complex step through the simulation kernel (exact to rounding).
        """
        n = self.n_joints
        q0 = np.asarray(self._as_batch(q, "q"), dtype=np.float64).reshape(n)
        qd0 = np.zeros(n) if qd is None else np.asarray(self._as_batch(qd, "qd"), float).reshape(n)
        u0 = self.equilibrium_input(q0) if u is None else np.asarray(self._as_batch(u, "u"), float)
        u0 = u0.reshape(n)
        if not (np.all(np.isfinite(q0)) and np.all(np.isfinite(qd0)) and np.all(np.isfinite(u0))):
            raise ValueError("linearize: the operating point (q, qd, u) must be finite")
        z = np.concatenate([q0, qd0, u0]).astype(np.complex128)
        pert = np.tile(z, (3 * n, 1))
        pert[np.arange(3 * n), np.arange(3 * n)] += 1j * _COMPLEX_STEP
        qdd = self.forward_dynamics(pert[:, :n], pert[:, n : 2 * n], pert[:, 2 * n :])
        jac = np.imag(qdd).T / _COMPLEX_STEP  # (n, 3n): d qdd / d (q, qd, u)
        a = np.zeros((2 * n, 2 * n))
        a[:n, n:] = np.eye(n)
        a[n:, :] = jac[:, : 2 * n]
        b = np.zeros((2 * n, n))
        b[n:, :] = jac[:, 2 * n :]
        c = np.hstack([self.output_gain * np.eye(n), np.zeros((n, n))])
        import control

        return control.ss(a, b, c, np.zeros((n, n)))

    def step_expression(
        self, q: list[Any], qd: list[Any], u: list[Any], dt: float, substeps: int
    ) -> tuple[list[Any], list[Any]]:
        """One control period of the plant on symbolic scalars (e.g. casadi ``SX``).

        Runs the Python source of the simulation kernel itself (``rk4`` of
        :mod:`armbench.envs.kernels`, not compiled): ``substeps`` RK4 steps of ``dt / substeps``
        with the input ``u`` held, exactly what the environment integrates, so a prediction
        model built from it is no second copy of the physics. The scalars must support
        arithmetic and numpy's ``sin``, ``cos`` and ``tanh``.

        Parameters
        ----------
        q, qd, u : lists of n scalars
            Joint angles [rad], velocities [rad/s] and actuator inputs (N m or V).
        dt : float
            Control period [s].
        substeps : int
            RK4 steps per period (the task's ``substeps``).

        Returns
        -------
        q_next, qd_next : lists of n scalars
        """
        n = self.n_joints
        if not (len(q) == len(qd) == len(u) == n):
            raise ValueError(f"step_expression needs {n} entries of q, qd and u")
        if not isinstance(substeps, int) or substeps < 1 or not dt > 0.0:
            raise ValueError(f"need dt > 0 and an integer substeps >= 1, got {dt!r}, {substeps!r}")
        rk4 = _python_rk4()
        q1, qd1 = q[0], qd[0]
        q2, qd2, f2 = (q[1], qd[1], u[1]) if n == 2 else (0.0 * q1, 0.0 * qd1, 0.0)
        h = dt / substeps
        for _ in range(substeps):
            q1, q2, qd1, qd2 = rk4(self.kind, q1, q2, qd1, qd2, u[0], f2, self.lumped, h)
        return ([q1, q2], [qd1, qd2]) if n == 2 else ([q1], [qd1])


def _python_rk4() -> Any:
    """The kernels' ``rk4`` as plain Python calling the plain-Python ``accel`` and
    ``mass_two_link`` (same code objects, uncompiled, so they run on symbolic scalars)."""

    def plain(fn: Any, **calls: Any) -> Any:
        py = fn.py_func
        scope = {**py.__globals__, **calls}
        return types.FunctionType(py.__code__, scope, py.__name__, py.__defaults__)

    accel = plain(K.accel, mass_two_link=K.mass_two_link.py_func)
    return plain(K.rk4, accel=accel)


def make_model(name: str, **overrides: float) -> ArmModel:
    """Build a plant model by parameter-set name, with fields overridden.

    Parameters
    ----------
    name : str
        ``"bhadra"``, ``"khan"``, ``"textbook-rr"``, ``"marques"``, ``"cs223a-block"`` or
        ``"cs223a-block-coulomb"``.
    **overrides : float
        Parameter fields to replace, e.g. ``make_model("khan", m3=0.5)``.

    Examples
    --------
    >>> sys = make_model("bhadra").linearize([np.pi / 2, 0.0])
    >>> round(float(sys.A[2, 0]), 4)
    4.0424
    """
    return ArmModel(name=name, params=get_params(name, **overrides))


def model_names() -> list[str]:
    """Names accepted by :func:`make_model`."""
    return list(PARAMETER_SETS)


__all__ = ["ArmModel", "make_model", "model_names"]
