"""Read SB3 model files and rl_zoo3 experiment folders, and import them (``armbench agents
import``).

An rl_zoo3 experiment folder (``logs/<algo>/<env name>_<n>/``) holds the models
(``best_model.zip`` from its evaluations, ``<env name>.zip`` at the end of training) and a
folder ``<env name>/`` with ``args.yml`` (the command line: env id and env kwargs),
``config.yml`` (the hyperparameters) and ``vecnormalize.pkl`` (observation statistics). The
YAML files are read with a safe loader (rl_zoo3 writes them as ``OrderedDict`` tags, which the
loader here turns into plain dicts; nothing else is constructed); the ``.zip`` and ``.pkl``
files are pickles and are opened only with ``trust=True``.
"""

from __future__ import annotations

import json
import pickle
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from armbench.agents.importing import (
    SUPPORTED_ALGOS,
    ImportRefusedError,
    check_import_target,
    export_sb3,
    file_sha256,
    write_imported,
)


class UntrustedFileError(ImportRefusedError):
    """A pickle-based file (SB3 ``.zip``, ``vecnormalize.pkl``) was to be read without
    ``trust=True``."""


class _ZooLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that also reads rl_zoo3's ``OrderedDict`` tags (as plain dicts)."""


def _ordered_dict(loader: yaml.SafeLoader, node: yaml.Node) -> dict[Any, Any]:
    if not isinstance(node, yaml.SequenceNode) or len(node.value) != 1:
        raise yaml.constructor.ConstructorError(
            None, None, "malformed OrderedDict", node.start_mark
        )
    pairs = loader.construct_sequence(node.value[0], deep=True)
    return {k: v for k, v in pairs}


_ZooLoader.add_constructor(
    "tag:yaml.org,2002:python/object/apply:collections.OrderedDict", _ordered_dict
)


def read_zoo_yaml(path: Path) -> dict[str, Any]:
    """A YAML file of an rl_zoo3 experiment, as plain Python data (safe loader)."""
    try:
        data = yaml.load(path.read_text(), Loader=_ZooLoader)
    except (OSError, yaml.YAMLError) as exc:
        raise ImportRefusedError(f"{path}: cannot read it as rl_zoo3 YAML ({exc})") from exc
    if not isinstance(data, dict):
        raise ImportRefusedError(f"{path}: expected a mapping, got {type(data).__name__}")
    return data


@dataclass(frozen=True)
class ZooExperiment:
    """What an rl_zoo3 experiment folder says about its model."""

    folder: Path
    model_path: Path
    vecnormalize_path: Path | None
    algo: str
    env_id: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)


def is_zoo_experiment(path: Path) -> bool:
    """Whether ``path`` looks like an rl_zoo3 experiment folder (a sub-folder with args.yml)."""
    return path.is_dir() and any(p.is_file() for p in path.glob("*/args.yml"))


def read_zoo_experiment(folder: Path, model: str = "best") -> ZooExperiment:
    """Locate the model, statistics, env id and env kwargs of an rl_zoo3 experiment.

    ``model="best"`` takes ``best_model.zip`` when the run saved one (else the last model),
    ``"last"`` the model saved at the end of training.
    """
    params = sorted(p.parent for p in folder.glob("*/args.yml"))
    if not params:
        raise ImportRefusedError(
            f"{folder} is not an rl_zoo3 experiment folder (no <env>/args.yml inside); pass "
            "the folder logs/<algo>/<env>_<n> that rl_zoo3 train printed"
        )
    args = read_zoo_yaml(params[0] / "args.yml")
    config_path = params[0] / "config.yml"
    config = read_zoo_yaml(config_path) if config_path.is_file() else {}
    for key in ("env_wrapper", "frame_stack"):
        if config.get(key):
            raise ImportRefusedError(
                f"{folder}: the model was trained with {key}={config[key]!r}, which changes "
                "what it observes; only models on the plain armbench observation can be imported"
            )
    env_id, algo = args.get("env"), args.get("algo")
    if not isinstance(env_id, str) or not isinstance(algo, str):
        raise ImportRefusedError(f"{params[0] / 'args.yml'}: no env id or algo recorded")
    if model not in ("best", "last"):
        raise ValueError(f"model must be 'best' or 'last', got {model!r}")
    last = folder / f"{params[0].name}.zip"
    best = folder / "best_model.zip"
    chosen = best if model == "best" and best.is_file() else last
    if not chosen.is_file():
        raise ImportRefusedError(
            f"{folder} has no model (neither best_model.zip nor {last.name}): the training did "
            "not finish or saved elsewhere"
        )
    vn = params[0] / "vecnormalize.pkl"
    kwargs = args.get("env_kwargs") or {}
    if not isinstance(kwargs, dict):
        raise ImportRefusedError(f"{params[0] / 'args.yml'}: env_kwargs is not a mapping")
    return ZooExperiment(folder, chosen, vn if vn.is_file() else None, algo, env_id, kwargs)


