"""Frequency-domain analysis and fragility of any policy, learned or classical, on an armbench env.

Method
------
**What is linearised.** The discrete-time closed loop that ``predict`` runs on the env, about an
equilibrium at the task's operating point, with the reference held there (``r = output_gain *
q_op``, derivatives zero), no sensor noise, no disturbance and the nominal plant parameters:

* *plant*: ``model.linearize(q*)`` (states ``q, qd``; input the physical actuator input, N m or
  V) discretised with a zero-order hold over the policy's **decision period** ``T = k dt``
  (``k`` = the agent's ``action_repeat``, 1 for the classical controllers). A [Marques] agent
  decides every 10 steps of the 1 ms env and holds its action: the 10-step hold is *lifted*
  exactly (``x`` after 10 ZOH steps of 1 ms is the 10 ms ZOH step), which is the loop the agent
  is deployed in (its training env, ``dt=0.01, substeps=10``, has the same plant step but
  integrates the error once per 10 ms instead of every 1 ms);
* *env integrator*: the observed ``ie`` entries are the env's state ``z``. The env adds
  ``dt * e`` after every env step, with ``e = r - y`` the error at the new state, so over one
  decision ``z+ = z + dt * sum_{i=1..k} e(x_i)`` — linear in ``(x, z, u)``;
* *observation map*: each named entry (``q``/``y``, ``sin_``/``cos_``, ``qd``/``yd``, ``r``,
  ``rd``, ``rdd``, ``e``, ``ie``) as the env computes it (wrapping has slope 1 away from ±π), a
  linear map of ``(x, z)``; the reference entries are constant;
* *controller*: the policy's map ``(o, c) -> (u, c+)`` (:mod:`armbench.evaluate.jacobian`),
  differentiated by torch autograd (learned agents) or central finite differences (any policy).
  The *unsaturated* map is linearised: actuator limit, PPO output clip, observation-
  normalisation clip, the env's integral clip and the classical anti-windup are ignored; whether
  the equilibrium sits on one of them is reported in ``saturation``.

**The equilibrium.** The plant rests at ``q*`` with the input ``u* = u_eq(q*)`` that holds it
(gravity); the env integral stays constant only if ``e = 0``, so ``q* = q_op`` and the policy must
supply ``u_eq`` from its integral state ``z*`` (and internal state ``c*``). A learned policy has a
nonzero ``z*`` (its gravity bias). ``(q*, z*, c*)`` is found by Gauss-Newton on these fixed-point
equations from ``(q_op, 0, c0)``, and if that fails (a network's output need not be monotone in
``z``) from the state the noise-free nonlinear loop reaches in 30 s at the held reference. The
equilibrium nearest to that start is analysed, stable or not (an unstable one is what a limit
cycle circles). If ``|z*|`` would exceed the env's ``integral_clip`` the integral is pinned at the
clip and ``e* != 0`` is the policy's steady-state error (``equilibrium_error``, output units:
rad, or V for ``marques``); without an ``ie`` entry ``e*`` is free as well.

**Where the loop is broken.** At the plant input, in :mod:`armbench.analysis.loops`'s
convention (``u = K (r - y)``, ``L_i = K P``, ``S = (I + L_i)^-1``): the plant's output is the
observation vector (every entry the policy sees, the env integral included), the controller is
the Jacobian realisation. Gain and phase margins are the toolkit's Nyquist-correct ones (the
smallest gain or phase inserted at the plant input that moves a closed-loop pole onto the unit
circle), per channel (loop-at-a-time, the other channels closed) and for all channels at once;
the disk margin is the balanced one (``alpha``, with its gain [dB] and phase [deg] reading).
Integrator or controller states that cannot influence the plant input (exactly zero Jacobian
entries: the env integral for a controller that does not read ``ie``, the velocity memory of a
PID with measured velocities) are removed first; they are listed in ``removed_states``.

**What the margins mean for a neural policy, and their limits.** They are the margins of the
network's *tangent* at the equilibrium: how much gain or phase (delay) at the actuator the
small-signal loop tolerates. They are local (valid for small deviations about the equilibrium;
a tanh/ReLU network's slope changes with the operating point), small-signal (the margin to
instability of the linearisation, not of the nonlinear loop, which may limit-cycle or leave the
region of attraction first) and they ignore saturation (a loop whose equilibrium sits on a limit
has different small-signal gain than reported). Margins and sensitivity peaks of an unstable
linearised loop are undefined and reported as NaN; margins that no finite perturbation exhausts
are ``math.inf`` (``-math.inf`` dB for a lower gain margin that reaches zero gain).

**Fragility.** Each coefficient of the controller is multiplied by ``1 + delta * xi``, ``xi ~
U[-1, 1]`` (seeded generator), on a copy of the policy; the copy's equilibrium is found again
(from the nominal one) and its loop linearised. The coefficients are what the policy computes
with: every weight and bias of a learned agent's network; the realisation entries ``A, B, C, D``
of the LTI baselines (lqg-ltr, H-infinity, [Marques]); the gains of PD/PID (``kp, kd, ki``),
LQR (its gain matrix) and computed torque (``kp, kv``) — not the structural ``1`` and ``dt`` of
their discrete integrators, whose perturbation would only make the integrator leak or grow. For
any other policy the non-zero entries of its linearised controller matrices are perturbed. The
result is the fraction of ``n_samples`` perturbed loops that stay stable and the worst spectral
radius; a perturbed agent without an equilibrium near the nominal one counts as unstable.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np
import numpy.typing as npt
import scipy.linalg

from armbench.agents.artifact import Layer
from armbench.agents.policy import LearnedPolicy
from armbench.analysis.loops import Loop, closed_loop_poles, make_loop, margins, sensitivity_peaks
from armbench.baselines.design import PDGains
from armbench.baselines.policies import (
    ComputedTorquePolicy,
    DiscreteLTIPolicy,
    PIDPolicy,
    ServoLQRPolicy,
)
from armbench.envs.core import ArmSimulator
from armbench.envs.signals import Disturbance, Hold, SensorNoise
from armbench.evaluate.jacobian import (
    ControllerJacobian,
    JacobianMethod,
    PolicyMap,
    _env_base,
    controller_jacobian,
    policy_map,
)

FloatArray = npt.NDArray[np.float64]
_OBS_PATTERN = re.compile(r"^(sin_|cos_)?(q|y|qd|yd|r|rd|rdd|e|ie)(\d)$")


class EquilibriumError(RuntimeError):
    """No closed-loop equilibrium was found near the operating point."""


def _wrap(a: float) -> float:
    return a - 2 * math.pi * math.floor((a + math.pi) / (2 * math.pi))


# ----------------------------------------------------------------------------- observation map
@dataclass(frozen=True)
class _Observation:
    names: tuple[str, ...]
    entries: tuple[tuple[str, str, int], ...]  # (sin_/cos_/"", kind, joint index)
    n: int
    gain: float
    mode: str
    integral_joints: tuple[int, ...]

    @classmethod
    def from_env(cls, base: Any) -> _Observation:
        names = tuple(base.obs_names)
        entries = []
        for nm in names:
            m = _OBS_PATTERN.match(nm)
            if m is None:
                raise ValueError(f"unknown observation entry {nm!r} in {names}")
            entries.append((m.group(1) or "", m.group(2), int(m.group(3)) - 1))
        joints = tuple(j for _, kind, j in entries if kind == "ie")
        gain = float(base.sim.model.output_gain)
        return cls(names, tuple(entries), base.sim.n, gain, base.task.angle_encoding, joints)

    def evaluate(
        self, q: FloatArray, qd: FloatArray, r: FloatArray, z: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Observation (as the env writes it, noise-free) and ``d o / d (q, qd, z)``."""
        d, n = len(self.names), self.n
        o, jac = np.zeros(d), np.zeros((d, 2 * n + len(self.integral_joints)))
        for i, (trig, kind, j) in enumerate(self.entries):
            y = self.gain * q[j]
            if kind in ("q", "y") and trig:
                o[i] = math.sin(y) if trig == "sin_" else math.cos(y)
                jac[i, j] = self.gain * (math.cos(y) if trig == "sin_" else -math.sin(y))
            elif kind in ("q", "y"):
                o[i], jac[i, j] = (_wrap(y) if self.mode == "wrapped" else y), self.gain
            elif kind in ("qd", "yd"):
                o[i], jac[i, n + j] = self.gain * qd[j], self.gain
            elif kind == "r":
                o[i] = r[j]
            elif kind == "e":
                e = r[j] - y
                o[i], jac[i, j] = (e if self.mode == "raw" else _wrap(e)), -self.gain
            elif kind == "ie":
                k = self.integral_joints.index(j)
                o[i], jac[i, 2 * n + k] = z[k], 1.0
        return o, jac


