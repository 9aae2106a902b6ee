"""The shipped classical baselines: a builder per name (``armbench.baselines.make`` looks them up).

Each name pairs a builder with its defaults; the builder reads the env's model, operating
point, limits and control period, calls the pure design functions and wraps the result in a
policy. Defaults reproduce the documents' designs where they exist ([CS223A] gains on
``textbook-rr`` and the blocks, [Bhadra]'s LQR on ``bhadra``, the published [Marques]
controller on ``marques``).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Mapping
from typing import Any

import control
import numpy as np

from armbench.baselines.design import (
    critically_damped_gains,
    design_pd,
    design_servo_lqr,
)
from armbench.baselines.hinf import arm_mixsyn
from armbench.baselines.loopshaping import (
    WeightsWarning,
    auto_pd_weights,
    khan_weights,
    loop_shaping_synthesis,
)
from armbench.baselines.lqg import design_lqg_ltr, observer_antiwindup_gain
from armbench.baselines.marques import marques_controller, marques_mixsyn
from armbench.baselines.mpc import MPCOptions
from armbench.baselines.nmpc import NMPCOptions
from armbench.baselines.options import (
    ComputedTorqueOptions,
    LoopShapingOptions,
    LQGLTROptions,
    LQROptions,
    MarquesHinfOptions,
    MixsynOptions,
    PDOptions,
    PIDOptions,
    options_from_kwargs,
    reject_unused,
)
from armbench.baselines.policies import (
    ComputedTorquePolicy,
    DiscreteLTIPolicy,
    PIDPolicy,
    ServoLQRPolicy,
)
from armbench.baselines.protocol import ControllerPolicy, ObservationMap
from armbench.envs.models import ArmModel
from armbench.envs.params import KIND_SINGLE_AXIS, P_FV1, P_FV2, S_B, S_MGL
from armbench.errors import DesignError

#: Default closed-loop natural frequency per plant [rad/s] for the PD/PID and computed torque
#: designs where no document fixes the gains.
DEFAULT_BANDWIDTH = {
    "bhadra": 3.0,
    "khan": 10.0,
    "textbook-rr": 10.0,
    "marques": 10.0,
    "cs223a-block": 3.0,
    "cs223a-block-coulomb": 3.0,
}


def _env_parts(env: Any) -> tuple[ObservationMap, ArmModel, np.ndarray, str]:
    obs_map = ObservationMap.from_env(env)
    base = env.unwrapped
    return obs_map, base.sim.model, np.asarray(base.sim.q_op, dtype=float), base.task.plant


def _viscous_friction(model: ArmModel) -> np.ndarray:
    """Viscous friction per joint [N m s/rad] from the parameters (not the linearisation, whose
    damping also holds the slope of the smoothed Coulomb friction)."""
    p = model.lumped
    return np.array([p[S_B]]) if model.kind == KIND_SINGLE_AXIS else np.array([p[P_FV1], p[P_FV2]])


def _build_pid(env: Any, integral: bool, **kw: Any) -> ControllerPolicy:
    name = "pid" if integral else "pd"
    opts: PDOptions = options_from_kwargs(name, PIDOptions() if integral else PDOptions(), kw)
    obs_map, model, q_op, plant = _env_parts(env)
    n = model.n_joints
    lin = model.linearize(q_op)
    km = model.actuator_gain
    inertia = np.diag(model.mass_matrix(q_op)) / km
    damping = _viscous_friction(model) / km
    has_gravity = model.kind != KIND_SINGLE_AXIS or model.lumped[S_MGL] > 0
    gravity = has_gravity if opts.gravity_compensation is None else opts.gravity_compensation
    gravity = bool(gravity)
    # the linear stiffness the PD must add to: the spring (blocks), or nothing when gravity is
    # compensated (arms); without compensation the gravity Jacobian counts as stiffness
    stiffness = -np.diag(lin.A[n:, :n]) * inertia if not gravity else np.zeros(n)
    if plant.startswith("cs223a-block") and not gravity and opts.omega_n is None:
        default_k = np.full(n, 36.0)  # [CS223A]: closed-loop stiffness 36 -> kp = 11, kv = 4
    else:
        omega_n = DEFAULT_BANDWIDTH[plant] if opts.omega_n is None else opts.omega_n
        default_k = inertia * omega_n**2
    given_k = opts.closed_loop_stiffness
    k_cl = default_k if given_k is None else np.asarray(given_k, dtype=float)
    ti = None
    if isinstance(opts, PIDOptions):
        ti = opts.integral_time_s
        if ti is None:
            ti = 3.0 / math.sqrt(float(np.min(k_cl / inertia)))
    gains = design_pd(
        inertia,
        damping,
        stiffness,
        k_cl,
        zeta=opts.zeta,
        integral_time_s=ti,
        allow_overdamped=True,
    )
    policy = PIDPolicy(
        obs_map,
        model,
        gains,
        gravity_compensation=gravity,
        velocity_filter_s=opts.velocity_filter_s,
    )
    policy.name = name
    return policy


def _build_computed_torque(env: Any, **kw: Any) -> ControllerPolicy:
    opts = options_from_kwargs("computed-torque", ComputedTorqueOptions(), kw)
    obs_map, model, _, plant = _env_parts(env)
    n = model.n_joints
    if (opts.kp is None) != (opts.kv is None):
        raise DesignError("computed-torque needs both kp and kv (or neither: omega_n, zeta)")
    if opts.kp is not None and opts.kv is not None:
        reject_unused("computed-torque", opts, ("omega_n",), "with explicit kp and kv")
        kp = np.broadcast_to(np.asarray(opts.kp, float), (n,)).copy()
        kv = np.broadcast_to(np.asarray(opts.kv, float), (n,)).copy()
    else:
        # [CS223A]: RR wn = (10, 20) rad/s -> Kp = diag(100, 400), Kv = diag(20, 40); the
        # block: stiffness 36 on alpha = 4 -> wn = 3 -> kp' = 9, kv' = 6
        default = (10.0, 20.0) if plant == "textbook-rr" else DEFAULT_BANDWIDTH[plant]
        omega_n = default if opts.omega_n is None else opts.omega_n
        wn = np.broadcast_to(np.asarray(omega_n, float), (n,))
        kp, kv = critically_damped_gains(wn, opts.zeta)
    return ComputedTorquePolicy(obs_map, model, kp, kv)


def _build_lqr(env: Any, **kw: Any) -> ControllerPolicy:
    opts = options_from_kwargs("lqr", LQROptions(), kw)
    obs_map, model, q_op, plant = _env_parts(env)
    n = model.n_joints
    lin = model.linearize(q_op)
    scale, q, r = _lqr_weights(plant, model, obs_map)
    design = design_servo_lqr(
        lin.A[n:, :n],
        lin.B[n:, :],
        q if opts.Q is None else opts.Q,
        r if opts.R is None else opts.R,
        state_scale=scale,
        a22=lin.A[n:, n:],
    )
    u_ff = model.equilibrium_input(q_op)
    return ServoLQRPolicy(obs_map, design, u_ff, prefilter_rad_s=opts.prefilter_rad_s)


def _lqr_weights(
    plant: str, model: ArmModel, obs_map: ObservationMap
) -> tuple[float, np.ndarray, np.ndarray]:
    """The ``lqr`` baseline's design units (per rad) and weights on ``(z, y, yd)`` and ``u``."""
    n = model.n_joints
    if plant == "bhadra":  # [Bhadra]: degree units, Q = diag(1,1,1,1,0,0), R = 1e-4 I
        return 180.0 / math.pi, np.diag([1.0, 1.0, 1.0, 1.0, 0.0, 0.0]), 1e-4 * np.eye(2)
    # Bryson-style weights in rad (V for marques): 0.01 units of error, 10 % of u_max
    q = np.diag(np.concatenate([np.full(n, 1e3), np.full(n, 1e4), np.full(n, 1.0)]))
    return model.output_gain, q, np.diag(1.0 / (0.1 * obs_map.u_max) ** 2)


