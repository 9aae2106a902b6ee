"""Registration of the ``armbench/`` environment ids with Gymnasium.

Versions follow Gymnasium's convention (a change of reward changes the env's meaning, so it gets
a new version and the old id keeps working unchanged):

- ``-v0``: every id; the reward is minus the task cost (``TaskConfig.reward="cost"``).
- ``-v1``: the headline tasks (``BhadraUpright``, ``KhanTracking``, ``MarquesStable``,
  ``MarquesInverted``) with the benchmark score as reward (``reward="score"``): the return of an
  episode that runs to its end is ``-N * score``, the score the evaluator ranks by
  (:mod:`armbench.envs.tasks`). Everything else (dynamics, observation, limits, episode) is v0's.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym

from armbench.envs.params import get_params
from armbench.envs.tasks import TASKS


@dataclass(frozen=True)
class EnvEntry:
    """One registered id: its task (None for the generic ids), a one-line description and its
    reward (``"cost"`` for the ``-v0`` ids, ``"score"`` for ``-v1``)."""

    id: str
    task: str | None
    family: str
    description: str
    max_episode_steps: int
    reward: str = "cost"


_GENERIC = (
    EnvEntry(
        "armbench/TwoLinkArm-v0",
        None,
        "two-link",
        "Two-link planar arm; arm='bhadra' (default), 'khan' or 'textbook-rr'",
        500,
    ),
    EnvEntry(
        "armbench/OneLinkArm-v0",
        None,
        "single-axis",
        "Single-axis plant; arm='marques' (default), 'cs223a-block' or 'cs223a-block-coulomb'",
        5000,
    ),
)


def env_entries() -> list[EnvEntry]:
    """Every id this package registers, with its description."""
    entries = list(_GENERIC)
    for task, cfg in TASKS.items():  # the ids are facts of the tasks (TaskConfig.env_id)
        if cfg.env_id is not None:
            kind = get_params(cfg.plant).kind
            entries.append(EnvEntry(cfg.env_id, task, kind, cfg.description, cfg.max_episode_steps))
    for task, cfg in TASKS.items():
        if cfg.score_env_id is not None:
            desc = f"{cfg.description}; reward: minus the benchmark score"
            kind = get_params(cfg.plant).kind
            entries.append(
                EnvEntry(cfg.score_env_id, task, kind, desc, cfg.max_episode_steps, "score")
            )
    return entries


def register_envs() -> None:
    """Register all ids (idempotent)."""
    for e in env_entries():
        if e.id in gym.registry:
            continue
        single = "TwoLinkArmEnv" if e.family == "two-link" else "OneLinkArmEnv"
        vector = "TwoLinkArmVectorEnv" if e.family == "two-link" else "OneLinkArmVectorEnv"
        gym.register(
            id=e.id,
            entry_point=f"armbench.envs.arm_env:{single}",
            vector_entry_point=f"armbench.envs.vector:{vector}",
            max_episode_steps=e.max_episode_steps,
            kwargs=_kwargs(e),
        )


def _kwargs(entry: EnvEntry) -> dict[str, str]:
    if entry.task is None:
        return {}
    return (
        {"task": entry.task} if entry.reward == "cost" else {"task": entry.task, "reward": "score"}
    )
