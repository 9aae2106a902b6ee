"""``armbench controllers``: every controller name the evaluator accepts, and where it applies."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from armbench.agents import load, shipped_agents
from armbench.baselines.catalog import catalog
from armbench.baselines.registry import OPTIONS
from armbench.evaluate.run.controllers import ALIASES, task_name
from armbench.evaluate.run.episodes import design_env


@dataclass(frozen=True)
class ListedController:
    """One line of the listing."""

    name: str
    kind: str  # classical, alias, registered, plugin, agent
    source: str
    tasks: tuple[str, ...]
    options: tuple[str, ...] = ()  # design options of a shipped baseline

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "name": self.name,
            "kind": self.kind,
            "source": self.source,
            "tasks": self.tasks,
            "options": self.options,
        }


def registered_tasks() -> dict[str, Any]:
    """The design env of each registered task (the tasks the registered ids run)."""
    from armbench.envs.registration import env_entries
    from armbench.envs.tasks import get_task

    return {e.task: design_env(get_task(e.task)) for e in env_entries() if e.task is not None}


def controller_listing() -> list[ListedController]:
    """Shipped baselines, aliases, registered and plugin controllers, shipped agents."""
    envs = registered_tasks()
    out = []
    for name, reg in catalog().items():
        tasks = tuple(t for t, env in envs.items() if reg.applies(env))
        fields = dataclasses.fields(OPTIONS[name]) if name in OPTIONS else ()
        options = tuple(f.name for f in fields)
        out.append(ListedController(name, reg.kind, reg.source, tasks, options))
    for name, (base, kwargs) in ALIASES.items():
        tasks = tuple(t for t, env in envs.items() if catalog()[base].applies(env))
        out.append(ListedController(name, "alias", f"{base} with {kwargs}", tasks))
    for name in shipped_agents():
        meta = load(name).meta
        out.append(
            ListedController(
                name, "agent", f"armbench (shipped {meta.get('algo')})", (task_name(meta["task"]),)
            )
        )
    return out
