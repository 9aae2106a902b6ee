"""Behaviour cloning of a controller before reinforcement learning.

``armbench train --imitate lqr`` starts the agent from a copy of a controller instead of from
random weights: the expert drives the training envs (the randomised plants of the task) with a
Gaussian perturbation of every executed action, and the agent's actor is fitted to the expert's
*unperturbed* action in each visited state (DART, Laskey et al. 2017, "DART: Noise Injection for
Robust Imitation Learning": the perturbation shows the student the states its own errors lead
to, and the expert's correction there). PPO's value function is fitted to the discounted
(normalised) returns of the same episodes, so that its first advantage estimates are not noise.
Reinforcement learning then fine-tunes the clone on the task's reward; SAC and TD3 start
with the demonstrated transitions in their replay buffer (:func:`store`).

With the rate action (:mod:`armbench.agents.rate`) the label is the rate action that moves the
previous input onto the expert's input, clipped to the slew limit: the clone learns the
expert's law in velocity form, so an expert's integral action (a memory the agent's observation
lacks) is expressible, through the previous input the agent observes.

The expert is any policy with SB3's ``predict`` (an armbench baseline, a user's controller),
built on a single env of the training task with physical (not normalised) actions.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Imitation:
    """How to clone a controller before RL (``TrainConfig.imitation``).

    Attributes
    ----------
    expert : str
        The controller's name (``armbench train --imitate``; e.g. ``"lqr"``), kept with the run.
    steps : int
        Env steps of demonstrations, over all training envs.
    noise : float
        Standard deviation of the perturbation added to each executed action (normalised
        action units, the action box being ``[-1, 1]``).
    epochs : int
        Passes of Adam over the demonstrations.
    batch_size : int
    learning_rate : float
    critic_warmup : int
        Env steps of reinforcement learning during which the clone's actor is frozen and only
        the critic (value function) learns, so that the first actor updates follow a critic
        that has seen the clone act (0: none).
    bc_weight : float
        SAC/TD3 only: weight of a behaviour-cloning term kept in every actor update of
        reinforcement learning (TD3+BC, Fujimoto & Gu 2021): the actor's loss becomes
        ``loss + bc_weight * mean|Q| * mean((pi(s) - a_expert)^2)`` on a batch of
        ``batch_size`` demonstrations (0: none; TD3+BC's ``alpha = 2.5`` is
        ``bc_weight = 0.4``). It keeps the actor near the clone where the critic's action
        gradient is not yet trustworthy.

    Notes
    -----
    ``steps`` is rounded down to a multiple of the number of training envs. An off-policy
    model (SAC, TD3) learns from the first step after cloning (``learning_starts`` is set to
    0: SB3's random-action phase would replace the clone's actions).
    """

    expert: str
    steps: int = 200_000
    noise: float = 0.1
    epochs: int = 30
    batch_size: int = 1024
    learning_rate: float = 1e-3
    critic_warmup: int = 0
    bc_weight: float = 0.0

    def __post_init__(self) -> None:
        if not self.expert:
            raise ValueError("Imitation.expert must name the controller to clone, e.g. 'lqr'")
        for name in ("steps", "epochs", "batch_size"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"Imitation.{name} must be a positive integer, got {value!r}")
        if not isinstance(self.critic_warmup, int) or self.critic_warmup < 0:
            raise ValueError(
                f"Imitation.critic_warmup must be an integer >= 0, got {self.critic_warmup!r}"
            )
        if not (np.isfinite(self.noise) and 0.0 <= self.noise <= 1.0):
            raise ValueError(f"Imitation.noise must lie in [0, 1], got {self.noise!r}")
        if not (np.isfinite(self.learning_rate) and self.learning_rate > 0.0):
            raise ValueError(f"Imitation.learning_rate must be > 0, got {self.learning_rate!r}")
        if isinstance(self.bc_weight, bool) or not (
            isinstance(self.bc_weight, numbers.Real) and np.isfinite(self.bc_weight)
        ):
            raise ValueError(f"Imitation.bc_weight must be a finite number, got {self.bc_weight!r}")
        if self.bc_weight < 0.0:
            raise ValueError(f"Imitation.bc_weight must be >= 0, got {self.bc_weight!r}")


@dataclass(frozen=True)
class Demonstrations:
    """What the expert did (one row per env step and env).

    Attributes
    ----------
    obs : ndarray, shape (N, d)
        Unnormalised agent observations (with the previous input for a rate agent).
    actions : ndarray, shape (N, m)
        The expert's unperturbed action in the agent's action space, in ``[-1, 1]``.
    returns : ndarray, shape (N,)
        Discounted sum of the (normalised) training rewards from each step to its episode's
        end; NaN where the episode did not end within the demonstrations.
    """

    obs: FloatArray
    actions: FloatArray
    returns: FloatArray


@dataclass(frozen=True)
class CloneReport:
    """The fit of the clone (recorded in the run's ``imitation.json``).

    Attributes
    ----------
    samples : int
    action_rmse : float
        Root mean squared error of the clone's deterministic action against the labels
        (normalised action units), after the fit.
    initial_action_rmse : float
        The same before the fit.
    expert_return : float or None
        Mean undiscounted training return (the training reward's units per episode) of the
        expert's finished, perturbed episodes; None when no episode finished within the
        demonstrations (then PPO's value function is not fitted either).
    episodes : int
        Finished episodes in the demonstrations.
    """

    samples: int
    action_rmse: float
    initial_action_rmse: float
    expert_return: float | None
    episodes: int


def expert_labels(
    expert_u: FloatArray, u_max: FloatArray, u_prev: FloatArray | None, rate_step: FloatArray | None
) -> FloatArray:
    """The agent's action that reproduces the expert's physical input ``expert_u`` (B, n).

    Without a rate action, the normalised input ``u / u_max``; with one, the rate action that
    moves the normalised previous input ``u_prev`` onto it, ``(u / u_max - u_prev) / step``;
    both clipped to ``[-1, 1]``.
    """
    target = np.clip(expert_u / u_max, -1.0, 1.0)
    if rate_step is None or u_prev is None:
        return target
    return np.clip((target - u_prev) / rate_step, -1.0, 1.0)


@dataclass(frozen=True)
class ActionLayout:
    """Where the agent's observation and action differ from the expert's.

    Attributes
    ----------
    n_native_obs : int
        The env's own observation entries (what the expert sees); a rate agent's observation
        has its previous normalised input after them.
    u_max : ndarray, shape (n,)
        Actuator limits (input units).
    rate_step : ndarray, shape (n,), optional
        A rate agent's largest move of the normalised input per decision (None: the action
        is the input).
    """

    n_native_obs: int
    u_max: FloatArray
    rate_step: FloatArray | None = None

    def expert_obs(self, obs: FloatArray) -> FloatArray:
        """The expert's part (B, n_native_obs) of a batch of agent observations."""
        return obs[:, : self.n_native_obs]

    def labels(self, expert_u: FloatArray, obs: FloatArray) -> FloatArray:
        """The agent's actions (:func:`expert_labels`) for the expert's inputs (B, n) in the
        agent observations ``obs`` (B, d)."""
        u_prev = obs[:, self.n_native_obs :] if self.rate_step is not None else None
        return expert_labels(expert_u, self.u_max, u_prev, self.rate_step)


def discounted_returns(
    rewards: FloatArray, dones: npt.NDArray[np.bool_], gamma: float
) -> FloatArray:
    """Discounted return of every step (T, B) to its episode's end; NaN after the last end.

    ``dones[t, b]`` marks that env ``b``'s episode ended with step ``t``.
    """
    out = np.full(rewards.shape, np.nan)
    acc = np.full(rewards.shape[1], np.nan)
    for t in range(rewards.shape[0] - 1, -1, -1):
        acc = np.where(dones[t], rewards[t], rewards[t] + gamma * acc)
        out[t] = acc
    return out


def demonstrate(
    venv: Any,
    expert: Any,
    layout: ActionLayout,
    imitation: Imitation,
    gamma: float,
    seed: int,
    replay_buffer: Any = None,
) -> tuple[Demonstrations, float | None, int]:
    """Run ``expert`` on the training vector env ``venv`` (SB3 ``VecNormalize``, which updates
    its statistics) with perturbed actions.

    Returns the demonstrations, the mean undiscounted return of the finished episodes (None
    if none finished) and their number. With ``replay_buffer`` (an off-policy model's), every
    executed transition is also stored there as SB3 stores its own (unnormalised observations
    and rewards, the terminal observation of a finished episode), so that the critic learns
    from them.

    Raises
    ------
    ValueError
        The expert's input is not finite (it diverged).
    """
    rng = np.random.default_rng(seed)
    n_envs = venv.num_envs
    steps = max(1, imitation.steps // n_envs)
    venv.reset()
    raw = np.asarray(venv.get_original_obs(), dtype=np.float64)
    state: Any = None
    starts = np.ones(n_envs, dtype=bool)
    obs, labels, rewards, dones = [], [], [], []
    ep_return, finished = np.zeros(n_envs), []
    for _ in range(steps):
        try:
            u, state = expert.predict(layout.expert_obs(raw), state, starts, deterministic=True)
        except ArithmeticError as e:  # a baseline's ControllerDivergedError
            raise ValueError(
                f"the expert {imitation.expert!r} diverged on the randomised training envs "
                f"({e}); it cannot be cloned there: lower --imitate-noise or clone another "
                "controller"
            ) from e
        u = np.asarray(u, dtype=np.float64).reshape(n_envs, -1)
        if not np.all(np.isfinite(u)):
            raise ValueError(
                f"the expert {imitation.expert!r} returned a non-finite input on the training "
                "envs; it cannot be cloned on this task"
            )
        label = layout.labels(u, raw)
        act = np.clip(label + imitation.noise * rng.standard_normal(label.shape), -1.0, 1.0)
        obs.append(raw)
        labels.append(label)
        _, reward, done, infos = venv.step(act.astype(np.float32))
        raw_reward = np.asarray(venv.get_original_reward(), dtype=np.float64)
        if replay_buffer is not None:
            store(replay_buffer, venv, raw, act, raw_reward, done, infos)
        ep_return += raw_reward
        finished += list(ep_return[done])
        ep_return[done] = 0.0
        rewards.append(np.asarray(reward, dtype=np.float64))
        dones.append(np.asarray(done, dtype=bool))
        raw = np.asarray(venv.get_original_obs(), dtype=np.float64)
        starts = np.asarray(done, dtype=bool)
    returns = discounted_returns(np.stack(rewards), np.stack(dones), gamma)
    demos = Demonstrations(
        obs=np.concatenate(obs), actions=np.concatenate(labels), returns=returns.reshape(-1)
    )
    mean_return = float(np.mean(finished)) if finished else None
    return demos, mean_return, len(finished)


def store(
    buffer: Any,
    venv: Any,
    obs: FloatArray,
    action: FloatArray,
    reward: FloatArray,
    done: npt.NDArray[np.bool_],
    infos: list[dict[str, Any]],
) -> None:
    """Add one step of every env to an SB3 replay buffer (after ``venv.step``)."""
    next_obs = np.array(venv.get_original_obs(), dtype=np.float64)
    for i in np.flatnonzero(done):
        last = infos[i].get("terminal_observation")
        if last is not None:  # VecNormalize normalised it
            next_obs[i] = venv.unnormalize_obs(last)
    buffer.add(obs, next_obs, action, reward, done, infos)


def _actor_output(model: Any, obs: Any) -> Any:
    """The deterministic action of an SB3 PPO, SAC or TD3 model (differentiable)."""
    name = type(model).__name__
    if name == "PPO":
        return model.policy.get_distribution(obs).mode()
    if name == "SAC":
        return model.actor(obs, deterministic=True)
    if name == "TD3":
        return model.actor(obs)
    raise ValueError(f"cannot clone into a {name} model; use PPO, SAC or TD3")


def fit_clone(
    model: Any,
    normalize_obs: Callable[[FloatArray], FloatArray],
    demos: Demonstrations,
    imitation: Imitation,
    seed: int,
) -> tuple[float, float]:
    """Fit the model's actor to the labels (PPO's value function to the returns, SAC's log-std
    to the log of the demonstrations' perturbation) by Adam on the mean squared error; returns
    the action RMSE before and after."""
    import torch

    gen = torch.Generator().manual_seed(seed)
    obs = torch.as_tensor(normalize_obs(demos.obs), dtype=torch.float32)
    target = torch.as_tensor(demos.actions, dtype=torch.float32)
    returns = torch.as_tensor(demos.returns, dtype=torch.float32)
    has_value = type(model).__name__ == "PPO"
    # SAC's exploration is its actor's state-dependent log-std: fitted to the demonstrations'
    # perturbation (pre-squash), so that it first explores around the clone
    log_noise = math.log(max(imitation.noise, 1e-3)) if type(model).__name__ == "SAC" else None
    policy = model.policy
    params = list(policy.parameters())
    optimizer = torch.optim.Adam(params, lr=imitation.learning_rate)

    def rmse() -> float:
        with torch.no_grad():
            chunks = zip(obs.split(8192), target.split(8192), strict=True)
            err = torch.cat([_actor_output(model, o) - t for o, t in chunks])
        return float(torch.sqrt(torch.mean(err**2)))

    before = rmse()
    policy.set_training_mode(True)
    n = obs.shape[0]
    for _ in range(imitation.epochs):
        order = torch.randperm(n, generator=gen)
        for idx in order.split(imitation.batch_size):
            loss = torch.mean((_actor_output(model, obs[idx]) - target[idx]) ** 2)
            if log_noise is not None:  # SAC explores as the demonstrations did
                _, log_std, _ = model.actor.get_action_dist_params(obs[idx])
                loss = loss + torch.mean((log_std - log_noise) ** 2)
            if has_value:
                ret = returns[idx]
                known = ~torch.isnan(ret)
                if bool(known.any()):
                    value = policy.predict_values(obs[idx][known]).squeeze(-1)
                    loss = loss + torch.mean((value - ret[known]) ** 2)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
    policy.set_training_mode(False)
    if type(model).__name__ in ("SAC", "TD3"):
        _sync_targets(model)
    return before, rmse()


def actor_parameters(model: Any) -> list[Any]:
    """The parameters of an SB3 PPO, SAC or TD3 model's actor (PPO: its policy network, action
    head and exploration log-std; not the value network)."""
    name = type(model).__name__
    if name == "PPO":
        policy = model.policy
        params = [*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters()]
        log_std = getattr(policy, "log_std", None)
        return params + ([log_std] if log_std is not None else [])
    if name in ("SAC", "TD3"):
        return list(model.actor.parameters())
    raise ValueError(f"no actor to freeze in a {name} model; use PPO, SAC or TD3")


def critic_warmup_callback(steps: int) -> Any:
    """An SB3 callback that freezes the actor for the first ``steps`` env steps of learning
    (``requires_grad`` off: its optimiser skips it) and then releases it."""
    from stable_baselines3.common.callbacks import BaseCallback

    class CriticWarmup(BaseCallback):
        def _on_training_start(self) -> None:
            self.frozen = actor_parameters(self.model)
            self._freeze(self.model.num_timesteps < steps)

        def _freeze(self, frozen: bool) -> None:
            for p in self.frozen:
                p.requires_grad_(not frozen)

        def _on_step(self) -> bool:
            if self.model.num_timesteps >= steps:
                self._freeze(False)
            return True

    return CriticWarmup()


class BehaviourCloningTerm:
    """TD3+BC's behaviour-cloning term on an SB3 SAC or TD3 actor, as a step pre-hook of the
    actor's optimiser (:func:`regularize_actor` installs it).

    SB3 updates the actor by ``zero_grad(); actor_loss.backward(); step()``. Before each
    ``step`` this hook adds the gradient of ``weight * mean|Q| * mean((pi(s) - a)^2)`` over a
    random batch of ``batch_size`` demonstrations (``pi(s)``: the deterministic action;
    ``mean|Q|``: the smaller of the critics' values of it on that batch, held constant, so
    that the weight does not depend on the reward's scale; TD3+BC takes TD3's first critic).
    So the step follows the gradient of the sum of SB3's actor loss and the term, as TD3+BC's
    does. While the actor is frozen (a critic warm-up) nothing is added. The optimiser stays
    SB3's own (its state is what is saved and loaded).
    """

    def __init__(
        self,
        model: Any,
        demos: Demonstrations,
        normalize_obs: Callable[[FloatArray], FloatArray],
        weight: float,
        batch_size: int,
        seed: int,
    ) -> None:
        import torch

        self.model = model
        self.demos = demos
        self.normalize_obs = normalize_obs
        self.weight = float(weight)
        self.batch_size = int(batch_size)
        self.generator = torch.Generator().manual_seed(seed)
        self.targets = torch.as_tensor(demos.actions, dtype=torch.float32)
        self.handle: Any = None  # the hook's handle (``handle.remove()`` uninstalls it)

    def loss(self) -> Any:
        """The term on a fresh batch of demonstrations (differentiable in the actor)."""
        import torch

        n = self.demos.obs.shape[0]
        idx = torch.randint(n, (min(self.batch_size, n),), generator=self.generator)
        obs = torch.as_tensor(self.normalize_obs(self.demos.obs[idx.numpy()]), dtype=torch.float32)
        act = _actor_output(self.model, obs)
        with torch.no_grad():
            q = torch.cat(self.model.critic(obs, act), dim=1).min(dim=1).values
            scale = q.abs().mean()
        return self.weight * scale * torch.mean((act - self.targets[idx]) ** 2)

    def __call__(self, optimizer: Any, args: Any, kwargs: Any) -> None:
        """The step pre-hook: backpropagate the term into the actor's gradients."""
        import torch

        trainable = any(
            p.requires_grad for group in optimizer.param_groups for p in group["params"]
        )
        if trainable and self.weight > 0.0:
            with torch.enable_grad():
                self.loss().backward()


def regularize_actor(
    model: Any,
    demos: Demonstrations,
    normalize_obs: Callable[[FloatArray], FloatArray],
    weight: float,
    batch_size: int,
    seed: int,
) -> BehaviourCloningTerm:
    """Give an SB3 SAC or TD3 model's actor TD3+BC's behaviour-cloning term on ``demos`` in
    every update from now on (:class:`BehaviourCloningTerm`, a step pre-hook of
    ``model.actor.optimizer``; a model loaded again has a new optimiser, without it).

    Raises
    ------
    ValueError
        The model is not SAC or TD3 (PPO has no critic of actions to regularise against).
    """
    if type(model).__name__ not in ("SAC", "TD3"):
        raise ValueError(
            f"a behaviour-cloning term needs an off-policy actor-critic (SAC or TD3), not a "
            f"{type(model).__name__}; drop bc_weight (--bc-weight) for it"
        )
    term = BehaviourCloningTerm(model, demos, normalize_obs, weight, batch_size, seed)
    term.handle = model.actor.optimizer.register_step_pre_hook(term)
    return term


def _sync_targets(model: Any) -> None:
    """Copy the fitted actor into TD3's target actor (SAC has none)."""
    target = getattr(model, "actor_target", None)
    if target is not None:
        target.load_state_dict(model.actor.state_dict())


def clone(
    model: Any,
    venv: Any,
    expert: Any,
    layout: ActionLayout,
    imitation: Imitation,
    gamma: float,
    seed: int,
) -> tuple[CloneReport, Demonstrations]:
    """Demonstrate (:func:`demonstrate`) and fit (:func:`fit_clone`) in one call; an off-policy
    model's replay buffer receives the demonstrated transitions. Returns the fit's report and
    the demonstrations."""
    buffer = getattr(model, "replay_buffer", None)
    demos, mean_return, episodes = demonstrate(venv, expert, layout, imitation, gamma, seed, buffer)
    before, after = fit_clone(model, venv.normalize_obs, demos, imitation, seed)
    report = CloneReport(
        samples=int(demos.obs.shape[0]),
        action_rmse=after,
        initial_action_rmse=before,
        expert_return=mean_return,
        episodes=episodes,
    )
    return report, demos


__all__ = [
    "ActionLayout",
    "BehaviourCloningTerm",
    "CloneReport",
    "Demonstrations",
    "Imitation",
    "actor_parameters",
    "clone",
    "critic_warmup_callback",
    "demonstrate",
    "discounted_returns",
    "expert_labels",
    "fit_clone",
    "regularize_actor",
    "store",
]
