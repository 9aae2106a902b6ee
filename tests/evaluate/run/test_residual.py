"""Residual agents in the evaluator: an untrained one is its base bit for bit, the correction
bound holds in the evaluator's loops, the compiled loop is the Python loop, and the
linearisation is the base's plus the network's tangent."""

from __future__ import annotations

import math
import pickle
from pathlib import Path

import numpy as np
import pytest

from armbench.agents import load
from armbench.agents.residual import ResidualPolicy
from armbench.baselines import make
from armbench.evaluate.linear.closedloop import linearize_loop
from armbench.evaluate.linear.jacobian import controller_jacobian, policy_map, torch_actor
from armbench.evaluate.run.controllers import resolve
from armbench.evaluate.run.episodes import compiled_residual, design_env, simulate
from armbench.evaluate.run.residual import training_ranges
from armbench.evaluate.spec.scenarios import get_scenario

#: (task, base, scenario case): a model-based base, an affine one, a delay case
CASES = [
    ("khan-tracking", "computed-torque", "khan-quintic"),
    ("khan-tracking", "computed-torque", "khan-delay/20ms"),
    ("bhadra-upright", "lqr", "bhadra-step-q1"),
    ("marques-stable", "lqr", "marques-steps-stable/2V"),
]


def _case(entry: str):
    name, _, label = entry.partition("/")
    scenario = get_scenario(name)
    case = next(c for c in scenario.cases if c.label == label) if label else scenario.cases[0]
    return scenario, case


def _policies(tmp_path: Path, residual_agent, task: str, base: str, entry: str, **kw):
    scenario, case = _case(entry)
    env = design_env(scenario.design_config(case))
    agent = residual_agent(tmp_path / "agent", task, base, **kw)
    residual = resolve(str(agent)).build(env)
    return scenario, case, residual, make(base, env)


def _same(a, b) -> None:
    assert np.array_equal(a.cost, b.cost)
    for ta, tb in zip(a.trajectories, b.trajectories, strict=True):
        np.testing.assert_array_equal(ta.y, tb.y)
        np.testing.assert_array_equal(ta.u, tb.u)


@pytest.mark.parametrize(("task", "base", "entry"), CASES)
@pytest.mark.parametrize("compiled", [True, False])
def test_an_untrained_residual_agent_is_its_base_bit_for_bit(
    tmp_path: Path, residual_agent, task: str, base: str, entry: str, compiled: bool
) -> None:
    scenario, case, residual, controller = _policies(tmp_path, residual_agent, task, base, entry)
    assert isinstance(residual, ResidualPolicy) and residual.base_name == base
    assert compiled_residual(residual)
    cfg, seeds = scenario.config(case), (0, 1, 2)
    ours = simulate(residual, cfg, seeds, case.delay_steps, compiled=compiled)
    theirs = simulate(controller, cfg, seeds, case.delay_steps, compiled=compiled)
    _same(ours, theirs)


@pytest.mark.parametrize(("task", "base", "entry"), CASES)
def test_the_compiled_loop_is_the_python_loop(
    tmp_path: Path, residual_agent, task: str, base: str, entry: str
) -> None:
    """A trained-like correction (the shipped agent's output layer, halved, plus a bias)."""
    scenario, case, residual, _ = _policies(
        tmp_path, residual_agent, task, base, entry, weight_scale=0.5, bias=0.1
    )
    cfg, seeds = scenario.config(case), (0, 1, 2)
    fast = simulate(residual, cfg, seeds, case.delay_steps, compiled=True)
    slow = simulate(residual, cfg, seeds, case.delay_steps, compiled=False)
    _same(fast, slow)
    # and the correction did something: not the base's episodes
    base_run = simulate(residual.base, cfg, seeds, case.delay_steps)
    assert not np.array_equal(fast.cost, base_run.cost)


