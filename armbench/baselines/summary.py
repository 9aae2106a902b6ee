"""Linear loops of the designed baselines and the design summary printed by ``armbench design``.

:func:`linear_loop` builds the python-control loop a baseline forms with its plant's
linearisation at the operating point, in the convention of :mod:`armbench.analysis.loops`
(``u = K (r - y)``). State-feedback designs are analysed with the full state as the plant's
output (so the loop broken at the plant input is the meaningful one); output-feedback designs
(the LTI controllers) with the ZOH-discretised plant and the controller exactly as it runs.
"""

from __future__ import annotations

import math
from typing import Any

import control
import numpy as np

from armbench.analysis.loops import Loop, make_loop, margins, pole_info
from armbench.baselines.policies import (
    ComputedTorquePolicy,
    DiscreteLTIPolicy,
    PIDPolicy,
    ServoLQRPolicy,
)
from armbench.baselines.protocol import ControllerPolicy
from armbench.envs.models import ArmModel
from armbench.errors import DesignError


def _state_plant(model: ArmModel, q_op: np.ndarray, compensate_gravity: bool) -> control.StateSpace:
    lin = model.linearize(q_op)
    a = np.array(lin.A)
    n = model.n_joints
    if compensate_gravity:  # u = u_eq(q) + ... cancels the gravity (and spring) Jacobian
        a[n:, :n] = 0.0
    return control.ss(a, lin.B, np.eye(2 * n), np.zeros((2 * n, n)))


def linear_loop(policy: ControllerPolicy, env: Any) -> Loop:
    """The baseline's linear loop at its env's operating point."""
    base = env.unwrapped
    model: ArmModel = base.sim.model
    q_op = np.asarray(base.sim.q_op, dtype=float)
    n = model.n_joints
    if isinstance(policy, PIDPolicy):
        g = policy.gains
        plant = _state_plant(model, q_op, policy.gravity_compensation)
        s = control.tf("s")
        rows = []
        for j in range(n):  # u_j = -(Kp + Ki/s) q_j - Kd qd_j  (regulation, r = 0)
            pi = control.ss(g.kp[j] + g.ki[j] / s) if g.ki[j] else control.ss([], [], [], g.kp[j])
            sel_q = np.eye(2 * n)[j : j + 1]
            sel_v = np.eye(2 * n)[n + j : n + j + 1]
            rows.append(
                pi * control.ss([], [], [], sel_q) + control.ss([], [], [], g.kd[j] * sel_v)
            )
        ctrl = control.ss(rows[0]) if n == 1 else control.append(*rows)
        if n > 1:  # append stacks inputs; sum the state copies back to one (2n)-input map
            ctrl = ctrl * control.ss([], [], [], np.vstack([np.eye(2 * n)] * n))
        return make_loop(plant, ctrl)
    if isinstance(policy, ComputedTorquePolicy):
        lin = model.linearize(q_op)
        mass = model.mass_matrix(q_op) / model.actuator_gain
        a21, a22 = lin.A[n:, :n], lin.A[n:, n:]
        gain = mass @ np.hstack([np.diag(policy.kp) + a21, np.diag(policy.kv) + a22])
        return make_loop(_state_plant(model, q_op, False), gain)
    if isinstance(policy, ServoLQRPolicy):
        d = policy.design
        plant = control.ss(d.a_aug, d.b_aug, np.eye(d.a_aug.shape[0]), np.zeros(d.b_aug.shape))
        return make_loop(plant, d.gain)
    if isinstance(policy, DiscreteLTIPolicy):
        lin = model.linearize(q_op)
        plant = control.c2d(lin, policy.dt, method="zoh")
        ctrl = control.ss(policy.a, policy.b, policy.c, policy.d, policy.dt)
        return make_loop(plant, ctrl * policy.error_sign)
    raise DesignError(f"no linear loop is defined for {type(policy).__name__}")


def _poles_s(loop: Loop) -> np.ndarray:
    poles = pole_info(loop).poles
    return np.log(poles.astype(complex)) / loop.dt if loop.dt else poles


def _pairs(values: np.ndarray) -> list[list[float]]:
    return [[float(v.real), float(v.imag)] for v in np.sort_complex(np.asarray(values, complex))]