#: MPC horizon per plant [control periods]: about a tenth of the closed loop's settling time
#: and long enough for the limits to bind inside it (0.2 s on ``khan``'s 2 s move, 0.3 s on
#: ``bhadra``'s 3 s settling, 40 ms at ``marques``'s 1 ms period).
MPC_HORIZON = {"bhadra": 30, "khan": 20, "textbook-rr": 20, "marques": 40}


def _linear_mpc(env: Any, name: str, horizon: int, q: Any, r: Any) -> tuple[Any, ...]:
    """The linear MPC design of ``env`` (also the NMPC's weights, limits and fallback)."""
    from armbench.baselines.mpc import design_mpc, discrete_servo_model

    obs_map, model, q_op, plant = _env_parts(env)
    if plant not in MPC_HORIZON:
        raise DesignError(
            f"{name} applies to the two-link arms and marques, not to {plant!r}; use 'lqr' there"
        )
    n = model.n_joints
    lin = model.linearize(q_op)
    scale, q_lqr, r_lqr = _lqr_weights(plant, model, obs_map)
    q = q_lqr if q is None else np.asarray(q, dtype=float)
    r = r_lqr if r is None else np.asarray(r, dtype=float)
    a, b = discrete_servo_model(lin.A[n:, :n], lin.B[n:, :], obs_map.dt, scale, lin.A[n:, n:])
    u_ff = model.equilibrium_input(q_op)
    problem = design_mpc(a, b, q, r, -obs_map.u_max - u_ff, obs_map.u_max - u_ff, horizon)
    return obs_map, model, problem, u_ff, scale


