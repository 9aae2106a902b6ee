"""The compiled closed loop gives the numbers of the step-by-step loop (issue 12, item 8).

The oracle is the evaluator's Python loop around the controller's own ``predict``
(``simulate(..., compiled=False)``): the compiled loop must reproduce it bit for bit on
every kind of case it takes (tracking, steps, delays, saturation, disturbances, perturbed
plants, a prefiltered LQR, anti-windup, a controller that diverges).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from armbench.baselines import ControllerPolicy, make
from armbench.baselines.policies import DiscreteLTIPolicy, ServoLQRPolicy
from armbench.baselines.protocol import ObservationMap
from armbench.evaluate.run.episodes import Episodes, compiled_law, design_env, simulate
from armbench.evaluate.spec.scenarios import get_scenario

#: (scenario, case index, controller, options): each kind of case the compiled loop meets
CASES = [
    ("khan-quintic", 0, "lqr", {}),
    ("khan-delay", -1, "lqr", {}),
    ("khan-saturation", 0, "lqr", {}),
    ("bhadra-step-q1", 0, "lqr", {"prefilter_rad_s": 4.0}),
    ("bhadra-step-q1", 0, "lqg-ltr", {}),
    ("khan-sine-disturbance", 0, "hinf-loopshaping", {}),
    ("bhadra-saturation", -1, "lqr", {}),
    ("marques-push", 0, "hinf-loopshaping", {}),
    ("khan-payload-sweep", -1, "hinf-mixsyn", {}),
    ("marques-steps-inverted", 0, "marques-hinf", {}),
    ("marques-steps-stable", -1, "lqg-ltr", {}),
]


def run_both(scenario: str, index: int, name: str, options: dict[str, Any]) -> tuple[Episodes, ...]:
    sc = get_scenario(scenario)
    case = sc.cases[index]
    policy = make(name, design_env(sc.design_config(case)), **options)
    assert compiled_law(policy) is not None
    seeds = [11, 12, 13]
    cfg = sc.config(case)
    return (
        simulate(policy, cfg, seeds, case.delay_steps, compiled=False),
        simulate(policy, cfg, seeds, case.delay_steps),
    )


def assert_same(step: Episodes, fast: Episodes) -> None:
    assert fast.steps == step.steps
    np.testing.assert_array_equal(fast.cost, step.cost)
    np.testing.assert_array_equal(fast.controller_diverged, step.controller_diverged)
    for a, b in zip(step.trajectories, fast.trajectories, strict=True):
        assert a.diverged == b.diverged
        for field in ("t", "y", "r", "u"):
            np.testing.assert_array_equal(getattr(b, field), getattr(a, field))


@pytest.mark.parametrize(("scenario", "index", "name", "options"), CASES)
def test_the_compiled_loop_matches_the_step_by_step_loop_bit_for_bit(
    scenario: str, index: int, name: str, options: dict[str, Any]
) -> None:
    step, fast = run_both(scenario, index, name, options)
    assert_same(step, fast)


def test_a_saturating_case_exercises_the_integrator_freeze() -> None:
    step, fast = run_both("khan-saturation", 0, "lqr", {})
    u_max = fast.trajectories[0].u_max
    assert any(np.any(np.abs(t.u) >= u_max - 1e-9) for t in fast.trajectories)
    assert_same(step, fast)


def test_a_diverging_controller_stops_its_rows_as_the_seed_by_seed_rerun_does() -> None:
    sc = get_scenario("marques-steps-stable")
    env = design_env(sc.design_config(sc.cases[0]))
    om = ObservationMap.from_env(env)
    # grows by 1.5 per step: not finite after a few hundred steps, at the same step in every row
    unstable = DiscreteLTIPolicy(om, [[1.5]], [[1.0]], [[1e-300]], [[0.0]])
    step = simulate(unstable, sc.config(sc.cases[0]), [0, 1], compiled=False)
    fast = simulate(unstable, sc.config(sc.cases[0]), [0, 1])
    assert fast.controller_diverged.tolist() == [True, True]
    assert 0 < fast.trajectories[0].t.size < sc.config(sc.cases[0]).max_episode_steps
    assert_same(step, fast)


def test_a_subclass_that_changes_the_law_runs_step_by_step() -> None:
    env = design_env(get_scenario("khan-quintic").design_config())
    lqr = make("lqr", env)
    assert isinstance(lqr, ServoLQRPolicy)

    class Doubled(ServoLQRPolicy):
        def control(self, m: Any, state: Any) -> Any:
            u, nxt = super().control(m, state)
            return 2.0 * u, nxt

    doubled = Doubled(lqr.obs_map, lqr.design, lqr.u_ff)
    assert compiled_law(lqr) is not None
    assert compiled_law(doubled) is None
    assert compiled_law(make("pid", env)) is not None  # a model-based law

    class Plain(ControllerPolicy):
        def control(self, m: Any, state: Any) -> Any:
            return np.zeros_like(m.q), state

    assert compiled_law(Plain(lqr.obs_map)) is None


def python_law(policy: ControllerPolicy, obs: np.ndarray, x: np.ndarray) -> tuple[Any, Any]:
    """The controller's own Python law: ``control`` then the anti-windup hook."""
    m = policy.obs_map.decode(obs)
    u, x_next = policy.control(m, x)
    u_sat = np.clip(u, -policy.obs_map.u_max, policy.obs_map.u_max)
    return u_sat, policy.update_state_after_saturation(x, x_next, u, u_sat)


