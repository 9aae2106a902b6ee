"""The linearised closed loop of any policy, learned or classical, on an armbench env.

:func:`linearize_loop` builds it; :mod:`armbench.evaluate.linear.analysis` computes its margins,
sensitivity peaks and poles, :mod:`armbench.evaluate.linear.fragility` its coefficient fragility.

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
* *controller*: the policy's map ``(o, c) -> (u, c+)`` (:mod:`armbench.evaluate.linear.jacobian`),
  differentiated by the chain rule through the network (learned agents; torch autograd on
  request) or central finite differences (any policy).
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

The fragility test is described in :mod:`armbench.evaluate.linear.fragility`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np
import numpy.typing as npt
import scipy.linalg

from armbench.analysis.loops import Loop, make_loop
from armbench.evaluate.linear.equilibrium import (
    Equilibrium,
    EquilibriumError,
    ObservationEntries,
    find_equilibrium,
)
from armbench.evaluate.linear.jacobian import (
    ControllerJacobian,
    JacobianMethod,
    controller_jacobian,
    env_base,
    policy_map,
)

FloatArray = npt.NDArray[np.float64]

#: The loop :func:`linearize_loop` builds, as reports name it (with its sample time)
EVALUATOR_LOOP = (
    "the evaluator's loop: ZOH plant and the controller as it runs, linearised about the "
    "closed loop's equilibrium (armbench.evaluate.linear.closedloop.linearize_loop)"
)


# ----------------------------------------------------------------------------- plant
def _lifted_plant(
    base: Any, q: FloatArray, steps: int, obs: ObservationEntries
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
        return closed_loop_matrix(np.asarray(p.A), np.asarray(p.B), c_fb, self.controller_matrices)


def closed_loop_matrix(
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


class LiftedPlants:
    """The lifted plants of one env (:func:`linearize_loop`'s plant step), kept by the exact
    bytes of the equilibrium ``q*`` and the decision steps: the perturbed copies of a classical
    controller in a fragility test share the nominal one's ``q* = q_op`` bit for bit, so their
    plant is discretised once (an agent's equilibria differ, and are discretised each).

    Parameters
    ----------
    env : gymnasium.Env
        The armbench env the plants are of (its observation layout is read once).
    """

    def __init__(self, env: Any) -> None:
        self._base = env_base(env)
        self._obs = ObservationEntries.from_env(self._base)
        self._memo: dict[tuple[bytes, int], tuple[FloatArray, FloatArray]] = {}

    @property
    def obs(self) -> ObservationEntries:
        """The env's observation entries (read once)."""
        return self._obs

    def lifted(self, base: Any, q: FloatArray, steps: int) -> tuple[FloatArray, FloatArray]:
        """The lifted plant's ``(A, B)`` at ``q`` over ``steps`` env steps per decision,
        computed once per ``(q, steps)``; the arrays are shared and read-only.

        Parameters
        ----------
        base : armbench env (unwrapped)
            Must be the env these plants are of.
        q : (n,) array
            Equilibrium positions [rad or m].
        steps : int
            Env steps per controller decision.

        Raises
        ------
        ValueError
            ``base`` is not the env these plants are of.
        """
        if base is not self._base:
            raise ValueError("LiftedPlants is for one env; make one per env")
        key = (np.ascontiguousarray(q, dtype=np.float64).tobytes(), int(steps))
        if key not in self._memo:
            a, b = _lifted_plant(base, q, steps, self._obs)
            a.setflags(write=False)
            b.setflags(write=False)
            self._memo[key] = (a, b)
        return self._memo[key]


@dataclass(frozen=True)
class _LoopParts:
    """What :func:`linearize_loop` computes before it builds the state-space objects."""

    base: Any
    obs: ObservationEntries
    n_states: int
    decision_steps: int
    eq: Equilibrium
    jac: ControllerJacobian
    ap: FloatArray
    bp: FloatArray
    cp: FloatArray
    fb: npt.NDArray[np.bool_]
    keep_z: npt.NDArray[np.bool_]
    keep_c: npt.NDArray[np.bool_]
    k: tuple[FloatArray, FloatArray, FloatArray, FloatArray]  # (A, B, C, D) on the fb entries


def _loop_parts(
    policy: Any,
    env: Any,
    jacobian: JacobianMethod,
    guess: Equilibrium | None,
    plants: LiftedPlants | None,
) -> _LoopParts:
    base = env_base(env)
    if jacobian not in ("auto", "analytic", "autograd", "finite-difference"):
        raise ValueError(
            "jacobian method must be 'auto', 'analytic', 'autograd' or 'finite-difference', "
            f"got {jacobian!r}"
        )
    pmap = policy_map(policy, env)
    obs = ObservationEntries.from_env(base) if plants is None else plants.obs
    eq = find_equilibrium(pmap, env, guess)
    jac = controller_jacobian(pmap, env, eq.observation, eq.controller_state, method=jacobian)
    n, nz = base.sim.n, len(obs.integral_joints)
    q = np.asarray(eq.q)
    if plants is None:
        ap, bp = _lifted_plant(base, q, pmap.decision_steps, obs)
    else:
        ap, bp = plants.lifted(base, q, pmap.decision_steps)
    _, cp = obs.evaluate(q, np.zeros(n), np.zeros(n), np.asarray(eq.integral))
    keep_z, keep_c = _influencing(jac, cp[:, 2 * n :], nz)
    keep_p = np.concatenate([np.ones(2 * n, bool), keep_z])
    ap, bp, cp = ap[np.ix_(keep_p, keep_p)], bp[keep_p], cp[:, keep_p]
    fb = np.any(cp != 0.0, axis=1)
    ka = jac.dc_dc[np.ix_(keep_c, keep_c)]
    kb, kc, kd = jac.dc_do[keep_c][:, fb], jac.du_dc[:, keep_c], jac.du_do[:, fb]
    return _LoopParts(
        base, obs, pmap.n_states, pmap.decision_steps, eq, jac, ap, bp, cp, fb, keep_z, keep_c,
        (ka, kb, kc, kd),
    )  # fmt: skip


def linearize_loop(
    policy: Any,
    env: Any,
    *,
    jacobian: JacobianMethod = "auto",
    guess: Equilibrium | None = None,
    plants: LiftedPlants | None = None,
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
    jacobian : {"auto", "analytic", "autograd", "finite-difference"}
        How the policy is differentiated.
    guess : Equilibrium, optional
        Start of the equilibrium search (default: the operating point, see
        :func:`find_equilibrium`).
    plants : LiftedPlants, optional
        Lifted plants of ``env`` to reuse (and add to); the same numbers as without.

    Raises
    ------
    TypeError, ValueError
        Not an armbench env, not a policy, a policy built for another env, a bad method.
    EquilibriumError
        The policy has no equilibrium near the operating point.
    """
    parts = _loop_parts(policy, env, jacobian, guess, plants)
    base, obs, fb = parts.base, parts.obs, parts.fb
    ap, bp, cp = parts.ap, parts.bp, parts.cp
    ka, kb, kc, kd = parts.k
    n, nz = base.sim.n, len(obs.integral_joints)
    period = parts.decision_steps * float(base.task.dt)
    plant = control.ss(ap, bp, cp, np.zeros((cp.shape[0], bp.shape[1])), period)
    # controller from e = -o (the toolkit's convention) to u; only the feedback entries matter
    kb_full = np.zeros((ka.shape[0], cp.shape[0]))
    kd_full = np.zeros((kd.shape[0], cp.shape[0]))
    kb_full[:, fb], kd_full[:, fb] = kb, kd
    ctrl = control.ss(ka, -kb_full, kc, -kd_full, period)
    jn = [str(j + 1) for j in range(n)]
    z_names = [f"ie{obs.integral_joints[k] + 1}" for k in range(nz)]
    c_names = [f"c{i + 1}" for i in range(parts.n_states)]
    keep_z, keep_c = parts.keep_z, parts.keep_c
    removed = [nm for nm, k in zip(z_names, keep_z, strict=True) if not k]
    removed += [nm for nm, k in zip(c_names, keep_c, strict=True) if not k]
    return ClosedLoopLinearization(
        loop=make_loop(plant, ctrl),
        equilibrium=parts.eq,
        jacobian=parts.jac,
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


def linearized_state_matrix(
    policy: Any,
    env: Any,
    *,
    jacobian: JacobianMethod = "auto",
    guess: Equilibrium | None = None,
    plants: LiftedPlants | None = None,
) -> FloatArray:
    """``linearize_loop(...).closed_loop_matrix``, the same numbers, without building the
    loop's state-space objects (what a fragility test needs of each perturbed copy).

    Raises
    ------
    The errors of :func:`linearize_loop`.
    """
    parts = _loop_parts(policy, env, jacobian, guess, plants)
    return closed_loop_matrix(parts.ap, parts.bp, parts.cp[parts.fb], parts.k)


__all__ = [
    "ClosedLoopLinearization",
    "Equilibrium",
    "EquilibriumError",
    "LiftedPlants",
    "find_equilibrium",
    "linearize_loop",
    "linearized_state_matrix",
]
