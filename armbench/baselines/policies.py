"""Classical controllers as SB3-compatible policies (each wraps a design result and runs it)."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from armbench.baselines.design import PDGains, ServoLQR
from armbench.baselines.protocol import (
    AffineLaw,
    ControllerPolicy,
    FloatArray,
    Measurements,
    ModelLaw,
    ObservationMap,
    selection,
)
from armbench.envs import loop
from armbench.envs.models import ArmModel
from armbench.errors import DesignError


def _saturating(u: FloatArray, u_sat: FloatArray) -> npt.NDArray[np.bool_]:
    """Joints whose command was clipped."""
    return np.asarray(np.abs(u - u_sat) > 1e-12 * np.maximum(1.0, np.abs(u_sat)))


class PIDPolicy(ControllerPolicy):
    """Per-joint PD/PID with optional gravity compensation.

    ``u = g(q) + Kp e + Kd (rd - qd) + Ki z``, ``z`` the integral of ``e`` (forward Euler, i.e.
    the ZOH equivalent ``T/(z - 1)`` of ``1/s``) with conditional integration as anti-windup:
    a joint's integrator is frozen while its input is saturated. Without measured velocities
    (output-feedback envs) the velocity is a first-order filtered difference of the measured
    angle (time constant ``velocity_filter_s``).

    State per env: ``[z (n), q_prev (n), v_est (n), started (1)]``.
    """

    name = "pid"

    def __init__(
        self,
        obs_map: ObservationMap,
        model: ArmModel,
        gains: PDGains,
        gravity_compensation: bool = True,
        velocity_filter_s: float | None = None,
    ) -> None:
        n = obs_map.n_joints
        super().__init__(obs_map, n_states=3 * n + 1)
        self.model = model
        self.gains = gains
        self.gravity_compensation = gravity_compensation
        tau = velocity_filter_s if velocity_filter_s is not None else 5.0 * obs_map.dt
        self.alpha = obs_map.dt / (tau + obs_map.dt)

    def model_law(self) -> ModelLaw:
        """The law in :func:`armbench.envs.loop.model_step`'s form."""
        g = self.gains
        return ModelLaw.build(
            self,
            loop.LAW_PID,
            self.model,
            (g.kp, g.kd, g.ki),
            self.gravity_compensation,
            self.alpha,
        )

    def _velocity(self, m: Measurements, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        n = self.obs_map.n_joints
        if m.qd is not None:
            return m.qd, x[:, 2 * n : 3 * n]
        started = x[:, 3 * n : 3 * n + 1] > 0.5
        raw = np.where(started, (m.q - x[:, n : 2 * n]) / self.dt, 0.0)
        v = x[:, 2 * n : 3 * n] + self.alpha * (raw - x[:, 2 * n : 3 * n])
        return v, v

    def control(self, m: Measurements, state: FloatArray) -> tuple[FloatArray, FloatArray]:
        """PID law on decoded measurements."""
        n = self.obs_map.n_joints
        qd, v_state = self._velocity(m, state)
        z = state[:, :n]
        g = self.gains
        u = g.kp * m.e + g.kd * (m.rd - qd) + g.ki * z
        if self.gravity_compensation:
            u = u + self.model.equilibrium_input(m.q)
        nxt = np.concatenate([z + self.dt * m.e, m.q, v_state, np.ones((m.q.shape[0], 1))], axis=1)
        return u, nxt

    def update_state_after_saturation(
        self, state: FloatArray, state_next: FloatArray, u: FloatArray, u_sat: FloatArray
    ) -> FloatArray:
        """Freeze the integrators of saturated joints."""
        n = self.obs_map.n_joints
        sat = _saturating(u, u_sat)
        state_next[:, :n] = np.where(sat, state[:, :n], state_next[:, :n])
        return state_next


class ComputedTorquePolicy(ControllerPolicy):
    """Computed torque / partitioned control ([CS223A]).

    ``u = Km^-1 (M(q) a + h(q, qd))`` with ``a = rdd + Kv (rd - qd) + Kp e`` and the bias
    ``h = -M(q) qdd(q, qd, u=0)`` (Coriolis, friction, gravity and spring, all from the plant
    model; the disturbance is never part of it). For the single-axis plants this is
    ``f = alpha f' + beta`` with ``alpha = J``. Static law: no state. Needs measured velocities.
    """

    name = "computed-torque"

    def __init__(
        self, obs_map: ObservationMap, model: ArmModel, kp: FloatArray, kv: FloatArray
    ) -> None:
        if not obs_map.has_velocity:
            raise DesignError(
                "computed torque needs measured velocities; build the env with "
                "output_feedback=False (or use 'pid', which estimates them)"
            )
        super().__init__(obs_map, n_states=0)
        self.model = model
        self.kp = np.asarray(kp, dtype=np.float64)
        self.kv = np.asarray(kv, dtype=np.float64)

    def model_law(self) -> ModelLaw:
        """The law in :func:`armbench.envs.loop.model_step`'s form."""
        zero = np.zeros(self.obs_map.n_joints)
        return ModelLaw.build(
            self, loop.LAW_COMPUTED_TORQUE, self.model, (self.kp, self.kv, zero), False
        )

    def control(self, m: Measurements, state: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Model-based law."""
        qd = m.qd if m.qd is not None else np.zeros_like(m.q)
        a = m.rdd + self.kv * (m.rd - qd) + self.kp * m.e
        qdd0 = np.asarray(self.model.forward_dynamics(m.q, qd, np.zeros_like(m.q)), float)
        mass = self.model.mass_matrix(m.q)
        u = np.einsum("bij,bj->bi", mass, a - qdd0) / self.model.actuator_gain
        return u, state


class ServoLQRPolicy(ControllerPolicy):
    """LQR with integral action ([Bhadra]): ``u = u_ff - G [z; s (y - r); s yd]``.

    ``s`` is the design's unit scale (180/pi: degrees for [Bhadra]); ``z`` integrates
    ``s (y - r)`` with forward Euler (the ZOH equivalent of the integrator); the continuous gain
    is applied at the control period. ``u_ff`` is the equilibrium input at the operating point.
    Anti-windup: integrators of saturated inputs' rows are frozen. An optional first-order
    reference prefilter (pole ``prefilter_rad_s``, [Bhadra]'s suggestion) smooths steps.
    State per env: ``[z (n), r_filtered (n), started (1)]``.
    """

    name = "lqr"

    def __init__(
        self,
        obs_map: ObservationMap,
        design: ServoLQR,
        u_ff: FloatArray,
        prefilter_rad_s: float | None = None,
    ) -> None:
        if not obs_map.has_velocity:
            raise DesignError(
                "LQR state feedback needs measured velocities; build the env with "
                "output_feedback=False or use 'lqg-ltr'"
            )
        n = obs_map.n_joints
        super().__init__(obs_map, n_states=2 * n + 1)
        self.design = design
        self.u_ff = np.asarray(u_ff, dtype=np.float64)
        self.prefilter_rad_s = prefilter_rad_s

    def _reference(self, m: Measurements, state: FloatArray) -> tuple[FloatArray, FloatArray]:
        n = self.obs_map.n_joints
        if self.prefilter_rad_s is None:
            return m.r, m.r
        started = state[:, 2 * n : 2 * n + 1] > 0.5
        rf = np.where(started, state[:, n : 2 * n], m.q)  # start from the measured angle
        a = np.exp(-self.prefilter_rad_s * self.dt)
        rf_next = a * rf + (1.0 - a) * m.r
        return rf, rf_next

    def control(self, m: Measurements, state: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Servo LQR law."""
        n = self.obs_map.n_joints
        s = self.design.state_scale
        r, r_next = self._reference(m, state)
        err = s * (m.q - r)  # y - r in design units
        qd = m.qd if m.qd is not None else np.zeros_like(m.q)
        z = state[:, :n]
        xa = np.concatenate([z, err, s * qd], axis=1)
        u = self.u_ff - xa @ self.design.gain.T
        nxt = np.concatenate([z + self.dt * err, r_next, np.ones((m.q.shape[0], 1))], axis=1)
        return u, nxt

    def affine_law(self) -> AffineLaw:
        """The law in observation coordinates, on the same state ``[z, r_filtered, started]``
        (the filter starts from the measured angle: ``E``; ``started`` is 1 after the first
        step: ``x_offset``)."""
        m, n = self.obs_map, self.obs_map.n_joints
        s, g, dt = self.design.state_scale, m.output_gain, self.dt
        dim = len(m.names)
        pick_r, pick_e = selection(m, ("r",)), selection(m, ("e",))
        pick_v = selection(m, ("qd", "yd"))
        nx = self.n_states
        eye, zero, col = np.eye(n), np.zeros((n, n)), np.zeros((n, 1))
        # err = s (q - r) = err_x x + err_o o, with q = (r_y - e_y) / g
        if self.prefilter_rad_s is None:
            err_x = np.zeros((n, nx))
            err_o = -(s / g) * pick_e
            pole = 0.0
            start_rf = np.zeros((n, dim))
        else:
            err_x = np.hstack([zero, -s * eye, col])
            err_o = (s / g) * (pick_r - pick_e)
            pole = float(np.exp(-self.prefilter_rad_s * dt))
            start_rf = (pick_r - pick_e) / g
        gain = self.design.gain
        g_z, g_e, g_v = gain[:, :n], gain[:, n : 2 * n], gain[:, 2 * n : 3 * n]
        keep_z = np.hstack([eye, zero, col])
        a = np.vstack([keep_z + dt * err_x, np.hstack([zero, pole * eye, col]), np.zeros((1, nx))])
        b = np.vstack([dt * err_o, ((1.0 - pole) / g) * pick_r, np.zeros((1, dim))])
        return AffineLaw(
            a=a,
            b=b,
            c=-g_z @ keep_z - g_e @ err_x,
            d=-g_e @ err_o - g_v @ ((s / g) * pick_v),
            u0=self.u_ff.copy(),
            e=np.vstack([np.zeros((n, dim)), start_rf, np.zeros((1, dim))]),
            antiwindup=np.zeros((nx, n)),
            freeze=np.arange(nx) < n,
            u_max=m.u_max.copy(),
            action_divisor=self.action_divisor(),
            x_offset=np.r_[np.zeros(2 * n), 1.0],
        )

    def update_state_after_saturation(
        self, state: FloatArray, state_next: FloatArray, u: FloatArray, u_sat: FloatArray
    ) -> FloatArray:
        """Freeze all integrators of an env whose input saturates (the gain couples joints)."""
        n = self.obs_map.n_joints
        sat = _saturating(u, u_sat).any(axis=1, keepdims=True)
        state_next[:, :n] = np.where(sat, state[:, :n], state_next[:, :n])
        return state_next


class DiscreteLTIPolicy(ControllerPolicy):
    """A discrete-time LTI controller on the tracking error: ``x+ = A x + B e``, ``u = C x + D e``.

    ``e`` is the error in output units (V for ``marques``, rad for the arms); ``u_ff`` a
    constant feedforward (the operating point's equilibrium input). With ``antiwindup_gain``
    ``L`` the controller runs in observer form ``x+ = A x + B e + L (u_sat - u)`` (Åström's
    anti-windup: the controller state tracks the saturated input).
    """

    name = "discrete-lti"

    def __init__(
        self,
        obs_map: ObservationMap,
        a: FloatArray,
        b: FloatArray,
        c: FloatArray,
        d: FloatArray,
        u_ff: FloatArray | None = None,
        antiwindup_gain: FloatArray | None = None,
        error_sign: float = 1.0,
    ) -> None:
        self.a, self.b, self.c, self.d = (np.atleast_2d(np.asarray(v, float)) for v in (a, b, c, d))
        nx = self.a.shape[0]
        n = obs_map.n_joints
        if self.b.shape != (nx, n) or self.c.shape != (n, nx) or self.d.shape != (n, n):
            raise DesignError(
                f"controller realisation must map {n} errors to {n} inputs with {nx} states; got "
                f"B {self.b.shape}, C {self.c.shape}, D {self.d.shape}"
            )
        super().__init__(obs_map, n_states=nx)
        self.u_ff = np.zeros(n) if u_ff is None else np.asarray(u_ff, dtype=np.float64)
        self.antiwindup_gain = antiwindup_gain
        self.error_sign = error_sign
        #: The design result this controller realises (LQG/LTR, loop shaping, mixsyn), if any.
        self.design: Any = None

    def affine_law(self) -> AffineLaw:
        """The realisation in observation coordinates (the error entries picked from ``o``)."""
        n = self.obs_map.n_joints
        pick = self.error_sign * selection(self.obs_map, ("e",))
        aw = self.antiwindup_gain
        return AffineLaw(
            a=self.a,
            b=self.b @ pick,
            c=self.c,
            d=self.d @ pick,
            u0=self.u_ff.copy(),
            e=np.zeros((self.n_states, pick.shape[1])),
            antiwindup=np.zeros((self.n_states, n)) if aw is None else np.asarray(aw, float),
            freeze=np.zeros(self.n_states, dtype=bool),
            u_max=self.obs_map.u_max.copy(),
            action_divisor=self.action_divisor(),
            x_offset=np.zeros(self.n_states),
        )

    def control(self, m: Measurements, state: FloatArray) -> tuple[FloatArray, FloatArray]:
        """One step of the realisation."""
        e = self.error_sign * m.ey
        u = self.u_ff + state @ self.c.T + e @ self.d.T
        return u, state @ self.a.T + e @ self.b.T

    def update_state_after_saturation(
        self, state: FloatArray, state_next: FloatArray, u: FloatArray, u_sat: FloatArray
    ) -> FloatArray:
        """Observer-form anti-windup, if a gain was given."""
        if self.antiwindup_gain is None:
            return state_next
        return state_next + (u_sat - u) @ np.asarray(self.antiwindup_gain).T
