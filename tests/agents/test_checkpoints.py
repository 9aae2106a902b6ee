"""Resuming an interrupted training run from its last complete checkpoint."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from armbench.agents import TrainConfig, train

TINY_SAC = {"learning_starts": 100, "gradient_steps": 1, "batch_size": 64}


def _config(out: Path, timesteps: int, **kw: object) -> TrainConfig:
    base = TrainConfig(
        algo="sac",
        task="marques-stable",
        timesteps=timesteps,
        n_envs=4,
        seed=3,
        out=str(out),
        eval_freq=256,
        n_eval_episodes=2,
        overrides=TINY_SAC,
    )
    return dataclasses.replace(base, **kw)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def interrupted(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A run of 512 steps: checkpoints at 256 and 512 steps."""
    return train(_config(tmp_path_factory.mktemp("runs"), 512))


def test_a_run_keeps_one_replay_buffer_and_marks_complete_checkpoints(interrupted: Path) -> None:
    names = sorted(p.name for p in (interrupted / "checkpoints").iterdir())
    assert "rl_model_256_steps.done" in names and "rl_model_512_steps.done" in names
    assert [n for n in names if "replay_buffer" in n] == ["rl_model_replay_buffer_512_steps.pkl"]
    # each checkpoint keeps the evaluation history up to it
    history = np.load(interrupted / "checkpoints" / "rl_model_evaluations_256_steps.npz")
    assert history["timesteps"].tolist() == [256]
    identity = json.loads((interrupted / "run-config.json").read_text())
    assert identity["config"]["seed"] == 3 and "source" not in identity["hyperparameters"]


