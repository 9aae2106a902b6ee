"""Native batched vector environment: all sub-environments in one compiled kernel call.

``gym.make_vec("armbench/KhanTracking-v0", num_envs=4096, vectorization_mode="vector_entry_point")``
builds an :class:`ArmVectorEnv`. Sub-environment ``i`` reset with ``seed=s`` is seeded with
``s + i``, exactly like ``SyncVectorEnv``, and follows the same trajectory as a single env reset
with ``seed=s + i`` (the single env is the same simulator with one row).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
import numpy.typing as npt
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from armbench.envs.arm_env import resolve_task
from armbench.envs.core import ArmSimulator
from armbench.envs.tasks import TaskConfig, check_normalize_actions

#: What a vector step returns: observations (N, d), rewards, terminated, truncated (N,), info
_StepResult = tuple[
    npt.NDArray[np.float32],
    npt.NDArray[np.float64],
    npt.NDArray[np.bool_],
    npt.NDArray[np.bool_],
    dict[str, Any],
]


class ArmVectorEnv(VectorEnv[npt.NDArray[np.float32], npt.NDArray[np.float32], Any]):
    """``num_envs`` copies of one arm task stepped in one batched computation.

    Parameters
    ----------
    num_envs : int
        Number of sub-environments.
    arm, task, normalize_actions, **overrides
        As for :class:`~armbench.envs.arm_env.ArmEnv`.
    max_episode_steps : int, optional
        Truncation length (``gym.make_vec`` passes the registered value); default the task's.
    autoreset_mode : AutoresetMode or str
        ``NEXT_STEP`` (Gymnasium's default: the step after an episode ends resets that
        sub-environment and ignores its action), ``SAME_STEP`` (reset within the step, the last
        observation in ``info["final_obs"]``) or ``DISABLED`` (reset with ``options={"reset_mask":
        ...}``).

    num_threads : int, optional
        Threads a step shares the sub-environments among (numba's threading layer; the
        results are the same bit for bit for any count). Default: the CPUs of this process's
        affinity mask (at most ``NUMBA_NUM_THREADS``) from
        :data:`~armbench.envs.core.THREADED_MIN_ROWS` sub-environments on, else 1 (serial).

    Notes
    -----
    ``info`` holds arrays with a leading ``num_envs`` axis: ``state`` (true state), ``time``,
    ``u_applied``, ``saturation``, ``disturbance``, ``diverged`` and ``nonfinite``.
    """

    family: ClassVar[str | None] = None

    def __init__(
        self,
        num_envs: int = 1,
        arm: str | None = None,
        task: str | TaskConfig | None = None,
        max_episode_steps: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        normalize_actions: bool = False,
        num_threads: int | None = None,
        **overrides: Any,
    ) -> None:
        check_normalize_actions(normalize_actions)
        cfg = resolve_task(arm, task, self.family, **overrides)
        if render_mode is not None:
            raise ValueError(
                "ArmVectorEnv does not render; use a single env "
                "(gym.make(..., render_mode='rgb_array')) to watch an episode"
            )
        self.sim = ArmSimulator(cfg, num_envs, num_threads)
        self.task = cfg
        self.num_envs = num_envs
        self.render_mode = None
        steps = cfg.max_episode_steps if max_episode_steps is None else max_episode_steps
        if not isinstance(steps, int) or steps < 1:
            raise ValueError(f"max_episode_steps must be an integer >= 1, got {steps!r}")
        self.max_episode_steps = steps
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        self.metadata = {"autoreset_mode": self.autoreset_mode, "render_modes": []}
        n = self.sim.n
        umax = self.sim.umax.astype(np.float32)
        self.single_action_space = (
            spaces.Box(-1.0, 1.0, (n,), np.float32)
            if normalize_actions
            else spaces.Box(-umax, umax, dtype=np.float32)
        )
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (self.sim.obs_dim,), np.float32)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.obs_names = self.sim.obs_names
        self._scale = self.sim.umax if normalize_actions else None
        self._rngs = [seeding.np_random(None)[0] for _ in range(num_envs)]
        self._autoreset = np.zeros(num_envs, dtype=bool)

    # ------------------------------------------------------------------ reset
    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[npt.NDArray[np.float32], dict[str, Any]]:
        """Reset all (or, with ``options["reset_mask"]``, some) sub-environments."""
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(
                    f"reset(seed=...) needs one seed per sub-environment ({n}), got {len(seeds)}"
                )
        opts = dict(options or {})
        mask = np.asarray(opts.pop("reset_mask", np.ones(n, dtype=bool)))
        if mask.shape != (n,) or mask.dtype != np.bool_:
            raise ValueError(
                f"options['reset_mask'] must be a boolean array of shape ({n},), got "
                f"{mask.dtype} {mask.shape}"
            )
        rows = np.flatnonzero(mask)
        for i in rows:
            if seeds[i] is not None:
                self._rngs[i] = seeding.np_random(seeds[i])[0]
        self.sim.reset_rows(rows, self._row_rngs(rows), opts)
        self._autoreset[mask] = False
        obs, _, _, _, infos = self._publish()
        return obs, infos

    @property
    def action_scale(self) -> npt.NDArray[np.float64]:
        """What an action is multiplied by to give the input: ``u_max`` with normalised
        actions, else ones, shape ``(n,)`` (a copy)."""
        return np.array(self.sim.umax if self._scale is not None else np.ones(self.sim.n))

    # ------------------------------------------------------------------ step
    def step(self, actions: npt.ArrayLike) -> _StepResult:
        """Step every sub-environment; see the class docstring for the autoreset modes."""
        sim = self.sim
        sim.set_actions(actions, self._scale, batched=True)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            rows = np.flatnonzero(self._autoreset)
            if rows.size:
                sim.u_cmd[rows] = 0.0  # the action of a resetting env is ignored
            sim.step()
            if rows.size:  # a fresh episode: reward 0, not terminated, not truncated
                sim.reset_rows(rows, self._row_rngs(rows))
            obs, reward, terminated, truncated, infos = self._publish()
            self._autoreset = terminated | truncated
            return obs, reward, terminated, truncated, infos
        sim.step()
        obs, reward, terminated, truncated, infos = self._publish()
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            done = terminated | truncated
            if done.any():
                rows = np.flatnonzero(done)
                sim.reset_rows(rows, self._row_rngs(rows))
                final_obs, final_info = obs, infos
                obs, _, _, _, infos = self._publish()
                infos = {
                    **infos,
                    "final_obs": final_obs,
                    "_final_obs": done,
                    "final_info": final_info,
                    "_final_info": done,
                }
        return obs, reward, terminated, truncated, infos

    def _row_rngs(self, rows: npt.NDArray[np.intp]) -> list[np.random.Generator]:
        """The generators of ``rows`` (indexed by Python ints: numpy ints index a list slowly)."""
        rngs = self._rngs
        return [rngs[i] for i in rows.tolist()]

    def _publish(self) -> _StepResult:
        """``(obs, reward, terminated, truncated, info)`` of the simulator's rows as they are,
        new arrays made in one compiled pass (:meth:`ArmSimulator.publish`)."""
        (obs, reward, terminated, truncated, state, time, applied, saturation, disturbance,
         diverged, nonfinite) = self.sim.publish(self.max_episode_steps)  # fmt: skip
        infos = {
            "state": state,
            "time": time,
            "u_applied": applied,
            "saturation": saturation,
            "disturbance": disturbance,
            "diverged": diverged,
            "nonfinite": nonfinite,
        }
        return obs, reward, terminated, truncated, infos

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release (no subprocesses)."""


class TwoLinkArmVectorEnv(ArmVectorEnv):
    """Vector env of the two-link arms (``vector_entry_point`` of ``armbench/TwoLinkArm-v0``)."""

    family = "two-link"


class OneLinkArmVectorEnv(ArmVectorEnv):
    """Vector env of the single-axis plants (``vector_entry_point`` of ``OneLinkArm-v0``)."""

    family = "single-axis"
