"""Residual agents' training side: the zero start, the training env, the bound, the agent
file and its checks, the options."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from armbench.agents import TrainConfig, load, train
from armbench.agents.artifact import AgentFileError, read_agent, write_agent
from armbench.agents.imitation import Imitation
from armbench.agents.residual import (
    Residual,
    residual_action,
    residual_vec_env_class,
    zero_output_layer,
)
from armbench.baselines import make
from armbench.cli import main
from armbench.envs.arm_env import design_env
from armbench.envs.sb3 import ArmSB3VecEnv
from armbench.envs.tasks import get_task


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_the_zeroed_output_layer_acts_exactly_zero(algo: str) -> None:
    from stable_baselines3 import PPO, SAC

    venv = ArmSB3VecEnv(2, task="khan-tracking", normalize_actions=True)
    model = {"ppo": PPO, "sac": SAC}[algo]("MlpPolicy", venv, seed=0, device="cpu")
    obs = np.random.default_rng(0).normal(size=(16, venv.observation_space.shape[0]))
    before, _ = model.predict(obs.astype(np.float32), deterministic=True)
    assert np.any(before != 0)
    zero_output_layer(model)
    after, _ = model.predict(obs.astype(np.float32), deterministic=True)
    assert np.array_equal(after, np.zeros_like(after))


def test_residual_action_is_the_base_moved_within_its_bound() -> None:
    rng = np.random.default_rng(1)
    limit = np.array([1.0, 2.5])
    base = rng.uniform(-1, 1, size=(500, 2)).astype(np.float32) * limit.astype(np.float32)
    a = rng.uniform(-1, 1, size=(500, 2))
    out = residual_action(base, a, 0.3, limit)
    assert out.dtype == np.float32
    delta = out.astype(np.float64) - base.astype(np.float64)
    assert np.all(np.abs(delta) <= 0.3 * limit * (1 + 1e-6))
    assert np.all(np.abs(out) <= limit)
    free = np.abs(base + 0.3 * a * limit) < limit
    np.testing.assert_allclose(delta[free], (0.3 * a * limit)[free], rtol=0, atol=1e-6 * 2.5)
    assert np.array_equal(residual_action(base, np.zeros_like(a), 0.3, limit), base)


def _base_factory(name: str):
    return lambda env: make(name, env)


def test_the_training_env_with_a_zero_correction_is_the_base_alone() -> None:
    """The base driving a plain vector env on the same seeds: the same observations and
    rewards, step for step (no delay)."""
    task = get_task("khan-tracking")
    base = make("computed-torque", design_env(task, normalize_actions=True))
    plain = ArmSB3VecEnv(4, task=task, normalize_actions=True)
    wrapped = residual_vec_env_class()(
        ArmSB3VecEnv(4, task=task, normalize_actions=True), base, 0.2
    )
    plain.seed(7)
    wrapped.seed(7)
    o1, o2 = plain.reset(), wrapped.reset()
    twin = make("computed-torque", design_env(task, normalize_actions=True))
    state, start = None, np.ones(4, dtype=bool)
    for _ in range(60):
        action, state = twin.predict(o1, state=state, episode_start=start)
        start = np.zeros(4, dtype=bool)
        o1, r1, _d1, _ = plain.step(action)
        o2, r2, _d2, _ = wrapped.step(np.zeros((4, 2), dtype=np.float32))
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)


def test_the_training_env_delays_each_episodes_observation() -> None:
    task = get_task("khan-tracking")
    base = make("computed-torque", design_env(task, normalize_actions=True))
    inner = ArmSB3VecEnv(3, task=task, normalize_actions=True)
    env = residual_vec_env_class()(inner, base, 0.2, max_delay_steps=3, seed=0)
    env.seed(3)
    env.reset()
    assert np.all((env.delay >= 0) & (env.delay <= 3)) and len(set(env.delay.tolist())) > 1
    history = []
    for _ in range(8):
        seen, _, _, _ = env.step(np.zeros((3, 2), dtype=np.float32))
        history.append(env.hist[0].copy())  # the newest, undelayed observation
        for i, d in enumerate(env.delay):
            if len(history) > d:
                np.testing.assert_array_equal(seen[i], history[-1 - d][i].astype(np.float32))


def _config(tmp_path: Path, **kw) -> TrainConfig:
    residual = kw.pop("residual", Residual("computed-torque", masked_inputs=("ie1", "ie2")))
    return TrainConfig(
        algo="ppo",
        task="khan-tracking",
        residual=residual,
        timesteps=256,
        n_envs=2,
        eval_freq=128,
        n_eval_episodes=2,
        out=str(tmp_path),
        overrides={"n_steps": 64, "batch_size": 64, "n_epochs": 2},
        **kw,
    )


def test_a_residual_run_names_its_base_and_keeps_masked_inputs_at_zero(tmp_path: Path) -> None:
    run = train(_config(tmp_path), base=_base_factory("computed-torque"))
    assert run.name == "ppo-khan-tracking-residual-computed-torque-seed0"
    meta, layers = read_agent(run / "agent")
    assert meta["residual"]["base"] == "computed-torque" and meta["residual"]["fraction"] == 0.2
    assert meta["residual"]["training"]["masked_inputs"] == ["ie1", "ie2"]
    assert meta["name"] == "ppo-khan-tracking-residual-computed-torque"
    first = layers[0].w
    cols = [meta["obs_names"].index(n) for n in ("ie1", "ie2")]
    assert np.all(first[:, cols] == 0.0)
    assert np.any(first[:, [i for i in range(first.shape[1]) if i not in cols]] != 0.0)
    assert json.loads((run / "config.json").read_text())["config"]["residual"]["base"]
    # the first evaluation is of the base itself (step 0): RL must beat it
    assert int(np.load(run / "eval" / "evaluations.npz")["timesteps"][0]) == 0


def test_a_residual_run_needs_its_base(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="pass base="):
        train(_config(tmp_path))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"action_repeat": 10}, "action_repeat 1"),
        ({"imitation": Imitation("lqr")}, "cannot be combined"),
        ({"action_mode": "rate"}, "cannot be combined"),
    ],
)
def test_residual_options_that_cannot_combine_are_refused(
    tmp_path: Path, kwargs: dict, match: str
) -> None:
    with pytest.raises(ValueError, match=match):
        _config(tmp_path, **kwargs)


@pytest.mark.parametrize(
    ("field", "value"),
    [("fraction", 0.0), ("fraction", 1.5), ("base", "../lqr"), ("max_delay_steps", -1)],
)
def test_bad_residual_options_are_refused(field: str, value: object) -> None:
    kw = {"base": "lqr", field: value}
    with pytest.raises(ValueError, match=f"Residual.{field}"):
        Residual(**kw)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda r: r.update(fraction=2.0), "fraction"),
        (lambda r: r.update(fraction=math.nan), "fraction"),
        (lambda r: r.update(fraction="0.2"), "fraction"),
        (lambda r: r.update(base="lqr; rm -rf"), "registry name"),
        (lambda r: r.pop("base"), "registry name"),
        (lambda r: r.update(base_version=["x"]), "base_version"),
    ],
)
def test_a_crafted_residual_record_is_refused(
    tmp_path: Path, residual_agent, edit, match: str
) -> None:
    path = Path(residual_agent(tmp_path / "agent", "khan-tracking", "computed-torque"))
    meta, layers = read_agent(path)
    meta = {k: v for k, v in meta.items() if k not in ("format_version", "layers")}
    edit(meta["residual"])
    write_agent(path, meta, layers)
    with pytest.raises(AgentFileError, match=match):
        load(str(path))


def test_a_residual_agent_with_an_action_repeat_is_refused(tmp_path: Path, residual_agent) -> None:
    path = Path(residual_agent(tmp_path / "agent", "khan-tracking", "computed-torque"))
    meta, layers = read_agent(path)
    meta = {k: v for k, v in meta.items() if k not in ("format_version", "layers")}
    meta["action_repeat"] = 10
    write_agent(path, meta, layers)
    with pytest.raises(AgentFileError, match="action_repeat"):
        load(str(path))


def test_the_cli_refuses_a_fraction_without_a_base(capsys: pytest.CaptureFixture[str]) -> None:
    args = ["train", "--algo", "ppo", "--task", "khan-tracking", "--residual-fraction", "0.1"]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--residual BASE" in err[0]