# ----------------------------------------------------------------------------- plant
def _lifted_plant(
    base: Any, q: FloatArray, steps: int, obs: _Observation
) -> tuple[FloatArray, FloatArray]:
    """``[x; z]+ = A [x; z] + B u`` over one decision period (``steps`` ZOH env steps)."""
    lin = base.sim.model.linearize(q)
    a, b = np.asarray(lin.A, float), np.asarray(lin.B, float)
    nx, nu, dt = a.shape[0], b.shape[1], float(base.task.dt)
    blk = np.zeros((nx + nu, nx + nu))
    blk[:nx, :nx], blk[:nx, nx:] = a, b
    e = scipy.linalg.expm(blk * dt)
    ad, bd = e[:nx, :nx], e[:nx, nx:]
    c_err = -obs.gain * np.eye(nx)[list(obs.integral_joints)]  # d e_j / d x for ie joints
    phi, gam = np.eye(nx), np.zeros((nx, nu))
    sum_phi, sum_gam = np.zeros((nx, nx)), np.zeros((nx, nu))
    for _ in range(steps):
        phi, gam = ad @ phi, ad @ gam + bd
        sum_phi, sum_gam = sum_phi + phi, sum_gam + gam
    nz = len(obs.integral_joints)
    a_p = np.block([[phi, np.zeros((nx, nz))], [dt * c_err @ sum_phi, np.eye(nz)]])
    b_p = np.vstack([gam, dt * c_err @ sum_gam])
    return a_p, b_p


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

    def __init__(self, pmap: PolicyMap, base: Any, obs: _Observation) -> None:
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

    def residual(self, v: FloatArray) -> FloatArray:
        q, z, c = self.split(v)
        _, u, c_next = self.point(v)
        u_eq = self.base.sim.model.equilibrium_input(q)
        err = self.r - self.obs.gain * q
        r_int = np.array(
            [
                z[k] - self.pinned[k] if k in self.pinned else err[j]
                for k, j in enumerate(self.obs.integral_joints)
            ]
        )
        rows = [(u - u_eq) / self.umax, r_int, (c_next - c) / np.maximum(1.0, np.abs(c))]
        if not self.obs.integral_joints:  # no integral: any steady-state error is allowed
            rows[1] = np.zeros(0)
        return np.concatenate(rows)

    def jacobian(self, v: FloatArray) -> FloatArray:
        h = 1e-6 * np.maximum(1.0, np.abs(v))
        cols = [
            (self.residual(v + hi * ei) - self.residual(v - hi * ei)) / (2 * hi)
            for hi, ei in zip(h, np.eye(v.size), strict=True)
        ]
        return np.array(cols).T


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
    """Closed-loop equilibrium of the policy on ``env`` at the operating point (see module doc).

    Gauss-Newton on the fixed-point equations from ``guess`` (default: the operating point with
    zero integral and the policy's initial state); if that fails, from the state the noise-free
    nonlinear loop reaches after ``simulate_s`` seconds at the held reference.

    Raises
    ------
    EquilibriumError
        Neither start reaches a fixed point (the policy does not hold the arm there).
    """
    base = _env_base(env)
    obs = _Observation.from_env(base)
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


