"""Checkpoints of a training run, and resuming from the last complete one.

A run directory's ``checkpoints/`` holds, every ``eval_freq`` env steps, SB3's model
(``rl_model_<N>_steps.zip``), the observation statistics (``rl_model_vecnormalize_<N>_steps.pkl``)
and, for the off-policy algorithms (SAC, TD3), the replay buffer
(``rl_model_replay_buffer_<N>_steps.pkl``; only the newest complete one is kept: one buffer is
tens of MB). These are SB3's own files (pickles), for resuming one's own run; the agent armbench
ships and loads is the pickle-free ``agent/`` directory.

Each checkpoint also keeps a copy of the evaluation history up to it
(``rl_model_evaluations_<N>_steps.npz``; SB3 rewrites ``eval/evaluations.npz`` in place). A
checkpoint is complete when its files are all written: ``rl_model_<N>_steps.done`` is written
after them, and the older replay buffers are deleted only then. A run killed while
writing a checkpoint leaves it without its marker, and :func:`complete_checkpoints` offers the
older, complete one.
``run-config.json``, written when a run starts, records what a resumed run must share with it.
"""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from armbench.agents.imitation import Imitation
from armbench.files import write_atomic

PREFIX = "rl_model"
RUN_CONFIG = "run-config.json"
_MODEL = re.compile(rf"{PREFIX}_(\d+)_steps\.zip")


@dataclass(frozen=True)
class Checkpoint:
    """The files of one checkpoint.

    Attributes
    ----------
    steps : int
        Env steps (summed over the parallel envs) when it was written.
    model, vecnormalize : Path
        SB3's model zip and the ``VecNormalize`` statistics.
    replay_buffer : Path or None
        The replay buffer (SAC, TD3; None for PPO).
    evaluations : Path
        The evaluation history up to ``steps`` (``EvalCallback``'s ``evaluations.npz``).
    done : Path
        The marker written once the others are complete.
    """

    steps: int
    model: Path
    vecnormalize: Path
    replay_buffer: Path | None
    evaluations: Path
    done: Path


