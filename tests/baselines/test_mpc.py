"""Linear MPC (``mpc``): equals the discrete LQR when the limits are inactive, respects the
limits when they are active, beats the saturated ``lqr`` there, and survives solver failures.

The oracle of the equivalence is python-control's ``dlqr`` on the MPC's own prediction model
(a Riccati solver independent of the QP): the unconstrained MPC with the DARE terminal cost is
that LQR exactly.
"""

from __future__ import annotations

import dataclasses
import sys
from typing import Any

import control
import numpy as np
import pytest
import scipy.optimize
from gymnasium.error import DependencyNotInstalled
from gymnasium.vector import AutoresetMode

from armbench.baselines import DesignError, available, make
from armbench.baselines.mpc import MPCOptions, design_mpc, discrete_servo_model, linear_cost
from armbench.baselines.policies import ServoLQRPolicy
from armbench.envs.tasks import TASKS
from armbench.envs.vector import ArmVectorEnv
from armbench.evaluate.run.episodes import design_env, run_case
from armbench.evaluate.spec.scenarios import get_scenario


def _discrete_lqr(mpc: Any, lqr: ServoLQRPolicy) -> ServoLQRPolicy:
    """The ``lqr`` baseline's law with python-control's discrete gain on the MPC's model."""
    pr = mpc.problem
    k, _, _ = control.dlqr(pr.a, pr.b, pr.q, pr.r)
    return ServoLQRPolicy(
        lqr.obs_map, dataclasses.replace(lqr.design, gain=np.asarray(k)), lqr.u_ff
    )


def _closed_loop(policy: Any, config: Any, others: tuple[Any, ...] = ()) -> dict[str, Any]:
    """Run ``policy.control`` in closed loop (float64 inputs, clipped by the env) and feed the
    same observations to ``others``; their unsaturated inputs per step."""
    venv = ArmVectorEnv(1, task=config, autoreset_mode=AutoresetMode.DISABLED)
    obs, _ = venv.reset(seed=[0])
    states = [p.initial_state(1) for p in (policy, *others)]
    out: dict[str, list[Any]] = {"u": [], "others": [], "applied": []}
    for _ in range(config.max_episode_steps):
        m = policy.obs_map.decode(obs)
        us = []
        for i, p in enumerate((policy, *others)):
            u, states[i] = p.control(m, states[i])
            us.append(u[0])
        out["u"].append(us[0])
        out["others"].append(us[1:])
        obs, _, terminated, _, info = venv.step(us[0][None, :].astype(np.float32))
        out["applied"].append(info["u_applied"][0])
        if terminated.any():
            break
    return {k: np.asarray(v) for k, v in out.items()}


@pytest.mark.parametrize("scenario", ["bhadra-step-q1", "khan-quintic"])
def test_unconstrained_mpc_is_the_discrete_lqr(scenario: str) -> None:
    sc = get_scenario(scenario)
    case = sc.cases[0]
    env = design_env(sc.design_config(case))
    mpc = make("mpc", env, preview=False)
    oracle = _discrete_lqr(mpc, make("lqr", env))
    run = _closed_loop(mpc, sc.config(case), (oracle,))
    u_max = mpc.obs_map.u_max
    assert np.all(np.abs(run["u"]) < u_max)  # the limits never bind on these nominal episodes
    np.testing.assert_allclose(run["u"], run["others"][:, 0], rtol=0, atol=1e-6)
    assert np.abs(run["u"]).max() > 10.0  # and the episode moves the arm


def test_mpc_respects_active_limits_exactly() -> None:
    sc = get_scenario("khan-saturation")
    case = next(c for c in sc.cases if c.label == "25Nm")
    env = design_env(sc.design_config(case))
    mpc = make("mpc", env)
    run = _closed_loop(mpc, sc.config(case))
    u_max = mpc.obs_map.u_max
    assert u_max.tolist() == [25.0, 25.0]
    at_limit = np.isclose(np.abs(run["u"]), u_max, rtol=0, atol=1e-9)
    assert at_limit.sum() >= 10  # the limits are active ...
    assert np.all(np.abs(run["u"]) <= u_max)  # ... and the planned input never exceeds them
    np.testing.assert_array_equal(run["applied"], run["u"].astype(np.float32))