@pytest.mark.parametrize(
    ("task", "name", "options"),
    [
        ("khan-tracking", "lqr", {}),
        ("bhadra-upright", "lqr", {"prefilter_rad_s": 4.0}),
        ("marques-inverted", "lqr", {}),
        ("khan-tracking", "lqg-ltr", {}),
        ("bhadra-upright", "hinf-loopshaping", {}),
        ("marques-stable", "marques-hinf", {}),
        ("marques-inverted", "hinf-mixsyn", {}),
        ("khan-tracking", "pd", {}),
        ("bhadra-upright", "pid", {}),
        ("marques-inverted", "pid", {}),
        ("khan-tracking-output", "pid", {}),  # velocities estimated by the filter
        ("khan-tracking", "computed-torque", {}),
        ("marques-stable", "computed-torque", {}),
    ],
)
def test_each_compiled_law_is_its_controllers_python_law(
    task: str, name: str, options: dict[str, Any]
) -> None:
    """The oracle: ``control`` + ``update_state_after_saturation`` on random observations
    and states (saturating and not) against the compiled law that ``predict`` runs."""
    from armbench.baselines.policies import PIDPolicy
    from armbench.envs.tasks import TASKS

    if task.endswith("-output"):
        config = TASKS[task.removesuffix("-output")].replace(output_feedback=True)
    else:
        config = TASKS[task]
    policy = make(name, design_env(config), **options)
    assert compiled_law(policy) is not None
    rng = np.random.default_rng(7)
    dim = len(policy.obs_map.names)
    for spread in (1e-3, 1.0, 30.0):  # small errors, then inputs driven into the limits
        obs = (spread * rng.normal(size=(16, dim))).astype(np.float32)
        _, x1 = policy.predict(obs, None, np.ones(16, dtype=bool))  # a state after one step
        x = np.asarray(x1, dtype=np.float64) + (
            spread * rng.normal(size=x1.shape) if x1 is not None else 0
        )
        if x1 is None:
            x = np.zeros((16, 0))
        elif isinstance(policy, ServoLQRPolicy | PIDPolicy):
            x[:, -1] = 1.0  # the "started" flag is 0 or 1
        u_ref, x_ref = python_law(policy, obs.astype(np.float64), x)
        action, x_fast = policy.predict(obs, x, np.zeros(16, dtype=bool))
        u_fast = np.asarray(action, np.float64) * (
            policy.obs_map.u_max if policy.obs_map.normalized_actions else 1.0
        )
        np.testing.assert_allclose(u_fast, u_ref.astype(np.float32), rtol=1e-6, atol=0)
        if x1 is not None:
            np.testing.assert_allclose(x_fast, x_ref, rtol=1e-12, atol=1e-12 * np.abs(x_ref).max())