def checkpoint(directory: Path, steps: int, off_policy: bool) -> Checkpoint:
    """The file names of the checkpoint after ``steps`` env steps in ``directory``."""
    return Checkpoint(
        steps,
        directory / f"{PREFIX}_{steps}_steps.zip",
        directory / f"{PREFIX}_vecnormalize_{steps}_steps.pkl",
        directory / f"{PREFIX}_replay_buffer_{steps}_steps.pkl" if off_policy else None,
        directory / f"{PREFIX}_evaluations_{steps}_steps.npz",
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
    """Whether ``run`` holds checkpoint files of an earlier run (a run that stopped before its
    first checkpoint left nothing to resume, and may be started afresh)."""
    ck = run / "checkpoints"
    return ck.is_dir() and any(ck.glob(f"{PREFIX}_*"))


def prune_replay_buffers(directory: Path, keep_steps: int) -> None:
    """Delete the replay buffers of checkpoints older than ``keep_steps`` (call it once the
    checkpoint of ``keep_steps`` is complete, so that one complete buffer always exists)."""
    pattern = re.compile(rf"{PREFIX}_replay_buffer_(\d+)_steps\.pkl")
    for p in directory.iterdir():
        m = pattern.fullmatch(p.name)
        if m and int(m.group(1)) < keep_steps:
            p.unlink()


def checkpoint_callback_class() -> Any:
    """SB3's ``CheckpointCallback`` saving everything a resumed run needs (with a copy of the
    evaluation history), marking each checkpoint complete and keeping only the newest replay
    buffer. Constructor: ``(save_freq, save_path, off_policy, evaluations)``, ``evaluations``
    the path of ``EvalCallback``'s ``evaluations.npz`` (list the ``EvalCallback`` first, so
    that an evaluation at the same step is in the copy)."""
    from stable_baselines3.common.callbacks import CheckpointCallback

    class ResumableCheckpoint(CheckpointCallback):
        def __init__(
            self, save_freq: int, save_path: str, off_policy: bool, evaluations: Path
        ) -> None:
            super().__init__(
                save_freq,
                save_path,
                name_prefix=PREFIX,
                save_replay_buffer=off_policy,
                save_vecnormalize=True,
            )
            self.off_policy, self.evaluations = off_policy, evaluations

        def _on_step(self) -> bool:
            keep_going: bool = super()._on_step()
            if self.n_calls % self.save_freq == 0:  # saved: history, mark complete, prune
                ck = checkpoint(Path(self.save_path), self.num_timesteps, self.off_policy)
                if self.evaluations.is_file():
                    shutil.copyfile(self.evaluations, ck.evaluations)
                ck.done.write_text("")
                if self.off_policy:
                    prune_replay_buffers(ck.done.parent, self.num_timesteps)
            return keep_going

    return ResumableCheckpoint


#: the parts of a run's identity
PARTS = ("config", "hyperparameters")
#: options a resumed run may change (or that name a file rather than a value)
_NOT_IDENTITY = ("timesteps", "out", "progress_bar", "resume", "hyperparameters")


def run_identity(config: dict[str, Any], hyperparameters: dict[str, Any]) -> dict[str, Any]:
    """What a resumed run must share with the run it continues, in JSON types: every option
    except the total steps, the output directory, the progress bar and ``resume`` itself, and
    the parsed hyperparameters (not the YAML file's path: the same values from another
    checkout or machine are the same run). Imitation options added since a run was recorded
    count at their defaults."""
    options = {k: v for k, v in config.items() if k not in _NOT_IDENTITY}
    _with_new_defaults(options)
    values = {k: v for k, v in hyperparameters.items() if k != "source"}
    identity: dict[str, Any] = json.loads(
        json.dumps({"config": options, "hyperparameters": values}, default=str)
    )
    return identity


def _with_new_defaults(config: dict[str, Any]) -> None:
    """Give a stored run's ``imitation`` the options added since it was recorded, at their
    defaults (a run started before ``bc_weight`` existed ran without the term: it resumes)."""
    imitation = config.get("imitation")
    if isinstance(imitation, dict):
        defaults = {
            f.name: f.default
            for f in dataclasses.fields(Imitation)
            if f.default is not dataclasses.MISSING
        }
        config["imitation"] = {**defaults, **imitation}


def write_run_config(run: Path, identity: dict[str, Any]) -> None:
    """Record ``identity`` (:func:`run_identity`) as the run's ``run-config.json``."""
    write_atomic(run / RUN_CONFIG, json.dumps(identity, indent=2) + "\n")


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
    try:
        stored = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"cannot resume {run}: {path} is not valid JSON ({e})") from e
    if not (isinstance(stored, dict) and all(isinstance(stored.get(k), dict) for k in PARTS)):
        raise ValueError(f"cannot resume {run}: {path} does not hold a run's options")
    stored = run_identity(stored["config"], stored["hyperparameters"])  # as recorded now
    differing = [
        f"{part}.{k}: {stored[part].get(k)!r} -> {identity[part].get(k)!r}"
        for part in PARTS
        for k in sorted(set(stored[part]) | set(identity[part]))
        if stored[part].get(k) != identity[part].get(k)
    ]
    if differing:
        raise ValueError(
            f"cannot resume {run} with other options than it was started with "
            f"({'; '.join(differing)}); use the original options (only --timesteps may change) "
            "or another --out/--seed for a new run"
        )


def restore_evaluations(callback: Any, ck: Checkpoint) -> None:
    """Give SB3's ``EvalCallback`` the evaluation history saved with checkpoint ``ck`` and its
    best mean return, so that the best agent exported is the best over the whole run.

    Parameters
    ----------
    callback : stable_baselines3.common.callbacks.EvalCallback
    ck : Checkpoint
        The checkpoint resumed from (no history file: no evaluation before it).
    """
    if not ck.evaluations.is_file():
        return
    with np.load(ck.evaluations) as data:
        callback.evaluations_timesteps = data["timesteps"].tolist()
        callback.evaluations_results = data["results"].tolist()
        callback.evaluations_length = data["ep_lengths"].tolist()
        if "successes" in data.files:
            callback.evaluations_successes = data["successes"].tolist()
        if len(data["timesteps"]):
            callback.best_mean_reward = float(np.max(np.mean(data["results"], axis=1)))


def best_evaluated_steps(ck: Checkpoint) -> int | None:
    """Env steps of the best evaluation up to checkpoint ``ck`` (None: none)."""
    if not ck.evaluations.is_file():
        return None
    with np.load(ck.evaluations) as data:
        if not len(data["timesteps"]):
            return None
        return int(data["timesteps"][int(np.argmax(np.mean(data["results"], axis=1)))])


__all__ = [
    "PREFIX",
    "RUN_CONFIG",
    "Checkpoint",
    "best_evaluated_steps",
    "check_resumable",
    "checkpoint",
    "checkpoint_callback_class",
    "complete_checkpoints",
    "holds_a_run",
    "prune_replay_buffers",
    "restore_evaluations",
    "run_identity",
    "write_run_config",
]
