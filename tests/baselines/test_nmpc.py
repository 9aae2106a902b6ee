"""Nonlinear MPC (``nmpc``, casadi multiple shooting + IPOPT) on the simulated plant model."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from armbench.baselines import DesignError, make
from armbench.baselines.nmpc import NMPCOptions
from armbench.envs.vector import ArmVectorEnv
from armbench.evaluate.run.episodes import design_env, run_case
from armbench.evaluate.spec.scenarios import get_scenario

pytest.importorskip("casadi")


def _success(scenario: str, label: str | None = None) -> list[float]:
    sc = get_scenario(scenario)
    out = []
    for case in sc.cases:
        if label is not None and case.label != label:
            continue
        rows, _ = run_case(make("nmpc", design_env(sc.design_config(case))), sc, case, [0])
        out += [v for _, m, j, v in rows if m in ("success", "solver_failures") and j is None]
    return out


@pytest.mark.parametrize("scenario", ["khan-quintic", "bhadra-step-q1"])
def test_nmpc_succeeds_without_solver_failures(scenario: str) -> None:
    assert _success(scenario) == [1.0, 0.0]  # success, solver_failures


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["marques-steps-stable", "marques-steps-inverted"])
def test_nmpc_succeeds_on_every_marques_step(scenario: str) -> None:
    results = _success(scenario)
    assert results == [1.0, 0.0] * (len(results) // 2)


def test_nmpc_failure_falls_back_to_the_lqr_and_is_counted() -> None:
    sc = get_scenario("khan-quintic")
    config = sc.config(sc.cases[0])
    nmpc = make("nmpc", design_env(config), max_iter=1)
    venv = ArmVectorEnv(1, task=config, autoreset_mode=AutoresetMode.DISABLED)
    obs, _ = venv.reset(seed=0)
    state = None
    pr = nmpc.problem
    for k in range(5):
        m = nmpc.obs_map.decode(obs)
        z = state[0, :2] if state is not None else np.zeros(2)
        x = np.concatenate([z, -m.e[0], m.qd[0]])
        action, state = nmpc.predict(obs, state, episode_start=np.array([k == 0]))
        du = np.clip(-pr.k_lqr @ x, pr.u_lower, pr.u_upper)
        np.testing.assert_allclose(action[0], nmpc.u_ff + du, rtol=1e-6, atol=1e-5)
        obs, *_ = venv.step(action)
    assert nmpc.episode_diagnostics()["solver_failures"].tolist() == [5.0]


def test_nmpc_options_are_validated() -> None:
    env = design_env(get_scenario("khan-quintic").config())
    with pytest.raises(DesignError, match=r"unknown design options \['horizn'\]"):
        make("nmpc", env, horizn=3)
    with pytest.raises(DesignError, match="horizon must be an integer >= 1"):
        NMPCOptions(horizon=0)
    with pytest.raises(DesignError, match="tol must be > 0"):
        NMPCOptions(tol=0.0)