# ----------------------------------------------------------------------------- the linear loop
@dataclass(frozen=True)
class ClosedLoopLinearization:
    """The linearised loop of a policy on an env (see the module docstring).

    Attributes
    ----------
    loop : armbench.analysis.loops.Loop
        Plant (input ``u`` -> observation) and controller (``-o`` -> ``u``), discrete at
        ``decision_period_s``, in the toolkit's ``u = K (r - y)`` convention.
    equilibrium : Equilibrium
    jacobian : ControllerJacobian
        The controller's Jacobians at the equilibrium (full internal state).
    decision_period_s : float
        Sample time of the loop [s].
    plant_states, controller_states : tuple of str
        Names of the kept states (``q1, .., qd1, .., ie1, ..`` and ``c1, ..``).
    removed_states : tuple of str
        States that cannot influence the plant input (dropped).
    feedback_entries : tuple of str
        Observation entries that depend on the loop's states.
    controller_matrices : tuple of ndarray
        ``(A, B, C, D)`` of the kept controller states on the feedback entries:
        ``c+ = A c + B o_fb``, ``u = C c + D o_fb`` (deviations, physical input units).
    """

    loop: Loop
    equilibrium: Equilibrium
    jacobian: ControllerJacobian
    decision_period_s: float
    plant_states: tuple[str, ...]
    controller_states: tuple[str, ...]
    removed_states: tuple[str, ...]
    feedback_entries: tuple[str, ...]
    controller_matrices: tuple[FloatArray, FloatArray, FloatArray, FloatArray] = field(
        repr=False, compare=False
    )

    @property
    def closed_loop_matrix(self) -> FloatArray:
        """State matrix of the closed loop, states ``plant_states + controller_states``."""
        p = self.loop.plant
        c = np.asarray(p.C, dtype=np.float64)
        c_fb = c[np.any(c != 0.0, axis=1)]
        return _closed_loop(np.asarray(p.A), np.asarray(p.B), c_fb, self.controller_matrices)


