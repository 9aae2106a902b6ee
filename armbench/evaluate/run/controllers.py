"""Controllers as the evaluator sees them: every kind of entry a user can put on the leaderboard.

An entry is resolved once, before any work starts, into a :class:`ControllerSpec` that says
where it applies, builds its policy for a scenario's design env and identifies its definition
for stored results. Entries (freely mixed, each optionally as a ``(display_name, entry)`` pair):

* a registry name (shipped baselines, :func:`armbench.baselines.register`-ed names, plugins of
  the ``armbench.controllers`` entry-point group) or an alias;
* a shipped agent's name or an agent directory (the safe format);
* an import path ``module:attr`` or ``path/file.py:attr`` (Gymnasium's entry-point form) of a
  factory, a class taking the env, or a controller object;
* a controller object (anything with SB3's ``predict``) or a factory ``env -> controller``;
* a Stable-Baselines3 model, or :class:`armbench.agents.SB3Model` (model + VecNormalize): it
  is exported into the safe format first (under ``OUT/imported/``), checked against
  ``model.predict``.

The controller contract is documented in :mod:`armbench.baselines.catalog`.
"""

from __future__ import annotations

import hashlib
import inspect
import pickle
import re
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from armbench._names import unknown_name
from armbench.agents import agent_groups, load, newest_agents, shipped_agents
from armbench.agents.artifact import AgentFileError
from armbench.agents.importing import SB3Model, export_sb3, is_sb3_model, write_imported
from armbench.baselines import make
from armbench.baselines.catalog import (
    AppliesTo,
    applies,
    builtins,
    catalog,
    check_applies_to,
    lookup,
    registered,
)
from armbench.baselines.marques import PERTURBED_SCALES
from armbench.baselines.mpc import NEEDS_EXTRA, solver_installed
from armbench.baselines.registry import OPT_IN
from armbench.baselines.targets import ControllerSpecError, code_digest, is_target, load_target
from armbench.evaluate.run.notices import notify
from armbench.evaluate.run.residual import residual_policy

#: Classical variants worth comparing by name: registry name and design options.
ALIASES: dict[str, tuple[str, dict[str, Any]]] = {
    # [Marques]: q6, q5 +200 % and p6 +300 % on the continuous controller, Tustin at 1 ms
    "marques-hinf-perturbed": ("marques-hinf", {"variant": "continuous", **PERTURBED_SCALES}),
    "marques-hinf-continuous": ("marques-hinf", {"variant": "continuous"}),
}

_DISPLAY_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]*$")


