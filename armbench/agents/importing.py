"""Import Stable-Baselines3 models and rl_zoo3 experiments into the safe agent format.

An SB3 ``model.zip`` (and ``vecnormalize.pkl``) are pickles: loading them runs code from the
file, so :func:`import_agent` reads them only with ``trust=True`` (``--trust`` on the command
line) — give it files you made or whose origin you trust. What it writes is the pickle-free
format of :mod:`armbench.agents.artifact` (JSON, a NumPy archive, a checksummed manifest), which
the evaluator then loads without unpickling, like the shipped agents.

The actor is exported layer by layer, with the observation statistics of the ``VecNormalize``.
Actions: the model's action box is mapped affinely onto the env's actuator limits, which is what
``normalize_actions=True`` (or Gymnasium's ``RescaleAction``) did in training; a box that is
neither ``[-1, 1]`` nor the target env's own action space is refused (make the target env with
the env kwargs the model was trained with). Before anything is written, the exported agent's
actions are compared with ``model.predict`` on 1,000 observations drawn from the env; the import
is refused when they differ by more than ``1e-6`` of the action range.

Supported: PPO, A2C, SAC, TD3 and DDPG with MLP policies on the flat armbench observation.
CNN, recurrent and multi-input policies are refused with the policy class named.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from armbench.agents.artifact import AgentFileError, Layer, export_actor_layers, write_agent
from armbench.agents.policy import LearnedPolicy

#: SB3 algorithms whose deterministic actor can be exported (class name -> algo name).
SUPPORTED_ALGOS = {"PPO": "ppo", "A2C": "a2c", "SAC": "sac", "TD3": "td3", "DDPG": "ddpg"}
#: Policy classes with a flat MLP actor.
MLP_POLICIES = {"ActorCriticPolicy", "MlpPolicy", "SACPolicy", "TD3Policy"}
#: The exported actions must agree with ``model.predict`` to this fraction of the action range.
IMPORT_TOLERANCE = 1e-6
#: Observations drawn from the env for that check.
CHECK_OBSERVATIONS = 1000


class ImportRefusedError(ValueError):
    """A model cannot be imported (unsupported policy, another observation layout, an action
    space that does not map onto the env, or exported actions that disagree with the model)."""


@dataclass(frozen=True)
class SB3Model:
    """A Stable-Baselines3 model as an evaluator entry (see :func:`armbench.evaluate.evaluate`).

    Attributes
    ----------
    model : stable_baselines3.common.base_class.BaseAlgorithm
        The trained model (PPO, A2C, SAC, TD3 or DDPG with an MLP policy).
    vecnormalize : VecNormalize, optional
        Its observation statistics (default: the model's own ``get_vec_normalize_env()``).
    task : str, optional
        The armbench task or env id it was trained on (default: read from the model's env).
    env_kwargs : mapping
        Env keyword arguments of its training env (e.g. ``{"normalize_actions": True}``).
    """

    model: Any
    vecnormalize: Any = None
    task: str | None = None
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)


def is_sb3_model(obj: Any) -> bool:
    """Whether ``obj`` is a Stable-Baselines3 ``BaseAlgorithm`` (without importing SB3)."""
    return any(
        c.__name__ == "BaseAlgorithm" and c.__module__.startswith("stable_baselines3")
        for c in type(obj).__mro__
    )


def algo_name(model: Any) -> str:
    """``ppo``, ``a2c``, ``sac``, ``td3`` or ``ddpg`` (ImportRefusedError otherwise)."""
    cls = type(model)
    if cls.__name__ in SUPPORTED_ALGOS and cls.__module__.startswith("stable_baselines3"):
        return SUPPORTED_ALGOS[cls.__name__]
    policy = type(getattr(model, "policy", None)).__name__
    raise ImportRefusedError(
        f"cannot import a {cls.__module__}.{cls.__name__} model (policy {policy}): only "
        f"{', '.join(SUPPORTED_ALGOS)} from stable_baselines3 with MLP policies are supported"
    )


def _check_policy(model: Any) -> None:
    from gymnasium import spaces
    from stable_baselines3.common.torch_layers import FlattenExtractor

    policy = model.policy
    name = type(policy).__name__
    owner = getattr(policy, "actor", None) or policy  # SAC/TD3: the actor's own extractor
    extractor = getattr(owner, "features_extractor", None)
    if name not in MLP_POLICIES or not isinstance(extractor, FlattenExtractor):
        raise ImportRefusedError(
            f"cannot import policy {name} (features extractor {type(extractor).__name__}): "
            "only MLP policies on the flat armbench observation can be exported (CNN, recurrent "
            "and multi-input policies are not supported)"
        )
    if (
        not isinstance(model.observation_space, spaces.Box)
        or len(model.observation_space.shape) != 1
    ):
        raise ImportRefusedError(
            f"the model observes {model.observation_space}; armbench observations are flat "
            "Box vectors"
        )
    if not isinstance(model.action_space, spaces.Box) or len(model.action_space.shape) != 1:
        raise ImportRefusedError(f"the model acts in {model.action_space}; a Box is needed")


def actor_layers(model: Any) -> tuple[list[Layer], str]:
    """The deterministic actor of an SB3 model as layers producing normalised actions.

    Returns the layers and the squashing applied after them (``tanh`` or ``clip`` to
    ``[-1, 1]``). A clipped actor acting in a box other than ``[-1, 1]`` gets a final affine
    layer mapping its box onto ``[-1, 1]``.
    """
    import torch.nn as nn

    algo = algo_name(model)
    _check_policy(model)
    if algo in ("ppo", "a2c"):
        pol = model.policy
        actor: Any = nn.Sequential(pol.mlp_extractor.policy_net, pol.action_net)
        squash = "tanh" if pol.squash_output else "clip"
    elif algo == "sac":  # SquashedDiagGaussian: tanh of the mean action
        actor, squash = nn.Sequential(model.actor.latent_pi, model.actor.mu), "tanh"
    else:  # TD3/DDPG: the actor ends in its own Tanh, predict() rescales to the box
        actor, squash = model.actor.mu, "tanh_done"
    layers = export_actor_layers(actor)
    if squash == "tanh_done":
        return layers, "clip"
    if squash == "clip":
        low, high = _box(model.action_space)
        half, centre = (high - low) / 2.0, (high + low) / 2.0
        if not (np.allclose(half, 1.0) and np.allclose(centre, 0.0)):
            layers.append(Layer("linear", np.diag(1.0 / half), -centre / half))
    return layers, squash


def _box(space: Any) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    low = np.asarray(space.low, dtype=np.float64)
    high = np.asarray(space.high, dtype=np.float64)
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high > low)):
        raise ImportRefusedError(f"the model's action space {space} is not a bounded box")
    return low, high


def obs_normalization(vecnormalize: Any) -> dict[str, Any] | None:
    """The frozen observation statistics of a ``VecNormalize`` (None: no normalisation)."""
    if vecnormalize is None or not getattr(vecnormalize, "norm_obs", False):
        return None
    rms = vecnormalize.obs_rms
    if isinstance(rms, dict):
        raise ImportRefusedError("dict observation statistics (multi-input) are not supported")
    return {
        "mean": np.asarray(rms.mean, dtype=np.float64).tolist(),
        "var": np.asarray(rms.var, dtype=np.float64).tolist(),
        "epsilon": float(vecnormalize.epsilon),
        "clip": float(vecnormalize.clip_obs),
    }


def _check_actions_map(model: Any, env: Any) -> None:
    low, high = _box(model.action_space)
    env_low, env_high = _box(env.action_space)
    unit = np.allclose(low, -1.0) and np.allclose(high, 1.0)
    if low.shape != env_low.shape:
        raise ImportRefusedError(
            f"the model has {low.size} actions, the env {env_low.size}: it was trained for "
            "another plant"
        )
    if not unit and not (np.allclose(low, env_low) and np.allclose(high, env_high)):
        raise ImportRefusedError(
            f"the model's action space [{low.tolist()}, {high.tolist()}] is neither normalised "
            f"[-1, 1] nor the env's [{env_low.tolist()}, {env_high.tolist()}]: make the target "
            "env with the env kwargs the model was trained with (e.g. action_limit)"
        )


def check_observations(env: Any, n: int = CHECK_OBSERVATIONS, seed: int = 0) -> np.ndarray:
    """``n`` observations drawn from ``env``'s task: resets over seeds, then random actions."""
    from armbench.envs.vector import ArmVectorEnv

    base = env.unwrapped
    rows = 50
    venv = ArmVectorEnv(rows, task=base.task)
    obs, _ = venv.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [obs]
    while sum(o.shape[0] for o in out) < n:
        u = rng.uniform(-1.0, 1.0, size=(rows, base.sim.n)) * base.sim.umax
        obs, *_ = venv.step(u.astype(np.float32))
        out.append(obs)
    return np.concatenate(out)[:n]


def verify_import(model: Any, vecnormalize: Any, agent: LearnedPolicy, env: Any) -> float:
    """Largest difference, as a fraction of the half action range, between the exported
    agent's actions and ``model.predict`` on :data:`CHECK_OBSERVATIONS` observations."""
    obs = check_observations(env)
    model_in = obs if vecnormalize is None else vecnormalize.normalize_obs(obs)
    theirs, _ = model.predict(model_in, deterministic=True)
    low, high = _box(model.action_space)
    theirs_unit = (np.asarray(theirs, dtype=np.float64) - (high + low) / 2.0) / ((high - low) / 2)
    ours = agent.actions(obs)
    return float(np.max(np.abs(ours - theirs_unit)))


def export_sb3(
    model: Any,
    env: Any,
    vecnormalize: Any = None,
    name: str | None = None,
    meta: Mapping[str, Any] | None = None,
) -> tuple[dict[str, Any], list[Layer]]:
    """The safe-format metadata and layers of ``model`` for ``env``'s task, verified.

    Parameters
    ----------
    model : BaseAlgorithm
        A loaded SB3 model.
    env : gymnasium.Env
        An armbench env made as the model was trained (same observation layout and limits).
    vecnormalize : VecNormalize, optional
        The model's observation statistics.
    name : str, optional
        Agent name (default ``<algo>-<task>``).
    meta : mapping, optional
        Extra metadata to record (origin, hashes).

    Raises
    ------
    ImportRefusedError
        Unsupported model, another observation layout, actions that cannot be mapped, or
        exported actions that differ from ``model.predict`` by more than the tolerance.
    """
    from armbench.envs.tasks import TASKS

    base = env.unwrapped
    if not hasattr(base, "obs_names"):
        raise ImportRefusedError(f"{type(base).__name__} is not an armbench env")
    algo = algo_name(model)
    _check_policy(model)
    if tuple(model.observation_space.shape) != tuple(env.observation_space.shape):
        raise ImportRefusedError(
            f"the model observes vectors of shape {tuple(model.observation_space.shape)}, the "
            f"env {base.task.name!r} gives {tuple(env.observation_space.shape)} "
            f"({list(base.obs_names)}): it was trained on another observation layout; make the "
            "env with the kwargs it was trained with"
        )
    _check_actions_map(model, env)
    layers, squash = actor_layers(model)
    task = base.task.name
    repeat = _action_repeat(base.task.dt, TASKS[task].dt if task in TASKS else base.task.dt)
    doc: dict[str, Any] = {
        "name": name or f"{algo}-{task}",
        "algo": algo,
        "task": task,
        "env_id": getattr(getattr(env, "spec", None), "id", None) or f"armbench task {task}",
        "train_env_kwargs": {},
        "action_repeat": repeat,
        "obs_names": list(base.obs_names),
        "u_max": np.asarray(base.sim.umax, dtype=np.float64).tolist(),
        "squash": squash,
        "obs_normalization": obs_normalization(vecnormalize),
        **(meta or {}),
    }
    norm = doc["obs_normalization"]
    obs_dim = len(base.obs_names)
    if norm is not None and (len(norm["mean"]) != obs_dim or len(norm["var"]) != obs_dim):
        raise ImportRefusedError(
            f"the VecNormalize statistics are of {len(norm['mean'])} observations, the env "
            f"{task!r} gives {obs_dim}: they come from another env; pass the vecnormalize.pkl "
            "saved with this model"
        )
    agent = LearnedPolicy(doc, layers)
    diff = verify_import(model, vecnormalize, agent, env)
    if not diff <= IMPORT_TOLERANCE:
        raise ImportRefusedError(
            f"the exported actor's actions differ from model.predict by up to {diff:.3g} of the "
            f"action range on {CHECK_OBSERVATIONS} observations (tolerance {IMPORT_TOLERANCE}); "
            "the policy has a structure the exporter does not reproduce"
        )
    doc["import_check"] = {
        "observations": CHECK_OBSERVATIONS,
        "max_abs_diff_of_half_range": diff,
        "tolerance": IMPORT_TOLERANCE,
    }
    return doc, layers


def _action_repeat(train_dt: float, task_dt: float) -> int:
    ratio = train_dt / task_dt
    k = round(ratio)
    if k < 1 or abs(ratio - k) > 1e-9:
        raise ImportRefusedError(
            f"the model acts every {train_dt} s but the task's period is {task_dt} s: the "
            "training period must be a whole multiple of the task's"
        )
    return k


def file_sha256(path: Path) -> str:
    """Hex SHA-256 of a file."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def check_import_target(directory: Path, force: bool = False) -> None:
    """Refuse an output directory that is not an agent, and one that is unless ``force``.

    Raises
    ------
    AgentFileError
        ``directory`` holds other files.
    FileExistsError
        ``directory`` holds an agent and ``force`` is False.
    """
    if not directory.exists():
        return
    if not directory.is_dir():
        raise AgentFileError(f"{directory} is a file, not an agent directory; choose another --out")
    if (directory / "agent.json").exists():
        if not force:
            raise FileExistsError(
                f"{directory} already holds an agent; pass --force (force=True) to replace it, "
                "or choose another --out"
            )
    elif any(directory.iterdir()):
        raise AgentFileError(
            f"{directory} exists and is not an agent directory; choose another --out"
        )


def write_imported(
    directory: Path, doc: dict[str, Any], layers: list[Layer], force: bool = False
) -> Path:
    """Write an exported agent (see :func:`check_import_target`)."""
    check_import_target(directory, force)
    return write_agent(directory, dict(doc), layers)
