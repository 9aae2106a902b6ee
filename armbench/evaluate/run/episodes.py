"""Run a policy on a scenario case for a set of seeds and score the episodes.

All seeds of a case run together on the native vector env (row ``i`` reset with
``seeds[i]`` follows exactly the trajectory of a single env reset with that seed). A controller
whose internal state blows up in the batch (:class:`ControllerDivergedError`) is re-run seed by
seed, so that only the seeds where it diverged are marked, with identical numbers elsewhere.

Scoring uses the *true* output and the exact reference (float64, noise-free: the controller
sees the noisy, quantised, possibly delayed measurement). Definitions of the metrics:
:mod:`armbench.evaluate.spec.metrics`.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from gymnasium.vector import AutoresetMode

from armbench.agents.policy import LearnedPolicy, RatePolicy
from armbench.agents.residual import ResidualPolicy
from armbench.baselines import ControllerDivergedError
from armbench.baselines.protocol import AffineLaw, ControllerPolicy, ModelLaw
from armbench.envs.arm_env import design_env as design_env  # the evaluator's name for it
from armbench.envs.loop import (
    empty_affine_law,
    empty_model_law,
    empty_network,
    run_law_episodes,
)
from armbench.envs.signals import Disturbance
from armbench.envs.tasks import TASKS, TaskConfig
from armbench.envs.vector import ArmVectorEnv
from armbench.evaluate.spec.metrics import (
    SCORE_METRICS,
    Trajectory,
    disturbance_attenuation,
    disturbance_error_rms,
    episode_score,
    recovery_time,
    steady_state_samples,
    tracking_metrics,
    trajectory_step_metrics,
)
from armbench.evaluate.spec.scenarios import Case, Scenario

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Episodes:
    """The recorded episodes of one case: one trajectory per seed, plus outcomes.

    ``cost`` is minus the env's return (the task's tracking + effort cost, plus the termination
    cost when the arm leaves its safe region); ``controller_diverged`` marks seeds where the
    controller's own state stopped being finite (the episode stops there); ``solver_failures``
    counts the steps of each seed whose solve failed (the controller's
    ``episode_diagnostics()``; zeros for controllers without one).
    """

    seeds: tuple[int, ...]
    trajectories: tuple[Trajectory, ...]
    cost: FloatArray
    controller_diverged: npt.NDArray[np.bool_]
    steps: int
    solver_failures: FloatArray | None = None

    def failures(self) -> FloatArray:
        """Solver failures per seed (zeros when the controller reports none)."""
        if self.solver_failures is None:
            return np.zeros(len(self.seeds))
        return self.solver_failures


def episode_diagnostics(policy: Any, rows: int) -> FloatArray | None:
    """The controller's ``solver_failures`` per row since its episode started, if it reports
    them (``episode_diagnostics()``, see :mod:`armbench.baselines.catalog`); None otherwise.

    Raises
    ------
    ValueError
        The controller reports diagnostics of the wrong shape.
    """
    report = getattr(policy, "episode_diagnostics", None)
    if not callable(report):
        return None
    counts = np.asarray(report().get("solver_failures", np.zeros(rows)), dtype=np.float64)
    if counts.shape != (rows,):
        raise ValueError(
            f"{getattr(policy, 'name', type(policy).__name__)}: episode_diagnostics() gave "
            f"solver_failures of shape {counts.shape} for {rows} episodes; give one count per "
            "row of the last predict() batch"
        )
    return counts


def task_band(task: str) -> float | None:
    """The task's success band (output units): ``TaskConfig.success_band``."""
    return TASKS[task].success_band if task in TASKS else None


#: Single-observation ``predict`` calls timed per unit (:func:`time_decisions`): enough for
#: a p99 that is the 10th-largest of its sample, not the largest.
TIMED_DECISIONS = 1000
#: ... unless they take longer than this wall time [s] (a slow controller: ``nmpc``), ...
TIMING_BUDGET_S = 0.5
#: ... but never fewer calls than this.
MIN_TIMED_DECISIONS = 50


