"""Residual agents in the evaluator: their training ranges, read from the scenarios, and
their deployment (the correction network composed with its base, built here because only this
layer sees both the agents and the baselines).

The training ranges of a residual agent (:func:`training_residual`) are the task's documented
randomisation widened to every plant parameter its robustness *sweeps* reach (the held-out
cases stay held out: they are never trained on), sensor noise up to its noise cases' largest
factor, and observation delays up to the longest of its delay cases.
"""

from __future__ import annotations

import dataclasses
import warnings
from typing import Any

import numpy as np

from armbench.agents.artifact import RESIDUAL_KEY
from armbench.agents.residual import Residual, ResidualPolicy
from armbench.baselines import make
from armbench.baselines.catalog import lookup
from armbench.envs.params import get_params
from armbench.envs.signals import Randomization, SensorNoise
from armbench.envs.tasks import RANDOMIZATION_PRESETS, TASKS
from armbench.evaluate.spec.scenarios import SCENARIOS


def base_version(name: str) -> str:
    """The version recorded for base ``name``: its registry version, else armbench's."""
    from armbench import __version__

    version = lookup(name).version
    return str(version) if version is not None else f"armbench {__version__}"


def training_ranges(task: str) -> tuple[Randomization, int]:
    """The plant ranges and the longest observation delay [control periods] a residual agent
    of ``task`` trains over: the task's documented randomisation, widened to the parameter
    values of its ``sweep`` scenarios (multiplicative where the nominal value is nonzero,
    absolute where it is zero, e.g. a payload), the sensor-noise factors of its ``noise``
    cases (log-uniform from the task's own noise, 1, to the largest case's) and its ``delay``
    cases' longest delay."""
    cfg = TASKS[task]
    preset = RANDOMIZATION_PRESETS.get(cfg.plant, Randomization())
    scale = {k: list(v) for k, v in preset.scale.items()}
    absolute = {k: list(v) for k, v in preset.absolute.items()}
    nominal = dataclasses.asdict(get_params(cfg.plant))
    delay = 0
    noise = 1.0
    for scenario in SCENARIOS.values():
        if scenario.task != task:
            continue
        tags = set(scenario.tags)
        for case in scenario.cases:
            if "delay" in tags:
                delay = max(delay, case.delay_steps)
            if "noise" in tags and "noise" in case.overrides:
                noise = max(noise, louder_by(cfg.noise, case.overrides["noise"]))
            if "sweep" not in tags or "held-out" in tags:
                continue
            for name, value in dict(case.overrides.get("params", {})).items():
                ref = nominal[name]
                target, x = (scale, value / ref) if ref != 0 else (absolute, value)
                low, high = target.get(name, [1.0, 1.0] if ref != 0 else [0.0, 0.0])
                target[name] = [min(low, x), max(high, x)]
    rnd = Randomization(
        scale={k: (v[0], v[1]) for k, v in scale.items()},
        absolute={k: (v[0], v[1]) for k, v in absolute.items()},
        noise=(1.0, noise),
    )
    return rnd, delay


def louder_by(task_noise: SensorNoise, case_noise: SensorNoise) -> float:
    """The factor by which ``case_noise``'s standard deviations exceed ``task_noise``'s: the
    largest ratio over the position and velocity entries the task has noise on (1 if none)."""
    ratios = [1.0]
    for what in ("position_std", "velocity_std"):
        ours = np.atleast_1d(np.asarray(getattr(task_noise, what), dtype=np.float64))
        theirs = np.atleast_1d(np.asarray(getattr(case_noise, what), dtype=np.float64))
        ours, theirs = np.broadcast_arrays(ours, theirs)
        ratios += [float(b / a) for a, b in zip(ours, theirs, strict=True) if a > 0]
    return max(ratios)


def masked_inputs(task: str, base: str) -> tuple[str, ...]:
    """The observation entries a residual agent over ``base`` does not read: the env's error
    integral (``ie*``) when ``base`` has a state of its own (its integrator), else none (a
    static base such as computed torque leaves integral action to the correction)."""
    from armbench.envs.arm_env import design_env

    env = design_env(TASKS[task])
    controller = make(base, env)
    if int(getattr(controller, "n_states", 0)) == 0:
        return ()
    return tuple(n for n in env.obs_names if n.startswith("ie"))


def training_residual(
    task: str, base: str, fraction: float, mask: tuple[str, ...] | None = None
) -> Residual:
    """The :class:`~armbench.agents.residual.Residual` of ``armbench train --residual BASE``
    on ``task``: ``base`` with its version, over :func:`training_ranges`, with the log-cost
    reward whose floor is :func:`nominal_cost_floor`, not reading ``mask`` (default: the
    :func:`masked_inputs`)."""
    rnd, delay = training_ranges(task)
    return Residual(
        masked_inputs=masked_inputs(task, base) if mask is None else mask,
        base=base,
        fraction=fraction,
        randomization=rnd,
        max_delay_steps=delay,
        base_version=base_version(base),
        reward_floor=nominal_cost_floor(task, base),
    )


def residual_policy(agent: Any, design_env: Any) -> Any:
    """The deployed policy of a loaded agent: a :class:`ResidualPolicy` over its base (designed
    on ``design_env``) when the agent file has a ``residual`` record, else the agent itself.

    A base whose version differs from the one the agent was trained over is used, with a
    warning naming both (the correction was learnt against the other one)."""
    record = agent.meta.get(RESIDUAL_KEY)
    if record is None:
        return agent
    name = record["base"]
    recorded, current = record.get("base_version"), base_version(name)
    if recorded is not None and recorded != current:
        warnings.warn(
            f"residual agent {agent.name!r} was trained over {name} {recorded}; this is "
            f"{name} {current}",
            stacklevel=2,
        )
    base = make(name, design_env)
    u_max = design_env.unwrapped.sim.umax
    return ResidualPolicy(agent, base, float(record["fraction"]), name, u_max)


#: episodes of the base on the nominal plant that set the training reward's floor
FLOOR_SEEDS = (0, 1, 2, 3)


def nominal_cost_floor(task: str, base: str) -> float:
    """The training reward's floor of a residual agent over ``base`` on ``task``: the median
    per-step cost (minus the ``-v1`` reward, without a precision bonus) of ``base`` on the
    task's nominal plant over :data:`FLOOR_SEEDS` episodes. Deterministic."""
    import gymnasium as gym
    import numpy as np

    cfg = TASKS[task]
    if cfg.score_env_id is None:
        raise ValueError(f"task {task!r} has no score (-v1) env")
    kwargs: dict[str, Any] = {"precision_bonus": 0.0} if cfg.agent is not None else {}
    env = gym.make(cfg.score_env_id, **kwargs)
    policy = make(base, env)
    costs: list[float] = []
    for seed in FLOOR_SEEDS:
        obs, _ = env.reset(seed=seed)
        state, start = None, np.ones(1, dtype=bool)
        done = False
        while not done:
            action, state = policy.predict(obs[None], state=state, episode_start=start)
            start = np.zeros(1, dtype=bool)
            obs, reward, terminated, truncated, _ = env.step(action[0])
            costs.append(-float(reward))
            done = terminated or truncated
    env.close()
    return float(np.median(costs))