def test_resume_continues_the_model_buffer_and_evaluations(
    interrupted: Path, tmp_path: Path
) -> None:
    from stable_baselines3 import SAC
    from stable_baselines3.common.save_util import load_from_pkl

    def logs(tb: Path) -> dict[str, int]:
        return {str(p.relative_to(tb)): p.stat().st_size for p in tb.rglob("*") if p.is_file()}

    out = tmp_path / "runs"
    shutil.copytree(interrupted, out / interrupted.name)
    before = logs(interrupted / "tb")
    run = train(_config(out, 1024, resume=True))
    assert run == out / interrupted.name
    assert logs(interrupted / "tb") == before  # the resumed run logs into its own directory
    assert SAC.load(run / "model.zip", device="cpu").num_timesteps == 1024
    # the buffer of the first segment came along: SB3 saves a checkpoint before storing that
    # step's transitions, so each segment of 512 steps leaves 512 / 4 - 1 rows of 4 envs
    buffer = load_from_pkl(run / "checkpoints" / "rl_model_replay_buffer_1024_steps.pkl")
    assert buffer.size() == 2 * (512 // 4 - 1)
    evaluations = np.load(run / "eval" / "evaluations.npz")
    assert evaluations["timesteps"].tolist() == [256, 512, 768, 1024]
    first = np.load(interrupted / "eval" / "evaluations.npz")["results"]
    np.testing.assert_array_equal(evaluations["results"][:2], first)
    assert json.loads((run / "config.json").read_text())["resumed_from_timesteps"] == 512
    assert json.loads((run / "agent" / "agent.json").read_text())["timesteps"] == 1024
    assert len(logs(run / "tb")) > len(before)


def test_resume_restores_the_best_agent_of_the_history_it_keeps(
    interrupted: Path, tmp_path: Path
) -> None:
    """An evaluation in the segment that was cut off (after the last complete checkpoint) may
    have exported ``agent-best/``; the resumed run's best is the best up to its checkpoint."""
    out = tmp_path / "runs"
    run = out / interrupted.name
    shutil.copytree(interrupted, run)
    original = np.load(interrupted / "agent-best" / "weights.npz")
    history = np.load(interrupted / "eval" / "evaluations.npz")
    best_steps = int(history["timesteps"][np.argmax(history["results"].mean(axis=1))])
    # the cut-off segment's "best": other weights, exported at 768 steps
    shutil.rmtree(run / "agent-best")
    shutil.copytree(run / "agent", run / "agent-best")
    meta = json.loads((run / "agent-best" / "agent.json").read_text())
    (run / "agent-best" / "agent.json").write_text(json.dumps({**meta, "timesteps": 768}))
    (run / "eval" / "evaluations.npz").write_bytes(b"torn")  # cut off while SB3 rewrote it
    train(_config(out, 512, resume=True))  # nothing left to train: only the restore
    restored = np.load(run / "agent-best" / "weights.npz")
    assert json.loads((run / "agent-best" / "agent.json").read_text())["timesteps"] == best_steps
    for k in original.files:
        np.testing.assert_allclose(restored[k], original[k], rtol=1e-6)


def test_resume_skips_a_checkpoint_interrupted_while_written(
    interrupted: Path, tmp_path: Path
) -> None:
    out = tmp_path / "runs"
    run = out / interrupted.name
    shutil.copytree(interrupted, run)
    ck = run / "checkpoints"
    # a checkpoint at 768 steps whose writing was cut: files without the completion marker
    for kind in ("", "vecnormalize_", "replay_buffer_"):
        ext = "zip" if not kind else "pkl"
        shutil.copy(ck / f"rl_model_{kind}512_steps.{ext}", ck / f"rl_model_{kind}768_steps.{ext}")
    (ck / "rl_model_512_steps.done").unlink()  # and the 512-step one is incomplete too
    (ck / "rl_model_256_steps.done").unlink()
    with pytest.raises(FileNotFoundError, match="no complete checkpoint"):
        train(_config(out, 1024, resume=True))
    (ck / "rl_model_512_steps.done").write_text("")
    train(_config(out, 768, resume=True))
    assert json.loads((run / "config.json").read_text())["resumed_from_timesteps"] == 512


def test_resume_refuses_other_options_and_missing_runs(interrupted: Path, tmp_path: Path) -> None:
    from armbench.agents.config import hyperparameter_file

    out = tmp_path / "runs"
    shutil.copytree(interrupted, out / interrupted.name)
    # the same values from another copy of the hyperparameter file: the same run
    elsewhere = tmp_path / "sac.yml"
    shutil.copy(hyperparameter_file("sac"), elsewhere)
    train(_config(out, 512, resume=True, hyperparameters=str(elsewhere)))
    # a run-config.json that also records the file's path (as the first release wrote it)
    recorded = out / interrupted.name / "run-config.json"
    identity = json.loads(recorded.read_text())
    identity["hyperparameters"]["source"] = "/another/checkout/sac.yml"
    identity["config"]["hyperparameters"] = "/another/checkout/sac.yml"
    recorded.write_text(json.dumps(identity))
    train(_config(out, 512, resume=True))
    recorded.write_text("[]")
    with pytest.raises(ValueError, match="does not hold a run's options"):
        train(_config(out, 512, resume=True))
    recorded.write_text(json.dumps(identity))
    with pytest.raises(ValueError, match="batch_size"):
        train(_config(out, 1024, resume=True, overrides={**TINY_SAC, "batch_size": 32}))
    with pytest.raises(ValueError, match="env_kwargs"):
        train(_config(out, 1024, resume=True, env_kwargs={"precision_bonus": 2.0}))
    with pytest.raises(FileNotFoundError, match=r"run-config\.json"):
        train(_config(tmp_path / "elsewhere", 1024, resume=True))
    with pytest.raises(FileExistsError, match="--resume"):  # a fresh run over an earlier one
        train(_config(out, 1024))
    with pytest.raises(TypeError, match="resume"):
        _config(out, 1024, resume="yes")


def test_cli_resumes_a_ppo_run_and_refuses_to_overwrite_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from armbench.cli import main

    def cli(timesteps: int, *extra: str) -> int:
        return main(
            ["train", "--algo", "ppo", "--task", "khan-tracking", "--timesteps", str(timesteps),
             "--n-envs", "2", "--out", str(tmp_path), "--eval-freq", "128", "--no-progress",
             "--hyperparams", "n_steps=32", "batch_size=64", "n_epochs=1", *extra]
        )  # fmt: skip

    assert cli(256) == 0
    run = tmp_path / "ppo-khan-tracking-seed0"
    assert cli(512, "--resume") == 0
    resolved = json.loads((run / "config.json").read_text())
    assert resolved["resumed_from_timesteps"] == 256 and resolved["timesteps"] == 512
    assert np.load(run / "eval" / "evaluations.npz")["timesteps"].tolist() == [128, 256, 384, 512]
    capsys.readouterr()
    assert cli(512) == 2  # a fresh run over it
    assert "holds the checkpoints of an earlier run" in capsys.readouterr().err
    assert cli(768, "--resume", "--seed", "1") == 2  # no such run
    assert "run-config.json" in capsys.readouterr().err


def test_a_run_recorded_before_an_imitation_option_existed_resumes(tmp_path: Path) -> None:
    """A run-config.json written before ``Imitation.bc_weight`` existed lacks the key: the run
    ran without the term, so it resumes with the default; another value is refused."""
    from armbench.agents.checkpoints import check_resumable, run_identity
    from armbench.agents.imitation import Imitation

    now = {"algo": "sac", "imitation": dataclasses.asdict(Imitation("lqr"))}
    recorded = {k: v for k, v in now["imitation"].items() if k != "bc_weight"}
    old = {**now, "imitation": recorded}
    (tmp_path / "run-config.json").write_text(json.dumps(run_identity(old, {"gamma": 0.98})))
    check_resumable(tmp_path, run_identity(now, {"gamma": 0.98}))
    other = {**now, "imitation": {**now["imitation"], "bc_weight": 0.4}}
    with pytest.raises(ValueError, match="bc_weight"):
        check_resumable(tmp_path, run_identity(other, {"gamma": 0.98}))
