"""Linear model predictive control on the task's linearisation, solved with OSQP.

The prediction model is the zero-order-hold discretisation of the plant's linearisation at the
operating point, augmented with the servo LQR's discrete integrator of the tracking error
(:func:`discrete_servo_model`); the actuator limits are hard constraints; the terminal cost is
the solution of the discrete algebraic Riccati equation (:func:`terminal_cost`), so that with
the constraints inactive the MPC's first move is exactly the discrete LQR's. The sparse QP
(:func:`design_mpc`) is built once; each step only its linear cost and bounds change and OSQP
(warm-started) solves it, one problem per env row.

Design functions are pure (no env, no solver); :class:`MPCPolicy` runs the design.
"""

from __future__ import annotations

import importlib
import importlib.util
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import scipy.linalg
import scipy.sparse
from gymnasium.error import DependencyNotInstalled

from armbench.baselines.design import check_lqr_problem
from armbench.baselines.protocol import ControllerPolicy, FloatArray, Measurements, ObservationMap
from armbench.errors import DesignError
from armbench.predict_adapter import as_batch, episode_starts


@dataclass(frozen=True)
class MPCOptions:
    """Options of the linear MPC (horizon, weights, solver).

    Attributes
    ----------
    horizon : int
        Prediction horizon N in control periods (``N * dt`` seconds ahead).
    q, r : array_like or None
        Stage weights on the augmented state ``(z, s (y - r), s yd)`` (size 3n) and on the
        input deviation (size n), in the design's units (``s``: degrees per rad for
        ``bhadra``, V per rad for ``marques``). None: the same as the ``lqr`` baseline's.
    preview : bool
        Predict the reference over the horizon from the ``r, rd, rdd`` the observation gives
        (second-order Taylor extrapolation) and track it; False holds ``r`` constant over the
        horizon (then, with inactive limits, the MPC is the discrete LQR exactly).
    freeze_integrator_at_limit : bool
        Conditional integration: hold the integrators of an env while one of its planned
        inputs is at its limit (as the ``lqr`` baseline does when it saturates).
    eps_abs, eps_rel : float
        OSQP's absolute and relative tolerances.
    max_iter : int
        OSQP's iteration limit per solve (a solve that reaches it counts as a failure).
    polish : bool
        OSQP's solution polishing (an exact KKT solve on the guessed active set). Off by
        default: OSQP 1.1 prints "Polishing not needed" to stdout, even when not verbose,
        whenever no limit is active; the tight tolerances make the solution exact enough.
    warm_start : bool
        Start each solve from the previous step's solution.
    time_limit_s : float or None
        OSQP's wall-time limit per solve [s] (None: none); a solve that reaches it is a failure.
    """

    horizon: int = 20
    q: npt.ArrayLike | None = None
    r: npt.ArrayLike | None = None
    preview: bool = True
    freeze_integrator_at_limit: bool = True
    eps_abs: float = 1e-9
    eps_rel: float = 1e-9
    max_iter: int = 4000
    polish: bool = False
    warm_start: bool = True
    time_limit_s: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, int) or self.horizon < 1:
            raise DesignError(f"MPC horizon must be an integer >= 1, got {self.horizon!r}")
        if isinstance(self.max_iter, bool) or not isinstance(self.max_iter, int):
            raise DesignError(f"MPC max_iter must be an integer >= 1, got {self.max_iter!r}")
        if self.max_iter < 1:
            raise DesignError(f"MPC max_iter must be an integer >= 1, got {self.max_iter!r}")
        for name in ("eps_abs", "eps_rel"):
            if not float(getattr(self, name)) > 0.0:
                raise DesignError(f"MPC {name} must be > 0, got {getattr(self, name)!r}")
        if self.time_limit_s is not None and not float(self.time_limit_s) > 0.0:
            raise DesignError(f"MPC time_limit_s must be None or > 0 s, got {self.time_limit_s!r}")