def _closed_loop(
    ap: FloatArray, bp: FloatArray, c_fb: FloatArray, k: tuple[FloatArray, ...]
) -> FloatArray:
    """``[x_p; c]+`` for ``u = D o + C c``, ``c+ = A c + B o`` (``o`` the feedback entries)."""
    ka, kb, kc, kd = k
    return np.block([[ap + bp @ kd @ c_fb, bp @ kc], [kb @ c_fb, ka]])


def _influencing(
    jac: ControllerJacobian, c_z: FloatArray, nz: int
) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
    """Which env-integral and controller states can reach the plant input (exact zeros)."""
    u_from_z = jac.du_do @ c_z
    c_from_z = jac.dc_do @ c_z
    keep_z = np.any(u_from_z != 0.0, axis=0) if nz else np.zeros(0, bool)
    keep_c = np.any(jac.du_dc != 0.0, axis=0)
    while True:
        new_c = keep_c | np.any(jac.dc_dc[keep_c] != 0.0, axis=0)
        new_z = keep_z | (np.any(c_from_z[keep_c] != 0.0, axis=0) if nz else keep_z)
        if np.array_equal(new_c, keep_c) and np.array_equal(new_z, keep_z):
            return keep_z, keep_c
        keep_c, keep_z = new_c, new_z


def linearize_loop(
    policy: Any,
    env: Any,
    *,
    jacobian: JacobianMethod = "auto",
    guess: Equilibrium | None = None,
) -> ClosedLoopLinearization:
    """Linearise the closed loop of ``policy`` on ``env`` about its equilibrium.

    Parameters
    ----------
    policy : object
        A classical controller (``armbench.baselines.make``), a learned agent
        (``armbench.agents.load``) or anything with SB3's ``predict``.
    env : gymnasium.Env
        An armbench env (``gym.make("armbench/...")``); its noise, disturbance, reference and
        randomisation are ignored (see the module docstring).
    jacobian : {"auto", "autograd", "finite-difference"}
        How the policy is differentiated.
    guess : Equilibrium, optional
        Start of the equilibrium search (default: the operating point, see
        :func:`find_equilibrium`).

    Raises
    ------
    TypeError, ValueError
        Not an armbench env, not a policy, a policy built for another env, a bad method.
    EquilibriumError
        The policy has no equilibrium near the operating point.
    """
    base = _env_base(env)
    if jacobian not in ("auto", "autograd", "finite-difference"):
        raise ValueError(
            f"jacobian method must be 'auto', 'autograd' or 'finite-difference', got {jacobian!r}"
        )
    pmap = policy_map(policy, env)
    obs = _Observation.from_env(base)
    eq = find_equilibrium(pmap, env, guess)
    jac = controller_jacobian(pmap, env, eq.observation, eq.controller_state, method=jacobian)
    n, nz = base.sim.n, len(obs.integral_joints)
    q = np.asarray(eq.q)
    ap, bp = _lifted_plant(base, q, pmap.decision_steps, obs)
    _, cp = obs.evaluate(q, np.zeros(n), np.zeros(n), np.asarray(eq.integral))
    keep_z, keep_c = _influencing(jac, cp[:, 2 * n :], nz)
    keep_p = np.concatenate([np.ones(2 * n, bool), keep_z])
    ap, bp, cp = ap[np.ix_(keep_p, keep_p)], bp[keep_p], cp[:, keep_p]
    fb = np.any(cp != 0.0, axis=1)
    ka = jac.dc_dc[np.ix_(keep_c, keep_c)]
    kb, kc, kd = jac.dc_do[keep_c][:, fb], jac.du_dc[:, keep_c], jac.du_do[:, fb]
    period = pmap.decision_steps * float(base.task.dt)
    plant = control.ss(ap, bp, cp, np.zeros((cp.shape[0], bp.shape[1])), period)
    # controller from e = -o (the toolkit's convention) to u; only the feedback entries matter
    kb_full = np.zeros((ka.shape[0], cp.shape[0]))
    kd_full = np.zeros((kd.shape[0], cp.shape[0]))
    kb_full[:, fb], kd_full[:, fb] = kb, kd
    ctrl = control.ss(ka, -kb_full, kc, -kd_full, period)
    jn = [str(j + 1) for j in range(n)]
    z_names = [f"ie{obs.integral_joints[k] + 1}" for k in range(nz)]
    c_names = [f"c{i + 1}" for i in range(pmap.n_states)]
    removed = [nm for nm, k in zip(z_names, keep_z, strict=True) if not k]
    removed += [nm for nm, k in zip(c_names, keep_c, strict=True) if not k]
    return ClosedLoopLinearization(
        loop=make_loop(plant, ctrl),
        equilibrium=eq,
        jacobian=jac,
        decision_period_s=period,
        plant_states=tuple(
            [f"q{j}" for j in jn]
            + [f"qd{j}" for j in jn]
            + [nm for nm, k in zip(z_names, keep_z, strict=True) if k]
        ),
        controller_states=tuple(nm for nm, k in zip(c_names, keep_c, strict=True) if k),
        removed_states=tuple(removed),
        feedback_entries=tuple(nm for nm, f in zip(obs.names, fb, strict=True) if f),
        controller_matrices=(ka, kb, kc, kd),
    )