@dataclass(frozen=True)
class DecisionTiming:
    """Wall times of single-observation decisions (:func:`time_decisions`).

    Attributes
    ----------
    times_s : (K,) array
        Wall time of each ``predict`` call on one observation [s].
    decision_period_s : float
        The time between two decisions of the controller [s]: the env's period times its
        ``action_repeat`` (an agent that decides every 10th step has 10 periods).
    wait_share : float
        The share of the timed wall time the thread waited on the run queue for a CPU (0: the
        host let it run throughout, and where the kernel does not tell; well above 0: other
        work had the CPU, so the times are not the controller's own).
    """

    times_s: FloatArray
    decision_period_s: float
    wait_share: float


def compiled_law(policy: Any) -> AffineLaw | ModelLaw | None:
    """The compiled law of ``policy`` (:class:`~armbench.baselines.protocol.AffineLaw` or
    :class:`~armbench.baselines.protocol.ModelLaw`) when its episodes can run in the compiled
    loop (``ControllerPolicy.compiled_law``); None otherwise."""
    if not isinstance(policy, ControllerPolicy) or type(policy).predict is not (
        ControllerPolicy.predict
    ):
        return None
    return policy.compiled_law


def compiled_agent(policy: Any) -> bool:
    """True for a learned agent whose episodes can run in the compiled loop: armbench's own
    :class:`~armbench.agents.LearnedPolicy` or its rate-action
    :class:`~armbench.agents.policy.RatePolicy` (another subclass may change ``predict``)."""
    return type(policy) in (LearnedPolicy, RatePolicy)


def compiled_residual(policy: Any) -> bool:
    """True for a residual agent (:class:`~armbench.agents.residual.ResidualPolicy`) whose
    base has a compiled law and whose correction is armbench's own network: its episodes run
    in :func:`armbench.envs.loop.run_law_episodes`."""
    return (
        type(policy) is ResidualPolicy
        and type(policy.agent) is LearnedPolicy
        and compiled_law(policy.base) is not None
    )


def simulate(
    policy: Any,
    config: TaskConfig,
    seeds: Sequence[int],
    delay_steps: int = 0,
    compiled: bool = True,
) -> Episodes:
    """Run ``policy`` on ``config`` for every seed (batched; seed by seed on divergence).

    ``compiled``: run the episodes of a controller with an affine law (:func:`compiled_law`)
    or of a learned agent (:func:`compiled_agent`) in one compiled loop
    (:mod:`armbench.envs.loop`): the numbers of the step-by-step loop, bit for bit (the tests
    compare them), without Python between the steps.
    """
    if compiled and (
        compiled_law(policy) is not None or compiled_agent(policy) or compiled_residual(policy)
    ):
        return _simulate_compiled(policy, config, tuple(seeds), delay_steps)
    try:
        return _simulate_batch(policy, config, tuple(seeds), delay_steps, stop_on_diverge=False)
    except ControllerDivergedError:
        if len(seeds) == 1:
            return _simulate_batch(policy, config, tuple(seeds), delay_steps, stop_on_diverge=True)
    parts = [
        _simulate_batch(policy, config, (s,), delay_steps, stop_on_diverge=True) for s in seeds
    ]
    return Episodes(
        tuple(seeds),
        tuple(p.trajectories[0] for p in parts),
        np.concatenate([p.cost for p in parts]),
        np.concatenate([p.controller_diverged for p in parts]),
        sum(p.steps for p in parts),
        np.concatenate([p.failures() for p in parts]),
    )


