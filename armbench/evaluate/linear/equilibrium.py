"""The closed-loop equilibrium of a policy on an armbench env, and the env's observation map.

:func:`find_equilibrium` solves the fixed-point equations of the noise-free loop at the task's
operating point (plant at rest, env integral constant, policy state constant); the method and the
meaning of ``equilibrium_error`` are described in :mod:`armbench.evaluate.linear.closedloop` ("The
equilibrium"). :class:`ObservationEntries` is the env's observation map as a function of the plant
state and the env's integral state, with its Jacobian.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from armbench.envs.core import ArmSimulator
from armbench.envs.layout import ObservationLayout
from armbench.envs.signals import Disturbance, Hold, SensorNoise
from armbench.evaluate.linear.jacobian import PolicyMap, env_base

FloatArray = npt.NDArray[np.float64]


class EquilibriumError(RuntimeError):
    """No closed-loop equilibrium was found near the operating point."""


# ----------------------------------------------------------------------------- observation map
@dataclass(frozen=True)
class ObservationEntries:
    """The env's observation as a function of the plant state (its
    :class:`~armbench.envs.layout.ObservationLayout`, output gain and angle encoding)."""

    layout: ObservationLayout
    gain: float
    mode: str

    @classmethod
    def from_env(cls, base: Any) -> ObservationEntries:
        layout = ObservationLayout.from_names(tuple(base.obs_names), base.sim.n)
        return cls(layout, float(base.sim.model.output_gain), base.task.angle_encoding)

    @property
    def names(self) -> tuple[str, ...]:
        return self.layout.names

    @property
    def n(self) -> int:
        return self.layout.n_joints

    @property
    def integral_joints(self) -> tuple[int, ...]:
        return self.layout.integral_joints

    def evaluate(
        self, q: FloatArray, qd: FloatArray, r: FloatArray, z: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Observation (as the env writes it, noise-free) and ``d o / d (q, qd, z)``."""
        return self.layout.encode(q, qd, r, z, self.gain, self.mode)


# ----------------------------------------------------------------------------- equilibrium
@dataclass(frozen=True)
class Equilibrium:
    """The closed-loop equilibrium the loop is linearised about.

    Attributes
    ----------
    q : tuple of float
        Joint angles [rad] (m for the block).
    integral : tuple of float
        The env's error integrals ``ie`` (output units * s).
    controller_state : tuple of float
        The policy's internal state.
    input : tuple of float
        Plant input (N m, N or V).
    error : tuple of float
        Steady-state tracking error ``r - y`` (output units: rad, or V for ``marques``).
    observation : tuple of float
        The observation at the equilibrium.
    saturation : tuple of str
        Limits active at the equilibrium (empty if none).
    residual : float
        Scaled residual of the fixed-point equations.
    """

    q: tuple[float, ...]
    integral: tuple[float, ...]
    controller_state: tuple[float, ...]
    input: tuple[float, ...]
    error: tuple[float, ...]
    observation: tuple[float, ...]
    saturation: tuple[str, ...]
    residual: float