# ----------------------------------------------------------------------------- analysis
@dataclass(frozen=True)
class ChannelMargins:
    """Loop-at-a-time margins of one plant-input channel (the other channels closed).

    Attributes
    ----------
    channel : int
        Input index (0-based; ``u1`` is channel 0).
    gain_margin_db, gain_margin_lower_db : float
        Gain increase / decrease [dB] that destabilises (``inf`` / ``-inf`` if none does).
    phase_margin_deg : float
        Phase lag or lead [deg] that destabilises (``inf`` if none does).
    disk_margin : float
        Balanced disk margin ``alpha``.
    disk_gain_margin_db, disk_phase_margin_deg : float
        Its gain [dB] and phase [deg] reading.
    """

    channel: int
    gain_margin_db: float
    gain_margin_lower_db: float
    phase_margin_deg: float
    disk_margin: float
    disk_gain_margin_db: float
    disk_phase_margin_deg: float


_NAN = math.nan
_MARGIN_FIELDS = (
    "gain_margin_db",
    "gain_margin_lower_db",
    "phase_margin_deg",
    "disk_margin",
    "disk_gain_margin_db",
    "disk_phase_margin_deg",
)


def _margins_of(loop: Loop, channel: int | None, stable: bool) -> tuple[float, ...]:
    if not stable:
        return (_NAN,) * len(_MARGIN_FIELDS)
    m = margins(loop, channel=channel, side="input")
    return (
        m.gain_margin_db,
        m.gain_margin_lower_db,
        m.phase_margin_deg,
        m.disk_margin,
        m.disk_gain_margin_db,
        m.disk_phase_margin_deg,
    )