@dataclass(frozen=True)
class ControllerSpec:
    """A resolved controller entry.

    Attributes
    ----------
    name : str
        Display name in the results.
    kind : {"classical", "agent", "user"}
        A shipped baseline, an agent in the safe format, or user code.
    base : str
        Registry name (classical, registered, plugin), agent directory, or the user entry as
        given.
    design_kwargs : mapping
        Design options of a classical controller.
    agent_task : str, optional
        The task an agent was trained on (it applies to that task's scenarios only).
    digest : str
        Identity of the definition: agent weights' SHA-256; for user code the declared
        version or the source file's hash, and the actions on probe observations.
    role : {"factory", "object"}
        For user code: a factory called with each design env, or one controller object.
    target : str, optional
        Import path of user code (how a worker process rebuilds it).
    obj : object, optional
        The user's factory or object itself (not part of the identity; not sent to workers when
        ``target`` is set).
    applies_to : rule, optional
        Where user code applies (see :func:`armbench.baselines.catalog.applies`).
    reusable : bool
        False for user code with neither a version nor a source file: never reused from disk.
    batched : bool
        Whether the controller accepts a batch of observations (else it runs seed by seed).
    source : str
        Where the controller comes from (for the listing and the report).
    """

    name: str
    kind: Literal["classical", "agent", "user"]
    base: str
    design_kwargs: Mapping[str, Any] = field(default_factory=dict)
    agent_task: str | None = None
    digest: str = ""
    role: Literal["factory", "object"] = "factory"
    target: str | None = None
    obj: Any = field(default=None, compare=False, repr=False)
    applies_to: AppliesTo = field(default=None, compare=False, repr=False)
    reusable: bool = True
    batched: bool = True
    source: str = "armbench"

    def applies(self, task: str, design_env: Any) -> bool:
        """Whether this controller can run on a scenario of ``task`` (built as ``design_env``)."""
        if self.kind == "agent":
            return self.agent_task == task
        if self.kind == "classical":
            return lookup(self.base).applies(design_env)
        return applies(self.applies_to, design_env)

    def build(self, design_env: Any) -> Any:
        """The policy (SB3 ``predict``) for ``design_env``'s task."""
        if self.kind == "agent":
            return residual_policy(load(self.base, env=design_env), design_env)
        if self.kind == "classical":
            return make(self.base, design_env, **dict(self.design_kwargs))
        code = self.obj if self.obj is not None else load_target(str(self.target))
        policy = code(design_env) if self.role == "factory" else code
        check_predict(policy, self.name)
        return policy if self.batched else PerSeedPolicy(policy)

    def fingerprint(self) -> str:
        """Text identifying the controller's definition."""
        return f"{self.kind}:{self.base}:{sorted(self.design_kwargs.items())!r}:{self.digest}"

    def for_worker(self) -> ControllerSpec:
        """This spec as sent to a worker process: user code by import path where it has one."""
        return replace(self, obj=None) if self.target is not None else self

    def sendable(self) -> bool:
        """Whether the spec can be sent to a worker process (pickled)."""
        try:
            pickle.dumps(self.for_worker())
        except (pickle.PicklingError, TypeError, AttributeError):
            return False
        return True


def check_predict(policy: Any, name: str) -> None:
    """The controller contract's first rule: a callable ``predict``."""
    if not callable(getattr(policy, "predict", None)):
        raise ControllerSpecError(
            f"controller {name!r}: {type(policy).__name__} has no predict(observation, state, "
            "episode_start, deterministic) method (SB3's policy contract); see "
            "armbench.baselines.catalog"
        )


class PerSeedPolicy:
    """Runs a controller that takes one observation at a time over a batch, row by row.

    Each row keeps its own recurrent state; ``episode_start`` is handed to each row's call.
    """

    def __init__(self, policy: Any) -> None:
        self.policy = policy
        self.name = getattr(policy, "name", type(policy).__name__)

    def predict(
        self,
        observation: npt.NDArray[Any],
        state: Any = None,
        episode_start: npt.NDArray[Any] | None = None,
        deterministic: bool = True,
    ) -> tuple[npt.NDArray[np.float32], list[Any]]:
        """Actions (B, n) and the per-row states (a list)."""
        obs = np.asarray(observation)
        rows = obs.shape[0]
        states = [None] * rows if state is None else list(state)
        starts = (
            np.ones(rows, dtype=bool)
            if episode_start is None
            else np.asarray(episode_start, dtype=bool).reshape(rows)
        )
        actions = []
        for i in range(rows):
            a, states[i] = self.policy.predict(
                obs[i], states[i], episode_start=starts[i : i + 1], deterministic=deterministic
            )
            actions.append(np.asarray(a, dtype=np.float32).reshape(-1))
        return np.stack(actions), states


# --- resolving entries ---------------------------------------------------------------------


def split_display_name(entry: str) -> tuple[str | None, str]:
    """``"my-mpc=mylab.mpc:make"`` -> ``("my-mpc", "mylab.mpc:make")``; no ``=``: (None, entry)."""
    name, sep, rest = entry.partition("=")
    if sep and rest and _DISPLAY_NAME.match(name):
        return name, rest
    return None, entry