def _finite(x: float) -> float | str:
    return float(x) if math.isfinite(x) else ("inf" if x > 0 else "-inf")


def _gain_entry(policy: ControllerPolicy) -> dict[str, Any]:
    if isinstance(policy, ServoLQRPolicy):
        unit = "deg" if math.isclose(policy.design.state_scale, 180 / math.pi) else "rad (or V)"
        return {
            "matrix": policy.design.gain.tolist(),
            "units": f"input per [z ({unit} s), y - r ({unit}), yd ({unit}/s)]",
            "law": "u = u_ff - G [z; y - r; yd]",
        }
    if isinstance(policy, PIDPolicy):
        g = policy.gains
        return {
            "kp": g.kp.tolist(),
            "kd": g.kd.tolist(),
            "ki": g.ki.tolist(),
            "units": "kp: input/rad, kd: input s/rad, ki: input/(rad s)",
            "gravity_compensation": policy.gravity_compensation,
        }
    if isinstance(policy, ComputedTorquePolicy):
        return {
            "kp": policy.kp.tolist(),
            "kv": policy.kv.tolist(),
            "units": "kp: 1/s^2, kv: 1/s (unit-mass servo)",
        }
    if isinstance(policy, DiscreteLTIPolicy):
        return {
            "realisation": {k: np.asarray(getattr(policy, k)).tolist() for k in "abcd"},
            "sample_time_s": policy.dt,
            "units": "discrete state space from the tracking error (rad, V) to the input",
        }
    return {}


#: where the loop of :func:`linear_loop` comes from (named in every summary)
DESIGN_LOOP = "the design's loop (armbench.baselines.summary.linear_loop)"


def loop_name(loop: Loop, origin: str) -> str:
    """``continuous-time`` or ``discrete-time at T = ... s``, and where the loop comes from."""
    time_base = f"discrete-time at T = {loop.dt:g} s" if loop.dt else "continuous-time"
    return f"{time_base}, {origin}"


def design_summary(
    policy: ControllerPolicy, env: Any, loop: Loop | None = None, origin: str = DESIGN_LOOP
) -> dict[str, Any]:
    """Gains or realisation, closed-loop poles, margins (and ε/γ, target poles) as plain data.

    The margins and poles are those of ``loop`` (default: :func:`linear_loop`, the design's
    own loop); ``origin`` says where a given loop comes from. The summary's ``loop`` entry
    names it (continuous-time, or discrete-time at its sample time).
    """
    if loop is None:
        loop = linear_loop(policy, env)
    out: dict[str, Any] = {
        "controller": policy.name,
        "loop": loop_name(loop, origin),
        "plant": env.unwrapped.task.plant,
        "task": env.unwrapped.task.name,
        "control_period_s": policy.dt,
        "gain": _gain_entry(policy),
        "closed_loop_poles": _pairs(_poles_s(loop)),
    }
    if loop.dt:
        out["closed_loop_poles_z"] = _pairs(pole_info(loop).poles)
    chans = []
    for ch in [*range(loop.plant.ninputs), None]:
        m = margins(loop, channel=ch, side="input")
        chans.append(
            {
                "channel": "all" if ch is None else ch,
                "gain_margin_db": _finite(m.gain_margin_db),
                "gain_margin_lower_db": _finite(m.gain_margin_lower_db),
                "phase_margin_deg": _finite(m.phase_margin_deg),
                "disk_margin": _finite(m.disk_margin),
                "disk_gain_margin_db": _finite(m.disk_gain_margin_db),
                "disk_phase_margin_deg": _finite(m.disk_phase_margin_deg),
            }
        )
    out["margins_at_plant_input"] = chans
    design = getattr(policy, "design", None)
    if design is not None and hasattr(design, "target_poles"):
        out["target_poles"] = _pairs(design.target_poles)
        out["mu"] = design.mu
    if design is not None and hasattr(design, "gamma") and not hasattr(design, "gamma_min"):
        out["gamma"] = float(design.gamma)  # mixed sensitivity: the achieved H-infinity norm
    if design is not None and hasattr(design, "gamma_min"):
        out["gamma_min"] = float(design.gamma_min)
        out["epsilon_max"] = float(design.epsilon_max)
        out["gamma"] = float(design.gamma)
        out["weights_ok"] = bool(design.weights_ok)
    return out
