"""Residual agents: a learned, bounded correction added to a classical controller's input.

The applied input of a residual agent is its *base*'s input (a classical controller designed
on the nominal plant, by its registry name) plus a learned correction:

.. math::

    u_k = \\operatorname{sat}\\big(u^{base}_k + f\\, u_{max} \\odot a_k\\big), \\qquad
    a_k = \\pi_\\theta(o_k) \\in [-1, 1]^n,

``f`` the *fraction* of the actuator limit the correction may use, ``sat`` the actuator limit,
``u^{base}`` the base's own (saturated) input with its own state and anti-windup, exactly as it
runs alone. The network's output layer starts at zero, so before training ``a = 0`` and the
residual agent *is* its base, step for step and bit for bit. The correction is recomputed every
control period, as the base acts (``action_repeat`` 1): the agent's decision period is its
base's, and its linearisation is the base's plus the network's tangent.

This is residual policy learning (Silver et al. 2018, "Residual Policy Learning",
arXiv:1812.06298; Johannink et al. 2019, "Residual Reinforcement Learning for Robot Control",
ICRA). What differs here: the base is a model-based design (LQR, computed torque,
loop-shaping H-infinity) rather than a hand-tuned or scripted controller, the correction is
bounded to a documented fraction of the actuator limit (the safety envelope is the base's
plus ``f``), training randomises the plant over the evaluator's robustness ranges, and the
agent is judged against its own base on matched episodes (:mod:`armbench.evaluate.run.residual`).

This module needs only the envs: the base is any policy with SB3's ``predict`` (the caller
builds it, e.g. with :func:`armbench.baselines.make`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from armbench.agents.artifact import RESIDUAL_NAME
from armbench.envs.signals import Randomization
from armbench.predict_adapter import as_batch

FloatArray = npt.NDArray[np.float64]

#: the default bound of the correction, as a fraction of the actuator limit
DEFAULT_FRACTION = 0.2


@dataclass(frozen=True)
class Residual:
    """How a residual agent is trained and deployed.

    Attributes
    ----------
    base : str
        Registry name of the classical controller the correction is added to (``lqr``,
        ``computed-torque``, ...), designed on the task's nominal plant.
    fraction : float
        Bound of the correction as a fraction of the actuator limit, in (0, 1].
    randomization : Randomization, optional
        The per-episode plant perturbation while training (``None``: the task's own).
    max_delay_steps : int
        While training, each episode's observation is delayed by a random number of control
        periods in ``0 .. max_delay_steps`` (the base and the correction see the same delayed
        observation, as in the evaluator's delay cases).
    base_version : str, optional
        The base's version (its registry version, else armbench's), recorded in the agent file.
    reward_floor : float, optional
        While training, the reward is ``-log(1 + c / reward_floor)`` of the task's per-step
        cost ``c`` (minus its reward, without a precision bonus) instead of ``-c``: a relative
        measure, so that halving the cost on a plant the base handles well counts as much as
        on one it handles badly (the verdicts compare score ratios). ``None``: the task's
        reward as it is.
    masked_inputs : tuple of str
        Observation entries the correction does not read: its network's first-layer weights
        on them are zero and stay zero (their gradients are masked), so its tangent has
        exactly zero entries there. A base with its own integrator keeps the error's
        integral to itself this way (``ie1, ie2``): otherwise the loop holds two integrators
        of one error, and a mode at exactly 1 that no input sees.
    correction_penalty : float
        While training, each step's reward is lowered by ``correction_penalty`` times the mean
        square of the correction ``a`` (in the task reward's units per step): a correction
        that does not pay for itself decays to zero, the base.
    """

    base: str
    fraction: float = DEFAULT_FRACTION
    randomization: Randomization | None = None
    max_delay_steps: int = 0
    base_version: str | None = None
    reward_floor: float | None = None
    correction_penalty: float = 0.0
    masked_inputs: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.base, str) or not RESIDUAL_NAME.match(self.base):
            raise ValueError(
                f"Residual.base must be a controller's registry name (e.g. 'lqr'), got "
                f"{self.base!r}"
            )
        if not (isinstance(self.fraction, int | float) and 0 < self.fraction <= 1):
            raise ValueError(
                f"Residual.fraction must lie in (0, 1] (a fraction of the actuator limit), got "
                f"{self.fraction!r}"
            )
        floor = self.reward_floor
        if floor is not None and not (
            isinstance(floor, int | float) and math.isfinite(floor) and floor > 0
        ):
            raise ValueError(f"Residual.reward_floor must be a number > 0 or None, got {floor!r}")
        if not (
            isinstance(self.correction_penalty, int | float)
            and math.isfinite(self.correction_penalty)
            and self.correction_penalty >= 0
        ):
            raise ValueError(
                f"Residual.correction_penalty must be a finite number >= 0, got "
                f"{self.correction_penalty!r}"
            )
        if type(self.max_delay_steps) is not int or not 0 <= self.max_delay_steps <= 100:
            raise ValueError(
                f"Residual.max_delay_steps must be an integer in 0..100, got "
                f"{self.max_delay_steps!r}"
            )

    def record(self) -> dict[str, Any]:
        """The ``residual`` entry of ``agent.json`` (plain JSON)."""
        rnd = self.randomization
        return {
            "base": self.base,
            "base_version": self.base_version,
            "fraction": float(self.fraction),
            "training": {
                "randomization": None
                if rnd is None
                else {
                    "scale": {k: list(v) for k, v in sorted(rnd.scale.items())},
                    "absolute": {k: list(v) for k, v in sorted(rnd.absolute.items())},
                    "noise": list(rnd.noise),
                },
                "max_delay_steps": self.max_delay_steps,
                "correction_penalty": float(self.correction_penalty),
                "reward_floor": self.reward_floor,
                "masked_inputs": list(self.masked_inputs),
            },
        }


def residual_action(
    base_action: npt.NDArray[Any],
    correction: FloatArray,
    fraction: float,
    limit: FloatArray,
) -> npt.NDArray[np.float32]:
    """The action of a residual agent, in the env's action units.

    Parameters
    ----------
    base_action : (B, n) float32
        The base's action (its saturated input in the env's action units).
    correction : (B, n) float64
        The network's output in ``[-1, 1]``.
    fraction : float
        Bound of the correction, a fraction of the actuator limit.
    limit : (n,) float64
        The actuator limit in the env's action units (ones for normalised actions, else
        ``u_max`` [N m or V]).

    Returns
    -------
    (B, n) float32
        ``float32(clip(base + fraction * limit * correction, -limit, limit))``: with a zero
        correction exactly ``base_action``. :func:`armbench.envs.loop.residual_input` is the
        same arithmetic in the compiled loop.
    """
    base = np.asarray(base_action, dtype=np.float32).astype(np.float64)
    total = base + fraction * correction * limit
    return np.asarray(np.minimum(np.maximum(total, -limit), limit), dtype=np.float32)


class ResidualPolicy:
    """A residual agent as a policy with SB3's ``predict``: its base's action plus its bounded
    correction (:func:`residual_action`).

    ``state`` is the base's own recurrent state (the correction network has none).

    Parameters
    ----------
    agent : LearnedPolicy
        The correction network (its ``actions`` in ``[-1, 1]``), adopted to the env.
    base : policy
        The base controller, built for the same env (same action convention).
    fraction : float
        The correction bound (the agent file's ``residual.fraction``).
    base_name : str
        The base's registry name.
    u_max : (n,) array_like
        The env's actuator limits [N m or V] (the correction's scale in physical units).
    """

    def __init__(
        self, agent: Any, base: Any, fraction: float, base_name: str, u_max: npt.ArrayLike
    ) -> None:
        self.agent = agent
        self.base = base
        self.fraction = float(fraction)
        self.base_name = base_name
        self.name = agent.name
        self.meta = agent.meta
        self.u_max = np.asarray(u_max, dtype=np.float64)
        self.action_repeat = 1
        self.n_actions = len(self.u_max)

    @property
    def normalized_actions(self) -> bool:
        """Whether actions are normalised (the env's convention, adopted by the agent)."""
        return bool(self.agent.normalized_actions)

    @property
    def limit(self) -> FloatArray:
        """The actuator limit in the env's action units: ones (normalised) or ``u_max``."""
        return np.ones(self.n_actions) if self.normalized_actions else self.u_max.copy()

    def correction(self, obs: npt.NDArray[Any]) -> FloatArray:
        """The network's output in ``[-1, 1]`` for a batch of observations (B, d)."""
        return np.asarray(self.agent.actions(obs), dtype=np.float64)

    def predict(
        self,
        observation: npt.NDArray[Any],
        state: Any = None,
        episode_start: npt.NDArray[Any] | None = None,
        deterministic: bool = True,
    ) -> tuple[npt.NDArray[np.float32], Any]:
        """SB3-compatible: the residual action and the base's next state."""
        batch, single = as_batch(observation)
        base_action, base_next = self.base.predict(
            batch, state=state, episode_start=episode_start, deterministic=True
        )
        rows = batch.shape[0]
        a = self.correction(batch)
        out = residual_action(
            np.asarray(base_action).reshape(rows, -1), a, self.fraction, self.limit
        )
        if single:
            return out[0], base_next
        return out, base_next


def zero_output_layer(model: Any) -> None:
    """Zero the weights and bias of the actor's output layer of an SB3 model (PPO, SAC, TD3),
    so that its deterministic action is exactly 0 before training: a residual agent starts
    as its base."""
    import torch
    import torch.nn as nn

    policy = model.policy
    if hasattr(policy, "action_net"):  # PPO / A2C
        layer = policy.action_net
    elif hasattr(policy, "actor") and hasattr(policy.actor, "mu"):  # SAC: Linear; TD3: Sequential
        mu = policy.actor.mu
        layer = mu if isinstance(mu, nn.Linear) else [m for m in mu if isinstance(m, nn.Linear)][-1]
    else:
        raise TypeError(f"cannot find the actor's output layer of {type(model).__name__}")
    with torch.no_grad():
        layer.weight.zero_()
        layer.bias.zero_()
    target = getattr(policy, "actor_target", None)
    if target is not None:
        target.load_state_dict(policy.actor.state_dict())


def mask_actor_inputs(model: Any, columns: list[int]) -> None:
    """Zero the actor's first-layer weights on the observation ``columns`` of an SB3 model
    (PPO, SAC, TD3) and keep them zero: a hook zeroes their gradients, so no optimiser step
    moves them (Adam's moments of an always-zero gradient stay zero)."""
    import torch
    import torch.nn as nn

    policy = model.policy
    if hasattr(policy, "mlp_extractor"):  # PPO / A2C
        trunk = policy.mlp_extractor.policy_net
    elif hasattr(policy, "actor") and hasattr(policy.actor, "latent_pi"):  # SAC
        trunk = policy.actor.latent_pi
    elif hasattr(policy, "actor") and hasattr(policy.actor, "mu"):  # TD3
        trunk = policy.actor.mu
    else:
        raise TypeError(f"cannot find the actor's first layer of {type(model).__name__}")
    first = next(m for m in trunk.modules() if isinstance(m, nn.Linear))
    mask = torch.ones_like(first.weight)
    mask[:, columns] = 0.0
    with torch.no_grad():
        first.weight.mul_(mask)
    first.weight.register_hook(lambda grad: grad * mask)


def residual_vec_env_class() -> type:  # noqa: C901 (one class, built on first use)
    """:class:`ResidualVecEnv` (built on first use: SB3 is imported lazily)."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class ResidualVecEnv(VecEnvWrapper):
        """The training env of a residual agent, over the native vector env (normalised
        actions): the agent's action ``a`` in ``[-1, 1]`` is its correction, the env is stepped
        with :func:`residual_action` of the base's action; the reward is the task's, or
        ``-log(1 + cost / reward_floor)``, lowered by ``correction_penalty * mean(a**2)``.
        Each episode's observation is delayed by a random ``0 .. max_delay_steps`` periods,
        for the base and the agent alike; the delay is drawn from ``seed``'s stream.
        """

        def __init__(
            self,
            venv: Any,
            base: Any,
            fraction: float,
            max_delay_steps: int = 0,
            seed: int = 0,
            correction_penalty: float = 0.0,
            reward_floor: float | None = None,
        ) -> None:
            super().__init__(venv)
            self.base, self.fraction = base, float(fraction)
            self.penalty = float(correction_penalty)
            self.floor = reward_floor
            self.max_delay = int(max_delay_steps)
            self.rng = np.random.default_rng(seed)
            n = venv.num_envs
            self.limit = np.ones(venv.action_space.shape[0])
            self.hist = np.zeros((self.max_delay + 1, n, *venv.observation_space.shape))
            self.delay = np.zeros(n, dtype=np.int64)
            self.base_state: Any = None
            self.starts = np.ones(n, dtype=bool)
            self.pending: FloatArray = np.zeros((n, self.limit.size))

        def seed(self, seed: int | None = None) -> Any:
            """Seed the envs and the delay stream."""
            if seed is not None:
                self.rng = np.random.default_rng(seed)
            return self.venv.seed(seed)

        def _restart(self, rows: npt.NDArray[np.bool_], obs: npt.NDArray[Any]) -> None:
            self.hist[:, rows] = obs[rows]
            self.delay[rows] = self.rng.integers(0, self.max_delay + 1, size=int(rows.sum()))
            self.starts[rows] = True

        def _seen(self) -> npt.NDArray[np.float32]:
            idx = np.arange(self.delay.size)
            return np.asarray(self.hist[self.delay, idx], dtype=np.float32)

        def _push(self, obs: npt.NDArray[Any]) -> None:
            self.hist[1:] = self.hist[:-1].copy()
            self.hist[0] = obs

        def reset(self) -> Any:
            obs = np.asarray(self.venv.reset())
            self._restart(np.ones(obs.shape[0], dtype=bool), obs)
            self.base_state = None
            return self._seen()

        def step_async(self, actions: npt.NDArray[Any]) -> None:
            self.pending = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0)

        def step_wait(self) -> Any:
            base_action, self.base_state = self.base.predict(
                self._seen(), state=self.base_state, episode_start=self.starts, deterministic=True
            )
            self.starts[:] = False
            act = residual_action(base_action, self.pending, self.fraction, self.limit)
            self.venv.step_async(act)
            raw, rewards, dones, infos = self.venv.step_wait()
            obs = np.asarray(raw)
            if self.floor is not None:
                rewards = -np.log1p(np.maximum(-rewards, 0.0) / self.floor)
            if self.penalty:
                rewards = rewards - self.penalty * np.mean(self.pending**2, axis=1)
            for i in np.flatnonzero(dones):
                term = infos[i].get("terminal_observation")
                if term is not None:  # what the agent would have seen at the episode's end
                    self._push_row(int(i), term)
                    infos[i]["terminal_observation"] = self.hist[self.delay[i], i].astype(
                        np.float32
                    )
            self._push(obs)
            self._restart(dones, obs)
            return self._seen(), rewards, dones, infos

        def _push_row(self, i: int, obs: npt.NDArray[Any]) -> None:
            self.hist[1:, i] = self.hist[:-1, i].copy()
            self.hist[0, i] = obs

    return ResidualVecEnv


#: ``env -> policy``: how the caller builds a base on a design env
BaseFactory = Callable[[Any], Any]
