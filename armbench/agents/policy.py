"""A loaded agent as a policy: SB3's ``predict`` on the armbench observation (numpy MLP)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt

from armbench.agents.artifact import Layer
from armbench.agents.rate import RateAction
from armbench.envs import loop
from armbench.predict_adapter import as_batch, recurrent_state, unbatch

FloatArray = npt.NDArray[np.float64]

_KINDS = {
    "linear": loop.LAYER_LINEAR,
    "tanh": loop.LAYER_TANH,
    "relu": loop.LAYER_RELU,
    "hardtanh": loop.LAYER_HARDTANH,
}


def pack_network(
    layers: list[Layer],
    squash: int,
    normalisation: tuple[FloatArray, FloatArray, float] | None = None,
) -> tuple[Any, ...]:
    """The actor in the packed form of :func:`armbench.envs.loop.mlp_actions`.

    ``squash`` is one of ``loop.SQUASH_*``; ``normalisation`` is ``(mean, std, clip)`` of the
    observation (None: none).

    Raises
    ------
    ValueError
        A layer of a kind the packed form does not know.
    """
    unknown = sorted({layer.kind for layer in layers} - set(_KINDS))
    if unknown:
        raise ValueError(f"actor layers of unknown kind {unknown}; known: {sorted(_KINDS)}")
    count = len(layers)
    linear = [layer for layer in layers if layer.kind == "linear"]
    w_shape = np.zeros((count, 2), dtype=np.int64)
    w_off = np.zeros(count, dtype=np.int64)
    b_off = np.zeros(count, dtype=np.int64)
    w_at = b_at = 0
    for i, layer in enumerate(layers):
        w_off[i], b_off[i] = w_at, b_at
        if layer.kind == "linear":
            w_shape[i] = layer.w.shape
            w_at += layer.w.size
            b_at += layer.b.size
    w_flat = np.concatenate([np.ravel(v.w) for v in linear]) if linear else np.zeros(0)
    b_flat = np.concatenate([np.ravel(v.b) for v in linear]) if linear else np.zeros(0)
    width = int(w_shape[0, 1]) if linear and layers[0].kind == "linear" else 0
    mean, std, clip = normalisation or (np.zeros(width), np.ones(width), np.inf)
    return (
        np.array([_KINDS[layer.kind] for layer in layers], dtype=np.int64),
        np.ascontiguousarray(w_flat, dtype=np.float64),
        w_off,
        w_shape,
        np.ascontiguousarray(b_flat, dtype=np.float64),
        b_off,
        np.array([layer.low for layer in layers], dtype=np.float64),
        np.array([layer.high for layer in layers], dtype=np.float64),
        np.ascontiguousarray(mean, dtype=np.float64),
        np.ascontiguousarray(std, dtype=np.float64),
        float(clip),
        normalisation is not None,
        int(squash),
    )


def mlp_forward(layers: list[Layer], x: FloatArray) -> FloatArray:
    """Evaluate the exported actor (the network alone) on a batch ``x`` (B, d)."""
    net = pack_network(layers, loop.SQUASH_NONE)
    return np.asarray(loop.mlp_actions(np.ascontiguousarray(x, dtype=np.float64), net))


def _zeros(n_states: int) -> Callable[[int], FloatArray]:
    """The hold state at an episode's start: no step taken, no action held."""
    return lambda n_envs: np.zeros((n_envs, n_states))