@pytest.mark.parametrize("bias", [20.0, -20.0])
def test_the_correction_bound_holds_in_the_evaluator(
    tmp_path: Path, residual_agent, bias: float
) -> None:
    """A correction pinned at its bound: every applied input is the base's action on the same
    observation moved by at most ``fraction * u_max``, exactly by it where no limit clips,
    and the evaluator's compiled episodes are those of this step-by-step loop."""
    task, base, entry = CASES[0]
    fraction = 0.15
    scenario, case, residual, _ = _policies(
        tmp_path, residual_agent, task, base, entry, fraction=fraction, bias=bias
    )
    cfg = scenario.config(case)
    env = design_env(cfg)
    u_max = np.asarray(env.unwrapped.sim.umax, dtype=np.float64)
    twin = make(base, env)
    obs, _ = env.reset(seed=0)
    state = twin_state = None
    start = np.ones(1, dtype=bool)
    applied = []
    for _ in range(cfg.max_episode_steps):
        action, state = residual.predict(obs[None], state=state, episode_start=start)
        base_action, twin_state = twin.predict(obs[None], state=twin_state, episode_start=start)
        start = np.zeros(1, dtype=bool)
        delta = action[0].astype(np.float64) - base_action[0].astype(np.float64)
        assert np.all(np.abs(delta) <= fraction * u_max * (1 + 1e-6))
        free = np.abs(base_action[0] + np.sign(bias) * fraction * u_max) < u_max
        expected = np.float32(np.sign(bias) * fraction * u_max) - 0.0
        np.testing.assert_allclose(delta[free], expected[free], rtol=1e-6)
        obs, _, terminated, truncated, _ = env.step(action[0])
        applied.append(env.unwrapped.sim.u_applied[0].copy())
        if terminated or truncated:
            break
    run = simulate(residual, cfg, (0,), 0, compiled=True)
    np.testing.assert_array_equal(run.trajectories[0].u, np.asarray(applied))


