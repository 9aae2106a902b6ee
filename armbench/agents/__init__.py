"""Learned agents: Stable-Baselines3 training, the safe agent format and the shipped agents.

``armbench.agents.train(TrainConfig(...)) -> Path`` trains; ``armbench.agents.load(name_or_path,
env=None)`` returns an object with the policy protocol's ``predict`` (normalisation applied),
reading only plain JSON and a NumPy archive whose SHA-256 is checked against a manifest.
``armbench.agents.import_agent(path, out, trust=True)`` brings an SB3 ``model.zip`` or an
rl_zoo3 experiment into that format.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

from armbench._names import unknown_name
from armbench.agents.artifact import AgentFileError, read_agent
from armbench.agents.config import AGENT_TASKS, TrainConfig, load_hyperparameters
from armbench.agents.importing import ImportRefusedError, SB3Model
from armbench.agents.policy import LearnedPolicy, RatePolicy, policy_from_file
from armbench.agents.zoo import UntrustedFileError, import_agent, is_zoo_experiment


def pretrained_dir() -> Path:
    """Directory of the agents shipped inside the package."""
    return Path(str(resources.files("armbench.agents") / "pretrained"))


def shipped_agents() -> list[str]:
    """Names of the shipped agents (``<algo>-<task>``)."""
    root = pretrained_dir()
    return (
        sorted(p.name for p in root.iterdir() if (p / "agent.json").is_file())
        if root.is_dir()
        else []
    )


_GENERATION = re.compile(r"-v(\d+)$")


def agent_generation(name: str) -> int:
    """The generation of a shipped agent's name: ``N`` for ``<algo>-<task>-vN``, 0 without a
    suffix (the first agents, trained on the task cost)."""
    m = _GENERATION.search(name)
    return int(m.group(1)) if m else 0


def agent_lineage(name: str) -> str:
    """``<algo>-<task>``: the name without its generation suffix."""
    return _GENERATION.sub("", name)


def newest_agents() -> list[str]:
    """The newest generation of every ``<algo>-<task>`` among the shipped agents: what the
    evaluator runs by default (older generations run when named, or by their group)."""
    newest: dict[str, str] = {}
    for name in shipped_agents():
        line = agent_lineage(name)
        if line not in newest or agent_generation(name) > agent_generation(newest[line]):
            newest[line] = name
    return sorted(newest.values())


def is_residual_name(name: str) -> bool:
    """Whether a shipped agent's name is a residual agent's (``<algo>-<task>-residual``,
    :mod:`armbench.agents.residual`)."""
    return agent_lineage(name).endswith("-residual")


def agent_groups() -> dict[str, list[str]]:
    """Named groups of shipped agents for ``--controllers``: ``agents`` (the newest generation
    of every line, the default), ``agents-vN`` (generation ``N`` of the plain agents;
    ``agents-v0`` are the first, cost-reward agents, kept to show what naive RL does on these
    plants), ``agents-residual`` (the residual agents over a classical base) and
    ``agents-all``."""
    names = shipped_agents()
    plain = [n for n in names if not is_residual_name(n)]
    groups = {"agents": newest_agents(), "agents-all": names}
    for gen in sorted({agent_generation(n) for n in plain}):
        groups[f"agents-v{gen}"] = [n for n in plain if agent_generation(n) == gen]
    groups["agents-residual"] = [n for n in names if is_residual_name(n)]
    return groups


def load(name_or_path: str | Path, env: Any | None = None) -> LearnedPolicy:
    """Load a shipped agent by name, or an agent directory (a run's ``agent/``) by path.

    With ``env`` the agent checks that the env's observation layout is the one it was trained
    on (``ValueError`` otherwise) and returns actions in that env's action convention.
    """
    path = Path(name_or_path)
    looks_like_path = isinstance(name_or_path, Path) or "/" in str(name_or_path)
    if path.is_file() or is_zoo_experiment(path):
        what = "an rl_zoo3 experiment folder" if path.is_dir() else "a file, not an agent directory"
        if path.suffix == ".zip":
            what = "a Stable-Baselines3 model file"
        raise AgentFileError(
            f"{path} is {what}. SB3 and rl_zoo3 files are pickles, which load() never opens; "
            f"import it into the safe format first: armbench agents import {path} --out DIR "
            "--trust (or armbench.agents.import_agent), then load DIR"
        )
    if not path.exists() and looks_like_path:
        raise AgentFileError(f"agent directory {path} does not exist")
    if not path.exists():
        names = shipped_agents()
        if str(name_or_path) not in names:
            raise ValueError(
                unknown_name("agent", str(name_or_path), names)
                + " (or the path of an agent directory)"
            )
        path = pretrained_dir() / str(name_or_path)
    if path.is_dir() and (path / "agent").is_dir() and not (path / "agent.json").exists():
        path = path / "agent"  # a training run directory
    meta, layers = read_agent(path)
    policy = policy_from_file(meta, layers)
    return policy.for_env(env) if env is not None else policy


def train(
    config: TrainConfig,
    expert: Callable[[Any], Any] | None = None,
    base: Callable[[Any], Any] | None = None,
) -> Path:
    """Train an agent (see :func:`armbench.agents.training.train`; ``expert`` builds the
    controller that ``config.imitation`` clones, ``base`` the one a ``config.residual`` agent
    corrects)."""
    from armbench.agents.training import train as _train

    return _train(config, expert, base)


__all__ = [
    "AGENT_TASKS",
    "AgentFileError",
    "ImportRefusedError",
    "LearnedPolicy",
    "RatePolicy",
    "SB3Model",
    "TrainConfig",
    "UntrustedFileError",
    "import_agent",
    "is_residual_name",
    "load",
    "load_hyperparameters",
    "shipped_agents",
    "train",
]
