"""Stable-Baselines3's ``predict`` conventions, written once for every armbench policy.

``predict(observation, state=None, episode_start=None, deterministic=True)`` takes one
observation ``(d,)`` or a batch ``(n_envs, d)`` and returns the action in the same form; a
policy with an internal state hands it back as ``state`` (an array ``(n_envs, n_states)``) and
restarts the rows where ``episode_start`` is true, as SB3's recurrent policies and
``evaluate_policy`` expect. The classical controllers
(:class:`armbench.baselines.ControllerPolicy`) and the learned agents
(:class:`armbench.agents.LearnedPolicy`) both use these helpers.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


def as_batch(observation: npt.ArrayLike) -> tuple[npt.NDArray[Any], bool]:
    """``(batch (n_envs, d), single)``: a single observation ``(d,)`` becomes a batch of one."""
    obs = np.asarray(observation)
    single = obs.ndim == 1
    return (obs[None, :] if single else obs), single


def episode_starts(
    state: Any, n_envs: int, episode_start: npt.ArrayLike | None, owner: str
) -> npt.NDArray[np.bool_]:
    """Which rows of a ``predict`` call start an episode: every row when ``state`` is None
    (SB3's convention), else the rows where ``episode_start`` is true (none if it is None).

    Raises
    ------
    ValueError
        ``episode_start`` of another shape than ``(n_envs,)``.
    """
    if state is None:
        return np.ones(n_envs, dtype=bool)
    if episode_start is None:
        return np.zeros(n_envs, dtype=bool)
    starts = np.asarray(episode_start, dtype=bool).reshape(-1)
    if starts.shape != (n_envs,):
        raise ValueError(
            f"{owner}: episode_start must have shape ({n_envs},), got {np.shape(episode_start)}"
        )
    return starts


def recurrent_state(
    state: Any,
    n_envs: int,
    n_states: int,
    episode_start: npt.ArrayLike | None,
    initial: Callable[[int], FloatArray],
    owner: str,
) -> FloatArray:
    """The state batch ``(n_envs, n_states)`` a ``predict`` call starts from (a copy).

    ``state=None`` is the start of every episode (``initial(n_envs)``); otherwise ``state``
    must be what the previous call returned, and the rows where ``episode_start`` is true
    restart from ``initial``. ``owner`` names the policy in the errors.
    """
    if n_states == 0:
        return np.zeros((n_envs, 0))
    if state is None:
        return np.asarray(initial(n_envs), dtype=np.float64)
    x = np.array(state, dtype=np.float64, copy=True)
    if x.shape != (n_envs, n_states):
        raise ValueError(
            f"{owner}: state must have shape ({n_envs}, {n_states}), got {x.shape}; pass back "
            "the state returned by the previous predict() call"
        )
    starts = episode_starts(state, n_envs, episode_start, owner)
    if starts.any():
        x[starts] = initial(int(starts.sum()))
    return x


def unbatch(
    action: npt.NDArray[np.float32], state: FloatArray | None, single: bool
) -> tuple[npt.NDArray[np.float32], FloatArray | None]:
    """``predict``'s return: the action of a single observation comes back unbatched."""
    return (action[0], state) if single else (action, state)