def test_the_agent_file_names_its_base_and_loads_without_unpickling(
    tmp_path: Path, residual_agent, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = residual_agent(tmp_path / "agent", "bhadra-upright", "lqr")

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("an agent file was unpickled")

    monkeypatch.setattr(pickle, "load", refuse)
    monkeypatch.setattr(pickle, "loads", refuse)
    monkeypatch.setattr(pickle, "Unpickler", refuse)
    agent = load(str(path))
    assert agent.meta["residual"]["base"] == "lqr"
    spec = resolve(str(path))
    scenario, case = _case("bhadra-step-q1")
    policy = spec.build(design_env(scenario.design_config(case)))
    assert isinstance(policy, ResidualPolicy) and policy.base.name == "lqr"


def test_a_changed_base_version_warns(tmp_path: Path, residual_agent) -> None:
    path = Path(residual_agent(tmp_path / "agent", "bhadra-upright", "lqr"))
    import json

    from armbench.agents.artifact import read_agent, write_agent

    meta, layers = read_agent(path)
    meta = {k: v for k, v in meta.items() if k not in ("format_version", "layers")}
    meta["residual"] = {**meta["residual"], "base_version": "lqr 0.0-other"}
    write_agent(path, meta, layers)
    assert json.loads((path / "agent.json").read_text())["residual"]["base_version"]
    scenario, case = _case("bhadra-step-q1")
    with pytest.warns(UserWarning, match="trained over lqr lqr 0.0-other"):
        resolve(str(path)).build(design_env(scenario.design_config(case)))


@pytest.mark.parametrize(("task", "base", "entry"), [CASES[0], CASES[2], CASES[3]])
def test_the_linearisation_of_a_zero_correction_is_the_bases(
    tmp_path: Path, residual_agent, task: str, base: str, entry: str
) -> None:
    _, _, residual, controller = _policies(tmp_path, residual_agent, task, base, entry)
    env = design_env(get_scenario(entry.partition("/")[0]).config())
    ours = linearize_loop(residual, env)
    theirs = linearize_loop(controller, env)
    np.testing.assert_array_equal(ours.closed_loop_matrix, theirs.closed_loop_matrix)
    assert ours.decision_period_s == theirs.decision_period_s


def test_the_linearisation_adds_the_networks_tangent(tmp_path: Path, residual_agent) -> None:
    """The residual's Jacobian is its base's plus ``fraction * u_max`` times the network's,
    the latter from torch autograd (an independent computation of the network's tangent)."""
    import torch

    task, base, entry = CASES[2]
    fraction = 0.2
    _, _, residual, controller = _policies(
        tmp_path, residual_agent, task, base, entry, weight_scale=0.7, bias=0.05
    )
    env = design_env(get_scenario(entry).config())
    pmap = policy_map(residual, env)
    o = np.asarray(env.reset(seed=3)[0], dtype=np.float64)
    jac = controller_jacobian(pmap, env, o)
    jb = controller_jacobian(policy_map(controller, env), env, o)
    u_max = np.asarray(env.unwrapped.sim.umax, dtype=np.float64)
    actor = torch_actor(residual.agent)  # o -> a in [-1, 1] units
    x = torch.tensor(o, dtype=torch.float64)
    ja = torch.autograd.functional.jacobian(actor, x).numpy()
    expected = jb.du_do + (fraction * u_max)[:, None] * ja
    scale = np.abs(expected).max()
    np.testing.assert_allclose(jac.du_do, expected, rtol=0, atol=1e-9 * scale)
    assert not np.allclose(jac.du_do, jb.du_do, rtol=0, atol=1e-6 * scale)


def test_the_training_ranges_are_the_robustness_cases_without_the_held_out_ones() -> None:
    khan, delay = training_ranges("khan-tracking")
    assert khan.scale["fv1"] == (0.5, 4.0) and khan.scale["fv2"] == (0.5, 4.0)
    assert khan.absolute["m3"] == (0.0, 2.0)
    assert "a1" not in khan.scale  # khan-heldout-length stays held out
    assert delay == 4
    bhadra, delay = training_ranges("bhadra-upright")
    assert bhadra.scale["m1"] == (0.7, 1.3) and bhadra.absolute["m3"] == (0.0, 5.0)
    assert delay == 5
    # sensor noise up to the noise cases' largest factor (bhadra-noise/100x, khan-noise/100x,
    # marques-noise/10x); the inverted Marques task has no noise case, so no noise range
    assert bhadra.noise == pytest.approx((1.0, 100.0), rel=1e-12)
    assert khan.noise == pytest.approx((1.0, 100.0), rel=1e-12)
    assert training_ranges("marques-stable")[0].noise == pytest.approx((1.0, 10.0), rel=1e-12)
    assert training_ranges("marques-inverted")[0].noise == (1.0, 1.0)


def test_the_report_judges_a_residual_agent_against_its_base(tmp_path: Path) -> None:
    """The shipped residual agent and its base in one run: the report's section has its row;
    without the base the section is absent."""
    from armbench.evaluate import evaluate

    run = evaluate(
        scenarios=["bhadra-step-q1", "bhadra-delay/10ms"],
        controllers=["lqr", "ppo-bhadra-upright-residual"],
        seeds=8,
        out_dir=tmp_path / "both",
        jobs=1,
        figures=False,
    )
    section = run.report.split("## Residual agents against their bases", 1)
    assert len(section) == 2
    row = next(ln for ln in section[1].splitlines() if ln.startswith("| ppo-bhadra"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == "lqr" and cells[-1] == "n/a (no -linear case)"
    alone = evaluate(
        scenarios=["bhadra-step-q1"],
        controllers=["ppo-bhadra-upright-residual"],
        seeds=2,
        out_dir=tmp_path / "alone",
        jobs=1,
        figures=False,
    )
    assert "## Residual agents against their bases" not in alone.report


def _card_cases(card: str) -> dict[str, list[str]]:
    section = card.split("## The shipped agent", 1)[1].split("\n## ", 1)[0]
    rows = [ln.strip("|").split("|") for ln in section.splitlines() if ln.startswith("| ")]
    return {cells[0].strip(): [c.strip() for c in cells[1:]] for cells in rows[2:]}


RESIDUAL_AGENTS = __import__("armbench.agents", fromlist=["agent_groups"]).agent_groups()[
    "agents-residual"
]


@pytest.mark.parametrize("name", RESIDUAL_AGENTS)
def test_a_shipped_cards_cases_are_what_the_agent_does(name: str) -> None:
    """The card's nominal case and its first robustness case, re-run on the card's seeds:
    the same success rates and median scores for the agent and its base."""
    from armbench.agents import pretrained_dir
    from armbench.evaluate.api import FIRST_SEED
    from armbench.evaluate.run.episodes import run_case
    from armbench.evaluate.shipping.residual_cards import _num, _pct

    card = (pretrained_dir() / name / "card.md").read_text()
    cases = _card_cases(card)
    picked = [next(c for c, v in cases.items() if v[0] == cat) for cat in ("nominal", "robustness")]
    spec = resolve(name)
    base = load(name).meta["residual"]["base"]
    for label in picked:
        scenario, case = _case(label)
        env = design_env(scenario.design_config(case))
        seeds = range(FIRST_SEED, FIRST_SEED + 10)
        measured = []
        for policy in (spec.build(env), make(base, env)):
            rows, _ = run_case(policy, scenario, case, seeds)
            ok = [v for _, m, j, v in rows if m == "success" and j is None]
            sc = sorted(math.inf if math.isnan(v) else v for _, m, _, v in rows if m == "score")
            measured.append((_pct(float(np.mean(ok))), _num(sc[(len(sc) - 1) // 2], 4)))
        (sa, ma), (sb, mb) = measured
        assert cases[label][1:5] == [sa, sb, ma, mb], label


def test_a_residual_agents_network_alone_refuses_to_act(tmp_path: Path, residual_agent) -> None:
    """Its output is a correction: acting with it alone would be silently wrong."""
    path = residual_agent(tmp_path / "agent", "bhadra-upright", "lqr")
    scenario, case = _case("bhadra-step-q1")
    env = design_env(scenario.design_config(case))
    agent = load(str(path), env=env)
    with pytest.raises(TypeError, match=r"residual agent.*residual_policy"):
        agent.predict(env.reset(seed=0)[0])
