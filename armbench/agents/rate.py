"""The rate action: an agent that commands how fast its input moves, not the input itself.

With ``action_mode="rate"`` the agent's action ``a`` in ``[-1, 1]`` (per joint) moves the
input from its previous value at up to the actuator's full-scale slew rate::

    u_k = clip(u_(k-1) + a_k * S * T, -u_max, u_max)

``S`` is the score's input-rate scale (``actuator_bandwidth * action_limit``, input units / s,
:meth:`armbench.envs.tasks.TaskConfig.score_scales`) and ``T`` the decision period [s]; the
input starts at zero with each episode. The agent observes the env's observation followed by
``u_(k-1) / u_max`` (one entry per joint), so the chatter that the benchmark score charges is
structurally bounded (at most ``S`` per second, the score's rate term at most 1 per step) and
visible to the agent. Training wraps the vector env (:class:`RateActionVecEnv`); the deployed
agent (:class:`RatePolicy`) carries ``u_(k-1)`` in its recurrent state.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

#: the agent's action modes (``TrainConfig.action_mode``; the agent file's ``action_mode``)
ACTION_MODES = ("input", "rate")


@dataclass(frozen=True)
class RateAction:
    """How an action moves the input.

    Attributes
    ----------
    step : ndarray, shape (n,)
        ``S T / u_max``: the largest move of the normalised input per decision (1/decision).
    """

    step: FloatArray

    @classmethod
    def for_task(
        cls, slew_rate: npt.ArrayLike, u_max: npt.ArrayLike, period_s: float
    ) -> RateAction:
        """From the slew rate ``S`` (input units / s), the limit ``u_max`` and the decision
        period ``T`` [s].

        Raises
        ------
        ValueError
            A non-finite or non-positive value, or shapes that differ.
        """
        s, u = np.asarray(slew_rate, dtype=np.float64), np.asarray(u_max, dtype=np.float64)
        if s.shape != u.shape or s.ndim != 1:
            raise ValueError(f"slew_rate and u_max need one entry per joint, got {s} and {u}")
        if not (np.all(np.isfinite(s)) and np.all(s > 0) and np.all(u > 0) and period_s > 0):
            raise ValueError(
                f"a rate action needs slew rates, limits and a period > 0, got {s}, {u}, {period_s}"
            )
        return cls(step=s * float(period_s) / u)

    def apply(self, u_prev: FloatArray, action: npt.ArrayLike) -> FloatArray:
        """The normalised input after ``action`` (B, n) from ``u_prev`` (B, n), both in
        ``[-1, 1]``."""
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        return np.clip(u_prev + a * self.step, -1.0, 1.0)


def rate_vec_env_class() -> Any:
    """:class:`RateActionVecEnv` (SB3 is imported only when training)."""
    from gymnasium import spaces
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class RateActionVecEnv(VecEnvWrapper):
        """A vector env with normalised actions, driven by rate actions (module docstring):
        the observation gains ``u_(k-1) / u_max`` per joint, the action moves the input."""

        def __init__(self, venv: Any, rate: RateAction) -> None:
            box = venv.observation_space
            n = len(rate.step)
            low = np.concatenate([box.low, -np.ones(n, dtype=box.dtype)])
            high = np.concatenate([box.high, np.ones(n, dtype=box.dtype)])
            super().__init__(venv, observation_space=spaces.Box(low, high, dtype=box.dtype))
            self.rate = rate
            self.u = np.zeros((venv.num_envs, n))

        def _observe(self, obs: Any, u: FloatArray) -> npt.NDArray[Any]:
            return np.concatenate([obs, u.astype(obs.dtype)], axis=1)

        def reset(self) -> npt.NDArray[Any]:
            self.u[:] = 0.0
            return self._observe(self.venv.reset(), self.u)

        def step_async(self, actions: npt.NDArray[Any]) -> None:
            self.u = self.rate.apply(self.u, actions)
            self.venv.step_async(self.u.astype(np.float32))

        def step_wait(self) -> Any:
            obs, rewards, dones, infos = self.venv.step_wait()
            for i in np.flatnonzero(dones):
                last = infos[i].get("terminal_observation")
                if last is not None:
                    infos[i]["terminal_observation"] = np.concatenate(
                        [last, self.u[i].astype(last.dtype)]
                    )
            self.u[dones] = 0.0  # a new episode starts with the input at zero
            return self._observe(obs, self.u), rewards, dones, infos

    return RateActionVecEnv


__all__ = ["ACTION_MODES", "RateAction", "rate_vec_env_class"]
