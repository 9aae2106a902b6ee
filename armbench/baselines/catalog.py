"""Every controller name: the shipped baselines, :func:`register` and plugin entry points.

The controller contract (one place for it)
------------------------------------------
A **controller** is any object with Stable-Baselines3's ``predict``::

    predict(observation, state=None, episode_start=None, deterministic=True) -> (action, state)

``observation`` is one armbench observation (shape ``(d,)``; the names are the env's
``obs_names``) and ``action`` one action of the env's action space (physical units, N m, N or V,
unless the env was made with ``normalize_actions=True``). ``state`` is the controller's own
recurrent state (``None`` for static laws), handed back on the next call; ``episode_start``
(shape ``(n,)``, bool) marks the rows whose episode just began. A batch of observations
``(n, d)`` may be accepted too (every shipped controller does), but it is not required: the
evaluator finds out on the design env and otherwise calls the controller seed by seed.

A **factory** is a callable ``factory(env) -> controller``: a function, or a class whose
constructor takes the env. It receives the scenario's *design env*: the nominal model
(``env.unwrapped.sim.model``), ``env.unwrapped.obs_names``, the action limits
(``env.action_space``) and the control period (``env.unwrapped.task.dt`` [s]) — what the
classical designs get. It never sees the scenario's perturbation.

Optional attributes a controller (or a factory) may carry:

* ``name`` (str): the display name when none is given;
* ``version`` (str): part of the identity of stored results (without it, the hash of the
  source file of the factory or class is used; an entry with neither is never reused);
* ``applies_to`` (sequence of task names, plant names or plant families, e.g.
  ``("khan-tracking",)``, ``("marques",)``, ``("two-link",)``; or a callable ``env -> bool``):
  where it runs (default: every task whose design env it accepts);
* ``episode_diagnostics()`` (method): a dict whose ``"solver_failures"`` entry is an array of
  one count per row of the last ``predict`` batch, the steps since that row's episode started
  whose optimisation failed (the ``mpc`` baseline's); the evaluator stores it as the episode's
  ``solver_failures`` row (0 for controllers without the method).

Registering
-----------
``register(name, factory, applies_to=None, version=None)`` makes ``name`` usable wherever a
shipped baseline's name is (``armbench.baselines.make``, ``armbench evaluate --controllers``,
``armbench controllers``). A package registers its controllers without code in armbench through
the entry-point group ``armbench.controllers`` of its metadata::

    [project.entry-points."armbench.controllers"]
    my-pd = "mypackage.controllers:make_pd"

Entry points are loaded when a name is first looked up; their version is the factory's
``version`` attribute, else the installed distribution's version.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

from armbench._names import unknown_name
from armbench.baselines.registry import BUILDERS, BUILTIN_APPLIES_TO
from armbench.baselines.targets import ControllerSpecError, import_path
from armbench.envs.arm_env import plant_family

#: The entry-point group third-party packages declare their controllers in.
ENTRY_POINT_GROUP = "armbench.controllers"

AppliesTo = Sequence[str] | Callable[[Any], bool] | None


class PluginWarning(UserWarning):
    """A controller plugin could not be loaded and was left out (the message says why)."""


@dataclass(frozen=True)
class Registration:
    """A controller name bound to a factory.

    Attributes
    ----------
    name : str
        The name it is used by.
    factory : callable
        ``factory(env, **design_kwargs) -> controller``.
    kind : {"classical", "registered", "plugin"}
        Shipped with armbench, registered at run time with :func:`register`, or found through
        the ``armbench.controllers`` entry points.
    source : str
        Where it comes from (``armbench``, ``module:attr``, ``dist version (module:attr)``).
    applies_to : sequence of str, callable or None
        Tasks, plants or plant families it applies to (None: every task).
    version : str or None
        The declared version (part of the identity of stored results).
    target : str or None
        Import path ``module:attr`` of the factory, when it can be imported again (this is how
        a worker process rebuilds it).
    """

    name: str
    factory: Callable[..., Any]
    kind: Literal["classical", "registered", "plugin"]
    source: str
    applies_to: AppliesTo = None
    version: str | None = None
    target: str | None = None

    def applies(self, env: Any) -> bool:
        """Whether the controller runs on ``env``'s task."""
        return applies(self.applies_to, env)


def applies(rule: AppliesTo, env: Any) -> bool:
    """Evaluate an ``applies_to`` rule on an env (task name, plant name or plant family)."""
    if rule is None:
        return True
    if callable(rule):
        return bool(rule(env))
    task = env.unwrapped.task
    keys = {task.name, task.plant, plant_family(task.plant)}
    return any(str(r) in keys for r in rule)


def check_applies_to(rule: Any, what: str) -> AppliesTo:
    """Validate an ``applies_to`` value (None, a callable, or a sequence of names)."""
    if rule is None or callable(rule):
        return rule
    if isinstance(rule, str):
        return (rule,)
    if isinstance(rule, Sequence | set | frozenset) and all(isinstance(r, str) for r in rule):
        return tuple(rule)
    raise ControllerSpecError(
        f"{what}: applies_to must be None, a callable env -> bool or a sequence of task/plant "
        f"names, got {rule!r}"
    )


_REGISTERED: dict[str, Registration] = {}
_PLUGINS: dict[str, Registration] | None = None