def test_constrained_plan_is_the_box_qp_optimum() -> None:
    """Where the limits bind, the plan is the optimum of the box-constrained QP as scipy's
    bounded least squares finds it (an independent solver), not the clipped free optimum."""
    _, env = _khan()
    mpc = make("mpc", env)
    pr = mpc.problem
    x0 = np.zeros(pr.nx)
    x0[2:4] = (-0.3, -0.5)  # 0.3 and 0.5 rad short of the reference
    state = np.zeros((1, mpc.n_states))
    state[0, -1] = pr.horizon
    obs = np.zeros((1, len(mpc.obs_map.names)))
    names = mpc.obs_map.names
    obs[0, names.index("e1")], obs[0, names.index("e2")] = 0.3, 0.5
    obs[0, names.index("q1")], obs[0, names.index("q2")] = -0.3, -0.5
    _, nxt = mpc.predict(obs.astype(np.float32), state, episode_start=np.array([False]))
    plan = nxt[0, 2 : 2 + 2 * pr.horizon]
    chol = np.linalg.cholesky(pr.hessian)
    q = linear_cost(pr, x0)
    lo, hi = pr.bounds()
    oracle = scipy.optimize.lsq_linear(
        chol.T, -np.linalg.solve(chol, q), bounds=(lo, hi), tol=1e-12
    ).x
    np.testing.assert_allclose(plan, oracle, rtol=0, atol=1e-5 * float(hi.max()))
    clipped = np.clip(np.linalg.solve(pr.hessian, -q), lo, hi)
    assert np.abs(clipped - oracle).max() > 1.0  # the limits change the plan, not just clip it


def _mean(rows: list[tuple[int, str, int | None, float]], metric: str) -> float:
    return float(np.mean([v for _, m, j, v in rows if m == metric and j is None]))


@pytest.mark.parametrize(
    ("scenario", "label", "metrics"),
    [
        ("khan-saturation", "40Nm", ("score", "cost")),
        ("khan-saturation", "25Nm", ("score", "cost")),
        # the 10 % case never binds (both stay below 153 of 200 N m: the MPC is the discrete
        # LQR there); at 5 % the MPC scores better, its cost is 1.7 % higher (see the README)
        ("bhadra-saturation", "5pct", ("score",)),
    ],
)
def test_mpc_beats_saturated_lqr(scenario: str, label: str, metrics: tuple[str, ...]) -> None:
    sc = get_scenario(scenario)
    case = next(c for c in sc.cases if c.label == label)
    env = design_env(sc.design_config(case))
    rows_mpc, _ = run_case(make("mpc", env), sc, case, [0])
    rows_lqr, _ = run_case(make("lqr", env), sc, case, [0])
    assert _mean(rows_mpc, "success") == 1.0
    for metric in metrics:
        assert _mean(rows_mpc, metric) < _mean(rows_lqr, metric), metric


def _khan() -> tuple[Any, Any]:
    sc = get_scenario("khan-saturation")
    case = next(c for c in sc.cases if c.label == "25Nm")
    return sc.config(case), design_env(sc.design_config(case))


def test_solver_failure_falls_back_to_the_clipped_lqr_and_is_counted() -> None:
    config, env = _khan()
    mpc = make("mpc", env, max_iter=1)  # no QP can be solved in one iteration
    venv = ArmVectorEnv(1, task=config, autoreset_mode=AutoresetMode.DISABLED)
    obs, _ = venv.reset(seed=[0])
    state = None
    pr = mpc.problem
    frozen = 0
    for k in range(150):
        m = mpc.obs_map.decode(obs)
        z = state[0, :2] if state is not None else np.zeros(2)
        x = np.concatenate([z, -m.e[0], m.qd[0]])
        action, state = mpc.predict(obs, state, episode_start=np.array([k == 0]))
        du = np.clip(-pr.k_lqr @ x, pr.u_lower, pr.u_upper)
        np.testing.assert_allclose(action[0], mpc.u_ff + du, rtol=1e-6, atol=1e-5)
        at_limit = np.any((du == pr.u_lower) | (du == pr.u_upper))
        frozen += int(at_limit)
        np.testing.assert_allclose(state[0, :2], z if at_limit else z - mpc.dt * m.e[0])
        obs, *_ = venv.step(action)
    assert 0 < frozen < 150  # the integrators were held while the LQR's input was clipped
    assert mpc.episode_diagnostics()["solver_failures"].tolist() == [150.0]
    mpc.predict(obs, state, episode_start=np.array([True]))  # a new episode starts a new count
    assert mpc.episode_diagnostics()["solver_failures"].tolist() == [1.0]


def test_solver_failure_applies_the_shifted_previous_plan_first() -> None:
    config, env = _khan()
    mpc = make("mpc", env)
    venv = ArmVectorEnv(1, task=config, autoreset_mode=AutoresetMode.DISABLED)
    obs, _ = venv.reset(seed=[0])
    action, state = mpc.predict(obs, None, episode_start=np.array([True]))
    n, horizon = 2, mpc.problem.horizon
    plan = state[0, n : n + horizon * n].reshape(horizon, n).copy()
    np.testing.assert_allclose(action[0], mpc.u_ff + plan[0], rtol=1e-6)
    obs, *_ = venv.step(action)
    mpc.solvers[0].update_settings(max_iter=1)  # from now on every solve fails
    for j in (1, 2, 3):
        action, state = mpc.predict(obs, state)
        np.testing.assert_allclose(action[0], mpc.u_ff + plan[j], rtol=1e-6)
        obs, *_ = venv.step(action)
    assert mpc.episode_diagnostics()["solver_failures"].tolist() == [3.0]