@dataclass(frozen=True)
class _Batch:
    """A reset vector env of one batch of seeds and the per-step records of its episodes
    (``ys``, ``rs``, ``us``: ``(horizon, rows, n)``, true output, reference, applied input)."""

    venv: ArmVectorEnv
    sim: Any
    obs: npt.NDArray[np.float32]
    y0: FloatArray
    ys: FloatArray
    rs: FloatArray
    us: FloatArray
    length: npt.NDArray[np.int64]
    lost: npt.NDArray[np.bool_]  # left the safe region or went non-finite
    ctrl_div: npt.NDArray[np.bool_]
    cost: FloatArray

    @classmethod
    def start(cls, config: TaskConfig, seeds: tuple[int, ...], delay_steps: int) -> _Batch:
        """Reset ``len(seeds)`` envs of ``config`` with ``seeds`` (``ValueError`` for a bad
        ``delay_steps``)."""
        if not isinstance(delay_steps, int) or delay_steps < 0:
            raise ValueError(f"delay_steps must be an integer >= 0, got {delay_steps!r}")
        b = len(seeds)
        venv = ArmVectorEnv(b, task=config, autoreset_mode=AutoresetMode.DISABLED)
        obs, _ = venv.reset(seed=list(seeds))
        y0, _ = venv.sim.true_output_and_reference()
        shape = (config.max_episode_steps, b, venv.sim.n)
        return cls(
            venv,
            venv.sim,
            obs,
            y0,
            np.zeros(shape),
            np.zeros(shape),
            np.zeros(shape),
            np.full(b, config.max_episode_steps, dtype=np.int64),
            np.zeros(b, dtype=bool),
            np.zeros(b, dtype=bool),
            np.zeros(b),
        )


def _simulate_batch(
    policy: Any,
    config: TaskConfig,
    seeds: tuple[int, ...],
    delay_steps: int,
    stop_on_diverge: bool,
) -> Episodes:
    bt = _Batch.start(config, seeds, delay_steps)
    venv, sim, obs, y0, ys, rs, us = bt.venv, bt.sim, bt.obs, bt.y0, bt.ys, bt.rs, bt.us
    length, lost, ctrl_div, cost = bt.length, bt.lost, bt.ctrl_div, bt.cost
    b, n, dt, horizon = len(seeds), sim.n, config.dt, config.max_episode_steps
    alive = np.ones(b, dtype=bool)
    history: deque[npt.NDArray[np.float32]] = deque([obs] * (delay_steps + 1))
    state: Any = None
    start = np.ones(b, dtype=bool)
    seen = obs.copy()
    steps = 0
    failures = np.zeros(b)
    for k in range(horizon):
        seen[alive] = history[0][alive]  # finished rows keep their last observation
        try:
            action, state = policy.predict(seen, state, episode_start=start, deterministic=True)
        except ControllerDivergedError:
            if not stop_on_diverge:
                raise
            ctrl_div[:] = True
            length[alive] = k
            break
        counts = episode_diagnostics(policy, b)
        if counts is not None:  # rows whose episode ended keep the count they ended with
            failures[alive] = counts[alive]
        start = np.zeros(b, dtype=bool)
        u = np.array(action, dtype=np.float32).reshape(b, n)
        u[~alive] = 0.0  # rows whose episode ended are parked (their actions are not used)
        obs, reward, terminated, _, info = venv.step(u)
        steps += int(alive.sum())
        y, r = sim.true_output_and_reference()
        ys[k], rs[k], us[k] = y, r, info["u_applied"]
        cost[alive] -= reward[alive]
        history.append(obs)
        history.popleft()
        ended = alive & terminated
        length[ended] = k + 1
        lost |= ended
        alive &= ~terminated
        if not alive.any():
            break
    trajectories = _trajectories(ys, rs, us, length, lost | ctrl_div, y0, sim.umax, dt)
    return Episodes(seeds, trajectories, cost, ctrl_div, steps, failures)


def _trajectories(
    ys: FloatArray,
    rs: FloatArray,
    us: FloatArray,
    length: npt.NDArray[np.int64],
    diverged: npt.NDArray[np.bool_],
    y0: FloatArray,
    u_max: FloatArray,
    dt: float,
) -> tuple[Trajectory, ...]:
    """Each row's record: its first ``length`` samples (a row that diverged before its first
    step gets a one-sample record at its reset)."""
    out = []
    for i in range(ys.shape[1]):
        m = max(int(length[i]), 1)
        if length[i] == 0:
            ys[0, i], rs[0, i], us[0, i] = y0[i], y0[i], 0.0
        out.append(
            Trajectory(
                t=dt * np.arange(1, m + 1, dtype=np.float64),
                y=ys[:m, i],
                r=rs[:m, i],
                u=us[:m, i],
                u_max=u_max,
                dt=dt,
                y0=y0[i],
                diverged=bool(diverged[i]),
            )
        )
    return tuple(out)


