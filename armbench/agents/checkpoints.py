"""Checkpoints of a training run, and resuming from the last complete one.

A run directory's ``checkpoints/`` holds, every ``eval_freq`` env steps, SB3's model
(``rl_model_<N>_steps.zip``), the observation statistics (``rl_model_vecnormalize_<N>_steps.pkl``)
and, for the off-policy algorithms (SAC, TD3), the replay buffer
(``rl_model_replay_buffer_<N>_steps.pkl``; only the newest complete one is kept: one buffer is
tens of MB). These are SB3's own files (pickles), for resuming one's own run; the agent armbench
ships and loads is the pickle-free ``agent/`` directory.

A checkpoint is complete when its files are all written: ``rl_model_<N>_steps.done`` is
written after them, and the older replay buffers are deleted only then. A run killed while
writing a checkpoint leaves it without its marker, and :func:`complete_checkpoints` offers the
older, complete one.
``run-config.json``, written when a run starts, records what a resumed run must share with it.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

PREFIX = "rl_model"
RUN_CONFIG = "run-config.json"
_MODEL = re.compile(rf"{PREFIX}_(\d+)_steps\.zip")


@dataclass(frozen=True)
class Checkpoint:
    """The files of one checkpoint, after ``steps`` env steps."""

    steps: int
    model: Path
    vecnormalize: Path
    replay_buffer: Path | None
    done: Path


def checkpoint(directory: Path, steps: int, off_policy: bool) -> Checkpoint:
    """The file names of the checkpoint after ``steps`` env steps in ``directory``."""
    return Checkpoint(
        steps,
        directory / f"{PREFIX}_{steps}_steps.zip",
        directory / f"{PREFIX}_vecnormalize_{steps}_steps.pkl",
        directory / f"{PREFIX}_replay_buffer_{steps}_steps.pkl" if off_policy else None,
        directory / f"{PREFIX}_{steps}_steps.done",
    )


def complete_checkpoints(directory: Path, off_policy: bool) -> Iterator[Checkpoint]:
    """The complete checkpoints in ``directory`` (marker and files), newest first."""
    if not directory.is_dir():
        return
    steps = sorted(
        (int(m.group(1)) for p in directory.iterdir() if (m := _MODEL.fullmatch(p.name))),
        reverse=True,
    )
    for n in steps:
        ck = checkpoint(directory, n, off_policy)
        files = [ck.done, ck.model, ck.vecnormalize]
        files += [ck.replay_buffer] if ck.replay_buffer else []
        if all(f.is_file() for f in files):
            yield ck


def holds_a_run(run: Path) -> bool:
    """Whether ``run`` holds an earlier run: its ``run-config.json`` or any checkpoint file."""
    ck = run / "checkpoints"
    return (run / RUN_CONFIG).exists() or (ck.is_dir() and any(ck.glob(f"{PREFIX}_*")))


def prune_replay_buffers(directory: Path, keep_steps: int) -> None:
    """Delete the replay buffers of checkpoints older than ``keep_steps`` (call it once the
    checkpoint of ``keep_steps`` is complete, so that one complete buffer always exists)."""
    pattern = re.compile(rf"{PREFIX}_replay_buffer_(\d+)_steps\.pkl")
    for p in directory.iterdir():
        m = pattern.fullmatch(p.name)
        if m and int(m.group(1)) < keep_steps:
            p.unlink()


def checkpoint_callback_class() -> Any:
    """SB3's ``CheckpointCallback`` saving everything a resumed run needs, keeping only the
    newest replay buffer."""
    from stable_baselines3.common.callbacks import CheckpointCallback

    class ResumableCheckpoint(CheckpointCallback):
        def __init__(self, save_freq: int, save_path: str, off_policy: bool) -> None:
            super().__init__(
                save_freq,
                save_path,
                name_prefix=PREFIX,
                save_replay_buffer=off_policy,
                save_vecnormalize=True,
            )
            self.off_policy = off_policy

        def _on_step(self) -> bool:
            keep_going: bool = super()._on_step()
            if self.n_calls % self.save_freq == 0:  # saved: mark it complete, then prune
                directory = Path(self.save_path)
                checkpoint(directory, self.num_timesteps, self.off_policy).done.write_text("")
                if self.off_policy:
                    prune_replay_buffers(directory, self.num_timesteps)
            return keep_going

    return ResumableCheckpoint


def run_identity(config: dict[str, Any], hyperparameters: dict[str, Any]) -> dict[str, Any]:
    """What a resumed run must share with the run it continues: every option except the
    total steps, the output directory, the progress bar and ``resume`` itself (JSON types)."""
    options = {
        k: v for k, v in config.items() if k not in ("timesteps", "out", "progress_bar", "resume")
    }
    identity: dict[str, Any] = json.loads(
        json.dumps({"config": options, "hyperparameters": hyperparameters}, default=str)
    )
    return identity


def check_resumable(run: Path, identity: dict[str, Any]) -> None:
    """Refuse to resume ``run`` with other options than it was started with.

    Raises
    ------
    FileNotFoundError
        ``run`` has no ``run-config.json`` (not a run directory, or trained before resuming
        existed).
    ValueError
        An option differs; the message names it.
    """
    path = run / RUN_CONFIG
    if not path.is_file():
        raise FileNotFoundError(
            f"cannot resume {run}: it has no {RUN_CONFIG} (not a run directory of `armbench "
            "train`, or one trained before runs could be resumed); train it afresh without "
            "--resume"
        )
    stored = json.loads(path.read_text())
    differing = [
        f"{part}.{k}: {stored.get(part, {}).get(k)!r} -> {identity[part].get(k)!r}"
        for part in ("config", "hyperparameters")
        for k in sorted(set(stored.get(part, {})) | set(identity[part]))
        if stored.get(part, {}).get(k) != identity[part].get(k)
    ]
    if differing:
        raise ValueError(
            f"cannot resume {run} with other options than it was started with "
            f"({'; '.join(differing)}); use the original options (only --timesteps may change) "
            "or another --out/--seed for a new run"
        )


def restore_evaluations(callback: Any, log_path: Path, steps: int) -> None:
    """Give SB3's ``EvalCallback`` the evaluations of the interrupted run up to ``steps`` (its
    ``evaluations.npz`` is rewritten whole at each evaluation) and their best mean return, so
    that the best agent exported is the best over the whole run."""
    path = log_path / "evaluations.npz"
    if not path.is_file():
        return
    with np.load(path) as data:
        keep = data["timesteps"] <= steps
        callback.evaluations_timesteps = data["timesteps"][keep].tolist()
        callback.evaluations_results = data["results"][keep].tolist()
        callback.evaluations_length = data["ep_lengths"][keep].tolist()
        if "successes" in data.files:
            callback.evaluations_successes = data["successes"][keep].tolist()
        if keep.any():
            callback.best_mean_reward = float(np.max(np.mean(data["results"][keep], axis=1)))


__all__ = [
    "PREFIX",
    "RUN_CONFIG",
    "Checkpoint",
    "check_resumable",
    "checkpoint",
    "checkpoint_callback_class",
    "complete_checkpoints",
    "holds_a_run",
    "prune_replay_buffers",
    "restore_evaluations",
    "run_identity",
]