def _build_mpc(env: Any, **kw: Any) -> ControllerPolicy:
    from armbench.baselines.mpc import MPCPolicy

    plant = env.unwrapped.task.plant
    opts = options_from_kwargs("mpc", MPCOptions(horizon=MPC_HORIZON.get(plant, 20)), kw)
    obs_map, _, problem, u_ff, scale = _linear_mpc(env, "mpc", opts.horizon, opts.q, opts.r)
    return MPCPolicy(obs_map, problem, u_ff, scale, opts)


#: NMPC horizon per plant [control periods] (each IPOPT solve grows with it): 0.1 s on the
#: 10 ms arms, 20 ms on ``marques``.
NMPC_HORIZON = {"bhadra": 10, "khan": 10, "textbook-rr": 10, "marques": 20}


def _build_nmpc(env: Any, **kw: Any) -> ControllerPolicy:
    from armbench.baselines.nmpc import NMPCPolicy

    plant = env.unwrapped.task.plant
    opts = options_from_kwargs("nmpc", NMPCOptions(horizon=NMPC_HORIZON.get(plant, 10)), kw)
    obs_map, model, problem, u_ff, scale = _linear_mpc(env, "nmpc", opts.horizon, None, None)
    substeps = int(env.unwrapped.task.substeps)
    return NMPCPolicy(obs_map, problem, u_ff, scale, model, substeps, opts)


def _build_marques_hinf(env: Any, **kw: Any) -> ControllerPolicy:
    opts = options_from_kwargs("marques-hinf", MarquesHinfOptions(), kw)
    obs_map, model, q_op, plant = _env_parts(env)
    if plant != "marques":
        raise DesignError(
            f"marques-hinf is the published controller of the marques arm, not of {plant!r}"
        )
    ctrl = marques_controller(
        opts.variant,
        dt=obs_map.dt,
        numerator_scale=opts.numerator_scale,
        denominator_scale=opts.denominator_scale,
    )
    a, b, c, d = ctrl.realisation()
    policy = DiscreteLTIPolicy(obs_map, a, b, c, d, u_ff=model.equilibrium_input(q_op))
    policy.name = f"marques-hinf ({opts.variant})"
    return policy


def _design_scale(plant: str) -> float:
    """Units of the design per unit of the measured output ([Bhadra]: degrees per rad)."""
    return 180.0 / math.pi if plant == "bhadra" else 1.0


def lti_policy_from_continuous(
    obs_map: ObservationMap,
    controller: control.StateSpace,
    scale: float,
    u_ff: np.ndarray,
    name: str,
    antiwindup: bool = True,
) -> DiscreteLTIPolicy:
    """Tustin-discretise a continuous controller (design units -> input) for the env's period.

    ``scale`` converts the measured error (rad, or V) into the design's units.
    """
    kd = control.c2d(controller, obs_map.dt, method="tustin")
    a, b, c, d = (np.asarray(m, dtype=float) for m in (kd.A, kd.B, kd.C, kd.D))
    gain = observer_antiwindup_gain(a, c) if antiwindup else None
    policy = DiscreteLTIPolicy(obs_map, a, b * scale, c, d * scale, u_ff=u_ff, antiwindup_gain=gain)
    policy.name = name
    return policy