@dataclass(frozen=True)
class LinearAnalysis:
    """Small-signal analysis of one policy on one env, loop broken at the plant input.

    Margins are for all input channels perturbed together (``channels`` holds the
    loop-at-a-time ones); NaN when the linearised loop is unstable (undefined), ``inf`` when no
    finite perturbation destabilises. See the module docstring for the method and its limits.

    Attributes
    ----------
    controller : str
        Policy name.
    task : str
        The env's task.
    decision_period_s : float
        Sample time of the linearised loop [s].
    jacobian_method : str
        ``"autograd"`` or ``"finite-difference"``.
    stable : bool
        All closed-loop poles strictly inside the unit circle.
    spectral_radius : float
        Largest closed-loop pole modulus ``|z|``.
    poles : tuple of complex
        Closed-loop poles (z-plane).
    gain_margin_db, gain_margin_lower_db, phase_margin_deg : float
        Multivariable (simultaneous) gain [dB] and phase [deg] margins.
    disk_margin, disk_gain_margin_db, disk_phase_margin_deg : float
        Balanced disk margin (diagonal complex perturbation) and its gain/phase reading.
    channels : tuple of ChannelMargins
        Loop-at-a-time margins per input.
    peak_sensitivity_db, peak_complementary_db : float
        ``max_w sigma(S_i)`` and ``max_w sigma(T_i)`` at the plant input [dB].
    peak_sensitivity_rad_s, peak_complementary_rad_s : float
        Where they occur [rad/s].
    equilibrium_error : tuple of float
        Steady-state error ``r - y`` per joint (output units: rad, or V for ``marques``).
    saturation : tuple of str
        Limits active at the equilibrium (the linearisation ignores them).
    removed_states : tuple of str
        States dropped because they cannot influence the plant input.
    linearization : ClosedLoopLinearization
        The loop itself.
    """

    controller: str
    task: str
    decision_period_s: float
    jacobian_method: str
    stable: bool
    spectral_radius: float
    poles: tuple[complex, ...]
    gain_margin_db: float
    gain_margin_lower_db: float
    phase_margin_deg: float
    disk_margin: float
    disk_gain_margin_db: float
    disk_phase_margin_deg: float
    channels: tuple[ChannelMargins, ...]
    peak_sensitivity_db: float
    peak_complementary_db: float
    peak_sensitivity_rad_s: float
    peak_complementary_rad_s: float
    equilibrium_error: tuple[float, ...]
    saturation: tuple[str, ...]
    removed_states: tuple[str, ...]
    linearization: ClosedLoopLinearization = field(repr=False, compare=False)

    def metrics(self) -> dict[str, float]:
        """Flat ``{snake_case_name: value}`` for a results table (units in the names).

        ``stable`` and ``saturated`` are 1.0/0.0; ``equilibrium_error`` is the largest
        ``|r - y|`` over joints (output units); per-channel margins are ``u1_gain_margin_db``,
        ``u1_phase_margin_deg``, ... .
        """
        out: dict[str, float] = {
            "stable": float(self.stable),
            "spectral_radius": self.spectral_radius,
            "decision_period_s": self.decision_period_s,
        }
        out.update({k: float(getattr(self, k)) for k in _MARGIN_FIELDS})
        out["peak_sensitivity_db"] = self.peak_sensitivity_db
        out["peak_complementary_db"] = self.peak_complementary_db
        out["equilibrium_error"] = float(np.max(np.abs(self.equilibrium_error), initial=0.0))
        out["saturated"] = float(bool(self.saturation))
        for ch in self.channels:
            out.update({f"u{ch.channel + 1}_{k}": float(getattr(ch, k)) for k in _MARGIN_FIELDS})
        return out


def linear_analysis(policy: Any, env: Any, *, jacobian: JacobianMethod = "auto") -> LinearAnalysis:
    """Margins, sensitivity peaks and closed-loop poles of ``policy`` on ``env``.

    Parameters
    ----------
    policy : object
        A classical controller, a learned agent or anything with SB3's ``predict``.
    env : gymnasium.Env
        An armbench env.
    jacobian : {"auto", "autograd", "finite-difference"}
        How the policy is differentiated (``"auto"``: autograd for learned agents).

    Returns
    -------
    LinearAnalysis

    Raises
    ------
    TypeError, ValueError
        Not an armbench env, not a policy, a mismatched policy or a bad method.
    EquilibriumError
        No equilibrium near the operating point.
    """
    lin = linearize_loop(policy, env, jacobian=jacobian)
    loop = lin.loop
    poles = closed_loop_poles(loop)
    radius = float(np.max(np.abs(poles), initial=0.0))
    stable = radius < 1.0
    n_in = loop.plant.ninputs
    # one input: loop-at-a-time and simultaneous margins coincide (channel 0 is the fast path)
    overall = _margins_of(loop, 0 if n_in == 1 else None, stable)
    per = [overall if n_in == 1 else _margins_of(loop, j, stable) for j in range(n_in)]
    if stable:
        s_peak, t_peak = sensitivity_peaks(loop, side="input")
        peaks = (s_peak.value_db, t_peak.value_db, s_peak.omega_rad_s, t_peak.omega_rad_s)
    else:
        peaks = (_NAN, _NAN, _NAN, _NAN)
    return LinearAnalysis(
        controller=str(getattr(policy, "name", type(policy).__name__)),
        task=str(_env_base(env).task.name),
        decision_period_s=lin.decision_period_s,
        jacobian_method=lin.jacobian.method,
        stable=stable,
        spectral_radius=radius,
        poles=tuple(complex(p) for p in poles),
        gain_margin_db=overall[0],
        gain_margin_lower_db=overall[1],
        phase_margin_deg=overall[2],
        disk_margin=overall[3],
        disk_gain_margin_db=overall[4],
        disk_phase_margin_deg=overall[5],
        channels=tuple(ChannelMargins(j, *per[j]) for j in range(n_in)),
        peak_sensitivity_db=peaks[0],
        peak_complementary_db=peaks[1],
        peak_sensitivity_rad_s=peaks[2],
        peak_complementary_rad_s=peaks[3],
        equilibrium_error=lin.equilibrium.error,
        saturation=lin.equilibrium.saturation,
        removed_states=lin.removed_states,
        linearization=lin,
    )


