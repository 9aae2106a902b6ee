"""Importing SB3 models and rl_zoo3 experiments into the safe format, and evaluating them."""

from __future__ import annotations

import functools
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import armbench  # noqa: F401
from armbench.agents import (
    AgentFileError,
    ImportRefusedError,
    SB3Model,
    UntrustedFileError,
    import_agent,
    load,
)
from armbench.agents.importing import check_observations, export_sb3
from armbench.evaluate import evaluate as draw_and_evaluate

#: these tests check results, not pictures (the report's figures: test_runner.py's report test)
evaluate = functools.partial(draw_and_evaluate, figures=False)

sb3 = pytest.importorskip("stable_baselines3")
ENV_ID = "armbench/KhanTracking-v0"


def model_on(algo: str, normalize_actions: bool, **env_kwargs: Any) -> tuple[Any, Any]:
    """An untrained (randomly initialised) SB3 model and its VecNormalize with statistics."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    kwargs = {"normalize_actions": normalize_actions, **env_kwargs}
    venv = VecNormalize(make_vec_env(ENV_ID, n_envs=2, seed=0, env_kwargs=kwargs))
    venv.reset()
    for _ in range(20):  # give the statistics something to be
        venv.step(np.stack([venv.action_space.sample() for _ in range(2)]))
    cls = getattr(sb3, algo.upper())
    extra: dict[str, Any] = {"learning_starts": 10, "buffer_size": 1000}
    if algo in ("ppo", "a2c"):
        extra = {"n_steps": 64} | ({"batch_size": 64, "n_epochs": 1} if algo == "ppo" else {})
    model = cls("MlpPolicy", venv, seed=0, device="cpu", **extra)
    if algo in ("ppo", "a2c"):  # SB3 initialises the action head at 0.01 gain: widen it
        import torch

        with torch.no_grad():
            torch.manual_seed(0)
            model.policy.action_net.weight.normal_(0.0, 0.2)
    return model, venv


@pytest.mark.parametrize("algo", ["ppo", "a2c", "sac", "td3", "ddpg"])
@pytest.mark.parametrize("normalize_actions", [True, False])
def test_exported_actions_equal_model_predict(algo: str, normalize_actions: bool) -> None:
    """The export reproduces model.predict in physical units (N m), whatever the action box:
    a model trained on the raw 200 N m box is not rescaled 200x."""
    model, venv = model_on(algo, normalize_actions)
    env = gym.make(ENV_ID)  # the evaluator's convention: physical actions
    doc, layers = export_sb3(model, env, venv)
    assert doc["import_check"]["max_abs_diff_of_half_range"] <= 1e-6
    from armbench.agents.policy import LearnedPolicy

    agent = LearnedPolicy(doc, layers).for_env(env)
    obs = check_observations(env, 200, seed=3)
    theirs, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
    physical = np.asarray(theirs, np.float64) * (200.0 if normalize_actions else 1.0)
    ours, _ = agent.predict(obs)
    np.testing.assert_allclose(ours, physical, rtol=0, atol=200.0 * 2e-6)
    assert np.max(np.abs(physical)) > 1.0  # not a vacuous comparison of zeros


@pytest.fixture(scope="module")
def saved_ppo(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A PPO trained briefly with plain SB3 on the raw action space, saved the SB3 way."""
    model, venv = model_on("ppo", False)
    model.learn(256)
    out = tmp_path_factory.mktemp("sb3")
    model.save(out / "model.zip")
    venv.save(str(out / "vecnormalize.pkl"))
    return out


