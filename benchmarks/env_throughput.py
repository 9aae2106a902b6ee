"""Throughput of the armbench environments against named anchors measured in the same run.

Run from anywhere with the package importable::

    python benchmarks/env_throughput.py [--seconds 1.5] [--sizes 1024,4096] [--curve 1,...,65536]
                                        [--check] [--json P]

What is measured (all in one process, repeats interleaved round-robin by ``harness.measure`` so
that clock drift and background load hit every entry of a comparison alike):

1. Single-env steps/s through ``gym.make`` (default wrappers: ``TimeLimit``, ``OrderEnforcing``,
   ``PassiveEnvChecker``) of ``armbench/TwoLinkArm-v0`` with its default sensor noise and actuator
   limits, against Gymnasium's ``Pendulum-v1`` and ``Acrobot-v1``. Random actions are sampled
   before timing; an episode end (terminated or truncated) resets the env inside the timed loop
   and those steps count.
2. Native vector env (``vectorization_mode="vector_entry_point"``, default thread count)
   env-steps/s (``N`` x steps/s) for each ``--sizes`` entry against ``SyncVectorEnv`` of 16
   single envs (``vectorization_mode="sync"``), plus the kernel alone (``venv.unwrapped.sim
   .step()``) at the largest size, which shows the cost of the Gymnasium-facing work around the
   compiled kernel; and a check that the threaded step is bit-identical with the serial kernel.
3. The scaling curve: for every ``--curve`` size, the vector env on the serial kernel
   (``num_threads=1``) against the threaded kernel (``num_threads`` = the usable CPUs), in the
   same round; the default picks the threaded one from ``THREADED_MIN_ROWS`` rows on. N = 1 on
   the default path against the serial kernel is the small-N overhead.
4. The cost of a row's step against its arithmetic: floating-point operations of one step of
   the default ``bhadra`` task counted by hand from the kernel's source (:data:`FLOPS`; every
   ``+ - * /`` of ``kernels.accel`` and ``kernels.rk4``, the sensor noise, reference,
   observation and cost), against the machine's double-precision peak (cores x clock x 16
   flop/cycle: two 4-wide FMA units of AVX2).
5. Targets, printed as PASS/MISS: single env >= 1.2x ``Pendulum-v1``; vector env at N = 4096
   >= 40x ``SyncVectorEnv(16)`` and >= 5e6 env-steps/s. The exit status is 0 unless
   ``--check`` is given and a (non-stretch) target is missed.

Every rate is the best of ``--repeats`` timed repeats, which split the ``--seconds`` budget of the
measurement between them. Performance claims are the printed ratios, never the absolute numbers;
the 5e6 env-steps/s goal is stated for this 2-core machine, with the load average beside it.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import harness
import numba
import numpy as np
import numpy.typing as npt
from harness import Measurement, Run, Target, fmt_rate

from armbench.envs.core import THREADED_MIN_ROWS, usable_threads

ARM_ID = "armbench/TwoLinkArm-v0"
PENDULUM_ID = "Pendulum-v1"
ACROBOT_ID = "Acrobot-v1"
SYNC_NUM_ENVS = 16
SYNC_NAME = f"SyncVectorEnv({SYNC_NUM_ENVS})"
TARGET_SIZE = 4096
VECTOR_SPEEDUP_TARGET = 40.0
#: the vector env's goal at N = TARGET_SIZE on this machine [env-steps/s]
VECTOR_RATE_TARGET = 5e6
#: the single env's goal: this multiple of Pendulum-v1's steps/s
SINGLE_TARGET = 1.2
#: default sizes of the scaling curve
CURVE_SIZES = (1, 4, 16, 64, 256, 1024, 4096, 16384, 65536)
#: the curve's warm-up is one episode, but at most this many env-steps (large N)
CURVE_WARMUP_WORK = 2_000_000

#: Floating-point operations of one env-step of the default bhadra task (TwoLinkArm-v0), counted
#: by hand from the kernel source: every + - * / and the calls of libm functions (which cost
#: tens of flops each; counted apart). ``accel``: c12 (3), M(q) (4), Coriolis (12), gravity
#: (4), viscous friction (2), right-hand sides (8), det (3), the two solutions (6 + 2 div).
#: ``rk4`` (substeps = 1): three stage states (24; the stage velocities are the same
#: expressions, computed once), h/2 and h/6 (2), the weighted sums (28), 4 accel. The rest of
#: the step: saturation and effort (8), sensor noise (2 joints: Box-Muller 6, scaling 4), the
#: multistep reference (2 x 3), observation with wrapping (2 x 10), integral (2 x 4), cost (8),
#: status checks (8 compares, not counted).
FLOPS = {
    "accel": 42,
    "rk4 (4 accel + 54)": 4 * 42 + 54,
    "rest of the step": 8 + 2 * 10 + 2 * 3 + 2 * 10 + 2 * 4 + 8,
}
#: libm calls of one env-step: LLVM fuses the sin and cos of one argument into one ``sincos``
#: (seen in the assembly of a numba loop with ``fastmath=False``), so: 2 sincos per accel (8),
#: Box-Muller's sincos, log and sqrt per joint (6), wrap's floor (4)
LIBM_CALLS = 8 + 6 + 4
#: double-precision flop per cycle and core: AVX2, two 4-wide FMA units
PEAK_FLOP_PER_CYCLE = 16

#: Distinct pre-sampled actions per single env (cycled) and action batches per vector env.
SINGLE_ACTIONS = 2048
VECTOR_ACTIONS = 4
#: Single-env steps between two clock reads (keeps the timer out of the per-step cost).
CHUNK = 128
#: Untimed single-env steps before the first repeat (the first step may compile numba kernels).
WARMUP_STEPS = 300
#: Untimed vector-env steps before the first repeat, at least: one episode length of the env, so
#: that every sub-environment has ended an episode and the episode phases are spread out (right
#: after ``reset`` no row ends an episode for a while, which makes the first steps cheaper).
MIN_WARMUP_VECTOR_STEPS = 5
#: A measurement whose process CPU time / wall time is below this did not get a full core.
BUSY_CPU = 0.9
#: Steps of the serial-against-threaded bit-identity check.
BIT_IDENTITY_STEPS = 100


class Workload:
    """Something that can be warmed up, then stepped in chunks for a time budget.

    Attributes
    ----------
    name : str
        Display name (the measurement's name).
    num_envs : int
        Environments stepped per call (1 for a single env).
    steps, ends : int
        Env steps done and episodes ended over all :meth:`run` calls so far.
    """

    def __init__(self, name: str, num_envs: int) -> None:
        self.name, self.num_envs = name, num_envs
        self.steps = self.ends = 0

    def warmup(self) -> None:
        """Run untimed steps (the first ones compile or load the numba kernels)."""

    def chunk(self) -> tuple[int, int]:
        """Step a little; return the env steps done and the episodes that ended."""
        raise NotImplementedError

    def run(self, budget: float) -> int:
        """Step in chunks until ``budget`` seconds have passed; return the env steps done."""
        steps, deadline = 0, time.perf_counter() + budget
        while time.perf_counter() < deadline:
            done, ends = self.chunk()
            steps, self.ends = steps + done, self.ends + ends
        self.steps += steps
        return steps

    def close(self) -> None:
        """Release the environments."""


class SingleEnvWorkload(Workload):
    """A ``gym.make`` env stepped with pre-sampled random actions, reset on every episode end.

    Parameters
    ----------
    env_id : str
        Gymnasium id, made with the default wrappers.
    seed : int
        Seed of the first reset and of the action sampling.
    """

    def __init__(self, env_id: str, seed: int) -> None:
        super().__init__(env_id, 1)
        self.seed = seed
        self.env: gym.Env[Any, Any] = gym.make(env_id)
        self.env.action_space.seed(seed)
        self.actions: list[Any] = [self.env.action_space.sample() for _ in range(SINGLE_ACTIONS)]
        self._next = 0

    def warmup(self) -> None:
        """Reset with the seed, step ``WARMUP_STEPS`` times and reset again."""
        self.env.reset(seed=self.seed)
        self._steps(WARMUP_STEPS)
        self.env.reset()

    def _steps(self, count: int) -> int:
        """Do ``count`` steps, resetting after each episode end; return the episode ends."""
        env, actions = self.env, self.actions
        i, n_actions, ends = self._next, len(actions), 0
        for _ in range(count):
            _, _, terminated, truncated, _ = env.step(actions[i])
            i += 1
            if i == n_actions:
                i = 0
            if terminated or truncated:
                env.reset()
                ends += 1
        self._next = i
        return ends

    def chunk(self) -> tuple[int, int]:
        """``CHUNK`` steps between two clock reads."""
        return CHUNK, self._steps(CHUNK)

    def close(self) -> None:
        """Close the env."""
        self.env.close()


class VectorEnvWorkload(Workload):
    """A ``gym.make_vec`` env stepped with a few pre-sampled random action batches, cycled.

    Episode ends are handled by the vector env's own autoreset (Gymnasium's default next-step
    mode for both the native vector env and ``SyncVectorEnv``).

    Parameters
    ----------
    name : str
        Display name.
    num_envs : int
        Number of sub-environments.
    mode : str
        ``vectorization_mode`` of ``gym.make_vec`` (``"vector_entry_point"`` or ``"sync"``).
    seed : int
        Seed of the reset and of the action sampling.
    """

    def __init__(
        self,
        name: str,
        num_envs: int,
        mode: str,
        seed: int,
        num_threads: int | None = None,
        warmup_work: int | None = None,
    ) -> None:
        super().__init__(name, num_envs)
        self.seed = seed
        self.warmup_work = warmup_work
        kw = {} if num_threads is None else {"num_threads": num_threads}
        self.venv: gym.vector.VectorEnv[Any, Any, Any] = gym.make_vec(
            ARM_ID, num_envs=num_envs, vectorization_mode=mode, **kw
        )
        self.venv.action_space.seed(seed)
        self.actions: list[npt.NDArray[Any]] = [
            np.asarray(self.venv.action_space.sample()) for _ in range(VECTOR_ACTIONS)
        ]
        self._next = 0

    def warmup(self) -> None:
        """Reset with the seed and step one episode length (reach the steady state), at most
        ``warmup_work`` env-steps when given."""
        self.venv.reset(seed=self.seed)
        steps = episode_length(ARM_ID)
        if self.warmup_work is not None:
            steps = min(steps, self.warmup_work // self.num_envs)
        for _ in range(max(MIN_WARMUP_VECTOR_STEPS, steps)):
            self.chunk()

    def chunk(self) -> tuple[int, int]:
        """One vector step (one clock read per vector step)."""
        _, _, terminated, truncated, _ = self.venv.step(self.actions[self._next])
        self._next = (self._next + 1) % len(self.actions)
        return self.num_envs, int(np.count_nonzero(terminated | truncated))

    def close(self) -> None:
        """Close the vector env."""
        self.venv.close()


class KernelWorkload(Workload):
    """The batched simulator's ``step()`` of a native vector env, without the Gymnasium layer.

    Every repeat first restores the simulator arrays to a snapshot taken after the vector env's
    warm-up (a copy of a few N-row arrays, negligible next to the budget), so the kernel steps
    live episodes (the kernel alone never resets a row, and rows that left the safe region would
    otherwise pile up). Each step copies one of the pre-sampled action batches into
    ``sim.u_cmd`` (a 2N-float copy, negligible) and calls ``sim.step()``.

    Parameters
    ----------
    vector : VectorEnvWorkload
        A warmed-up native vector env workload whose simulator is stepped.
    """

    def __init__(self, vector: VectorEnvWorkload) -> None:
        super().__init__(f"kernel only: sim.step(), N={vector.num_envs}", vector.num_envs)
        self.sim: Any = vector.venv.unwrapped.sim  # type: ignore[attr-defined]
        self.actions = [np.asarray(a, dtype=np.float64) for a in vector.actions]
        self._snapshot = {
            k: v.copy() for k, v in vars(self.sim).items() if isinstance(v, np.ndarray)
        }
        self._next = 0
        self.final_status: dict[str, float] = {}

    def _restore(self) -> None:
        """Copy the snapshot back into the simulator arrays."""
        for k, v in self._snapshot.items():
            np.copyto(getattr(self.sim, k), v)

    def warmup(self) -> None:
        """Step a few times (the kernel is already compiled by the vector env's warm-up)."""
        self._restore()
        for _ in self.actions:
            self.chunk()

    def chunk(self) -> tuple[int, int]:
        """One ``sim.step()`` with the next action batch."""
        np.copyto(self.sim.u_cmd, self.actions[self._next])
        self.sim.step()
        self._next = (self._next + 1) % len(self.actions)
        return self.num_envs, 0

    def run(self, budget: float) -> int:
        """Step the simulator from the snapshot until ``budget`` seconds have passed."""
        self._restore()
        steps = super().run(budget)
        status = np.asarray(self.sim.status)
        self.final_status = {"steps": steps / self.num_envs, "ok": float(np.mean(status == 0))}
        return steps


def episode_length(env_id: str) -> int:
    """The registered ``max_episode_steps`` of ``env_id`` (500 if it has none)."""
    steps = gym.spec(env_id).max_episode_steps
    return int(steps) if steps is not None else 500


def measure(
    workloads: Sequence[Workload], unit: str, seconds: float, repeats: int
) -> list[Measurement]:
    """Warm up every workload (timed), then time them in ``repeats`` round-robin rounds.

    ``seconds`` [s] is each workload's budget, split evenly between the repeats; the rates are
    in ``unit``.
    """
    warm = []
    for w in workloads:
        t0 = time.perf_counter()
        w.warmup()
        warm.append(time.perf_counter() - t0)
    calls = {w.name: (lambda w=w: w.run(seconds / repeats)) for w in workloads}
    measured = harness.measure(calls, unit, repeats, warmup=0)
    return [dataclasses.replace(m, warmup_s=t) for m, t in zip(measured, warm, strict=True)]


def table(title: str, rows: Sequence[tuple[Measurement, Workload, str]]) -> None:
    """Print measurements with their ratio column (already formatted) and load columns."""
    unit = rows[0][0].unit
    header = ["", unit, "median", "per cpu-s", "ratio", "ends/kstep", "cpu/wall", "warm-up"]
    cells = []
    for m, w, ratio_text in rows:
        work_cpu = zip(m.samples, m.wall_s, m.cpu_s, strict=True)
        per_cpu = max((s * wall / cpu for s, wall, cpu in work_cpu if cpu > 0), default=math.nan)
        cells.append(
            [
                *(m.name, fmt_rate(m.best), fmt_rate(m.median), fmt_rate(per_cpu), ratio_text),
                *(f"{1000 * w.ends / max(w.steps, 1):.2f}", f"{m.cpu_per_wall:.2f}"),
                f"{m.warmup_s:.2f}s",
            ]
        )
    print(f"\n{title}\n{harness.format_table(header, cells)}")


def single_env(run: Run, seconds: float, repeats: int, seed: int) -> None:
    """Single-env steps/s of the armbench arm and the two Gymnasium anchors."""
    workloads = [SingleEnvWorkload(i, seed) for i in (ARM_ID, PENDULUM_ID, ACROBOT_ID)]
    try:
        arm, pend, acro = run.add(measure(workloads, "steps/s", seconds, repeats)).values()
    finally:
        for w in workloads:
            w.close()
    r_pend, r_acro = run.ratio(ARM_ID, PENDULUM_ID), run.ratio(ARM_ID, ACROBOT_ID)
    table(
        "1. single env via gym.make (default wrappers), random actions, reset on episode end",
        list(
            zip(
                (arm, pend, acro),
                workloads,
                ("1.00x", f"{r_pend:.2f}x", f"{r_acro:.2f}x"),
                strict=True,
            )
        ),
    )
    print(f"  ratio {ARM_ID} / {PENDULUM_ID} = {r_pend:.2f}")
    print(f"  ratio {ARM_ID} / {ACROBOT_ID} = {r_acro:.2f}")
    print("  (the ratio column of an anchor row is armbench / that anchor)")
    detail = f"{fmt_rate(arm.best)} vs {fmt_rate(pend.best)} steps/s ({r_pend:.2f}x)"
    desc = f"single env {ARM_ID} >= {SINGLE_TARGET:g}x {PENDULUM_ID} steps/s"
    run.targets.append(Target(desc, r_pend, SINGLE_TARGET, detail))


def vector_env(run: Run, sizes: Sequence[int], seconds: float, repeats: int, seed: int) -> None:
    """Env-steps/s of ``SyncVectorEnv(16)``, the native vector env and its kernel."""
    sync = VectorEnvWorkload(SYNC_NAME, SYNC_NUM_ENVS, "sync", seed)
    native = [
        VectorEnvWorkload(f"ArmVectorEnv N={n}", n, "vector_entry_point", seed) for n in sizes
    ]
    try:
        run.add(measure([sync, *native], "env-steps/s", seconds, repeats))
        kernel = KernelWorkload(native[-1])  # the largest size (sizes are sorted)
        run.add(measure([kernel], "env-steps/s", seconds, repeats))
    finally:
        for w in (sync, *native):
            w.close()
    workloads: list[Workload] = [sync, *native, kernel]
    rows = [
        (run.measurements[w.name], w, f"{run.ratio(w.name, SYNC_NAME):.1f}x") for w in workloads
    ]
    table(f"2. vector envs via gym.make_vec, random action batches; ratio = / {SYNC_NAME}", rows)
    kernel_x = run.ratio(kernel.name, native[-1].name)
    print(
        f"  wrapper overhead at N={kernel.num_envs}: kernel alone is {kernel_x:.2f}x the vector "
        f"env; {1.0 - 1.0 / kernel_x:.0%} of a vector step is spent outside the kernel (action "
        "conversion, info copies, per-row Python resets of ended episodes)"
    )
    print(
        f"  kernel alone never resets: {kernel.final_status.get('ok', float('nan')):.0%} of the "
        f"rows were still in the safe region after the last repeat "
        f"({kernel.final_status.get('steps', 0):.0f} steps from a snapshot of the running "
        "vector env); rows outside it are integrated all the same"
    )
    same, threads = bit_identity(min(TARGET_SIZE, max(sizes)), BIT_IDENTITY_STEPS, seed)
    run.environment["bit_identical"] = same
    layer = threading_layer()
    run.environment["threading_layer"] = layer
    wait = os.environ.get("OMP_WAIT_POLICY", "(unset: active spinning)")
    print(f"  numba threading layer: {layer}; OMP_WAIT_POLICY = {wait}")
    print(
        f"  threads: ArmVectorEnv N={native[-1].num_envs} steps on "
        f"{default_threads(native[-1].num_envs)} thread(s) by default "
        f"(threaded from {THREADED_MIN_ROWS} rows on); {threads}-thread step bit-identical with "
        f"the serial kernel over {BIT_IDENTITY_STEPS} steps at N={min(TARGET_SIZE, max(sizes))} "
        f"(obs, reward, terminated, truncated, state): {'yes' if same else 'NO'}"
    )
    vector_targets(run, sizes, kernel.name)


def vector_targets(run: Run, sizes: Sequence[int], kernel_name: str) -> None:
    """The N = 4096 speed-up target and the 5e6 env-steps/s target (SKIP without N = 4096)."""
    desc_vec = f"vector env N={TARGET_SIZE} >= {VECTOR_SPEEDUP_TARGET:.0f}x {SYNC_NAME}"
    threads = default_threads(TARGET_SIZE)
    desc_rate = (
        f"vector env N={TARGET_SIZE} >= {VECTOR_RATE_TARGET:.0e} env-steps/s "
        f"({threads} thread{'s' if threads > 1 else ''})"
    )
    name = f"ArmVectorEnv N={TARGET_SIZE}"
    if name not in run.measurements:
        skipped = f"N={TARGET_SIZE} not in --sizes {','.join(map(str, sizes))}"
        run.targets.append(Target(desc_vec, None, VECTOR_SPEEDUP_TARGET, skipped))
        run.targets.append(Target(desc_rate, None, 1.0, skipped))
        return
    vec, kernel = run.measurements[name].best, run.measurements[kernel_name].best
    speedup = run.ratio(name, SYNC_NAME)
    detail = f"{speedup:.1f}x ({fmt_rate(vec)} env-steps/s)"
    run.targets.append(Target(desc_vec, speedup, VECTOR_SPEEDUP_TARGET, detail))
    share = f"{fmt_rate(vec)} env-steps/s ({vec / VECTOR_RATE_TARGET:.0%} of goal)"
    detail = f"{share}; kernel alone {fmt_rate(kernel)} ({kernel / VECTOR_RATE_TARGET:.0%})"
    run.targets.append(Target(desc_rate, vec / VECTOR_RATE_TARGET, 1.0, detail))


def threading_layer() -> str:
    """The threading layer numba loaded (``"not loaded"`` before a threaded call)."""
    try:
        return str(numba.threading_layer())
    except ValueError:
        return "not loaded"


def default_threads(num_envs: int) -> int:
    """Threads of a default native vector env of ``num_envs`` rows (armbench's rule)."""
    return usable_threads() if num_envs >= THREADED_MIN_ROWS else 1


def bit_identity(num_envs: int, steps: int, seed: int) -> tuple[bool, int]:
    """Step a serial (``num_threads=1``) and a threaded vector env of ``num_envs`` rows with the
    same random actions for ``steps`` steps; True if every observation, reward, termination and
    true state is the same bytes. Returns it with the threaded env's thread count."""
    threads = usable_threads()
    envs = [
        gym.make_vec(ARM_ID, num_envs=n, vectorization_mode="vector_entry_point", num_threads=t)
        for n, t in ((num_envs, 1), (num_envs, threads))
    ]
    rng = np.random.default_rng(seed)
    same = True
    try:
        for venv in envs:
            venv.reset(seed=seed)
        for _ in range(steps):
            a = np.asarray(envs[0].action_space.sample(), dtype=np.float32)
            a = a * rng.uniform(0.5, 1.5, size=a.shape).astype(np.float32)  # some saturate
            out = [venv.step(a) for venv in envs]
            (o1, r1, t1, u1, i1), (o2, r2, t2, u2, i2) = out
            pairs = [(o1, o2), (r1, r2), (t1, t2), (u1, u2), (i1["state"], i2["state"])]
            same &= all(x.tobytes() == y.tobytes() for x, y in pairs)
    finally:
        for venv in envs:
            venv.close()
    return same, threads


def scaling_curve(run: Run, sizes: Sequence[int], seconds: float, repeats: int, seed: int) -> None:
    """The vector env at every size on the serial and the threaded kernel (one comparison per
    size, interleaved), with the default's choice and the N = 1 overhead."""
    threads = usable_threads()
    rows = []
    for n in sizes:
        pair = [
            VectorEnvWorkload(
                f"curve N={n} {label}", n, "vector_entry_point", seed, t, CURVE_WARMUP_WORK
            )
            for label, t in (("serial", 1), (f"{threads} threads", threads))
        ]
        workloads: list[Workload] = list(pair)
        if n == 1:  # the default path at N = 1 (serial by the threshold), against the serial
            workloads.append(
                VectorEnvWorkload("curve N=1 default", 1, "vector_entry_point", seed, None)
            )
        try:
            measured = run.add(measure(workloads, "env-steps/s", seconds, repeats))
        finally:
            for w in workloads:
                w.close()
        serial, threaded = (measured[w.name] for w in pair)
        pick = default_threads(n)
        best = threaded if pick > 1 else serial
        rows.append(
            [
                f"{n:,}",
                fmt_rate(serial.best),
                fmt_rate(threaded.best),
                f"{run.ratio(threaded.name, serial.name):.2f}x",
                f"{pick}",
                f"{1e9 / best.best:,.0f}",
                f"{serial.cpu_per_wall:.2f} / {threaded.cpu_per_wall:.2f}",
            ]
        )
    header = ["N", "serial", f"{threads} threads", "threads / serial", "default", "ns/env-step"]
    header.append("cpu/wall s / t")
    title = (
        "3. scaling curve: vector env env-steps/s, serial kernel (num_threads=1) against the "
        f"threaded kernel ({threads} threads), same round; 'default': the threads a default "
        "env of that size uses"
    )
    print(f"\n{title}\n{harness.format_table(header, rows)}")
    if "curve N=1 default" in run.measurements:
        r = run.ratio("curve N=1 default", "curve N=1 serial")
        print(f"  N=1: the default path is {r:.2f}x the serial kernel (goal: within 10 %)")


def flop_account(run: Run, kernel_name: str) -> None:
    """The kernel's cost per env-step against the hand-counted flops and the machine's peak."""
    if kernel_name not in run.measurements:
        return
    m = run.measurements[kernel_name]
    threads = default_threads(TARGET_SIZE)
    ns = 1e9 / m.best  # wall ns per env-step, all threads
    flops = sum(FLOPS.values())
    mhz = cpu_mhz()
    print(f"\n4. cost of one env-step against its arithmetic ({kernel_name}, {threads} threads)")
    for k, v in FLOPS.items():
        print(f"  {k}: {v} flop")
    print(
        f"  total {flops} flop + {LIBM_CALLS} libm calls (sincos, log, sqrt, floor) per "
        f"env-step; measured {ns:.0f} ns per env-step ({ns * threads:.0f} ns per thread)"
    )
    if mhz:
        peak = threads * mhz * 1e6 * PEAK_FLOP_PER_CYCLE
        achieved = flops * m.best
        cycles = ns * threads * mhz * 1e-3
        print(
            f"  {achieved / 1e9:.2f} GFLOP/s achieved against a {peak / 1e9:.0f} GFLOP/s peak "
            f"({threads} cores x {mhz:.0f} MHz x {PEAK_FLOP_PER_CYCLE} flop/cycle): "
            f"{peak / achieved:.0f}x below peak; {cycles:.0f} cycles per env-step per thread "
            f"for {flops} flop ({cycles / LIBM_CALLS:.0f} cycles per libm call if they took all)"
        )
    run.environment["flops_per_env_step"] = flops


def cpu_mhz() -> float | None:
    """The first ``cpu MHz`` of ``/proc/cpuinfo`` (None where there is none)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("cpu MHz"):
                    return float(line.split(":", 1)[1])
    except (OSError, ValueError):
        return None
    return None


def numba_info() -> dict[str, Any]:
    """The threaded kernel's options, numba's thread limit and layer, the usable CPUs, the
    threshold of the threaded path and OPENBLAS_CORETYPE."""
    from armbench.envs import stepper

    options = getattr(stepper.step_batch_threaded, "targetoptions", {})
    return {
        "kernel_parallel": bool(options.get("parallel", False)),
        "numba_num_threads": getattr(numba.config, "NUMBA_NUM_THREADS", None),
        "usable_threads": usable_threads(),
        "threaded_min_rows": THREADED_MIN_ROWS,
        "threads_at_target_size": default_threads(TARGET_SIZE),
        "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE"),
        "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None,
    }


def parse_sizes(text: str) -> list[int]:
    """Parse ``"1024,4096"`` into sorted distinct positive ints (an ``argparse`` type)."""
    try:
        sizes = [int(s) for s in text.split(",") if s.strip()]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"sizes must be comma-separated ints: {text!r}") from exc
    if not sizes or any(n < 1 for n in sizes):
        raise argparse.ArgumentTypeError(f"sizes must be positive ints, got {text!r}")
    return sorted(set(sizes))


def parse_curve(text: str) -> list[int]:
    """:func:`parse_sizes`, or no sizes for ``""`` (an ``argparse`` type)."""
    return parse_sizes(text) if text.strip() else []


def main(argv: list[str] | None = None) -> int:
    """Run every measurement, print the report; return the exit status.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0, or 1 when ``--check`` is given and a non-stretch target is missed.
    """
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    harness.add_common_args(p, repeats=7, seconds=1.5, check=True)
    p.add_argument(
        "--sizes",
        type=parse_sizes,
        default=[1024, 4096],
        help="comma-separated native vector env sizes (default 1024,4096)",
    )
    p.add_argument(
        "--curve",
        type=parse_curve,
        default=list(CURVE_SIZES),
        help="comma-separated sizes of the scaling curve, '' for none (default "
        f"{','.join(map(str, CURVE_SIZES))})",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of resets and actions (default 0)")
    args = p.parse_args(argv)
    settings = {k: getattr(args, k) for k in ("seconds", "repeats", "sizes", "curve", "seed")}
    run = Run("armbench environment throughput", settings)
    run.environment.update(numba_info())
    run.print_header()
    e = run.environment
    blas = e["openblas_coretype"] or "(unset)"
    load = e["load_average"]
    load_text = "n/a" if load is None else " ".join(f"{x:.2f}" for x in load)
    print(
        f"  numba: threaded kernel (parallel=True): {e['kernel_parallel']}; NUMBA_NUM_THREADS "
        f"= {e['numba_num_threads']}; usable threads (affinity) {e['usable_threads']}; "
        f"threaded from N = {e['threaded_min_rows']}; N={TARGET_SIZE} runs on "
        f"{e['threads_at_target_size']} thread(s)\n"
        f"  host load average (1, 5, 15 min) at start: {load_text} on {e['usable']} CPUs\n"
        f"  OPENBLAS_CORETYPE = {blas} (no BLAS in the hot path; left as is)\n"
        f"  {args.seconds:g} s per measurement split over {args.repeats} interleaved repeats, "
        "best repeat reported",
        flush=True,
    )
    single_env(run, args.seconds, args.repeats, args.seed)
    vector_env(run, args.sizes, args.seconds, args.repeats, args.seed)
    if args.curve:
        scaling_curve(run, args.curve, args.seconds, args.repeats, args.seed)
    flop_account(run, f"kernel only: sim.step(), N={max(args.sizes)}")
    if hasattr(os, "getloadavg"):
        end_load = " ".join(f"{x:.2f}" for x in os.getloadavg())
        run.environment["load_average_end"] = end_load
        print(f"\nhost load average (1, 5, 15 min) at the end: {end_load}")
    busy = [m.name for m in run.measurements.values() if m.cpu_per_wall < BUSY_CPU]
    if busy:
        print(
            f"\nnote: cpu/wall < {BUSY_CPU} for {len(busy)} of {len(run.measurements)} "
            "measurements: the process did not get a full core (other load on the machine), "
            "so absolute rates are low and ratios noisier; rerun on an idle machine (a threaded "
            "entry's full value is its thread count)"
        )
    return run.finish(args.json, args.check)


if __name__ == "__main__":
    raise SystemExit(main())