def zip_algo(path: Path) -> str:
    """The algorithm of an SB3 ``.zip``, read from its JSON ``data`` entry (nothing unpickled)."""
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
    except (OSError, KeyError, zipfile.BadZipFile, json.JSONDecodeError) as exc:
        raise ImportRefusedError(f"{path} is not a Stable-Baselines3 model file ({exc})") from exc
    module = str(data.get("policy_class", {}).get("__module__", ""))
    if module.startswith("stable_baselines3.sac"):
        return "sac"
    if module.startswith("stable_baselines3.td3"):
        return (
            "ddpg"
            if data.get("policy_delay") == 1 and not data.get("target_policy_noise")
            else "td3"
        )
    if module == "stable_baselines3.common.policies":
        return "ppo" if "clip_range" in data else "a2c"
    raise ImportRefusedError(
        f"{path}: policy class from {module or 'an unknown module'} is not supported; only "
        f"{', '.join(SUPPORTED_ALGOS)} from stable_baselines3 with MLP policies are (CNN, "
        "recurrent and multi-input policies are not)"
    )


def load_sb3_zip(path: Path, algo: str) -> Any:
    """Load an SB3 model (this unpickles: call only on trusted files)."""
    import stable_baselines3 as sb3

    classes = {v: getattr(sb3, k) for k, v in SUPPORTED_ALGOS.items()}
    if algo not in classes:
        raise ImportRefusedError(f"unsupported algorithm {algo!r}; one of {sorted(classes)}")
    # as rl_zoo3's enjoy does: schedules are not needed to act, and may not unpickle elsewhere
    custom = {"learning_rate": 0.0, "lr_schedule": lambda _: 0.0, "clip_range": lambda _: 0.0}
    return classes[algo].load(str(path), device="cpu", custom_objects=custom)


def load_vecnormalize(path: Path) -> Any:
    """Load a ``vecnormalize.pkl`` (this unpickles: call only on trusted files).

    Raises
    ------
    ImportRefusedError
        The file is not a pickle, or holds something other than SB3's ``VecNormalize`` (the
        message names the file and what to pass instead).
    """
    fix = "pass the vecnormalize.pkl saved with the model (VecNormalize.save), or none"
    try:
        with path.open("rb") as handle:
            obj = pickle.load(handle)
    except OSError:
        raise
    except Exception as exc:  # a garbage file fails inside pickle in any of many ways
        raise ImportRefusedError(
            f"--vecnormalize {path} is not a readable VecNormalize pickle "
            f"({type(exc).__name__}: {exc}); {fix}"
        ) from exc
    if not (hasattr(obj, "obs_rms") and callable(getattr(obj, "normalize_obs", None))):
        raise ImportRefusedError(
            f"--vecnormalize {path} holds a {type(obj).__name__}, not SB3's VecNormalize; {fix}"
        )
    return obj


_TRUST_HINT = (
    "SB3 .zip and vecnormalize.pkl files are pickles: loading one runs code from the file. Pass "
    "trust=True (--trust) if you made it or trust its origin; the imported agent is then "
    "evaluated without unpickling"
)