def test_mpc_without_osqp_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "osqp", None)  # import osqp raises ImportError
    with pytest.raises(DependencyNotInstalled, match=r"armbench\[mpc\]"):
        make("mpc", design_env(TASKS["khan-tracking"]))


def test_mpc_options_are_validated() -> None:
    env = design_env(TASKS["khan-tracking"])
    with pytest.raises(DesignError, match=r"unknown design options \['horizn'\]"):
        make("mpc", env, horizn=10)
    with pytest.raises(DesignError, match="horizon must be an integer >= 1"):
        MPCOptions(horizon=0)
    with pytest.raises(DesignError, match="max_iter must be an integer >= 1"):
        MPCOptions(max_iter=0)
    a, b = [[1.0, 0.1], [0.0, 1.0]], [[0.005], [0.1]]
    with pytest.raises(DesignError, match="u_lower < u_upper"):
        design_mpc(a, b, np.eye(2), [[1.0]], [1.0], [-1.0], 5)
    with pytest.raises(DesignError, match=r"mode at 1 \(\|lambda\| >= 1\) is uncontrollable"):
        design_mpc(np.eye(2), [[0.0], [1.0]], np.eye(2), [[1.0]], [-1.0], [1.0], 5)
    # a stable uncontrollable mode (0.5) is no obstacle in discrete time
    design_mpc([[0.5, 0.0], [0.0, 1.0]], [[0.0], [1.0]], np.eye(2), [[1.0]], [-1.0], [1.0], 5)


def test_mpc_applies_to_the_two_link_arms_and_marques() -> None:
    for task in ("khan-tracking", "bhadra-upright", "marques-stable", "marques-inverted"):
        assert "mpc" in available(design_env(TASKS[task])), task
    assert "mpc" not in available(design_env(TASKS["cs223a-block"]))


def test_condensed_cost_matches_the_prediction_it_condenses() -> None:
    """``U^T H U / 2 + q^T U`` equals the cost summed along a simulated prediction (up to a
    constant independent of U), checked by differences of two random input sequences."""
    a, b = discrete_servo_model([[2.0]], [[3.0]], 0.01, a22=[[-0.5]])
    pr = design_mpc(a, b, np.diag([1.0, 10.0, 0.1]), [[0.01]], [-5.0], [5.0], 8)
    rng = np.random.default_rng(0)
    x0, ref, off = rng.normal(size=3), rng.normal(size=(8, 3)), rng.normal(size=(8, 3))
    q = linear_cost(pr, x0, ref, off)

    def direct(u: np.ndarray) -> float:
        x, cost = x0, 0.0
        for j in range(8):
            x = pr.a @ x + pr.b @ u[j : j + 1] + off[j]
            w = pr.p_terminal if j == 7 else pr.q
            cost += (x - ref[j]) @ w @ (x - ref[j]) + u[j] * pr.r[0, 0] * u[j]
        return cost

    u1, u2 = rng.normal(size=8), rng.normal(size=8)
    condensed = [0.5 * u @ pr.hessian @ u + q @ u for u in (u1, u2)]
    np.testing.assert_allclose(
        condensed[0] - condensed[1], 0.5 * (direct(u1) - direct(u2)), rtol=1e-10
    )


def test_solver_failures_are_an_episode_row() -> None:
    """The evaluator stores each episode's count: every step with max_iter=1, none with the
    default options, 0 for a controller that reports no diagnostics (lqr)."""
    sc = get_scenario("khan-saturation")
    case = next(c for c in sc.cases if c.label == "40Nm")
    env = design_env(sc.design_config(case))
    steps = sc.config(case).max_episode_steps

    def failures(policy: Any) -> list[float]:
        rows, _ = run_case(policy, sc, case, [0, 1])
        return [v for _, m, _, v in rows if m == "solver_failures"]

    assert failures(make("mpc", env, max_iter=1)) == [float(steps)] * 2
    assert failures(make("mpc", env)) == [0.0, 0.0]
    assert failures(make("lqr", env)) == [0.0, 0.0]


def test_main_job_leaves_mpc_out_with_a_notice_without_osqp(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from armbench.evaluate.run.controllers import default_controllers
    from armbench.evaluate.run.notices import EvaluationNotice

    assert "mpc" in [c.name for c in default_controllers()]
    assert "nmpc" not in [c.name for c in default_controllers()]  # opt-in: slow
    monkeypatch.setitem(sys.modules, "osqp", None)
    with pytest.warns(EvaluationNotice, match=r"'mpc' is left out: .*armbench\[mpc\]"):
        names = [c.name for c in default_controllers()]
    assert "mpc" not in names and "lqr" in names
