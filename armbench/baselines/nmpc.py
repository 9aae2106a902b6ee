"""Nonlinear MPC on the plant model itself: multiple shooting with casadi and its IPOPT.

The prediction model is one control period of the nominal plant as the simulation integrates
it (:meth:`armbench.envs.models.ArmModel.step_expression`: the kernels' own RK4 source run on
casadi symbols), with the servo LQR's forward-Euler integrator of the tracking error for
offset-free tracking; the actuator limits are bounds; the stage weights are the ``lqr``
baseline's and the terminal weight the discrete Riccati solution of the linear MPC's model
(:func:`armbench.baselines.mpc.design_mpc`). Each step warm-starts IPOPT from the previous
solution shifted by one period. Failures fall back like :class:`~armbench.baselines.mpc.MPCPolicy`
(its subclass): the shifted previous plan, then the discrete LQR.
"""

from __future__ import annotations

import importlib
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from armbench.baselines.mpc import MPCOptions, MPCPolicy, MPCProblem
from armbench.baselines.protocol import FloatArray, Measurements, ObservationMap
from armbench.envs.models import ArmModel
from armbench.errors import DesignError


@dataclass(frozen=True)
class NMPCOptions:
    """Options of the nonlinear MPC.

    Attributes
    ----------
    horizon : int
        Prediction horizon N in control periods.
    max_iter : int
        IPOPT's iteration limit per solve (reaching it counts as a solver failure).
    tol : float
        IPOPT's convergence tolerance.
    preview : bool
        Track the reference extrapolated from the observation's ``r, rd, rdd``.
    warm_start : bool
        Start IPOPT from the previous solution shifted by one period.
    """

    horizon: int = 10
    max_iter: int = 100
    tol: float = 1e-8
    preview: bool = True
    warm_start: bool = True

    def __post_init__(self) -> None:
        for name in ("horizon", "max_iter"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise DesignError(f"NMPC {name} must be an integer >= 1, got {v!r}")
        if not float(self.tol) > 0.0:
            raise DesignError(f"NMPC tol must be > 0, got {self.tol!r}")


def import_casadi() -> Any:
    """The ``casadi`` module, or ``DependencyNotInstalled`` naming the extra."""
    from gymnasium.error import DependencyNotInstalled

    try:
        return importlib.import_module("casadi")
    except ImportError as e:
        raise DependencyNotInstalled(
            "the nmpc controller needs casadi, which is not installed; run "
            '`pip install "armbench[mpc]"`'
        ) from e


def nmpc_solver(
    model: ArmModel,
    dt: float,
    substeps: int,
    problem: MPCProblem,
    state_scale: float,
    options: NMPCOptions,
) -> Any:
    """The casadi/IPOPT multiple-shooting NLP for ``model``.

    Decision variables ``w = (X_0, U_0, X_1, U_1, ..., X_N)`` with ``X = (z, s q, s qd)``
    (design units, absolute angles) and ``U`` the input's deviation from the operating point's
    equilibrium input; parameters ``p = (X_now, s r_1 .. s r_N, s rd_1 .. s rd_N, u_ff)``.
    Constraints: ``X_0 = X_now`` and ``X_{k+1} = F(X_k, U_k)`` (one simulated period), the
    integrator ``z+ = z + T s (q - r_k)``; bounds ``problem.u_lower <= U <= problem.u_upper``.
    Cost: ``problem.q`` on ``(z, s (q - r), s (qd - rd))``, ``problem.r`` on ``U`` and
    ``problem.p_terminal`` at ``X_N``.
    """
    ca = import_casadi()
    n = model.n_joints
    s = state_scale
    horizon = options.horizon
    xs = ca.SX.sym("x", 3 * n)
    us = ca.SX.sym("u", n)
    rs = ca.SX.sym("r", n)
    uff = ca.SX.sym("uff", n)
    q = [xs[n + j] / s for j in range(n)]
    qd = [xs[2 * n + j] / s for j in range(n)]
    u = [uff[j] + us[j] for j in range(n)]
    with warnings.catch_warnings():  # casadi 3.7+: numpy's sin/cos on SX (the kernels' code)
        warnings.simplefilter("ignore", FutureWarning)
        qn, qdn = model.step_expression(q, qd, u, dt, substeps)
    z_next = [xs[j] + dt * (xs[n + j] - s * rs[j]) for j in range(n)]
    step = ca.Function(
        "step",
        [xs, us, rs, uff],
        [ca.vertcat(*z_next, *[s * v for v in qn], *[s * v for v in qdn])],
    )
    x_now = ca.SX.sym("x_now", 3 * n)
    r_ref = ca.SX.sym("r_ref", n, horizon + 1)
    rd_ref = ca.SX.sym("rd_ref", n, horizon + 1)
    w, lbw, ubw, g = [], [], [], []
    cost = 0
    xk = ca.SX.sym("X0", 3 * n)
    w.append(xk)
    lbw += [-np.inf] * (3 * n)
    ubw += [np.inf] * (3 * n)
    g.append(xk - x_now)
    qm, rm, pm = (ca.DM(m) for m in (problem.q, problem.r, problem.p_terminal))
    for k in range(horizon):
        uk = ca.SX.sym(f"U{k}", n)
        w.append(uk)
        lbw += problem.u_lower.tolist()
        ubw += problem.u_upper.tolist()
        dev = ca.vertcat(xk[:n], xk[n : 2 * n] - r_ref[:, k], xk[2 * n :] - rd_ref[:, k])
        if k > 0:
            cost += ca.mtimes([dev.T, qm, dev])
        cost += ca.mtimes([uk.T, rm, uk])
        x_next = step(xk, uk, r_ref[:, k] / s, uff)
        xk = ca.SX.sym(f"X{k + 1}", 3 * n)
        w.append(xk)
        lbw += [-np.inf] * (3 * n)
        ubw += [np.inf] * (3 * n)
        g.append(x_next - xk)
    dev = ca.vertcat(xk[:n], xk[n : 2 * n] - r_ref[:, horizon], xk[2 * n :] - rd_ref[:, horizon])
    cost += ca.mtimes([dev.T, pm, dev])
    params = ca.vertcat(x_now, ca.vec(r_ref), ca.vec(rd_ref), uff)
    nlp = {"x": ca.vertcat(*w), "f": cost, "g": ca.vertcat(*g), "p": params}
    opts = {
        "ipopt.print_level": 0,
        "print_time": False,
        "ipopt.sb": "yes",
        "ipopt.max_iter": options.max_iter,
        "ipopt.tol": options.tol,
        "error_on_fail": False,
    }
    if options.warm_start:
        opts["ipopt.warm_start_init_point"] = "yes"
    solver = ca.nlpsol("nmpc", "ipopt", nlp, opts)
    return solver, np.asarray(lbw), np.asarray(ubw)


class NMPCPolicy(MPCPolicy):
    """Nonlinear MPC (:func:`nmpc_solver`) behind the linear MPC's loop, fallbacks and
    failure count (the linear ``problem`` gives the weights, limits, terminal weight and
    the fallback LQR). State per env as the linear MPC's (the plan holds the NLP's inputs)."""

    name = "nmpc"

    def __init__(
        self,
        obs_map: ObservationMap,
        problem: MPCProblem,
        u_ff: FloatArray,
        state_scale: float,
        model: ArmModel,
        substeps: int,
        options: NMPCOptions,
    ) -> None:
        linear = MPCOptions(horizon=options.horizon, preview=options.preview)
        super().__init__(obs_map, problem, u_ff, state_scale, linear, needs_osqp=False)
        self.nmpc_options = options
        self.nlp, self.lbw, self.ubw = nmpc_solver(
            model, obs_map.dt, substeps, problem, state_scale, options
        )
        self.n = obs_map.n_joints
        self._guess: dict[int, tuple[FloatArray, FloatArray, FloatArray]] = {}

    def reset_row(self, i: int) -> None:
        """Forget row ``i``'s warm start (its episode starts)."""
        self._guess.pop(i, None)

    def solve_row(self, i: int, x0: FloatArray, m: Measurements) -> FloatArray | None:
        """Solve row ``i``'s NLP from the measured state ``x0 = (z, s (q - r), s qd)``."""
        n, s, horizon = self.n, self.state_scale, self.problem.horizon
        t = self.dt * np.arange(horizon + 1)[:, None]
        if self.options.preview:
            r = m.r[i] + m.rd[i] * t + 0.5 * m.rdd[i] * t**2
            rd = m.rd[i] + m.rdd[i] * t
        else:
            r, rd = np.broadcast_to(m.r[i], (horizon + 1, n)), np.zeros((horizon + 1, n))
        x_abs = x0.copy()
        x_abs[n : 2 * n] = x0[n : 2 * n] + s * m.r[i]
        p = np.concatenate([x_abs, (s * r).ravel(), (s * rd).ravel(), self.u_ff])
        block = 4 * n  # X_k (3n) and U_k (n)
        bounds = {"p": p, "lbx": self.lbw, "ubx": self.ubw, "lbg": 0, "ubg": 0}
        if i in self._guess and self.nmpc_options.warm_start:
            w_prev, lam_x, lam_g = self._guess[i]

            def shifted(v: FloatArray, size: int) -> FloatArray:  # one period later
                return np.concatenate([v[size:], v[-size:]])

            w0 = shifted(w_prev, block)
            w0[: 3 * n] = x_abs
            sol = self.nlp(
                x0=w0, lam_x0=shifted(lam_x, block), lam_g0=shifted(lam_g, 3 * n), **bounds
            )
        else:
            w0 = np.concatenate([np.tile(np.concatenate([x_abs, np.zeros(n)]), horizon), x_abs])
            sol = self.nlp(x0=w0, **bounds)
        ok = bool(self.nlp.stats().get("success", False))
        w = np.asarray(sol["x"], dtype=np.float64).ravel()
        if not ok or not np.all(np.isfinite(w)):
            return None
        self._guess[i] = (
            w,
            np.asarray(sol["lam_x"], dtype=np.float64).ravel(),
            np.asarray(sol["lam_g"], dtype=np.float64).ravel(),
        )
        plan = np.stack([w[k * block + 3 * n : (k + 1) * block] for k in range(horizon)])
        return np.clip(plan, self.problem.u_lower, self.problem.u_upper)


__all__: list[str] = [
    "NMPCOptions",
    "NMPCPolicy",
    "import_casadi",
    "nmpc_solver",
]