class _FixedPoint:
    """Residual of the equilibrium equations in ``v = (q, z, c)``."""

    def __init__(self, pmap: PolicyMap, base: Any, obs: ObservationEntries) -> None:
        self.pmap, self.base, self.obs = pmap, base, obs
        self.n, self.nz = base.sim.n, len(obs.integral_joints)
        self.r = obs.gain * np.asarray(base.sim.q_op, dtype=float)
        self.umax = np.asarray(base.sim.umax, dtype=float)
        self.pinned: dict[int, float] = {}  # integral index -> value at the clip

    def split(self, v: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        n, nz = self.n, self.nz
        return v[:n], v[n : n + nz], v[n + nz :]

    def point(self, v: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        q, z, c = self.split(v)
        o, _ = self.obs.evaluate(q, np.zeros(self.n), self.r, z)
        u, c_next = self.pmap.step(o[None, :], c[None, :])
        return o, u[0], c_next[0]

    def residuals(self, vs: FloatArray) -> FloatArray:
        """The residual at each row of ``vs`` (m, len(v)): one batched call of the policy and
        of the plant's equilibrium input for all rows; shape (m, len(residual))."""
        n, nz = self.n, self.nz
        q, z, c = vs[:, :n], vs[:, n : n + nz], vs[:, n + nz :]
        zero = np.zeros(n)
        o = np.stack(
            [self.obs.evaluate(qi, zero, self.r, zi)[0] for qi, zi in zip(q, z, strict=True)]
        )
        u, c_next = self.pmap.step(o, c)
        u_eq = self.base.sim.model.equilibrium_input(q)
        err = self.r - self.obs.gain * q
        r_int = (
            np.stack(
                [
                    z[:, k] - self.pinned[k] if k in self.pinned else err[:, j]
                    for k, j in enumerate(self.obs.integral_joints)
                ],
                axis=1,
            )
            if self.obs.integral_joints
            else np.zeros((len(vs), 0))
        )
        rows = [(u - u_eq) / self.umax, r_int, (c_next - c) / np.maximum(1.0, np.abs(c))]
        return np.concatenate(rows, axis=1)

    def residual(self, v: FloatArray) -> FloatArray:
        return self.residuals(v[None, :])[0]

    def jacobian(self, v: FloatArray) -> FloatArray:
        """Central differences, all ``2 len(v)`` points in one :meth:`residuals` call."""
        h = 1e-6 * np.maximum(1.0, np.abs(v))
        steps = np.diag(h)
        res = self.residuals(np.concatenate([v + steps, v - steps]))
        return ((res[: v.size] - res[v.size :]) / (2 * h)[:, None]).T


def _gauss_newton(fp: _FixedPoint, v0: FloatArray, tol: float) -> tuple[FloatArray, float]:
    v, res = v0.copy(), fp.residual(v0)
    for _ in range(60):
        norm = float(np.max(np.abs(res), initial=0.0))
        if norm <= tol:
            break
        step = np.linalg.lstsq(fp.jacobian(v), -res, rcond=None)[0]
        for alpha in 0.5 ** np.arange(30):
            trial = fp.residual(v + alpha * step)
            if np.max(np.abs(trial), initial=0.0) < norm:
                v, res = v + alpha * step, trial
                break
        else:
            break
    return v, float(np.max(np.abs(res), initial=0.0))


def _solve(fp: _FixedPoint, v: FloatArray, tol: float, clip: float) -> tuple[FloatArray, float]:
    """Gauss-Newton; integrals that would pass the env's clip are pinned there, then again."""
    fp.pinned = {}
    v, res = _gauss_newton(fp, v, tol)
    for _ in range(fp.nz):
        z = fp.split(v)[1]
        over = [k for k in range(fp.nz) if abs(z[k]) > clip and k not in fp.pinned]
        if not over:
            break
        for k in over:  # the env clips the integral: pin it, let the error settle
            fp.pinned[k] = math.copysign(clip, z[k])
            v[fp.n + k] = fp.pinned[k]
        v, res = _gauss_newton(fp, v, tol)
    return v, res


def _simulated_guess(fp: _FixedPoint, seconds: float) -> FloatArray | None:
    """State after running the noise-free nonlinear loop from the operating point (or None)."""
    base, pmap = fp.base, fp.pmap
    task = base.task.replace(
        noise=SensorNoise(),
        reference=Hold(tuple(float(x) for x in fp.r)),
        disturbance=Disturbance(),
        randomization=None,
    )
    sim = ArmSimulator(task, 1)
    sim.reset_rows(np.zeros(1, np.intp), [np.random.default_rng(0)], {"initial_state": sim.q_op})
    c = pmap.initial_state.copy()
    k = pmap.decision_steps
    joints = list(fp.obs.integral_joints)
    v = np.concatenate([sim.x[0, : fp.n], sim.integ[0, joints], c])
    for _ in range(max(1, round(seconds / (k * task.dt)))):
        u, c_next = pmap.step(sim.obs[:1].astype(np.float64), c[None, :])
        if not (np.all(np.isfinite(u)) and np.all(np.isfinite(c_next))):
            return None
        c = c_next[0]
        for _ in range(k):
            sim.u_cmd[0] = u[0]
            sim.step()
        if sim.status[0] != 0:
            return None
        v_new = np.concatenate([sim.x[0, : fp.n], sim.integ[0, joints], c])
        settled = np.max(np.abs(v_new - v)) < 1e-12 * max(1.0, float(np.max(np.abs(v_new))))
        v = v_new
        if settled and np.max(np.abs(sim.x[0, fp.n :])) < 1e-9:
            break
    return v


def find_equilibrium(
    pmap: PolicyMap, env: Any, guess: Equilibrium | None = None, *, simulate_s: float = 30.0
) -> Equilibrium:
    """Closed-loop equilibrium of the policy on ``env`` at the operating point.

    Gauss-Newton on the fixed-point equations from ``guess`` (default: the operating point with
    zero integral and the policy's initial state); if that fails, from the state the noise-free
    nonlinear loop reaches after ``simulate_s`` seconds at the held reference (the method:
    :mod:`armbench.evaluate.linear.closedloop`).

    Raises
    ------
    EquilibriumError
        Neither start reaches a fixed point (the policy does not hold the arm there).
    """
    base = env_base(env)
    obs = ObservationEntries.from_env(base)
    fp = _FixedPoint(pmap, base, obs)
    if guess is None:
        v = np.concatenate([base.sim.q_op, np.zeros(fp.nz), pmap.initial_state])
    else:
        v = np.concatenate([guess.q, guess.integral, guess.controller_state])
    tol = 1e-6 if pmap.kind == "predict" else 1e-10  # predict() returns float32 actions
    clip = float(base.task.integral_clip)
    v, res = _solve(fp, v, tol, clip)
    if not res <= 100 * tol and simulate_s > 0:
        v_sim = _simulated_guess(fp, simulate_s)
        if v_sim is not None:
            v, res = _solve(fp, v_sim, tol, clip)
    if not res <= 100 * tol:
        raise EquilibriumError(
            f"{pmap.name}: no closed-loop equilibrium near the operating point "
            f"(scaled residual {res:.3g}); the policy does not hold the arm there"
        )
    q, z, c = fp.split(v)
    o, u, _ = fp.point(v)
    sat = list(pmap.limits(o, c))
    sat += [f"actuator limit u{j + 1}" for j in range(fp.n) if abs(u[j]) >= fp.umax[j]]
    sat += [f"integral clip ie{obs.integral_joints[k] + 1}" for k in sorted(fp.pinned)]
    if obs.mode == "wrapped":
        sat += [
            f"angle wrap q{j + 1}" for j in range(fp.n) if abs(obs.gain * q[j]) > math.pi - 1e-6
        ]
    t = lambda a: tuple(float(x) for x in a)  # noqa: E731
    return Equilibrium(t(q), t(z), t(c), t(u), t(fp.r - obs.gain * q), t(o), tuple(sat), res)


__all__ = ["Equilibrium", "EquilibriumError", "find_equilibrium"]