def resolve(entry: Any, imported_dir: Path | None = None) -> ControllerSpec:
    """Resolve one controller entry (see the module docstring for the kinds).

    Parameters
    ----------
    entry : str, path, object, callable, SB3 model, SB3Model, or (display_name, entry)
        The entry.
    imported_dir : path, optional
        Where SB3 model objects are exported to (default: a temporary directory).

    Raises
    ------
    ValueError
        Unknown name, missing module or attribute, an object without ``predict``, an SB3 file
        that must be imported first (each message names the entry and the fix).
    """
    display: str | None = None
    if isinstance(entry, tuple):
        if len(entry) != 2 or not isinstance(entry[0], str):
            raise ControllerSpecError(
                f"a controller pair must be (display_name, entry), got {entry!r}"
            )
        display, entry = entry
        _check_display(display)
    elif isinstance(entry, str):
        display, entry = split_display_name(entry)
    spec = _resolve(entry, display, imported_dir)
    return spec if display is None else replace(spec, name=display)


def _check_display(name: str) -> None:
    if not _DISPLAY_NAME.match(name):
        raise ControllerSpecError(
            f"display name {name!r} must start with a letter or digit and hold only letters, "
            "digits and . _ + -"
        )


def _resolve(entry: Any, display: str | None, imported_dir: Path | None) -> ControllerSpec:
    if isinstance(entry, Path):
        return _path_spec(entry, str(entry))
    if isinstance(entry, str):
        return _string_spec(entry)
    if isinstance(entry, SB3Model) or is_sb3_model(entry):
        model = entry if isinstance(entry, SB3Model) else SB3Model(entry)
        return _sb3_spec(model, display, imported_dir)
    if callable(getattr(entry, "predict", None)) and not inspect.isclass(entry):
        return user_spec(entry, "object", str(entry))
    if callable(entry):
        return user_spec(entry, "factory", str(entry))
    raise ControllerSpecError(
        f"controller entry of type {type(entry).__name__} is none of: a name, an agent "
        "directory, a module:attr path, an object with predict(), a factory env -> controller, "
        "or a Stable-Baselines3 model"
    )


def _string_spec(entry: str) -> ControllerSpec:
    entries = catalog()
    if entry in entries:
        reg = entries[entry]
        if reg.kind == "classical":
            return ControllerSpec(entry, "classical", entry)
        return replace(
            user_spec(reg.factory, "factory", entry, target=reg.target, version=reg.version),
            name=entry,
            base=entry,
            applies_to=reg.applies_to,
            source=f"{reg.kind}: {reg.source}",
        )
    if entry in ALIASES:
        base, kwargs = ALIASES[entry]
        return ControllerSpec(entry, "classical", base, kwargs)
    if entry in shipped_agents():
        return _agent_spec(entry, entry)
    path = Path(entry)
    if path.exists():
        return _path_spec(path, entry)
    if is_target(entry):
        code = load_target(entry)
        role: Literal["factory", "object"] = (
            "object"
            if callable(getattr(code, "predict", None)) and not inspect.isclass(code)
            else "factory"
        )
        if role == "factory" and not callable(code):
            raise ControllerSpecError(
                f"controller {entry!r} is a {type(code).__name__}: neither a factory env -> "
                "controller, a class taking the env, nor an object with predict()"
            )
        return user_spec(code, role, entry, target=entry)
    if "/" in entry or entry.endswith(".zip"):
        raise FileNotFoundError(f"controller {entry!r}: no such file or directory")
    known = [*entries, *ALIASES, *shipped_agents()]
    raise ValueError(
        unknown_name("controller", entry, known)
        + " (or an agent directory, or a module:attr import path)"
    )


def _path_spec(path: Path, entry: str) -> ControllerSpec:
    from armbench.agents.zoo import is_zoo_experiment

    hint = (
        "it holds pickles, which the evaluator does not open; import it into the safe format "
        f"first: armbench agents import {entry} --out DIR --trust (add --task T for a plain "
        "zip), then pass DIR"
    )
    if path.is_file() and path.suffix == ".zip":
        raise AgentFileError(f"{entry} is a Stable-Baselines3 model file: {hint}")
    if is_zoo_experiment(path):
        raise AgentFileError(f"{entry} is an rl_zoo3 experiment folder: {hint}")
    return _agent_spec(entry, _path_display(path))


