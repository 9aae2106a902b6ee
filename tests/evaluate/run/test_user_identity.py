"""Issue 3/6, findings 6 and 12: a changed user controller is recomputed even when the change
lives in a sibling module and touches only observations that a reset leaves at zero; a
``predict`` that breaks the ``(action, state)`` contract is named as such."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from armbench.envs.tasks import TASKS
from armbench.evaluate import evaluate
from armbench.evaluate.run.controllers import (
    ControllerSpecError,
    predict_action,
    probe,
    probe_observations,
    resolve,
)
from armbench.evaluate.run.episodes import design_env
from armbench.evaluate.spec.scenarios import get_scenario

PI_SOURCE = """import numpy as np
import gains3


class PI:
    version = None

    def __init__(self, env):
        names = list(env.unwrapped.obs_names)
        self.e = [names.index("e1"), names.index("e2")]
        self.ie = [names.index("ie1"), names.index("ie2")]

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        o = np.asarray(obs, dtype=np.float64)
        u = 50.0 * o[..., self.e] + gains3.KI * o[..., self.ie]
        return np.asarray(u, dtype=np.float32), state


def make(env):
    return PI(env)
"""


def write_pi(folder: Path, ki: float) -> str:
    folder.mkdir(exist_ok=True)
    (folder / "gains3.py").write_text(f"KI = {ki}\n")
    (folder / "ctrl.py").write_text(PI_SOURCE)
    for name in [m for m in sys.modules if m == "gains3" or m.startswith("armbench_user_")]:
        del sys.modules[name]  # what a new process would see
    return f"pi={folder / 'ctrl.py'}:make"


@pytest.mark.parametrize("task", sorted(TASKS))
def test_every_probe_observation_entry_is_non_zero(task: str) -> None:
    obs = probe_observations(TASKS[task])
    assert obs.dtype == np.float32 and np.all(obs != 0.0)


def test_a_gain_changed_in_a_sibling_module_is_recomputed(tmp_path: Path) -> None:
    # before: the probe saw ie1 = ie2 = 0 and only ctrl.py was hashed: the old score returned
    kw = {"scenarios": ["khan-quintic"], "seeds": 1, "jobs": 1, "figures": False}
    entry = write_pi(tmp_path / "mine", 0.0)
    first = evaluate(controllers=[entry], out_dir=tmp_path / "out", **kw)  # type: ignore[arg-type]
    entry = write_pi(tmp_path / "mine", 5000.0)
    again = evaluate(controllers=[entry], out_dir=tmp_path / "out", **kw)  # type: ignore[arg-type]
    assert first.reused == 0 and again.reused == 0
    cost = [next(r["value"] for r in ev.rows if r["metric"] == "cost") for ev in (first, again)]
    assert cost[0] != cost[1]


def test_the_probe_sees_a_gain_on_the_integral_observations(tmp_path: Path) -> None:
    sc = get_scenario("khan-quintic")
    env = design_env(sc.design_config(sc.cases[0]))
    hashes = []
    for ki in (0.0, 5000.0):
        spec = resolve(write_pi(tmp_path / f"k{ki:.0f}", ki))
        hashes.append(probe(spec, env)[0])
    assert hashes[0] != hashes[1]


def test_a_predict_that_returns_only_the_action_is_named(tmp_path: Path) -> None:
    # before: "returned an action of shape ()" (the array was unpacked as (action, state))
    with pytest.raises(ControllerSpecError, match=r"is a tuple \(action, state\); return"):
        predict_action(np.zeros(2, dtype=np.float32), "mine")
    assert predict_action((np.ones(2), None), "mine").shape == (2,)
