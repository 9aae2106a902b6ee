"""Throughput of the armbench environments against named anchors measured in the same run.

Run from anywhere with the package importable::

    python benchmarks/env_throughput.py [--seconds 1.5] [--sizes 1024,4096] [--check] [--json P]

What is measured (all in one process, repeats interleaved round-robin by ``harness.measure`` so
that clock drift and background load hit every entry of a comparison alike):

1. Single-env steps/s through ``gym.make`` (default wrappers: ``TimeLimit``, ``OrderEnforcing``,
   ``PassiveEnvChecker``) of ``armbench/TwoLinkArm-v0`` with its default sensor noise and actuator
   limits, against Gymnasium's ``Pendulum-v1`` and ``Acrobot-v1``. Random actions are sampled
   before timing; an episode end (terminated or truncated) resets the env inside the timed loop
   and those steps count.
2. Native vector env (``vectorization_mode="vector_entry_point"``) env-steps/s (``N`` x steps/s)
   for each ``--sizes`` entry against ``SyncVectorEnv`` of 16 single envs
   (``vectorization_mode="sync"``), plus the kernel alone (``venv.unwrapped.sim.step()``) at the
   largest size, which shows the cost of the Gymnasium-facing work around the compiled kernel.
3. Targets, printed as PASS/MISS: single env >= ``Pendulum-v1``; vector env at N = 4096 >= 40x
   ``SyncVectorEnv(16)``; stretch goal 5e6 env-steps/s at N = 4096 on one core (informational).
   The exit status is 0 unless ``--check`` is given and a (non-stretch) target is missed.

Every rate is the best of ``--repeats`` timed repeats, which split the ``--seconds`` budget of the
measurement between them. Performance claims are the printed ratios, never the absolute numbers.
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

ARM_ID = "armbench/TwoLinkArm-v0"
PENDULUM_ID = "Pendulum-v1"
ACROBOT_ID = "Acrobot-v1"
SYNC_NUM_ENVS = 16
SYNC_NAME = f"SyncVectorEnv({SYNC_NUM_ENVS})"
TARGET_SIZE = 4096
VECTOR_SPEEDUP_TARGET = 40.0
STRETCH_RATE = 5e6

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

    def __init__(self, name: str, num_envs: int, mode: str, seed: int) -> None:
        super().__init__(name, num_envs)
        self.seed = seed
        self.venv: gym.vector.VectorEnv[Any, Any, Any] = gym.make_vec(
            ARM_ID, num_envs=num_envs, vectorization_mode=mode
        )
        self.venv.action_space.seed(seed)
        self.actions: list[npt.NDArray[Any]] = [
            np.asarray(self.venv.action_space.sample()) for _ in range(VECTOR_ACTIONS)
        ]
        self._next = 0

    def warmup(self) -> None:
        """Reset with the seed and step one episode length (reach the steady state)."""
        self.venv.reset(seed=self.seed)
        for _ in range(max(MIN_WARMUP_VECTOR_STEPS, episode_length(ARM_ID))):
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
    run.targets.append(Target(f"single env {ARM_ID} >= {PENDULUM_ID} steps/s", r_pend, 1.0, detail))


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
    vector_targets(run, sizes, kernel.name)


def vector_targets(run: Run, sizes: Sequence[int], kernel_name: str) -> None:
    """The N = 4096 speed-up target and the stretch goal (SKIP without N = 4096)."""
    desc_vec = f"vector env N={TARGET_SIZE} >= {VECTOR_SPEEDUP_TARGET:.0f}x {SYNC_NAME}"
    desc_stretch = f"{STRETCH_RATE:.0e} env-steps/s at N={TARGET_SIZE} on one core"
    name = f"ArmVectorEnv N={TARGET_SIZE}"
    if name not in run.measurements:
        skipped = f"N={TARGET_SIZE} not in --sizes {','.join(map(str, sizes))}"
        run.targets.append(Target(desc_vec, None, VECTOR_SPEEDUP_TARGET, skipped))
        run.targets.append(Target(desc_stretch, None, 1.0, skipped, stretch=True))
        return
    vec, kernel = run.measurements[name].best, run.measurements[kernel_name].best
    speedup = run.ratio(name, SYNC_NAME)
    detail = f"{speedup:.1f}x ({fmt_rate(vec)} env-steps/s)"
    run.targets.append(Target(desc_vec, speedup, VECTOR_SPEEDUP_TARGET, detail))
    share = f"{fmt_rate(vec)} env-steps/s ({vec / STRETCH_RATE:.0%} of goal)"
    detail = f"{share}; kernel alone {fmt_rate(kernel)} ({kernel / STRETCH_RATE:.0%})"
    run.targets.append(Target(desc_stretch, vec / STRETCH_RATE, 1.0, detail, stretch=True))


def numba_info() -> dict[str, Any]:
    """Whether the kernel is single-threaded, numba's thread count and OPENBLAS_CORETYPE."""
    from armbench.envs import stepper

    options = getattr(stepper.step_batch, "targetoptions", {})
    return {
        "kernel_parallel": bool(options.get("parallel", False)),
        "numba_num_threads": getattr(numba.config, "NUMBA_NUM_THREADS", None),
        "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE"),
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
    p.add_argument("--seed", type=int, default=0, help="seed of resets and actions (default 0)")
    args = p.parse_args(argv)
    settings = {k: getattr(args, k) for k in ("seconds", "repeats", "sizes", "seed")}
    run = Run("armbench environment throughput", settings)
    run.environment.update(numba_info())
    run.print_header()
    e = run.environment
    serial = "no: parallel=True" if e["kernel_parallel"] else "yes (njit without parallel=True)"
    blas = e["openblas_coretype"] or "(unset)"
    print(
        f"  numba: kernel single-threaded: {serial}; NUMBA_NUM_THREADS = "
        f"{e['numba_num_threads']} (no thread pool used by the kernel)\n"
        f"  OPENBLAS_CORETYPE = {blas} (no BLAS in the hot path; left as is)\n"
        f"  {args.seconds:g} s per measurement split over {args.repeats} interleaved repeats, "
        "best repeat reported",
        flush=True,
    )
    single_env(run, args.seconds, args.repeats, args.seed)
    vector_env(run, args.sizes, args.seconds, args.repeats, args.seed)
    busy = [m.name for m in run.measurements.values() if m.cpu_per_wall < BUSY_CPU]
    if busy:
        print(
            f"\nnote: cpu/wall < {BUSY_CPU} for {len(busy)} of {len(run.measurements)} "
            "measurements: the process did not get a full core (other load on the machine), "
            "so absolute rates are low and ratios noisier; rerun on an idle machine"
        )
    return run.finish(args.json, args.check)


if __name__ == "__main__":
    raise SystemExit(main())