def _path_display(path: Path) -> str:
    """A path entry's display name: its directory's name (a run's ``agent/``: the run's)."""
    resolved = path.resolve()
    if resolved.name in ("agent", "agent-best") and resolved.parent.name:
        suffix = "-best" if resolved.name == "agent-best" else ""
        return resolved.parent.name + suffix
    return resolved.name


def task_name(task_or_env_id: str) -> str:
    """An agent's training task: a task name, or the task of a registered env id."""
    from armbench.envs.registration import env_entries

    for e in env_entries():
        if e.id == task_or_env_id and e.task is not None:
            return e.task
    return task_or_env_id


def _agent_spec(entry: str, display: str) -> ControllerSpec:
    policy = load(entry)
    root = Path(entry).resolve() if Path(entry).exists() else None
    sha = hashlib.sha256(repr(policy.meta).encode())
    for layer in policy.layers:
        sha.update(layer.kind.encode() + layer.w.tobytes() + layer.b.tobytes())
    base = entry if root is None else str(root)  # absolute: workers may run elsewhere
    return ControllerSpec(
        display,
        "agent",
        base,
        agent_task=task_name(str(policy.meta.get("task"))),
        digest=sha.hexdigest(),
        source="armbench (shipped)" if root is None else str(root),
    )


def user_spec(
    code: Any,
    role: Literal["factory", "object"],
    entry: str,
    target: str | None = None,
    version: str | None = None,
) -> ControllerSpec:
    """The spec of user code (a factory or a controller object).

    Its identity is its ``version`` (argument or attribute) or, without one, the hash of the
    source file that defines it; the evaluator adds the actions on probe observations
    (:func:`probe`). Code with neither is never reused from stored results.
    """
    from armbench.baselines.targets import import_path

    if role == "object":
        check_predict(code, entry)
    declared = version if version is not None else getattr(code, "version", None)
    source_hash = code_digest(code)
    identity = f"version {declared}" if declared is not None else source_hash
    target = target or (import_path(code) if role == "factory" else None)
    name = getattr(code, "name", None)
    if not isinstance(name, str) or not _DISPLAY_NAME.match(name):
        name = _target_display(entry) if target == entry else _code_name(code)
    return ControllerSpec(
        name,
        "user",
        target or entry,
        digest=hashlib.sha256(f"{identity}|{target}".encode()).hexdigest(),
        role=role,
        target=target,
        obj=code,
        applies_to=check_applies_to(getattr(code, "applies_to", None), entry),
        reusable=identity is not None,
        source=target or f"{type(code).__name__} object",
    )


def _target_display(target: str) -> str:
    """``mylab.mpc:make`` as given; ``path/to/file.py:make`` as ``file.py:make``."""
    module, _, attr = target.rpartition(":")
    return f"{Path(module).name}:{attr}" if module.endswith(".py") else target


def _code_name(code: Any) -> str:
    raw = getattr(code, "__name__", None) or type(code).__name__
    cleaned = re.sub(r"[^A-Za-z0-9._+-]", "", str(raw)) or "controller"
    return cleaned if _DISPLAY_NAME.match(cleaned) else f"c{cleaned}"


