"""Shared test configuration.

The suite runs on pytest-xdist workers (``-n auto --dist loadgroup`` in ``pyproject.toml``).
A session fixture runs once per worker, so the tests that share an expensive one (the rl_zoo3
training of ``tests/agents/conftest.py``) are kept on one worker by an ``xdist_group`` mark.
"""

import os
import tempfile

import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
# the per-user results key of the stored units (armbench.evaluate.run.storage.results_key): one for
# the session (its workers and subprocesses inherit it), never the user's own
os.environ.setdefault("ARMBENCH_CONFIG_DIR", tempfile.mkdtemp(prefix="armbench-test-config-"))
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

#: session fixtures too expensive to build on every worker -> the group that shares them
SHARED_FIXTURES = {"zoo_run": "zoo", "small_bundle": "bundle", "site_dir": "bundle"}


def pytest_configure(config: pytest.Config) -> None:
    """Compile the numba kernels once, in the controlling process, before any worker starts.

    A fresh clone has no numba cache: without this every xdist worker and every subprocess a
    test starts early would compile the same kernels at once (about a minute of CPU each)."""
    if hasattr(config, "workerinput"):  # an xdist worker: the controller compiled them
        return
    import gymnasium as gym
    import numpy as np

    import armbench
    from armbench.envs.vector import ArmVectorEnv

    for env_id in ("armbench/KhanTracking-v1", "armbench/MarquesStable-v0"):
        env = gym.make(env_id)
        env.reset(seed=0)
        env.step(np.zeros(env.action_space.shape, dtype=np.float32))
        env.close()
        task = gym.spec(env_id).kwargs["task"]
        venv = ArmVectorEnv(2, task=task)
        venv.reset(seed=0)
        venv.step(np.zeros((2, *env.action_space.shape), dtype=np.float32))
        venv.sim.true_output_and_reference()
    for plant, q in (("khan", [0.0, 0.0]), ("marques", [0.0])):
        armbench.make_model(plant).linearize(q)  # the complex-step kernels


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark the tests that use a shared expensive fixture with that fixture's xdist group."""
    for item in items:
        for fixture, group in SHARED_FIXTURES.items():
            if fixture in getattr(item, "fixturenames", ()):
                item.add_marker(pytest.mark.xdist_group(group))


def write_residual_agent(
    directory: "os.PathLike[str] | str",
    task: str,
    base: str,
    *,
    fraction: float = 0.2,
    weight_scale: float = 0.0,
    bias: float = 0.0,
) -> "os.PathLike[str] | str":
    """A residual agent of ``task`` over ``base`` in the safe format: the shipped v0 PPO agent's
    network and normalisation, its output layer's weights scaled by ``weight_scale`` and its
    bias set to ``bias`` (both 0: the untrained residual agent, whose correction is exactly 0)."""
    from pathlib import Path

    import numpy as np

    from armbench.agents import pretrained_dir
    from armbench.agents.artifact import Layer, read_agent, write_agent

    meta, layers = read_agent(pretrained_dir() / f"ppo-{task}")
    last = max(i for i, layer in enumerate(layers) if layer.kind == "linear")
    out = layers[last]
    layers = [
        *layers[:last],
        Layer("linear", out.w * weight_scale, np.full_like(out.b, bias)),
        *layers[last + 1 :],
    ]
    meta = {k: v for k, v in meta.items() if k not in ("format_version", "layers", "imitation")}
    meta.update(
        name=f"ppo-{task}-residual-{base}",
        action_repeat=1,
        residual={"base": base, "base_version": None, "fraction": fraction},
    )
    return write_agent(Path(directory), meta, layers)


@pytest.fixture
def residual_agent():
    """:func:`write_residual_agent` as a fixture."""
    return write_residual_agent