def _simulate_compiled(
    policy: Any,
    config: TaskConfig,
    seeds: tuple[int, ...],
    delay_steps: int,
) -> Episodes:
    """:func:`_simulate_batch` in one compiled loop, for a controller with an affine law or a
    learned agent."""
    bt = _Batch.start(config, seeds, delay_steps)
    venv, sim, y0, ys, rs, us = bt.venv, bt.sim, bt.y0, bt.ys, bt.rs, bt.us
    length, lost, ctrl_div, cost = bt.length, bt.lost, bt.ctrl_div, bt.cost
    b, n, dt = len(seeds), sim.n, config.dt
    args = sim.kernel_arguments()
    records = (ys, rs, us, length, lost)
    scale = np.asarray(venv.action_scale, dtype=np.float64)
    if compiled_residual(policy):
        steps = _run_law(compiled_law(policy.base), n, args, scale, delay_steps, records,
                         ctrl_div, cost, policy.agent.network, policy.fraction,
                         policy.limit)  # fmt: skip
    elif (law := compiled_law(policy)) is not None:
        steps = _run_law(law, n, args, scale, delay_steps, records, ctrl_div, cost)
    else:
        out_scale = np.ones(n) if policy.normalized_actions else policy.u_max
        rate_step = policy.rate.step if isinstance(policy, RatePolicy) else np.zeros(0)
        steps = _run_law(None, n, args, scale, delay_steps, records, ctrl_div, cost,
                         policy.network, 1.0, out_scale, policy.action_repeat,
                         rate_step)  # fmt: skip
    trajectories = _trajectories(ys, rs, us, length, lost | ctrl_div, y0, sim.umax, dt)
    return Episodes(seeds, trajectories, cost, ctrl_div, int(steps), np.zeros(b))


def _run_law(
    law: AffineLaw | ModelLaw | None,
    n: int,
    args: tuple[Any, ...],
    scale: FloatArray,
    delay_steps: int,
    records: tuple[Any, ...],
    ctrl_div: npt.NDArray[np.bool_],
    cost: FloatArray,
    network: tuple[Any, ...] | None = None,
    fraction: float = 0.0,
    limit: Any = None,
    repeat: int = 1,
    rate_step: Any = None,
) -> int:
    """The episodes in :func:`~armbench.envs.loop.run_law_episodes` of the compiled ``law``
    (None: a network alone) of ``n`` inputs on the simulator's kernel arguments ``args``,
    with the packed ``network`` scaled by ``fraction`` of ``limit`` [action units] when given
    (a residual agent's correction, or a learned agent's actions at ``fraction`` 1), deciding
    every ``repeat``-th step, with the rate action's ``rate_step`` when given."""
    divisor = np.ones(n) if law is None else np.asarray(law.action_divisor, dtype=np.float64)
    affine = law.arrays() if isinstance(law, AffineLaw) else empty_affine_law()
    model = law.arrays() if isinstance(law, ModelLaw) else empty_model_law()
    nx = law.n_states if isinstance(law, ModelLaw) else 0
    freeze = np.ascontiguousarray(
        law.freeze if isinstance(law, AffineLaw) else np.zeros(0), dtype=np.bool_
    )
    limit = divisor if limit is None else np.asarray(limit, dtype=np.float64)
    rate = np.zeros(0) if rate_step is None else np.asarray(rate_step, dtype=np.float64)
    ys, rs, us, length, lost = records
    horizon = ys.shape[0]
    steps = run_law_episodes(
        args, scale, law is not None, isinstance(law, ModelLaw), affine, freeze, model, nx,
        divisor, limit, empty_network() if network is None else network, float(fraction),
        int(repeat), rate, delay_steps, horizon, ys, rs, us, length, lost, ctrl_div, cost,
    )  # fmt: skip
    return int(steps)