def import_agent(
    path: str | Path,
    out: str | Path,
    *,
    trust: bool = False,
    vecnormalize: str | Path | None = None,
    task: str | None = None,
    env_id: str | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    algo: str | None = None,
    model: str = "best",
    name: str | None = None,
    force: bool = False,
) -> Path:
    """Import an SB3 ``model.zip`` or an rl_zoo3 experiment folder into the safe format.

    Parameters
    ----------
    path : path
        A ``.zip`` saved by ``model.save`` (PPO, A2C, SAC, TD3, DDPG with MLP policies) or an
        rl_zoo3 experiment folder.
    out : path
        Directory to write the agent to (``agent.json``, ``weights.npz``, ``manifest.json``).
    trust : bool
        Required: the model and statistics files are pickles (see the module docstring).
    vecnormalize : path, optional
        ``vecnormalize.pkl`` of a plain zip (an rl_zoo3 folder brings its own).
    task, env_id : str, optional
        The armbench task (``khan-tracking``) or env id the model was trained on (one of them
        for a plain zip; an rl_zoo3 folder records its env id).
    env_kwargs : mapping, optional
        Env keyword arguments of the training env (rl_zoo3's are read from the folder).
    algo : str, optional
        Algorithm, when it cannot be read from the zip.
    model : {"best", "last"}
        Which model of an rl_zoo3 folder.
    name : str, optional
        Agent name (default: the output directory's name).
    force : bool
        Replace an agent already in ``out`` (refused otherwise: ``FileExistsError``).

    Returns
    -------
    Path
        The agent directory, loadable with :func:`armbench.agents.load`.
    """
    import gymnasium as gym

    import armbench  # noqa: F401  (registers the ids)
    from armbench.envs.registration import env_entries

    src = Path(path)
    if not src.exists():
        raise FileNotFoundError(f"{src} does not exist; pass an SB3 .zip or an rl_zoo3 folder")
    zoo = None
    if src.is_dir():
        zoo = read_zoo_experiment(src, model)
        model_path, vn_path = zoo.model_path, zoo.vecnormalize_path
        env_id = env_id or zoo.env_id
        env_kwargs = {**zoo.env_kwargs, **(env_kwargs or {})}
        algo = algo or zoo.algo
    else:
        model_path, vn_path = src, None
    if vecnormalize is not None:
        vn_path = Path(vecnormalize)
        if not vn_path.is_file():
            raise FileNotFoundError(f"--vecnormalize {vn_path} does not exist")
    if task is not None and env_id is not None and zoo is None:
        raise ValueError("give either a task or an env id, not both")
    if task is not None:
        ids = {e.task: e.id for e in env_entries() if e.task is not None}
        if task not in ids:
            from armbench._names import unknown_name

            raise ValueError(unknown_name("task", task, ids))
        env_id = env_id or ids[task]
    if env_id is None:
        raise ValueError(
            f"{src} does not say which task it was trained on: pass --task (e.g. khan-tracking) "
            "or --env-id (e.g. armbench/KhanTracking-v0)"
        )
    if not trust:
        raise UntrustedFileError(f"refusing to load {model_path} without trust: {_TRUST_HINT}")
    check_import_target(Path(out), force)  # before any work
    algo = algo or zip_algo(model_path)
    sb3_model = load_sb3_zip(model_path, algo)
    vn = load_vecnormalize(vn_path) if vn_path is not None else None
    env = gym.make(env_id, **dict(env_kwargs or {}))
    target = Path(out)
    origin = {
        "path": str(src.resolve()),
        "model_file": model_path.name,
        "model_sha256": file_sha256(model_path),
        "vecnormalize_sha256": None if vn_path is None else file_sha256(vn_path),
        "rl_zoo3": zoo is not None,
        "env_kwargs": dict(env_kwargs or {}),
    }
    doc, layers = export_sb3(
        sb3_model, env, vn, name or target.name, meta={"imported_from": origin}
    )
    doc["env_id"] = env_id
    doc["train_env_kwargs"] = dict(env_kwargs or {})
    return write_imported(target, doc, layers, force=force)