def discrete_servo_model(
    a21: npt.ArrayLike,
    b2: npt.ArrayLike,
    dt: float,
    state_scale: float = 1.0,
    a22: npt.ArrayLike | None = None,
) -> tuple[FloatArray, FloatArray]:
    """ZOH discretisation of the linearised arm with the servo LQR's discrete integrator.

    State ``x = (z, e, v)`` in design units, ``e = s (q - r)``, ``v = s qd``, input the actuator
    input's deviation from the equilibrium input:

    .. math:: (e, v)_{k+1} = A_d (e, v)_k + B_d u_k, \\qquad z_{k+1} = z_k + T e_k

    with ``(A_d, B_d)`` the zero-order hold of ``d/dt (e, v) = [[0, I], [A21, A22]] (e, v) +
    [0; s B2] u`` and the integrator stepped by forward Euler, as
    :class:`~armbench.baselines.policies.ServoLQRPolicy` steps its own.

    Parameters
    ----------
    a21, a22 : (n, n) arrays
        ``d(qdd)/dq`` [1/s^2] and ``d(qdd)/dqd`` [1/s] of the linearisation (``a22`` default 0).
    b2 : (n, m) array
        ``d(qdd)/du`` [rad/s^2 per input unit].
    dt : float
        Control period T [s].
    state_scale : float
        Design units per rad (``s``).

    Returns
    -------
    a : (3n, 3n) array
    b : (3n, m) array
    """
    a21m = np.atleast_2d(np.asarray(a21, dtype=np.float64))
    n = a21m.shape[0]
    b2m = np.atleast_2d(np.asarray(b2, dtype=np.float64)) * state_scale
    a22m = np.zeros((n, n)) if a22 is None else np.atleast_2d(np.asarray(a22, dtype=np.float64))
    if a21m.shape != (n, n) or a22m.shape != (n, n) or b2m.shape[0] != n:
        raise DesignError(
            f"A21 and A22 must be {n}x{n} and B2 have {n} rows, got {a21m.shape}, "
            f"{a22m.shape}, {b2m.shape}"
        )
    if not dt > 0.0:
        raise DesignError(f"the control period must be > 0 s, got {dt!r}")
    m = b2m.shape[1]
    ac = np.block([[np.zeros((n, n)), np.eye(n)], [a21m, a22m]])
    bc = np.vstack([np.zeros((n, m)), b2m])
    # ZOH: expm([[A, B], [0, 0]] T) = [[Ad, Bd], [0, I]]
    big = np.zeros((2 * n + m, 2 * n + m))
    big[: 2 * n, : 2 * n], big[: 2 * n, 2 * n :] = ac, bc
    phi = scipy.linalg.expm(big * dt)
    ad, bd = phi[: 2 * n, : 2 * n], phi[: 2 * n, 2 * n :]
    a = np.zeros((3 * n, 3 * n))
    a[:n, :n] = np.eye(n)
    a[:n, n : 2 * n] = dt * np.eye(n)
    a[n:, n:] = ad
    b = np.vstack([np.zeros((n, m)), bd])
    return a, b