#: LQG/LTR bandwidth parameter ``mu`` per plant (target crossover near ``1 / sqrt(mu)`` rad/s in
#: the design's units). [Bhadra]'s 0.1 on its arm, the blocks and ``marques``; 1e-3 on ``khan``
#: and ``textbook-rr``, where at 0.1 the loops are too slow to finish their moves or reject
#: their disturbances. On ``marques`` every value from 0.1 to 1e-4 passes the inverted steps and
#: the 60 s hold (2 seeds), and only 0.1 passes the 1 V hanging step: LTR cancels the lightly
#: damped hanging poles (-1.46 +- 8.39j), so larger hanging-region moves fail at every ``mu``.
LQG_LTR_MU = {
    "bhadra": 0.1,
    "khan": 1e-3,
    "textbook-rr": 1e-3,
    "marques": 0.1,
    "cs223a-block": 0.1,
    "cs223a-block-coulomb": 0.1,
}


def _build_lqg_ltr(env: Any, **kw: Any) -> ControllerPolicy:
    opts = options_from_kwargs("lqg-ltr", LQGLTROptions(), kw)
    obs_map, model, q_op, plant = _env_parts(env)
    mu = LQG_LTR_MU[plant] if opts.mu is None else opts.mu
    scale = _design_scale(plant)
    lin = model.linearize(q_op)
    # design units: [Bhadra] rescales states and outputs to degrees (A unchanged, B and C scaled)
    design_plant = control.ss(lin.A, lin.B * scale, lin.C, lin.D)
    design = design_lqg_ltr(design_plant, mu=mu, rho=opts.rho, shift=opts.shift)
    policy = lti_policy_from_continuous(
        obs_map, design.controller, scale, model.equilibrium_input(q_op), "lqg-ltr"
    )
    policy.design = design
    return policy


#: Loop-shaping crossover [rad/s] of the PI weights used where no document gives weights.
#: ``marques`` and ``textbook-rr``: 40 rad/s (measured on the 1 and 2 V steps and the RR hold:
#: at 5-10 rad/s the hanging-pose design lets the 2 V step fall over the top and the RR arm
#: drifts 0.06 rad under its 2/4 N m disturbance; at 40 rad/s both settle well inside the band).
LOOPSHAPING_CROSSOVER = {
    "bhadra": 5.0,
    "textbook-rr": 40.0,
    "marques": 40.0,
    "cs223a-block": 5.0,
    "cs223a-block-coulomb": 5.0,
}


def pi_weights(plant: control.StateSpace, crossover_rad_s: float) -> control.StateSpace:
    """Diagonal PI pre-compensator ``W1 = k (s + wc/5) / s`` that puts the shaped plant's
    crossover near ``wc`` (``k`` the inverse geometric-mean gain of the plant at ``wc``)."""
    resp = np.atleast_2d(np.asarray(plant(1j * crossover_rad_s)))
    sv = np.linalg.svd(resp, compute_uv=False)
    k = 1.0 / math.sqrt(float(sv.max() * sv.min()))
    s = control.tf("s")
    w = control.ss(k * (s + crossover_rad_s / 5.0) / s)
    return control.append(*[w] * plant.ninputs) if plant.ninputs > 1 else w


def _build_loopshaping(env: Any, **kw: Any) -> ControllerPolicy:
    name = "hinf-loopshaping"
    opts = options_from_kwargs(name, LoopShapingOptions(), kw)
    obs_map, model, q_op, plant = _env_parts(env)
    lin = model.linearize(q_op)
    auto_pd = ("zeta", "min_bandwidth")
    if opts.weights == "auto-pd":  # [Khan]'s automatic PD selection
        reject_unused(name, opts, ("crossover_rad_s",), "to weights='auto-pd'")
        w1, w2, _ = auto_pd_weights(
            lin,
            zeta=0.01 if opts.zeta is None else opts.zeta,
            min_bandwidth=5.0 if opts.min_bandwidth is None else opts.min_bandwidth,
        )
    elif opts.weights == "default" and plant == "khan":
        reject_unused(name, opts, ("crossover_rad_s", *auto_pd), "to [Khan]'s weights")
        w1, w2 = khan_weights()
    elif opts.weights == "default":
        reject_unused(name, opts, auto_pd, "to weights='default' (only to 'auto-pd')")
        crossover = opts.crossover_rad_s
        w1 = pi_weights(lin, LOOPSHAPING_CROSSOVER[plant] if crossover is None else crossover)
        w2 = None
    else:
        raise DesignError(f"{name} weights must be 'default' or 'auto-pd', got {opts.weights!r}")
    with warnings.catch_warnings():  # the design records weights_ok; the policy carries it
        warnings.simplefilter("ignore", WeightsWarning)
        design = loop_shaping_synthesis(lin, w1, w2, gamma_factor=opts.gamma_factor)
    policy = lti_policy_from_continuous(
        obs_map, design.controller, 1.0, model.equilibrium_input(q_op), "hinf-loopshaping"
    )
    policy.design = design
    return policy