@pytest.mark.parametrize(
    ("scenario", "index", "agent"),
    [
        ("khan-quintic", 0, "sac-khan-tracking"),
        ("khan-delay", -1, "ppo-khan-tracking"),
        ("bhadra-step-q1", 0, "ppo-bhadra-upright"),
        ("marques-steps-inverted", 0, "sac-marques-inverted"),  # decides every 10 periods
        ("khan-quintic", 0, "ppo-khan-tracking-v2"),  # the rate action
        ("khan-delay", -1, "sac-khan-tracking-v2"),
        ("bhadra-saturation", 0, "ppo-bhadra-upright-v2"),
    ],
)
def test_agents_in_the_compiled_loop_match_the_step_by_step_loop_bit_for_bit(
    scenario: str, index: int, agent: str
) -> None:
    from armbench.evaluate.run.controllers import resolve
    from armbench.evaluate.run.episodes import compiled_agent

    sc = get_scenario(scenario)
    case = sc.cases[index]
    policy = resolve(agent).build(design_env(sc.design_config(case)))
    assert compiled_agent(policy)
    cfg = sc.config(case)
    seeds = [3, 4]
    step = simulate(policy, cfg, seeds, case.delay_steps, compiled=False)
    fast = simulate(policy, cfg, seeds, case.delay_steps)
    assert_same(step, fast)


def test_a_law_replaced_on_the_instance_runs_step_by_step() -> None:
    env = design_env(get_scenario("khan-quintic").design_config())
    lqr = make("lqr", env)
    obs, _ = env.reset(seed=0)
    before = lqr.predict(obs)[0]
    assert compiled_law(lqr) is not None
    lqr.control = lambda m, x: (np.zeros_like(m.q), np.zeros_like(x))  # type: ignore[method-assign]
    assert compiled_law(lqr) is None
    assert np.all(lqr.predict(obs)[0] == 0.0) and np.any(before != 0.0)


def test_a_compiled_case_times_its_controllers_predict() -> None:
    """Once per unit, after its episodes (two chunks and their twins here), on one observation
    per call: up to TIMED_DECISIONS calls or the time budget, at least MIN_TIMED_DECISIONS."""
    from armbench.evaluate.run.episodes import MIN_TIMED_DECISIONS, TIMED_DECISIONS, run_case

    sc = get_scenario("khan-sine-disturbance")  # has a disturbance-free twin
    case = sc.cases[0]
    policy = make("lqr", design_env(sc.design_config(case)))
    _, run = run_case(policy, sc, case, [1, 2, 3], chunk=2)
    times = run.timing.times_s
    assert MIN_TIMED_DECISIONS <= times.size <= TIMED_DECISIONS
    assert np.all(times > 0)
    assert run.timing.decision_period_s == sc.config(case).dt


@pytest.mark.parametrize(
    ("scenario", "index", "name"),
    [
        ("khan-quintic", 0, "computed-torque"),
        ("bhadra-step-q1", 0, "pid"),
        ("khan-saturation", 0, "pd"),
        ("marques-steps-inverted", 0, "pid"),
        ("marques-delay", -1, "computed-torque"),
    ],
)
def test_model_laws_in_the_compiled_loop_match_the_step_by_step_loop_bit_for_bit(
    scenario: str, index: int, name: str
) -> None:
    step, fast = run_both(scenario, index, name, {})
    assert_same(step, fast)