def register(
    name: str,
    factory: Callable[..., Any],
    *,
    applies_to: AppliesTo = None,
    version: str | None = None,
    replace: bool = False,
) -> Registration:
    """Register a controller factory under ``name``.

    Parameters
    ----------
    name : str
        The name (letters, digits, ``-``, ``_``, ``.``); it must not be taken by a shipped
        baseline or plugin.
    factory : callable
        ``factory(env) -> controller`` (see the module docstring for the contract).
    applies_to : sequence of str or callable, optional
        Task names, plant names or plant families it applies to, or ``env -> bool``.
    version : str, optional
        Identity of the controller's definition; change it whenever its behaviour changes.
        Without it the hash of the factory's source file is used.
    replace : bool
        Allow replacing an earlier :func:`register` of the same name.

    Returns
    -------
    Registration

    Examples
    --------
    >>> from armbench.baselines import make, register
    >>> reg = register("my-lqr", lambda env: make("lqr", env), replace=True)
    >>> reg.kind
    'registered'
    """
    if not isinstance(name, str) or not name or not all(c.isalnum() or c in "-_." for c in name):
        raise ControllerSpecError(
            f"controller name must be a non-empty string of letters, digits, '-', '_' or '.', "
            f"got {name!r}"
        )
    if not callable(factory):
        raise ControllerSpecError(
            f"register({name!r}, ...): the factory must be callable as factory(env) -> "
            f"controller, got {type(factory).__name__}"
        )
    if name in BUILDERS or name in plugins():
        raise ControllerSpecError(
            f"controller name {name!r} is taken by a shipped baseline or a plugin; choose another"
        )
    if name in _REGISTERED and not replace:
        raise ControllerSpecError(
            f"controller {name!r} is already registered; pass replace=True to replace it"
        )
    reg = Registration(
        name,
        factory,
        "registered",
        import_path(factory) or f"{getattr(factory, '__module__', '?')} (not importable)",
        check_applies_to(applies_to, f"register({name!r})"),
        None if version is None else str(version),
        import_path(factory),
    )
    _REGISTERED[name] = reg
    return reg


def unregister(name: str) -> None:
    """Remove a controller registered with :func:`register` (KeyError if there is none)."""
    if name not in _REGISTERED:
        raise KeyError(f"no controller {name!r} was registered with armbench.baselines.register")
    del _REGISTERED[name]


def plugins() -> dict[str, Registration]:
    """The controllers of the installed packages' ``armbench.controllers`` entry points.

    A plugin whose entry point cannot be loaded, or whose name is taken, is left out with a
    :class:`PluginWarning` naming it and the reason.
    """
    global _PLUGINS
    if _PLUGINS is None:
        _PLUGINS = _load_plugins()
    return _PLUGINS


def reload_plugins() -> dict[str, Registration]:
    """Read the entry points again (after installing a plugin package in this process)."""
    global _PLUGINS
    importlib.invalidate_caches()
    _PLUGINS = None
    return plugins()


def _load_plugins() -> dict[str, Registration]:
    found: dict[str, Registration] = {}
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        dist = getattr(ep, "dist", None)
        origin = f"{dist.name} {dist.version}" if dist is not None else "unknown package"
        if ep.name in BUILDERS or ep.name in found:
            warnings.warn(
                f"controller plugin {ep.name!r} from {origin} is left out: the name is taken",
                PluginWarning,
                stacklevel=3,
            )
            continue
        try:
            factory = ep.load()
            rule = check_applies_to(getattr(factory, "applies_to", None), f"plugin {ep.name}")
        except (ImportError, AttributeError, ControllerSpecError) as exc:
            warnings.warn(
                f"controller plugin {ep.name!r} ({ep.value}, from {origin}) is left out: "
                f"{type(exc).__name__}: {exc}",
                PluginWarning,
                stacklevel=3,
            )
            continue
        version = getattr(factory, "version", None)
        found[ep.name] = Registration(
            ep.name,
            factory,
            "plugin",
            f"{origin} ({ep.value})",
            rule,
            str(version) if version is not None else (dist.version if dist else None),
            ep.value,
        )
    return found


def registered() -> dict[str, Registration]:
    """Controllers registered with :func:`register` and through entry points, by name."""
    return {**plugins(), **_REGISTERED}


def builtins() -> dict[str, Registration]:
    """The classical baselines shipped with armbench."""
    return {
        name: Registration(name, factory, "classical", "armbench", BUILTIN_APPLIES_TO.get(name))
        for name, factory in BUILDERS.items()
    }


def catalog() -> dict[str, Registration]:
    """Every controller name: shipped baselines, plugins, then :func:`register`-ed ones."""
    return {**builtins(), **registered()}


def available(env: Any | None = None) -> list[str]:
    """Controller names (those that apply to ``env``'s task if given)."""
    entries = catalog()
    if env is None:
        return list(entries)
    return [name for name, reg in entries.items() if reg.applies(env)]


def lookup(name: str) -> Registration:
    """The registration of ``name`` (ValueError with suggestions for an unknown name)."""
    entries = catalog()
    if name not in entries:
        raise ValueError(unknown_name("controller", name, entries))
    return entries[name]


def make(name: str, env: Any, **design_kwargs: Any) -> Any:
    """Design controller ``name`` for ``env`` and return it (SB3's ``predict``).

    Parameters
    ----------
    name : str
        A shipped baseline (``pd``, ``lqr``, ...), a plugin's or a :func:`register`-ed name.
    env : gymnasium.Env
        An armbench env (its model, operating point, limits and period are designed for).
    **design_kwargs
        Design options of the controller.

    Raises
    ------
    ValueError
        Unknown name (with a suggestion), a name that does not apply to ``env``'s task, or a
        :class:`~armbench.baselines.DesignError` from the design.
    """
    reg = lookup(name)
    if reg.kind != "classical" and not reg.applies(env):  # shipped builders check their own
        task = env.unwrapped.task
        raise ValueError(
            f"controller {name!r} does not apply to task {task.name!r} (plant {task.plant!r}); "
            f"it applies to {reg.applies_to!r}"
        )
    return reg.factory(env, **design_kwargs)