#: Mixed-sensitivity bandwidth [rad/s] of the armbench designs (no document gives one).
MIXSYN_BANDWIDTH = {
    "bhadra": 5.0,
    "khan": 5.0,
    "textbook-rr": 5.0,
    "cs223a-block": 5.0,
    "cs223a-block-coulomb": 5.0,
}


def _build_mixsyn(env: Any, **kw: Any) -> ControllerPolicy:
    name = "hinf-mixsyn"
    opts = options_from_kwargs(name, MixsynOptions(), kw)
    obs_map, model, q_op, plant = _env_parts(env)
    arm_only = ("bandwidth_rad_s", "effort", "peak", "steady_state", "W3", "pole_shift")
    if plant == "marques":  # [Marques]'s specifications, designed on the hanging model
        reject_unused(name, opts, arm_only, "to marques ([Marques]'s weights; use weights=)")
        design = marques_mixsyn(
            weights=opts.weights, gamma_factor=opts.gamma_factor, timeout_s=opts.timeout_s
        )
    else:
        reject_unused(name, opts, ("weights",), f"to {plant!r} (only to marques)")
        lin = model.linearize(q_op)
        bandwidth = opts.bandwidth_rad_s
        effort = opts.effort
        design = arm_mixsyn(
            lin,
            MIXSYN_BANDWIDTH[plant] if bandwidth is None else bandwidth,
            peak=2.0 if opts.peak is None else opts.peak,
            steady_state=1e-3 if opts.steady_state is None else opts.steady_state,
            effort=(1e-3 if plant == "bhadra" else 0.01) if effort is None else effort,
            W3=opts.W3,
            pole_shift=opts.pole_shift,
            gamma_factor=opts.gamma_factor,
            timeout_s=opts.timeout_s,
        )
    policy = lti_policy_from_continuous(
        obs_map, design.K, 1.0, model.equilibrium_input(q_op), "hinf-mixsyn"
    )
    policy.design = design
    return policy


BUILDERS: dict[str, Callable[..., ControllerPolicy]] = {
    "pd": lambda env, **kw: _build_pid(env, integral=False, **kw),
    "pid": lambda env, **kw: _build_pid(env, integral=True, **kw),
    "computed-torque": _build_computed_torque,
    "lqr": _build_lqr,
    "marques-hinf": _build_marques_hinf,
    "lqg-ltr": _build_lqg_ltr,
    "hinf-loopshaping": _build_loopshaping,
    "hinf-mixsyn": _build_mixsyn,
    "mpc": _build_mpc,
    "nmpc": _build_nmpc,
}

#: The typed design options of each shipped baseline: ``make(name, env, **options)`` fills one
#: by keyword; ``help(OPTIONS[name])`` documents them.
OPTIONS: dict[str, type] = {
    "pd": PDOptions,
    "pid": PIDOptions,
    "computed-torque": ComputedTorqueOptions,
    "lqr": LQROptions,
    "marques-hinf": MarquesHinfOptions,
    "lqg-ltr": LQGLTROptions,
    "hinf-loopshaping": LoopShapingOptions,
    "hinf-mixsyn": MixsynOptions,
    "mpc": MPCOptions,
    "nmpc": NMPCOptions,
}

#: The per-plant default tables the options' documentation refers to (``registry.NAME``),
#: by name: what ``armbench design NAME --help`` prints next to the options.
PLANT_DEFAULTS: dict[str, Mapping[str, Any]] = {
    "DEFAULT_BANDWIDTH": DEFAULT_BANDWIDTH,
    "LQG_LTR_MU": LQG_LTR_MU,
    "LOOPSHAPING_CROSSOVER": LOOPSHAPING_CROSSOVER,
    "MIXSYN_BANDWIDTH": MIXSYN_BANDWIDTH,
}

#: Shipped baselines the main job runs only when named in ``--controllers`` (``nmpc`` solves
#: a nonlinear program per step: 10-20 ms, several minutes on the quick suite).
OPT_IN: tuple[str, ...] = ("nmpc",)

#: Where a shipped baseline applies (absent: every task); see ``catalog.applies``.
BUILTIN_APPLIES_TO: dict[str, tuple[str, ...]] = {
    "marques-hinf": ("marques",),
    "mpc": ("two-link", "marques"),
    "nmpc": ("two-link", "marques"),
}