# ----------------------------------------------------------------------------- fragility
@dataclass(frozen=True)
class FragilityResult:
    """Stability of the linearised loop under random relative coefficient perturbations.

    Attributes
    ----------
    controller : str
    delta : float
        Relative perturbation size (each coefficient times ``1 + delta * U[-1, 1]``).
    n_samples : int
    seed : int or None
        The seed (None if a Generator was passed).
    perturbed : str
        What was perturbed.
    n_coefficients : int
        Number of perturbed coefficients.
    stable_fraction : float
        Fraction of samples whose linearised loop is stable (a sample without an equilibrium
        counts as unstable).
    worst_spectral_radius : float
        Largest spectral radius over the samples that have an equilibrium.
    nominal_spectral_radius : float
    n_without_equilibrium : int
        Samples (learned agents) whose perturbed loop has no equilibrium near the nominal one.
    """

    controller: str
    delta: float
    n_samples: int
    seed: int | None
    perturbed: str
    n_coefficients: int
    stable_fraction: float
    worst_spectral_radius: float
    nominal_spectral_radius: float
    n_without_equilibrium: int

    def metrics(self) -> dict[str, float]:
        """Flat ``{name: value}`` for a results table."""
        return {
            "fragility_delta": self.delta,
            "fragility_stable_fraction": self.stable_fraction,
            "fragility_worst_spectral_radius": self.worst_spectral_radius,
            "fragility_nominal_spectral_radius": self.nominal_spectral_radius,
        }


def _radius(a: FloatArray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(a)), initial=0.0)) if a.size else 0.0


def _check_fragility_args(delta: float, n_samples: int) -> None:
    if isinstance(delta, bool) or not isinstance(delta, int | float) or not math.isfinite(delta):
        raise TypeError(f"delta must be a finite real number (e.g. 0.01 for 1 %), got {delta!r}")
    if delta < 0:
        raise ValueError(f"delta must be >= 0 (a relative size, e.g. 0.01 for 1 %), got {delta}")
    if isinstance(n_samples, bool) or not isinstance(n_samples, int | np.integer):
        raise TypeError(f"n_samples must be an integer >= 1, got {n_samples!r}")
    if n_samples < 1:
        raise ValueError(f"n_samples must be >= 1 (e.g. 100), got {n_samples}")


Rebuild = Callable[[list[FloatArray]], Any]


def _coefficients(policy: Any) -> tuple[str, list[FloatArray], Rebuild] | None:
    """``(description, arrays, rebuild)`` of a policy's own feedback coefficients, if known."""
    if isinstance(policy, LearnedPolicy):
        lin = [la for la in policy.layers if la.kind == "linear"]

        def agent(arrays: list[FloatArray]) -> Any:
            it = iter(arrays)
            other = copy.copy(policy)
            other.layers = [
                Layer("linear", next(it), next(it)) if la.kind == "linear" else la
                for la in policy.layers
            ]
            return other

        return "network weights and biases", [m for la in lin for m in (la.w, la.b)], agent
    if isinstance(policy, DiscreteLTIPolicy):
        return (
            "realisation entries (A, B, C, D)",
            [policy.a, policy.b, policy.c, policy.d],
            (lambda arrays: _copy_with(policy, dict(zip("abcd", arrays, strict=True)))),
        )
    if isinstance(policy, PIDPolicy):
        g = policy.gains
        return (
            "gains kp, kd, ki",
            [g.kp, g.kd, g.ki],
            (lambda arrays: _copy_with(policy, {"gains": PDGains(*arrays)})),
        )
    if isinstance(policy, ServoLQRPolicy):
        return (
            "state-feedback gain matrix",
            [policy.design.gain],
            (
                lambda arrays: _copy_with(
                    policy, {"design": dataclasses.replace(policy.design, gain=arrays[0])}
                )
            ),
        )
    if isinstance(policy, ComputedTorquePolicy):
        return (
            "gains kp, kv",
            [policy.kp, policy.kv],
            (lambda arrays: _copy_with(policy, {"kp": arrays[0], "kv": arrays[1]})),
        )
    return None


