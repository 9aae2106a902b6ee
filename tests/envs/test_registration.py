"""Registration: ids reachable with and without importing armbench first."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

from armbench.envs import env_entries

# The registered ids and what each must give, written out (README / registration docstring):
# (id, env class, plant, reward, episode length in control periods, control period [s])
EXPECTED = [
    ("armbench/TwoLinkArm-v0", "TwoLinkArmEnv", "bhadra", "cost", 500, 0.01),
    ("armbench/OneLinkArm-v0", "OneLinkArmEnv", "marques", "cost", 5000, 0.001),
    ("armbench/BhadraUpright-v0", "TwoLinkArmEnv", "bhadra", "cost", 500, 0.01),
    ("armbench/KhanTracking-v0", "TwoLinkArmEnv", "khan", "cost", 500, 0.01),
    ("armbench/MarquesStable-v0", "OneLinkArmEnv", "marques", "cost", 6000, 0.001),
    ("armbench/MarquesInverted-v0", "OneLinkArmEnv", "marques", "cost", 6000, 0.001),
    ("armbench/TextbookRR-v0", "TwoLinkArmEnv", "textbook-rr", "cost", 400, 0.005),
    ("armbench/CS223ABlock-v0", "OneLinkArmEnv", "cs223a-block", "cost", 3000, 0.001),
    (
        "armbench/CS223ABlockCoulomb-v0",
        "OneLinkArmEnv",
        "cs223a-block-coulomb",
        "cost",
        3000,
        0.001,
    ),
    ("armbench/BhadraUpright-v1", "TwoLinkArmEnv", "bhadra", "score", 500, 0.01),
    ("armbench/KhanTracking-v1", "TwoLinkArmEnv", "khan", "score", 500, 0.01),
    ("armbench/MarquesStable-v1", "OneLinkArmEnv", "marques", "score", 6000, 0.001),
    ("armbench/MarquesInverted-v1", "OneLinkArmEnv", "marques", "score", 6000, 0.001),
]


def test_the_registered_ids_are_the_documented_ones() -> None:
    import armbench  # noqa: F401

    ours = sorted(k for k in gym.registry if k.startswith("armbench/"))
    assert ours == sorted(e[0] for e in EXPECTED)
    assert sorted(e.id for e in env_entries()) == ours


@pytest.mark.parametrize(("env_id", "cls", "plant", "reward", "steps", "dt"), EXPECTED)
def test_each_id_makes_the_documented_env(
    env_id: str, cls: str, plant: str, reward: str, steps: int, dt: float
) -> None:
    env = gym.make(env_id)
    base = env.unwrapped
    assert type(base).__name__ == cls
    assert (base.task.plant, base.task.reward, base.dt) == (plant, reward, dt)
    # the episode is truncated by the TimeLimit after exactly `steps` control periods
    env.reset(seed=0)
    zero = np.zeros(env.action_space.shape, np.float32)
    for k in range(1, steps + 1):
        _, _, terminated, truncated, _ = env.step(zero)
        if terminated:  # an unstable plant may fall: then the limit is read from the spec
            assert env.spec is not None and env.spec.max_episode_steps == steps
            break
        assert truncated == (k == steps), k
    venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
    assert type(venv.unwrapped).__name__ == cls.replace("Env", "VectorEnv")
    assert venv.unwrapped.max_episode_steps == steps


def test_make_from_a_process_that_has_not_imported_armbench() -> None:
    code = (
        "import sys, gymnasium as gym\n"
        "assert 'armbench' not in sys.modules\n"
        "env = gym.make('armbench:armbench/MarquesInverted-v0')\n"
        "obs, _ = env.reset(seed=0)\n"
        "print(type(env.unwrapped).__name__, obs.shape)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "OneLinkArmEnv (7,)"


def test_register_is_idempotent() -> None:
    from armbench.envs import register_envs

    def armbench_specs() -> dict[str, tuple[object, ...]]:
        return {
            k: (s.entry_point, s.vector_entry_point, s.max_episode_steps, dict(s.kwargs))
            for k, s in gym.registry.items()
            if k.startswith("armbench/")
        }

    before = armbench_specs()
    objects = {k: gym.registry[k] for k in before}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # Gymnasium warns "Overriding environment ..."
        register_envs()
    assert armbench_specs() == before
    assert all(gym.registry[k] is spec for k, spec in objects.items())  # not re-registered


def test_a_task_s_ids_and_agent_defaults_are_written_once_in_its_task_config() -> None:
    """issue 12: the registered ids and the agents' training setup are fields of
    ``TaskConfig``; registration and the agents read them from there (no second table)."""
    import ast
    import re
    from pathlib import Path

    import armbench
    from armbench.agents.config import AGENT_TASKS
    from armbench.envs.tasks import TASKS

    for name, cfg in TASKS.items():
        for env_id in (cfg.env_id, cfg.score_env_id):
            if env_id is not None:
                assert gym.spec(env_id).kwargs.get("task") == name
    assert {n: t.env_id for n, t in AGENT_TASKS.items()} == {
        n: c.env_id for n, c in TASKS.items() if c.agent is not None
    }
    pattern = re.compile(r"armbench/[A-Z][A-Za-z0-9]+-v\d+")
    package = Path(armbench.__file__).parent
    literal = {}
    for path in package.rglob("*.py"):
        tree = ast.parse(path.read_text())
        docs = {
            id(node.body[0].value)
            for node in ast.walk(tree)
            if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef)
            and node.body
            and isinstance(node.body[0], ast.Expr)
        }
        for node in ast.walk(tree):
            text = node.value if isinstance(node, ast.Constant) else None
            if isinstance(text, str) and id(node) not in docs and pattern.fullmatch(text):
                literal.setdefault(text, set()).add(path.name)
    headline = {c.env_id for c in TASKS.values()} | {c.score_env_id for c in TASKS.values()}
    assert all(literal[i] == {"tasks.py"} for i in headline if i is not None), literal