def _sb3_spec(model: SB3Model, display: str | None, imported_dir: Path | None) -> ControllerSpec:
    import gymnasium as gym

    from armbench.agents.importing import algo_name
    from armbench.envs.arm_env import OneLinkArmEnv, TwoLinkArmEnv, plant_family

    algo = algo_name(model.model)
    if model.task is not None:
        env_id = model.task if model.task.startswith("armbench/") else None
        if env_id is None:
            ids = {e.task: e.id for e in _entries() if e.task}
            if model.task not in ids:
                raise ValueError(unknown_name("task", model.task, ids))
            env_id = ids[model.task]
        env = gym.make(env_id, **dict(model.env_kwargs))
    else:
        venv = model.model.get_env()
        try:
            cfg = venv.get_attr("task", [0])[0] if venv is not None else None
        except AttributeError:
            cfg = None
        if cfg is None:
            raise ControllerSpecError(
                f"cannot tell which armbench task this {algo.upper()} model was trained on (it "
                "has no armbench env attached); pass armbench.agents.SB3Model(model, "
                "task='khan-tracking', vecnormalize=...)"
            )
        cls = TwoLinkArmEnv if plant_family(cfg.plant) == "two-link" else OneLinkArmEnv
        env = cls(task=cfg)
    vecnorm = model.vecnormalize
    if vecnorm is None:
        vecnorm = model.model.get_vec_normalize_env()
    task_name = env.unwrapped.task.name  # type: ignore[attr-defined]
    name = display or f"sb3-{algo}-{task_name}"
    doc, layers = export_sb3(model.model, env, vecnorm, name, meta={"imported_from": "object"})
    digest = hashlib.sha256(repr(doc).encode())
    for layer in layers:
        digest.update(layer.w.tobytes() + layer.b.tobytes())
    root = imported_dir or Path(tempfile.mkdtemp(prefix="armbench-imported-"))
    # named by its content: writing it again writes the same agent
    directory = write_imported(root / f"{name}-{digest.hexdigest()[:12]}", doc, layers, force=True)
    return replace(_agent_spec(str(directory), name), source=f"SB3 {algo.upper()} model object")


def _entries() -> list[Any]:
    from armbench.envs.registration import env_entries

    return env_entries()


# --- probing user code on a design env -----------------------------------------------------


PROBE_ROWS = 8


def probe(spec: ControllerSpec, design_env: Any) -> tuple[str, bool]:
    """Check user code against the contract on ``design_env`` and fingerprint its behaviour.

    Builds the controller, asks it for actions on :data:`PROBE_ROWS` observations
    (:func:`probe_observations`: every entry non-zero) one at
    a time (shape, dtype and finiteness checked against the env's action space), then once as a
    batch. Returns the SHA-256 of the single-observation actions and whether the batch call
    gave the same actions.

    Raises
    ------
    ControllerSpecError
        The factory or ``predict`` raised, or the actions do not fit the env.
    """

    base = design_env.unwrapped
    task = base.task.name
    try:
        policy = spec.build(design_env)
    except ControllerSpecError:
        raise
    except Exception as exc:  # the user's factory: any failure is named, with its type
        raise ControllerSpecError(
            f"controller {spec.name!r} could not be built for task {task!r}: "
            f"{type(exc).__name__}: {exc}"
        ) from exc
    inner = policy.policy if isinstance(policy, PerSeedPolicy) else policy
    obs = probe_observations(base.task)
    shape = tuple(design_env.action_space.shape)
    single = []
    for row in obs:
        try:
            out = inner.predict(row, None, episode_start=np.ones(1, bool), deterministic=True)
        except Exception as exc:  # the user's predict: named with its type
            raise ControllerSpecError(
                f"controller {spec.name!r}: predict() failed on an observation of task "
                f"{task!r}: {type(exc).__name__}: {exc}"
            ) from exc
        action = predict_action(out, spec.name)
        single.append(check_action(action, shape, spec.name, task))
    actions = np.stack(single)
    batched = False
    try:
        batch, _ = inner.predict(obs, None, episode_start=np.ones(PROBE_ROWS, bool))
        arr = np.asarray(batch)
        batched = arr.shape == (PROBE_ROWS, *shape) and bool(
            np.allclose(arr.astype(np.float64), actions, rtol=1e-6, atol=1e-9)
        )
    except Exception:
        batched = False
    return hashlib.sha256(actions.astype(np.float64).tobytes()).hexdigest(), batched


