"""The main job's defaults: the newest agents, and enough seeds for its verdicts."""

from __future__ import annotations

from collections import Counter

import pytest

from armbench.agents import (
    agent_generation,
    agent_groups,
    is_residual_name,
    newest_agents,
    shipped_agents,
)
from armbench.evaluate.api import FIRST_SEED, plan
from armbench.evaluate.reporting.report import category
from armbench.evaluate.run.controllers import default_controllers, expand_groups
from armbench.evaluate.spec.scenarios import SUITES, suite
from armbench.evaluate.spec.stats import min_blocks


def test_the_default_agents_are_the_newest_generation() -> None:
    names = {c.name for c in default_controllers()}
    newest = set(newest_agents())
    assert newest <= names
    assert not (set(shipped_agents()) - newest) & names  # no older generation by default
    plain = {n for n in newest if not is_residual_name(n)}
    assert all(agent_generation(n) == 2 for n in plain)  # today's newest: the v2 agents
    assert set(agent_groups()["agents-residual"]) <= names  # and the residual ones
    assert "ppo-khan-tracking" not in names and "ppo-khan-tracking-v2" in names


def test_agent_groups_expand_in_order_and_once() -> None:
    groups = agent_groups()
    assert set(groups["agents-v0"]) == {
        n for n in shipped_agents() if not n.endswith("-v2") and not is_residual_name(n)
    }
    assert groups["agents-residual"] and all(is_residual_name(n) for n in groups["agents-residual"])
    assert groups["agents"] == newest_agents()
    assert sorted(groups["agents-all"]) == shipped_agents()
    out = expand_groups(["lqr", "agents-v0", "ppo-khan-tracking"])
    v0 = [n for n in groups["agents-v0"] if n != "ppo-khan-tracking"]
    assert out == ["lqr", *v0, "ppo-khan-tracking"]  # the named one once, where it is named
    assert expand_groups(["pd", "pd"]) == ["pd", "pd"]  # evaluate refuses an entry named twice


def test_the_quick_suite_has_seeds_enough_for_the_paired_tests() -> None:
    """Each quick-suite task runs one case, so its matched episodes per pair are its seeds;
    they must reach :func:`min_blocks` of the task's pairs with the default controllers."""
    cases, seeds = suite("quick")
    units = plan(cases, default_controllers(), [FIRST_SEED], explicit=False)
    per_task: Counter[str] = Counter()
    cases_per_task: Counter[str] = Counter()
    for scenario, case in cases:
        if category(f"{scenario.name}/{case.label}") != "linear":
            cases_per_task[scenario.task] += 1
    for task in cases_per_task:
        per_task[task] = len({u.controller.name for u in units if u.scenario.task == task})
    assert per_task and all(n == 1 for n in cases_per_task.values())
    for task, k in per_task.items():
        pairs = k * (k - 1) // 2
        assert seeds >= min_blocks(pairs), (task, k, seeds)
    assert SUITES["quick"][1] == seeds


@pytest.mark.parametrize("name", ["agents-v0", "agents"])
def test_groups_are_listed_as_controller_entries(name: str) -> None:
    assert name in agent_groups()