def terminal_cost(
    a: npt.ArrayLike, b: npt.ArrayLike, q: npt.ArrayLike, r: npt.ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Discrete LQR: the stabilising DARE solution ``P`` and the gain ``K`` of ``u = -K x``.

    ``P`` is the MPC's terminal cost: the cost-to-go of the unconstrained LQR beyond the
    horizon, which makes the unconstrained MPC equal to the LQR.

    Raises
    ------
    DesignError
        Bad shapes or weights, or a Riccati equation without a stabilising solution.
    """
    am, bm, qm, rm = (np.atleast_2d(np.asarray(v, dtype=np.float64)) for v in (a, b, q, r))
    check_lqr_problem(am, bm, qm, rm, time="discrete")
    try:
        p = scipy.linalg.solve_discrete_are(am, bm, qm, rm)
    except (np.linalg.LinAlgError, ValueError) as e:
        raise DesignError(
            f"the discrete Riccati equation has no stabilising solution ({e}); check that "
            "(A, B) is stabilisable and (Q, A) detectable"
        ) from e
    k = np.linalg.solve(rm + bm.T @ p @ bm, bm.T @ p @ am)
    return np.asarray(p, dtype=np.float64), np.asarray(k, dtype=np.float64)


@dataclass(frozen=True)
class MPCProblem:
    """The condensed QP of a linear MPC over the input sequence ``U = (u_0, ..., u_{N-1})``.

    With the predictions ``X = (x_1 .. x_N) = Phi x_0 + Gamma U + Gamma_c C`` of the model
    ``x_{j+1} = A x_j + B u_j + c_j`` (``C`` the known terms ``c_j``), the cost

    .. math::

        \\sum_{j=0}^{N-1} \\big(\\|x_j - x^r_j\\|_Q^2 + \\|u_j\\|_R^2\\big)
        + \\|x_N - x^r_N\\|_{P_N}^2

    is, up to a constant, ``U^T H U + 2 q^T U`` with ``H = Gamma^T Qbar Gamma + Rbar`` and
    ``q = Gamma^T Qbar (Phi x_0 + Gamma_c C - X^r)`` (``Qbar = diag(Q, .., Q, P_N)``). OSQP
    solves ``min 1/2 U^T H U + q^T U`` subject to ``l <= U <= u`` (the input limits); only
    ``q`` changes from step to step (:func:`linear_cost`).

    Attributes
    ----------
    a, b : (nx, nx), (nx, m) arrays
        The discrete prediction model.
    q, r, p_terminal : arrays
        Stage and terminal weights.
    k_lqr : (m, nx) array
        The discrete LQR gain of the same weights (``u = -K x``; the fallback law).
    u_lower, u_upper : (m,) arrays
        Input limits (deviation from the equilibrium input).
    horizon : int
        N.
    phi, gamma, gamma_c : (N nx, nx), (N nx, N m), (N nx, N nx) arrays
        The prediction matrices.
    hessian : (N m, N m) array
        ``H``.
    cost_map : (N m, N nx) array
        ``Gamma^T Qbar``.
    """

    a: FloatArray
    b: FloatArray
    q: FloatArray
    r: FloatArray
    p_terminal: FloatArray
    k_lqr: FloatArray
    u_lower: FloatArray
    u_upper: FloatArray
    horizon: int
    phi: FloatArray
    gamma: FloatArray
    gamma_c: FloatArray
    hessian: FloatArray
    cost_map: FloatArray

    @property
    def nx(self) -> int:
        """State dimension."""
        return int(self.a.shape[0])

    @property
    def nu(self) -> int:
        """Input dimension."""
        return int(self.b.shape[1])

    def bounds(self) -> tuple[FloatArray, FloatArray]:
        """``l`` and ``u`` of the QP: the input limits over the horizon, shape (N m,)."""
        return np.tile(self.u_lower, self.horizon), np.tile(self.u_upper, self.horizon)


def design_mpc(
    a: npt.ArrayLike,
    b: npt.ArrayLike,
    q: npt.ArrayLike,
    r: npt.ArrayLike,
    u_lower: npt.ArrayLike,
    u_upper: npt.ArrayLike,
    horizon: int,
    p_terminal: npt.ArrayLike | None = None,
) -> MPCProblem:
    """Build the condensed MPC QP from the discrete model, weights and input limits.

    Parameters
    ----------
    a, b : (nx, nx), (nx, m) arrays
        Discrete prediction model ``x+ = A x + B u``.
    q, r : (nx, nx), (m, m) arrays
        Stage weights (``Q`` positive semidefinite, ``R`` positive definite).
    u_lower, u_upper : (m,) arrays
        Hard input limits (``u_lower < u_upper``; ``+-inf`` for none).
    horizon : int
        N >= 1 steps.
    p_terminal : (nx, nx) array, optional
        Terminal weight; default the DARE solution (:func:`terminal_cost`).

    Returns
    -------
    MPCProblem

    Raises
    ------
    DesignError
        Bad shapes, weights, limits or horizon.

    See Also
    --------
    terminal_cost, linear_cost, discrete_servo_model

    Examples
    --------
    >>> import numpy as np
    >>> prob = design_mpc([[1.0, 0.1], [0.0, 1.0]], [[0.005], [0.1]], np.eye(2), [[1.0]],
    ...                   [-1.0], [1.0], horizon=10)
    >>> prob.hessian.shape
    (10, 10)
    """
    am, bm, qm, rm = (np.atleast_2d(np.asarray(v, dtype=np.float64)) for v in (a, b, q, r))
    check_lqr_problem(am, bm, qm, rm, time="discrete")
    nx, m = bm.shape
    if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1:
        raise DesignError(f"the horizon must be an integer >= 1, got {horizon!r}")
    lo = np.broadcast_to(np.asarray(u_lower, dtype=np.float64), (m,)).copy()
    hi = np.broadcast_to(np.asarray(u_upper, dtype=np.float64), (m,)).copy()
    if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or np.any(lo >= hi):
        raise DesignError(
            f"input limits must satisfy u_lower < u_upper, got {lo.tolist()} and {hi.tolist()}"
        )
    p_lqr, k_lqr = terminal_cost(am, bm, qm, rm)
    pn = p_lqr if p_terminal is None else np.atleast_2d(np.asarray(p_terminal, np.float64))
    if pn.shape != (nx, nx):
        raise DesignError(f"the terminal weight must be {nx}x{nx}, got {pn.shape}")
    n = horizon
    powers = [np.eye(nx)]
    for _ in range(n):
        powers.append(am @ powers[-1])
    phi = np.vstack(powers[1:])
    gamma = np.zeros((n * nx, n * m))
    gamma_c = np.zeros((n * nx, n * nx))
    for j in range(n):  # row block j: x_{j+1}
        for i in range(j + 1):
            gamma[j * nx : (j + 1) * nx, i * m : (i + 1) * m] = powers[j - i] @ bm
            gamma_c[j * nx : (j + 1) * nx, i * nx : (i + 1) * nx] = powers[j - i]
    q_bar = scipy.linalg.block_diag(*([qm] * (n - 1)), pn)
    cost_map = gamma.T @ q_bar
    hessian = cost_map @ gamma + np.kron(np.eye(n), rm)
    hessian = 0.5 * (hessian + hessian.T)
    return MPCProblem(am, bm, qm, rm, pn, k_lqr, lo, hi, n, phi, gamma, gamma_c, hessian, cost_map)


def linear_cost(
    problem: MPCProblem,
    x0: npt.ArrayLike,
    x_ref: npt.ArrayLike | None = None,
    offsets: npt.ArrayLike | None = None,
) -> FloatArray:
    """The QP's linear cost ``q`` for the measured state and a predicted reference.

    Parameters
    ----------
    problem : MPCProblem
    x0 : (nx,) array
        The state now.
    x_ref : (N, nx) array, optional
        Reference for ``x_1 .. x_N`` (default 0): the cost is ``sum (x_j - x_ref_j)^T Q (...)``.
    offsets : (N, nx) array, optional
        Known terms ``c_j`` of the dynamics ``x_{j+1} = A x_j + B u_j + c_j`` (default 0).

    Returns
    -------
    q : (N m,) array
    """
    n, nx = problem.horizon, problem.nx
    x = np.asarray(x0, dtype=np.float64).reshape(nx)
    ref = np.zeros((n, nx)) if x_ref is None else np.asarray(x_ref, np.float64)
    off = np.zeros((n, nx)) if offsets is None else np.asarray(offsets, np.float64)
    if ref.shape != (n, nx) or off.shape != (n, nx):
        raise DesignError(
            f"x_ref and offsets must have shape {(n, nx)}, got {ref.shape} and {off.shape}"
        )
    free = problem.phi @ x + problem.gamma_c @ off.ravel() - ref.ravel()
    return np.asarray(problem.cost_map @ free, dtype=np.float64)


#: The shipped controllers that need the ``armbench[mpc]`` extra, and the module each imports.
NEEDS_EXTRA = {"mpc": "osqp", "nmpc": "casadi"}


def solver_installed(controller: str) -> bool:
    """Whether the solver ``controller`` (a key of :data:`NEEDS_EXTRA`) needs can be imported."""
    try:
        return importlib.util.find_spec(NEEDS_EXTRA[controller]) is not None
    except ValueError:  # a module set to None in sys.modules: its import is blocked
        return False


def import_osqp() -> Any:
    """The ``osqp`` module, or ``DependencyNotInstalled`` naming the extra that installs it."""
    try:
        return importlib.import_module("osqp")
    except ImportError as e:
        raise DependencyNotInstalled(
            "the mpc controller needs osqp, which is not installed; run "
            '`pip install "armbench[mpc]"`'
        ) from e


class MPCPolicy(ControllerPolicy):
    """Linear MPC with integral action: ``u = u_ff + u_0*`` of the QP of :func:`design_mpc`.

    The measured state is the servo LQR's ``x = (z, s (y - r), s yd)``; ``z`` integrates
    ``s (y - r)`` by forward Euler (as in the prediction model). With ``preview`` the reference
    over the horizon is extrapolated from the observation's ``r, rd, rdd`` and the cost tracks
    ``(s (r_j - r), s rd_j)``; the integrator's prediction then integrates ``s (y_j - r_j)``.

    One OSQP problem per env row, warm-started from its previous solution. When a solve fails
    (infeasible, iteration or time limit, non-finite), the row applies its previous plan shifted
    by one step (while one is left), else the discrete LQR law ``-K x`` clipped to the limits;
    each such step counts in :meth:`episode_diagnostics` (``solver_failures`` per row, reset
    with the row's episode).

    State per env: ``[z (n), plan (N m), plan_age (1)]``.
    """

    name = "mpc"

    def __init__(
        self,
        obs_map: ObservationMap,
        problem: MPCProblem,
        u_ff: FloatArray,
        state_scale: float,
        options: MPCOptions,
        needs_osqp: bool = True,
    ) -> None:
        if not obs_map.has_velocity:
            raise DesignError(
                "MPC needs measured velocities; build the env with output_feedback=False"
            )
        n = obs_map.n_joints
        if problem.nx != 3 * n or problem.nu != n:
            raise DesignError(
                f"the MPC problem must have {3 * n} states and {n} inputs for this env, got "
                f"{problem.nx} and {problem.nu}"
            )
        self._osqp: Any = import_osqp() if needs_osqp else None
        super().__init__(obs_map, n_states=n + problem.horizon * n + 1)
        self.problem = problem
        self.u_ff = np.asarray(u_ff, dtype=np.float64)
        self.state_scale = float(state_scale)
        self.options = options
        #: One OSQP problem per env row (created on first use).
        self.solvers: list[Any] = []
        self._failures = np.zeros(0, dtype=np.int64)

    def initial_state(self, n_envs: int) -> FloatArray:
        """No integral, no plan (its age is the horizon: nothing left to apply)."""
        x = np.zeros((n_envs, self.n_states))
        x[:, -1] = self.problem.horizon
        return x

    def episode_diagnostics(self) -> dict[str, npt.NDArray[np.float64]]:
        """Per env row since its episode started: ``solver_failures`` (steps whose QP failed)."""
        return {"solver_failures": self._failures.astype(np.float64)}

    def predict(
        self,
        observation: npt.NDArray[Any],
        state: Any = None,
        episode_start: npt.NDArray[Any] | None = None,
        deterministic: bool = True,
    ) -> tuple[npt.NDArray[np.float32], FloatArray | None]:
        """As :meth:`ControllerPolicy.predict`; rows whose episode starts (every row when
        ``state`` is None) also get their failure count and solver warm start reset, so that
        an episode does not depend on the ones the same row ran before."""
        rows = as_batch(observation)[0].shape[0]
        fresh = state is None or self._failures.shape != (rows,)  # new episodes or batch size
        starts = episode_starts(None if fresh else state, rows, episode_start, self.name)
        if fresh:
            self._failures = np.zeros(rows, dtype=np.int64)
        for i in np.flatnonzero(starts):
            self._failures[i] = 0
            self.reset_row(int(i))
        return super().predict(observation, state, episode_start, deterministic)

    def reset_row(self, i: int) -> None:
        """Reset row ``i``'s solver warm start (its episode starts)."""
        if i < len(self.solvers):
            size = self.problem.horizon * self.problem.nu
            self.solvers[i].warm_start(x=np.zeros(size), y=np.zeros(size))

    def _solver(self, i: int) -> Any:
        while len(self.solvers) <= i:
            pr = self.problem
            lo, hi = pr.bounds()
            s = self._osqp.OSQP()
            o = self.options
            s.setup(
                scipy.sparse.csc_matrix(np.triu(pr.hessian)),
                np.zeros(lo.size),
                scipy.sparse.identity(lo.size, format="csc"),
                lo,
                hi,
                verbose=False,
                eps_abs=o.eps_abs,
                eps_rel=o.eps_rel,
                max_iter=o.max_iter,
                polishing=o.polish,
                warm_starting=o.warm_start,
                **({} if o.time_limit_s is None else {"time_limit": o.time_limit_s}),
            )
            self.solvers.append(s)
        return self.solvers[i]

    def _preview(self, m: Measurements, i: int) -> tuple[FloatArray | None, FloatArray | None]:
        if not self.options.preview:
            return None, None
        n, s, nj = self.problem.horizon, self.state_scale, self.obs_map.n_joints
        t = self.dt * np.arange(n + 1)[:, None]
        dr = m.rd[i] * t + 0.5 * m.rdd[i] * t**2  # r_j - r_0
        ref = np.zeros((n + 1, 3 * nj))
        ref[:, nj : 2 * nj] = s * dr
        ref[:, 2 * nj :] = s * (m.rd[i] + m.rdd[i] * t)
        ref = ref[1:]  # x_1 .. x_N
        off = np.zeros((n, 3 * nj))
        off[:, :nj] = -self.dt * s * dr[:n]
        return ref, off

    def solve_row(self, i: int, x0: FloatArray, m: Measurements) -> FloatArray | None:
        """Row ``i``'s plan: input deviations (N, m) from its QP, None when the solve failed."""
        pr = self.problem
        solver = self._solver(i)
        ref, off = self._preview(m, i)
        solver.update(q=linear_cost(pr, x0, ref, off))
        res = solver.solve(raise_error=False)
        ok = res.info.status_val in (
            self._osqp.SolverStatus.OSQP_SOLVED,
            self._osqp.SolverStatus.OSQP_SOLVED_INACCURATE,
        )
        if not ok or res.x is None or not np.all(np.isfinite(res.x)):
            return None
        plan = np.asarray(res.x, dtype=np.float64)
        return np.clip(plan.reshape(pr.horizon, pr.nu), pr.u_lower, pr.u_upper)

    def control(self, m: Measurements, state: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Solve each row's QP; fall back to the shifted plan, then to the LQR, on failure."""
        pr, nj = self.problem, self.obs_map.n_joints
        rows = m.q.shape[0]
        if self._failures.shape != (rows,):  # called without predict(): new episodes
            self._failures = np.zeros(rows, dtype=np.int64)
        s = self.state_scale
        err = s * (m.q - m.r)
        qd = m.qd if m.qd is not None else np.zeros_like(m.q)
        z = state[:, :nj]
        x = np.concatenate([z, err, s * qd], axis=1)
        du = np.zeros((rows, nj))
        nxt = state.copy()
        for i in range(rows):
            plan = self.solve_row(i, x[i], m)
            age = int(state[i, -1])
            if plan is not None:
                du[i] = plan[0]
                nxt[i, nj:-1] = plan.ravel()
                nxt[i, -1] = 0
                continue
            self._failures[i] += 1
            if age + 1 < pr.horizon:
                du[i] = state[i, nj:-1].reshape(pr.horizon, pr.nu)[age + 1]
                nxt[i, -1] = age + 1
            else:
                du[i] = -pr.k_lqr @ x[i]  # predict() saturates it
                nxt[i, -1] = pr.horizon
        at_limit = np.any(
            (du <= pr.u_lower + 1e-9 * (1.0 + np.abs(pr.u_lower)))
            | (du >= pr.u_upper - 1e-9 * (1.0 + np.abs(pr.u_upper))),
            axis=1,
            keepdims=True,
        )
        hold = at_limit if self.options.freeze_integrator_at_limit else np.zeros_like(at_limit)
        nxt[:, :nj] = np.where(hold, z, z + self.dt * err)
        return self.u_ff + du, nxt