def time_decisions(policy: Any, config: TaskConfig, seeds: Sequence[int]) -> DecisionTiming:
    """Time ``predict`` as a real controller decides: one observation per call.

    The calls cycle through the initial observations of ``seeds`` (at most 8 of them), with
    the state each call returns, until :data:`TIMED_DECISIONS` calls or
    :data:`TIMING_BUDGET_S` of wall time, whichever comes first (at least
    :data:`MIN_TIMED_DECISIONS`). The time the thread waited on the kernel's run queue over
    the same wall time tells whether the host let it run (:attr:`DecisionTiming.wait_share`;
    a controller that sleeps or waits on I/O does not count as waiting for a CPU). Called
    after the episodes, so that a controller's own warm starts cannot change their results.
    """
    bt = _Batch.start(config, tuple(seeds[:8]), 0)
    rows = np.ascontiguousarray(bt.obs)
    times = np.zeros(TIMED_DECISIONS)
    state: Any = None
    start = np.ones(1, dtype=bool)
    wall0, wait0 = time.perf_counter(), run_queue_wait_s()
    k = 0
    while k < TIMED_DECISIONS:
        obs = rows[k % rows.shape[0]][None, :]
        tick = time.perf_counter()
        _, state = policy.predict(obs, state, episode_start=start, deterministic=True)
        times[k] = time.perf_counter() - tick
        start = np.zeros(1, dtype=bool)
        k += 1
        if k >= MIN_TIMED_DECISIONS and time.perf_counter() - wall0 > TIMING_BUDGET_S:
            break
    wall, wait1 = time.perf_counter() - wall0, run_queue_wait_s()
    share = (wait1 - wait0) / wall if wait0 is not None and wait1 is not None and wall else 0.0
    steps = max(1, int(getattr(policy, "action_repeat", 1) or 1))
    return DecisionTiming(times[:k], config.dt * steps, min(1.0, max(0.0, share)))


def run_queue_wait_s() -> float | None:
    """The time this thread has waited on the kernel's run queue for a CPU [s], from Linux's
    ``/proc/thread-self/schedstat`` (its second field, in ns); None where it is not there."""
    try:
        with open("/proc/thread-self/schedstat", encoding="ascii") as f:
            return int(f.read().split()[1]) * 1e-9
    except (OSError, IndexError, ValueError):
        return None


def episode_success(traj: Trajectory, band: float, window_s: float) -> bool:
    """No divergence and ``|r - y| <= band`` on every joint over the final ``window_s``.

    The window is the ``round(window_s / dt)`` samples before the last one: a multi-step
    reference may switch to a new setpoint exactly at the final sample.
    """
    if traj.diverged:
        return False
    window = max(1, round(window_s / traj.dt))
    return bool(np.all(np.abs(traj.error[-window - 1 : -1]) <= band))


def score(
    scenario: Scenario, case: Case, episodes: Episodes, twin: Episodes | None
) -> list[tuple[int, str, int | None, float]]:
    """``(seed, metric, joint, value)`` rows of every episode (``joint`` None: whole loop).

    A diverged episode gets its whole-loop rows, ``cost = score = inf`` (a lost arm is worse
    than any finished episode: a truncated record must not look cheap), ``nan`` for the score's
    terms and for every per-joint metric (a truncated record has no comparable IAE); nothing is
    left out. The score's scales are those of the case's task configuration.
    """
    band = scenario.band(case)
    if band is None:
        band = task_band(scenario.task)
    if band is None:
        raise ValueError(f"scenario {scenario.name!r} needs a success_band (its task has none)")
    scales = scenario.config(case).score_scales()
    rows: list[tuple[int, str, int | None, float]] = []
    for i, (seed, traj) in enumerate(zip(episodes.seeds, episodes.trajectories, strict=True)):
        ok = episode_success(traj, band, scenario.success_window_s)
        rows += [
            (seed, "success", None, float(ok)),
            (seed, "diverged", None, float(traj.diverged)),
            (seed, "controller_diverged", None, float(episodes.controller_diverged[i])),
            (seed, "cost", None, math.inf if traj.diverged else float(episodes.cost[i])),
        ]
        terms = (
            dict.fromkeys(SCORE_METRICS, math.nan) | {"score": math.inf}
            if traj.diverged
            else episode_score(traj, scales)
        )
        rows += [(seed, m, None, terms[m]) for m in SCORE_METRICS]
        rows.append((seed, "solver_failures", None, float(episodes.failures()[i])))
        per_joint = _joint_metrics(scenario, traj, band, twin.trajectories[i] if twin else None)
        for metric, values in per_joint.items():
            rows += [(seed, metric, j + 1, float(v)) for j, v in enumerate(values)]
    return rows


