"""Controllers as the evaluator sees them: classical registry names, aliases and agents.

A controller entry is resolved once, before any work starts (unknown names and agents that fit
none of the selected scenarios are errors), into a :class:`ControllerSpec` that can say where it
applies and build its policy for a scenario's design env.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from armbench._names import unknown_name
from armbench.agents import load, shipped_agents
from armbench.baselines import available, make
from armbench.baselines.marques import PERTURBED_SCALES
from armbench.baselines.registry import BUILDERS

#: Classical variants worth comparing by name: registry name and design options.
ALIASES: dict[str, tuple[str, dict[str, Any]]] = {
    # [Marques]: q6, q5 +200 % and p6 +300 % on the continuous controller, Tustin at 1 ms
    "marques-hinf-perturbed": ("marques-hinf", {"variant": "continuous", **PERTURBED_SCALES}),
    "marques-hinf-continuous": ("marques-hinf", {"variant": "continuous"}),
}


@dataclass(frozen=True)
class ControllerSpec:
    """A resolved controller entry.

    Attributes
    ----------
    name : str
        Name in the results (the entry as given).
    kind : {"classical", "agent"}
    base : str
        Registry name (classical) or agent name/path.
    design_kwargs : mapping
        Design options of a classical controller.
    agent_task : str, optional
        The task an agent was trained on (it applies to that task's scenarios only).
    digest : str
        Identity of the controller's definition (agent weights' SHA-256), for resumable runs.
    """

    name: str
    kind: Literal["classical", "agent"]
    base: str
    design_kwargs: Mapping[str, Any] = field(default_factory=dict)
    agent_task: str | None = None
    digest: str = ""

    def applies_to(self, task: str, design_env: Any) -> bool:
        """Whether this controller can run on a scenario of ``task`` (built as ``design_env``)."""
        if self.kind == "agent":
            return self.agent_task == task
        return self.base in available(design_env)

    def build(self, design_env: Any) -> Any:
        """The policy (SB3 ``predict``) for ``design_env``'s task."""
        if self.kind == "agent":
            return load(self.base, env=design_env)
        return make(self.base, design_env, **dict(self.design_kwargs))

    def fingerprint(self) -> str:
        """Text identifying the controller's definition."""
        return f"{self.kind}:{self.base}:{sorted(self.design_kwargs.items())!r}:{self.digest}"


def _task_name(task_or_env_id: str) -> str:
    """An agent's training task: a task name, or the task of a registered env id."""
    from armbench.envs.registration import env_entries

    for e in env_entries():
        if e.id == task_or_env_id and e.task is not None:
            return e.task
    return task_or_env_id


def _agent_spec(entry: str) -> ControllerSpec:
    policy = load(entry)
    root = Path(entry).resolve() if Path(entry).exists() else None
    sha = hashlib.sha256(repr(policy.meta).encode())
    for layer in policy.layers:
        sha.update(layer.kind.encode() + layer.w.tobytes() + layer.b.tobytes())
    base = entry if root is None else str(root)  # absolute: workers may run elsewhere
    return ControllerSpec(
        entry,
        "agent",
        base,
        agent_task=_task_name(str(policy.meta.get("task"))),
        digest=sha.hexdigest(),
    )


def resolve(entry: str) -> ControllerSpec:
    """One controller entry: a registry name, an alias, a shipped agent or an agent directory."""
    if entry in BUILDERS:
        return ControllerSpec(entry, "classical", entry)
    if entry in ALIASES:
        base, kwargs = ALIASES[entry]
        return ControllerSpec(entry, "classical", base, kwargs)
    if entry in shipped_agents() or "/" in entry or Path(entry).is_dir():
        return _agent_spec(entry)
    known = [*BUILDERS, *ALIASES, *shipped_agents()]
    raise ValueError(unknown_name("controller", entry, known) + " (or an agent directory)")


def default_controllers() -> list[ControllerSpec]:
    """Every classical baseline and every shipped agent (each runs where it applies)."""
    return [resolve(name) for name in BUILDERS] + [resolve(name) for name in shipped_agents()]