def _copy_with(policy: Any, attributes: dict[str, Any]) -> Any:
    other = copy.copy(policy)
    for key, value in attributes.items():
        setattr(other, key, value)
    return other


def fragility(
    policy: Any,
    env: Any,
    delta: float,
    n_samples: int = 100,
    seed: int | np.random.Generator | None = 0,
    *,
    jacobian: JacobianMethod = "auto",
) -> FragilityResult:
    """Fraction of random relative coefficient perturbations that keep the linear loop stable.

    Parameters
    ----------
    policy : object
        A learned agent (its weights and biases are perturbed), a classical controller (its
        realisation ``A, B, C, D`` or its gains) or any other policy (the non-zero entries of
        its linearised controller matrices).
    env : gymnasium.Env
        An armbench env.
    delta : float
        Relative size: each coefficient is multiplied by ``1 + delta * xi``, ``xi ~ U[-1, 1]``.
    n_samples : int
        Number of perturbed copies (>= 1).
    seed : int, numpy.random.Generator or None
        Seeds the perturbations (same seed, same result).
    jacobian : {"auto", "autograd", "finite-difference"}
        How a learned agent is differentiated.

    Raises
    ------
    TypeError, ValueError
        Bad ``delta`` (negative or not finite) or ``n_samples`` (< 1), or the errors of
        :func:`linearize_loop`.
    """
    _check_fragility_args(delta, n_samples)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    nominal = linearize_loop(policy, env, jacobian=jacobian)
    radii: list[float] = []
    failed = 0
    own = _coefficients(policy)
    if own is not None:  # perturb a copy of the policy, find its equilibrium, re-linearise
        perturbed, arrays, rebuild = own
        n_coef = int(sum(np.count_nonzero(m) for m in arrays))
        for _ in range(n_samples):
            other = rebuild([m * (1.0 + delta * rng.uniform(-1.0, 1.0, m.shape)) for m in arrays])
            try:
                lin = linearize_loop(other, env, jacobian=jacobian, guess=nominal.equilibrium)
            except EquilibriumError:
                failed += 1
                continue
            radii.append(_radius(lin.closed_loop_matrix))
    else:  # an unknown policy: perturb its linearised realisation
        perturbed = "non-zero entries of the linearised controller matrices (A, B, C, D)"
        mats = nominal.controller_matrices
        n_coef = int(sum(np.count_nonzero(m) for m in mats))
        p = nominal.loop.plant
        c = np.asarray(p.C, dtype=np.float64)
        c_fb = c[np.any(c != 0.0, axis=1)]
        for _ in range(n_samples):
            k = tuple(m * (1.0 + delta * rng.uniform(-1.0, 1.0, m.shape)) for m in mats)
            radii.append(_radius(_closed_loop(np.asarray(p.A), np.asarray(p.B), c_fb, k)))
    stable = sum(r < 1.0 for r in radii)
    return FragilityResult(
        controller=str(getattr(policy, "name", type(policy).__name__)),
        delta=float(delta),
        n_samples=int(n_samples),
        seed=None if isinstance(seed, np.random.Generator) else seed,
        perturbed=perturbed,
        n_coefficients=n_coef,
        stable_fraction=stable / n_samples,
        worst_spectral_radius=max(radii, default=_NAN),
        nominal_spectral_radius=_radius(nominal.closed_loop_matrix),
        n_without_equilibrium=failed,
    )


def linear_rows(
    policy: Any,
    env: Any,
    *,
    delta: float = 0.01,
    n_samples: int = 100,
    seed: int = 0,
    jacobian: JacobianMethod = "auto",
) -> list[tuple[str, float]]:
    """``(metric, value)`` rows of :meth:`LinearAnalysis.metrics` and
    :meth:`FragilityResult.metrics` (``delta`` 1 %, 100 samples, seed 0 by default)."""
    rows = linear_analysis(policy, env, jacobian=jacobian).metrics()
    rows.update(fragility(policy, env, delta, n_samples, seed, jacobian=jacobian).metrics())
    return list(rows.items())


__all__ = [
    "ChannelMargins",
    "ClosedLoopLinearization",
    "Equilibrium",
    "EquilibriumError",
    "FragilityResult",
    "LinearAnalysis",
    "find_equilibrium",
    "fragility",
    "linear_analysis",
    "linear_rows",
    "linearize_loop",
]