def predict_action(out: Any, name: str) -> Any:
    """The action of a ``predict`` result, which SB3's contract makes ``(action, state)``."""
    if isinstance(out, tuple) and len(out) == 2:
        return out[0]
    kind = f"an array of shape {np.shape(out)}" if isinstance(out, np.ndarray) else type(out)
    raise ControllerSpecError(
        f"controller {name!r}: predict() returned {kind}, but the policy contract (SB3's) is "
        "a tuple (action, state); return (action, None) from a controller without state"
    )


def probe_observations(task: Any) -> npt.NDArray[np.float32]:
    """:data:`PROBE_ROWS` observations of ``task`` with every entry non-zero: reset
    observations (seed 0) whose zero entries (an integral of the error, a reference rate at
    rest) are drawn from ``+-[0.05, 0.5]`` (seeded), so that a controller's dependence on any
    observation entry shows in its probe actions."""
    from armbench.envs.vector import ArmVectorEnv

    obs, _ = ArmVectorEnv(PROBE_ROWS, task=task).reset(seed=0)
    rng = np.random.default_rng(20240917)
    draw = rng.uniform(0.05, 0.5, obs.shape) * rng.choice([-1.0, 1.0], obs.shape)
    out = np.where(np.abs(obs) < 1e-3, draw, obs).astype(np.float32)
    return np.ascontiguousarray(out)


def check_action(action: Any, shape: tuple[int, ...], name: str, task: str) -> np.ndarray:
    """One action as float64, checked against the action shape (clear errors otherwise)."""
    arr = np.asarray(action)
    if arr.dtype.kind not in "fiu" or arr.dtype == np.bool_:
        raise ControllerSpecError(
            f"controller {name!r} returned actions of dtype {arr.dtype} on task {task!r}; "
            "actions are real numbers"
        )
    if arr.shape != shape:
        raise ControllerSpecError(
            f"controller {name!r} returned an action of shape {arr.shape} on task {task!r}, "
            f"whose action space has shape {shape}; give it an applies_to attribute or choose "
            "scenarios of its task"
        )
    out = arr.astype(np.float64)
    if not np.all(np.isfinite(out)):
        raise ControllerSpecError(
            f"controller {name!r} returned a non-finite action on task {task!r}"
        )
    return out


def default_controllers() -> list[ControllerSpec]:
    """Every classical baseline, every registered or plugin controller and the newest
    generation of every shipped agent (:func:`armbench.agents.newest_agents`; each runs where
    it applies; the older generations run when named or by group, ``agents-v0``). A
    baseline whose optional solver is not installed (``mpc``
    without ``armbench[mpc]``) is left out with a one-line notice; the opt-in ones
    (``registry.OPT_IN``: ``nmpc``) run only when named."""
    classical = []
    for name in builtins():
        if name in OPT_IN:
            continue
        if name in NEEDS_EXTRA and not solver_installed(name):
            notify(
                f"{name!r} is left out: its solver {NEEDS_EXTRA[name]} is not installed "
                '(pip install "armbench[mpc]")'
            )
            continue
        classical.append(name)
    return (
        [resolve(name) for name in classical]
        + [resolve(name) for name in registered()]
        + [resolve(name) for name in newest_agents()]
    )


def shipped_controllers() -> list[str]:
    """Every controller armbench ships: the default ones (:func:`default_controllers`: the
    baselines and the newest agents), then the older generations of the shipped agents
    (``agents-all``). What ``scripts/make_shipped_bundle.py`` bundles for the docs."""
    names = [spec.name for spec in default_controllers()]
    return names + [n for n in agent_groups()["agents-all"] if n not in names]


def expand_groups(entries: Sequence[Any]) -> list[Any]:
    """``entries`` with every agent group name (``agents``, ``agents-v0``, ...; see
    :func:`armbench.agents.agent_groups`) replaced by its agents, in order. A group's member
    that is already listed is not added again; an entry named twice stays twice (the caller
    refuses it)."""
    groups = agent_groups()
    out: list[Any] = []
    for entry in entries:
        members = groups.get(entry) if isinstance(entry, str) else None
        if members is None:
            out.append(entry)
            continue
        out += [m for m in members if m not in out and m not in entries]
    return out