class LearnedPolicy:
    """A trained agent with the policy protocol's ``predict`` (deterministic actions).

    The observation is normalised with the statistics frozen at the end of training, the actor
    gives an action in ``[-1, 1]`` (tanh-squashed for SAC/TD3, clipped for PPO), and the action
    is returned in the env's action units: normalised when the env was made with
    ``normalize_actions=True``, physical (N m, V) otherwise. With ``action_repeat = k`` the agent
    decides every ``k``-th step and holds its action in between (``state`` carries the
    counter and the held action; ``episode_start`` restarts it).
    """

    def __init__(self, meta: dict[str, Any], layers: list[Layer]) -> None:
        self.meta = meta
        self.layers = layers
        self.name = str(meta.get("name", "agent"))
        self.obs_names = tuple(meta["obs_names"])
        norm = meta.get("obs_normalization")
        self.obs_mean = None if norm is None else np.asarray(norm["mean"], dtype=np.float64)
        self.obs_std = (
            None if norm is None else np.sqrt(np.asarray(norm["var"], float) + norm["epsilon"])
        )
        self.obs_clip = None if norm is None else float(norm["clip"])
        self.squash = str(meta["squash"])
        self.u_max = np.asarray(meta["u_max"], dtype=np.float64)
        self.action_repeat = int(meta.get("action_repeat", 1))
        self.normalized_actions = True
        self.n_actions = len(self.u_max)
        stats = (
            None
            if self.obs_mean is None or self.obs_std is None or self.obs_clip is None
            else (self.obs_mean, self.obs_std, self.obs_clip)
        )
        squash = loop.SQUASH_TANH if self.squash == "tanh" else loop.SQUASH_CLIP
        #: the actor, normalisation and squashing in :func:`armbench.envs.loop.mlp_actions`'s form
        self.network = pack_network(layers, squash, stats)
        #: the env's observation entries the agent reads (all of ``obs_names`` here)
        self.env_obs_names = self.obs_names

    def for_env(self, env: Any) -> LearnedPolicy:
        """Check the env's observation layout and adopt its action convention."""
        base = getattr(env, "unwrapped", env)
        names = tuple(getattr(base, "obs_names", ()))
        if names != self.env_obs_names:
            raise ValueError(
                f"agent {self.name!r} was trained on observations {list(self.env_obs_names)} "
                f"({self.meta.get('env_id')}), but this env observes {list(names)}; make the env "
                "with the agent's task defaults"
            )
        self.normalized_actions = bool(getattr(base, "normalize_actions", False))
        return self

    def actions(self, obs: npt.NDArray[Any]) -> FloatArray:
        """Deterministic normalised actions in ``[-1, 1]`` for a batch of observations."""
        x = np.asarray(obs, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != len(self.obs_names):
            raise ValueError(
                f"observation batch must have shape (n_envs, {len(self.obs_names)}), got {x.shape}"
            )
        return np.asarray(loop.mlp_actions(np.ascontiguousarray(x), self.network))

    def predict(
        self,
        observation: npt.NDArray[Any],
        state: Any = None,
        episode_start: npt.NDArray[Any] | None = None,
        deterministic: bool = True,
    ) -> tuple[npt.NDArray[np.float32], FloatArray | None]:
        """SB3-compatible: actions (and the hold state when ``action_repeat > 1``).

        Raises
        ------
        TypeError
            A residual agent's network (its actions are a correction of its base's input, not
            an input): deploy it with :func:`armbench.evaluate.run.residual.residual_policy`.
        """
        if self.meta.get("residual") is not None:
            base = self.meta["residual"].get("base")
            raise TypeError(
                f"{self.name!r} is a residual agent: its network's output is a correction of "
                f"{base!r}'s input, not an input. Deploy it with its base: "
                "armbench.evaluate.run.residual.residual_policy("
                "armbench.agents.load(name, env), env) "
                "(armbench evaluate does this for it)"
            )
        batch, single = as_batch(observation)
        a = self.actions(batch)
        next_state = None
        if self.action_repeat > 1:  # state: [steps since the decision, held action]
            n_held = 1 + self.n_actions
            held = recurrent_state(
                state, batch.shape[0], n_held, episode_start, _zeros(n_held), self.name
            )
            decide = held[:, 0] % self.action_repeat == 0
            a = np.where(decide[:, None], a, held[:, 1:])
            held[:, 1:] = a
            held[:, 0] += 1
            next_state = held
        out = a if self.normalized_actions else a * self.u_max
        return unbatch(np.asarray(out, dtype=np.float32), next_state, single)


class RatePolicy(LearnedPolicy):
    """A trained agent with the rate action (:mod:`armbench.agents.rate`): its network sees
    the env's observation and its previous input ``u_(k-1) / u_max``, and its action moves the
    input by at most ``rate.step`` (normalised) per period. ``predict``'s state is the
    normalised previous input (B, n), zero at an episode's start. The evaluator's compiled
    loop runs the same law (:func:`armbench.envs.loop.run_law_episodes`)."""

    def __init__(self, meta: dict[str, Any], layers: list[Layer]) -> None:
        super().__init__(meta, layers)
        self.rate = RateAction(step=np.asarray(meta["rate_step"], dtype=np.float64))
        #: the env's observation entries (the network's inputs without the previous input)
        self.env_obs_names = self.obs_names[: -self.n_actions]

    def predict(
        self,
        observation: npt.NDArray[Any],
        state: Any = None,
        episode_start: npt.NDArray[Any] | None = None,
        deterministic: bool = True,
    ) -> tuple[npt.NDArray[np.float32], FloatArray | None]:
        """SB3-compatible: actions and the state (the normalised input just commanded)."""
        batch, single = as_batch(observation)
        x = np.asarray(batch, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != len(self.env_obs_names):
            raise ValueError(
                f"observation batch must have shape (n_envs, {len(self.env_obs_names)}), "
                f"got {x.shape}"
            )
        n = self.n_actions
        u_prev = recurrent_state(state, x.shape[0], n, episode_start, _zeros(n), self.name)
        a = self.actions(np.concatenate([x, u_prev], axis=1))
        u = self.rate.apply(u_prev, a)
        out = u if self.normalized_actions else u * self.u_max
        return unbatch(np.asarray(out, dtype=np.float32), u, single)


def policy_from_file(meta: dict[str, Any], layers: list[Layer]) -> LearnedPolicy:
    """The policy an agent file describes: a :class:`RatePolicy` for ``action_mode="rate"``."""
    return (RatePolicy if meta.get("action_mode") == "rate" else LearnedPolicy)(meta, layers)
