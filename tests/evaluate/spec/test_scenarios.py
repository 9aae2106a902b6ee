"""The scenario registry: names, determinism, suites and the random-walk reference."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

from armbench.baselines import make
from armbench.envs import RandomWalk
from armbench.envs.tasks import TASKS
from armbench.envs.vector import ArmVectorEnv
from armbench.evaluate.run.episodes import design_env, simulate
from armbench.evaluate.spec.scenarios import (
    QUICK_SEEDS,
    SCENARIOS,
    SUITES,
    get_scenario,
    select,
    suite,
)

# docs/reference/experiments.md, as named in the evaluator issue
DOCUMENT_SCENARIOS = (
    "bhadra-step-q1",
    "bhadra-step-q2",
    "khan-quintic",
    "khan-sine-disturbance",
    "khan-constant-disturbance",
    "khan-payload",
    "rr-hold-disturbance",
    "marques-steps-stable",
    "marques-steps-inverted",
    "marques-random-steps",
    "marques-square",
    "marques-push",
    "marques-uncertainty",
    "block-coulomb-disturbance",
)


def test_every_document_experiment_is_registered_and_tagged() -> None:
    for name in DOCUMENT_SCENARIOS:
        assert "document" in get_scenario(name).tags, name
    steps = [c.label for c in get_scenario("marques-steps-stable").cases]
    assert steps == ["1V", "2V", "3V", "4V"]  # experiments.md: 1, 2, 3 and 4 V
    assert [c.label for c in get_scenario("marques-steps-inverted").cases] == ["1V", "1.5V", "1.7V"]


def test_beyond_the_documents_noise_delay_saturation_sweeps_held_out() -> None:
    tags = {t for s in SCENARIOS.values() for t in s.tags}
    assert {"noise", "delay", "saturation", "sweep", "held-out"} <= tags


def test_suites() -> None:
    quick, q_seeds = suite("quick")
    standard, s_seeds = suite("standard")
    robust, _ = suite("robustness")
    # the quick suite's seeds are chosen in tests/evaluate/spec/test_defaults.py
    assert len(quick) <= 8 and q_seeds == QUICK_SEEDS
    assert s_seeds >= 10
    names = {s.name for s, _ in standard}
    assert set(DOCUMENT_SCENARIOS) - {"marques-uncertainty"} <= names
    assert {s.name for s, _ in robust} >= {"marques-uncertainty", "khan-payload-sweep"}
    assert all(len(entries) for entries, _ in SUITES.values())


def test_bad_names_get_suggestions() -> None:
    with pytest.raises(ValueError, match="did you mean 'khan-quintic'"):
        select(["khan-quintc"])
    with pytest.raises(ValueError, match="has no case '5V'"):
        select(["marques-steps-stable/5V"])
    with pytest.raises(ValueError, match="unknown suite"):
        suite("huge")


def test_cases_expand_and_deduplicate() -> None:
    chosen = select(["marques-steps-stable", "marques-steps-stable/2V"])
    assert [s.label(c) for s, c in chosen] == [
        f"marques-steps-stable/{v}" for v in ("1V", "2V", "3V", "4V")
    ]


def test_controllers_are_designed_on_the_nominal_plant() -> None:
    sc = get_scenario("khan-payload")
    case = sc.cases[1]
    assert sc.config(case).params == {"m3": 0.5}
    assert sc.design_config(case).params == {}
    unc = get_scenario("marques-uncertainty")
    assert unc.config().randomization is not None and unc.design_config().randomization is None


@pytest.mark.parametrize("name", ["bhadra-step-q1", "marques-uncertainty", "khan-noise"])
def test_episodes_are_deterministic_given_the_seed(name: str) -> None:
    sc = get_scenario(name)
    case = sc.cases[-1]
    pol = make("lqr", design_env(sc.design_config(case)))
    cfg = sc.config(case).replace(max_episode_steps=300)
    a, b = simulate(pol, cfg, [3, 4]), simulate(pol, cfg, [3, 4])
    for ta, tb in zip(a.trajectories, b.trajectories, strict=True):
        np.testing.assert_array_equal(ta.y, tb.y)
    assert not np.array_equal(a.trajectories[0].y, a.trajectories[1].y)


def test_batched_seeds_equal_single_env_episodes() -> None:
    # row i of the batch is the single env reset with seeds[i] (the benchmark's numbers do not
    # depend on how seeds are grouped)
    sc = get_scenario("khan-quintic")
    cfg = sc.config().replace(max_episode_steps=200)
    pol = make("pid", design_env(sc.design_config()))
    batch = simulate(pol, cfg, [5, 6, 7])
    for i, s in enumerate([5, 6, 7]):
        one = simulate(pol, cfg, [s])
        np.testing.assert_array_equal(batch.trajectories[i].y, one.trajectories[0].y)
        assert batch.cost[i] == one.cost[0]


class _OpenLoop:
    """A policy that ignores what it sees (a fixed input sequence) and records it."""

    def __init__(self, n_joints: int) -> None:
        self.n = n_joints
        self.seen: list[np.ndarray] = []

    def predict(
        self, obs: np.ndarray, state: object = None, episode_start: object = None, **_: object
    ) -> tuple[np.ndarray, None]:
        k = len(self.seen)
        self.seen.append(np.array(obs, copy=True))
        u = 50.0 * np.sin(0.05 * k + np.arange(self.n))
        return np.tile(u, (obs.shape[0], 1)).astype(np.float32), None


@pytest.mark.parametrize("delay", [1, 4])
def test_measurement_delay_shows_the_observation_of_d_steps_before(delay: int) -> None:
    # open loop, so the plant does the same with and without the delay: the delayed policy's
    # observation at step k is exactly the undelayed one at step k - d (the reset observation
    # before that), noise and all
    cfg = get_scenario("khan-quintic").config().replace(max_episode_steps=40)
    fresh, late = _OpenLoop(2), _OpenLoop(2)
    a = simulate(fresh, cfg, [0, 1]).trajectories
    b = simulate(late, cfg, [0, 1], delay_steps=delay).trajectories
    for ta, tb in zip(a, b, strict=True):
        np.testing.assert_array_equal(ta.y, tb.y)
    assert len(late.seen) == len(fresh.seen) == 40
    # without delay, the policy sees the env's observation of the same step
    venv = ArmVectorEnv(2, task=cfg, autoreset_mode="Disabled")
    obs, _ = venv.reset(seed=[0, 1])
    replay = _OpenLoop(2)
    for k in range(40):
        np.testing.assert_array_equal(fresh.seen[k], obs, err_msg=f"step {k}")
        obs, *_ = venv.step(replay.predict(obs)[0])
    for k in range(40):
        expected = fresh.seen[max(k - delay, 0)]
        np.testing.assert_array_equal(late.seen[k], expected, err_msg=f"step {k}")
    assert not np.array_equal(fresh.seen[delay], fresh.seen[0])  # the observation moves


def test_measurement_delay_changes_the_closed_loop() -> None:
    sc = get_scenario("khan-quintic")
    cfg = sc.config().replace(max_episode_steps=150)
    pol = make("pd", design_env(sc.design_config()))
    fresh = simulate(pol, cfg, [0]).trajectories[0]
    late = simulate(pol, cfg, [0], delay_steps=4).trajectories[0]
    assert np.max(np.abs(late.y - fresh.y)) > 1e-3
    with pytest.raises(ValueError, match="delay_steps"):
        simulate(pol, cfg, [0], delay_steps=-1)


def test_random_walk_reference_moves_by_plus_minus_step_within_bounds() -> None:
    ref = RandomWalk(step=1.0, interval=3.0, low=-3.0, high=3.0, start=0.0)
    env = gym.make("armbench/MarquesStable-v0", reference=ref, max_episode_steps=60000)
    for seed in (0, 1):
        env.reset(seed=seed)
        sim = env.unwrapped.sim  # type: ignore[attr-defined]
        levels = []
        for _ in range(20):
            for _ in range(3000):
                env.step(np.zeros(1, np.float32))
            levels.append(float(sim.true_output_and_reference()[1][0, 0]))
        steps = np.diff([0.0, *levels])
        np.testing.assert_allclose(np.abs(steps), 1.0, atol=1e-12)
        assert min(levels) >= -3.0 and max(levels) <= 3.0
    with pytest.raises(ValueError, match="high - low >= 2 step"):
        gym.make("armbench/MarquesStable-v0", reference=RandomWalk(1.0, 3.0, -0.5, 0.5)).reset()
    with pytest.raises(ValueError, match="outside"):
        gym.make(
            "armbench/MarquesStable-v0", reference=RandomWalk(1.0, 3.0, 1.0, 4.0, start=0.0)
        ).reset()


def test_step_and_push_times_must_match_the_signals() -> None:
    from armbench.envs.signals import Disturbance, Step
    from armbench.evaluate.spec.scenarios import Scenario

    ok = {"reference": Step(final=1.0, time=0.5)}
    Scenario("s", "marques-stable", "d", "armbench", ok, step_time=0.5)
    with pytest.raises(ValueError, match="needs a Step reference at that time"):
        Scenario("s", "marques-stable", "d", "armbench", ok, step_time=0.4)
    push = {"disturbance": Disturbance(push_amplitude=1.0, push_time=1.0, push_duration=0.2)}
    Scenario("s", "marques-stable", "d", "armbench", push, push_end=1.2)
    with pytest.raises(ValueError, match="push_end"):
        Scenario("s", "marques-stable", "d", "armbench", push, push_end=1.0)


def test_a_scenario_builds_each_case_s_configuration_once_and_never_for_another() -> None:
    sc = SCENARIOS["khan-payload-sweep"]
    case = sc.cases[2]
    before = sc.fingerprint()
    first = sc.config(case)
    assert sc.config(case) is first  # built once
    assert sc.fingerprint() == before  # the built configurations are not part of its identity
    merged = {**sc.overrides, **case.overrides}
    assert first == TASKS[sc.task].replace(**merged)
    heavier = dataclasses.replace(sc, overrides={**sc.overrides, "max_episode_steps": 123})
    assert heavier.config(case).max_episode_steps == 123 != first.max_episode_steps
    other = sc.cases[3]
    assert sc.config(other).params != first.params  # each case its own payload
    assert sc.design_config(case) == sc.design_config(other)  # designed on the nominal plant
    assert sc.design_config(case).params == TASKS[sc.task].params  # the nominal plant
    foreign = dataclasses.replace(case, label="not-one-of-its-cases")  # not kept: no growth
    assert sc.config(foreign) == first and sc.config(foreign) is not sc.config(foreign)
    assert sc.design_config(foreign) is not sc.design_config(foreign)