def test_an_imported_zip_and_the_model_object_give_the_same_rows(
    saved_ppo: Path, tmp_path: Path
) -> None:
    agent = import_agent(
        saved_ppo / "model.zip",
        tmp_path / "my-ppo",
        trust=True,
        vecnormalize=saved_ppo / "vecnormalize.pkl",
        task="khan-tracking",
    )
    meta = json.loads((agent / "agent.json").read_text())
    assert meta["algo"] == "ppo" and meta["task"] == "khan-tracking"
    assert meta["imported_from"]["model_sha256"]
    from stable_baselines3.common.vec_env import VecNormalize

    model = sb3.PPO.load(saved_ppo / "model.zip", device="cpu")
    vn = VecNormalize.load(str(saved_ppo / "vecnormalize.pkl"), model.get_env() or _dummy())
    result = evaluate(
        scenarios=["khan-quintic"],
        controllers=[str(agent), ("object", SB3Model(model, vn, task="khan-tracking"))],
        seeds=2,
        out_dir=tmp_path / "out",
        jobs=1,
    )
    rows: dict[str, list[Any]] = {}
    for r in result.rows:
        rows.setdefault(r["controller"], []).append(
            (r["scenario"], r["seed"], r["metric"], r["joint"], str(r["value"]))
        )
    assert set(rows) == {"my-ppo", "object"}
    assert rows["my-ppo"] == rows["object"]
    assert "| my-ppo |" in result.report  # the directory's name, not its path


def _dummy() -> Any:
    from stable_baselines3.common.env_util import make_vec_env

    return make_vec_env(ENV_ID, n_envs=1)


def test_import_refuses_untrusted_and_misfit_inputs(saved_ppo: Path, tmp_path: Path) -> None:
    with pytest.raises(UntrustedFileError, match=r"pickles.*trust"):
        import_agent(saved_ppo / "model.zip", tmp_path / "a", task="khan-tracking")
    with pytest.raises(ValueError, match="does not say which task"):
        import_agent(saved_ppo / "model.zip", tmp_path / "a", trust=True)
    # another observation layout: trained on sin/cos angles, imported for the default task
    model, _ = model_on("ppo", True, angle_encoding="sincos")
    model.save(tmp_path / "sincos.zip")
    with pytest.raises(ImportRefusedError, match="another observation layout"):
        import_agent(tmp_path / "sincos.zip", tmp_path / "b", trust=True, task="khan-tracking")
    # with its own env kwargs it imports, but it cannot run the default-layout scenarios
    agent = import_agent(
        tmp_path / "sincos.zip",
        tmp_path / "c",
        trust=True,
        env_id=ENV_ID,
        env_kwargs={"angle_encoding": "sincos", "normalize_actions": True},
    )
    with pytest.raises(ValueError, match="was trained on observations"):
        evaluate(
            scenarios=["khan-quintic"], controllers=[str(agent)], seeds=1, out_dir=tmp_path / "d"
        )
    # the evaluator and load() point SB3 files to the import command
    for entry in (saved_ppo / "model.zip",):
        with pytest.raises(AgentFileError, match="armbench agents import"):
            load(entry)
        with pytest.raises(AgentFileError, match="armbench agents import"):
            evaluate(scenarios=["khan-quintic"], controllers=[str(entry)], out_dir=tmp_path / "e")


def test_policies_without_an_mlp_actor_are_refused(tmp_path: Path) -> None:
    from gymnasium import spaces
    from stable_baselines3.common.env_util import make_vec_env

    class DictObs(gym.Env):  # type: ignore[type-arg]
        observation_space = spaces.Dict({"q": spaces.Box(-1, 1, (2,))})
        action_space = spaces.Box(-1, 1, (2,))

        def reset(self, *, seed: Any = None, options: Any = None) -> Any:
            return self.observation_space.sample(), {}

        def step(self, action: Any) -> Any:
            return self.observation_space.sample(), 0.0, False, False, {}

    model = sb3.PPO("MultiInputPolicy", make_vec_env(DictObs, n_envs=1), device="cpu")
    with pytest.raises(ImportRefusedError, match="MultiInputActorCriticPolicy"):
        export_sb3(model, gym.make(ENV_ID))
    contrib = pytest.importorskip("sb3_contrib")
    recurrent = contrib.RecurrentPPO(
        "MlpLstmPolicy", make_vec_env(ENV_ID, n_envs=1), device="cpu", n_steps=8, batch_size=8
    )
    with pytest.raises(ImportRefusedError, match="RecurrentActorCriticPolicy"):
        export_sb3(recurrent, gym.make(ENV_ID))