def joint_metric_names(scenario: Scenario, disturbed: bool) -> list[str]:
    """The per-joint metrics reported for ``scenario``."""
    from armbench.evaluate.spec.metrics import STEP_METRICS, TRACKING_METRICS

    names = list(TRACKING_METRICS)
    names += STEP_METRICS if scenario.step_time is not None else ["steady_state_error"]
    if disturbed:
        names += ["disturbance_attenuation", "disturbance_error_rms"]
    if scenario.push_end is not None:
        names.append("recovery_time_s")
    return names


def _joint_metrics(
    scenario: Scenario, traj: Trajectory, band: float, twin: Trajectory | None
) -> dict[str, FloatArray]:
    names = joint_metric_names(scenario, twin is not None)
    n = traj.y.shape[1]
    if traj.diverged or traj.t.size < 2:
        return {name: np.full(n, math.nan) for name in names}
    out = dict(tracking_metrics(traj))
    if scenario.step_time is not None:
        out.update(trajectory_step_metrics(traj, step_time=scenario.step_time))
    else:  # as in trajectory_step_metrics: the mean error over the last tenth of the record
        n_ss = steady_state_samples(traj.t.size)
        out["steady_state_error"] = np.mean(traj.error[-n_ss:], axis=0)
    if twin is not None:
        comparable = not twin.diverged and twin.t.size == traj.t.size
        out["disturbance_attenuation"] = (
            disturbance_attenuation(traj, twin) if comparable else np.full(n, math.nan)
        )
        out["disturbance_error_rms"] = (
            disturbance_error_rms(traj, twin) if comparable else np.full(n, math.nan)
        )
    if scenario.push_end is not None:
        out["recovery_time_s"] = recovery_time(traj, scenario.push_end, band)
    return {name: out[name] for name in names}


#: Seeds simulated together: a unit runs its seeds in chunks of this many, so its memory
#: (trajectories of ``horizon x chunk x joints``) does not grow with the number of seeds; rows
#: are identical for any chunk size (every row of the vector env is its own episode).
SEED_CHUNK = 64


@dataclass(frozen=True)
class CaseRun:
    """What a unit keeps of a case's episodes besides their rows.

    Attributes
    ----------
    steps : int
        Controller steps simulated (all seeds, the disturbance-free twin included).
    timing : DecisionTiming
        The controller's single-observation decision times (:func:`time_decisions`).
    first : Trajectory
        The first seed's trajectory (the report's response figure).
    """

    steps: int
    timing: DecisionTiming
    first: Trajectory


def run_case(
    policy: Any,
    scenario: Scenario,
    case: Case,
    seeds: Sequence[int],
    chunk: int = SEED_CHUNK,
) -> tuple[list[tuple[int, str, int | None, float]], CaseRun]:
    """Simulate and score one case (plus its disturbance-free twin when it has a disturbance),
    ``chunk`` seeds at a time (only one chunk's trajectories are held in memory)."""
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise ValueError(f"chunk must be an integer >= 1, got {chunk!r}")
    if not seeds:
        raise ValueError("run_case needs at least one seed")
    config = scenario.config(case)
    free = (
        config.replace(disturbance=Disturbance()) if config.disturbance != Disturbance() else None
    )

    rows: list[tuple[int, str, int | None, float]] = []
    steps = 0
    first: list[Trajectory] = []  # the first seed's trajectory only
    for lo in range(0, len(seeds), chunk):
        part = list(seeds[lo : lo + chunk])
        episodes = simulate(policy, config, part, case.delay_steps)
        twin = None if free is None else simulate(policy, free, part, case.delay_steps)
        rows += score(scenario, case, episodes, twin)
        for ran in (episodes, twin):  # the twin's simulated steps (and decisions) count too
            if ran is not None:
                steps += ran.steps
        first = first or [episodes.trajectories[0]]
    return rows, CaseRun(steps, time_decisions(policy, config, seeds), first[0])