def test_an_rl_zoo3_run_is_imported_and_evaluated_from_the_cli(
    zoo_run: Path, tmp_path: Path
) -> None:
    from armbench.cli import main

    assert (zoo_run / "armbench-KhanTracking-v0.zip").is_file()
    assert main(["agents", "import", str(zoo_run), "--out", str(tmp_path / "zoo-ppo")]) == 2
    assert main(["agents", "import", str(zoo_run), "--out", str(tmp_path / "zoo-ppo"),
                 "--trust"]) == 0  # fmt: skip
    meta = json.loads((tmp_path / "zoo-ppo" / "agent.json").read_text())
    assert meta["env_id"] == ENV_ID and meta["train_env_kwargs"] == {"normalize_actions": True}
    assert meta["obs_normalization"] is not None  # the run's vecnormalize.pkl
    out = tmp_path / "res"
    code = main(["evaluate", "--scenarios", "khan-quintic", "--controllers",
                 f"{tmp_path / 'zoo-ppo'},lqr", "--seeds", "1", "--out", str(out),
                 "--no-progress", "--no-figures", "--jobs", "1"])  # fmt: skip
    assert code == 0
    assert "| zoo-ppo |" in (out / "report.md").read_text()


def test_a_zoo_folder_without_a_model_is_refused(zoo_run: Path, tmp_path: Path) -> None:
    import shutil

    broken = tmp_path / "broken"
    shutil.copytree(zoo_run, broken)
    for model in broken.glob("*.zip"):
        model.unlink()
    with pytest.raises(ImportRefusedError, match="has no model"):
        import_agent(broken, tmp_path / "x", trust=True)
    with pytest.raises(ImportRefusedError, match="not an rl_zoo3 experiment"):
        import_agent(tmp_path, tmp_path / "y", trust=True)


def test_rl_zoo3_enjoy_runs_on_the_zoo_extra(zoo_run: Path) -> None:
    """``armbench[zoo]`` installs what ``rl_zoo3 enjoy`` imports (it needs requests)."""
    cmd = [
        sys.executable, "-m", "rl_zoo3.enjoy", "--algo", "ppo", "--env", ENV_ID,
        "-f", str(zoo_run.parents[1]), "--exp-id", zoo_run.name.rpartition("_")[2],
        "--gym-packages", "armbench", "-n", "20", "--no-render",
    ]  # fmt: skip
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]


# ------------------------------------------------ issue 3/6, finding 12: bring your own, clearly
def test_a_garbage_or_foreign_vecnormalize_is_named(saved_ppo: Path, tmp_path: Path) -> None:
    import pickle

    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    from armbench.agents import ImportRefusedError

    garbage = tmp_path / "garbage.pkl"
    garbage.write_text("garbage\n")  # before: invalid literal for int() with base 10
    a_dict = tmp_path / "dict.pkl"
    a_dict.write_bytes(pickle.dumps({"obs_rms": None}))  # before: AttributeError traceback
    other = tmp_path / "other.pkl"  # before: operands could not be broadcast together
    venv = VecNormalize(make_vec_env("armbench/MarquesStable-v0", n_envs=1, seed=0))
    venv.save(str(other))
    cases = [
        (garbage, r"garbage\.pkl is not a readable VecNormalize pickle .*VecNormalize\.save"),
        (a_dict, r"dict\.pkl holds a dict, not SB3's VecNormalize"),
        (other, r"statistics are of \d+ observations, the env 'khan-tracking' gives 14"),
    ]
    for k, (path, match) in enumerate(cases):
        with pytest.raises(ImportRefusedError, match=match):
            import_agent(
                saved_ppo / "model.zip", tmp_path / f"out{k}", trust=True,
                task="khan-tracking", vecnormalize=path,
            )  # fmt: skip


def test_an_import_over_an_agent_needs_force(saved_ppo: Path, tmp_path: Path) -> None:
    # before: the second import replaced the first silently
    kw = {"trust": True, "task": "khan-tracking", "vecnormalize": saved_ppo / "vecnormalize.pkl"}
    out = import_agent(saved_ppo / "model.zip", tmp_path / "agent", **kw)  # type: ignore[arg-type]
    with pytest.raises(FileExistsError, match=r"already holds an agent; pass --force"):
        import_agent(saved_ppo / "model.zip", out, **kw)  # type: ignore[arg-type]
    import_agent(saved_ppo / "model.zip", out, force=True, **kw)  # type: ignore[arg-type]
    load(out)
