"""The threaded vector step: bit-identical with the serial kernel for any thread count, and it
leaves the caller's numba thread count as it found it."""

from __future__ import annotations

import os
import subprocess
import sys
from typing import Any

import numba
import numpy as np
import pytest

from armbench.envs import ArmVectorEnv
from armbench.envs.core import THREADED_MIN_ROWS, ArmSimulator, usable_threads
from armbench.envs.signals import Disturbance
from armbench.envs.stepper import step_batch, step_batch_threaded
from armbench.envs.tasks import get_task

#: Tasks covering both plant kinds, sensor noise, band-limited disturbance noise, the -v1 score
#: (its rate term reads the previous input) and a random reference.
TASKS = ["bhadra-upright", "khan-tracking", "marques-stable", "marques-inverted"]
ROWS = 301  # odd: numba's chunks of the rows are unequal
STEPS = 60


def _run(task: str, num_threads: int, caller_threads: int | None = None) -> list[np.ndarray]:
    """Every array a step writes, after each of STEPS steps with random (partly saturating)
    actions; the vector env autoresets ended episodes (NEXT_STEP)."""
    overrides: dict[str, Any] = {"reward": "score"} if task == "khan-tracking" else {}
    if task == "bhadra-upright":
        overrides["disturbance"] = Disturbance(noise_std=50.0, noise_bandwidth=5.0)
    venv = ArmVectorEnv(ROWS, task=task, num_threads=num_threads, **overrides)
    venv.reset(seed=7)
    rng = np.random.default_rng(1)
    umax = venv.sim.umax
    out = []
    for _ in range(STEPS):
        a = rng.uniform(-1.5, 1.5, size=(ROWS, venv.sim.n)) * umax
        if caller_threads is None:
            obs, reward, term, trunc, info = venv.step(a)
        else:  # the caller's own numba thread count caps the step's
            before = numba.get_num_threads()
            numba.set_num_threads(caller_threads)
            try:
                obs, reward, term, trunc, info = venv.step(a)
            finally:
                numba.set_num_threads(before)
        sim = venv.sim
        out += [obs, reward, term, trunc, info["state"], info["u_applied"], info["disturbance"]]
        out += [sim.integ.copy(), sim.dist_state.copy(), sim.steps.copy(), sim.status.copy()]
    return out


def _assert_bit_identical(a: list[np.ndarray], b: list[np.ndarray]) -> None:
    """Equal bytes (NaN payloads and signed zeros included): the rows are computed by the same
    scalar code in both kernels, so no tolerance is needed."""
    assert len(a) == len(b)
    for k, (x, y) in enumerate(zip(a, b, strict=True)):
        assert x.dtype == y.dtype and x.shape == y.shape, k
        assert x.tobytes() == y.tobytes(), f"array {k} (step {k // 11}) differs"


@pytest.fixture(scope="module")
def two_threads() -> None:
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("NUMBA_NUM_THREADS < 2: numba cannot run two threads here")


@pytest.mark.parametrize("task", TASKS)
@pytest.mark.usefixtures("two_threads")
def test_threaded_step_is_bit_identical_with_the_serial_kernel(task: str) -> None:
    serial = _run(task, num_threads=1)  # step_batch, one row after another
    _assert_bit_identical(serial, _run(task, num_threads=2))  # step_batch_threaded, 2 threads
    # the threaded kernel on one thread (the caller allows numba one thread: the serial kernel)
    _assert_bit_identical(serial, _run(task, num_threads=2, caller_threads=1))


@pytest.mark.usefixtures("two_threads")
def test_threaded_kernel_on_one_and_two_threads_is_bit_identical() -> None:
    """``step_batch_threaded`` itself with numba set to 1 and to 2 threads."""
    results = []
    for threads in (1, 2):
        sim = ArmSimulator(get_task("khan-tracking"), ROWS, num_threads=1)
        sim.reset_rows(np.arange(ROWS), [np.random.default_rng(i) for i in range(ROWS)])
        rng = np.random.default_rng(3)
        before = numba.get_num_threads()
        numba.set_num_threads(threads)
        try:
            for _ in range(STEPS):
                sim.u_cmd[...] = rng.uniform(-300.0, 300.0, size=sim.u_cmd.shape)
                assert step_batch_threaded(*sim.kernel_arguments()) == -1
        finally:
            numba.set_num_threads(before)
        results.append([sim.x.copy(), sim.obs.copy(), sim.reward.copy(), sim.status.copy()])
    _assert_bit_identical(results[0], results[1])


LEAVES_THREADS = """
import numba, numpy as np
from armbench.envs import ArmVectorEnv
venv = ArmVectorEnv(8, task="khan-tracking", num_threads=2)
venv.reset(seed=0)
venv.step(np.zeros((8, 2)))
after_step = numba.get_num_threads()
try:
    venv.step(np.where(np.arange(8)[:, None] == 3, np.nan, 0.0) * np.ones((8, 2)))
except ValueError as e:
    assert "action of environment 3 is not finite" in str(e), e
print(after_step, numba.get_num_threads())
"""


@pytest.mark.usefixtures("two_threads")
def test_threaded_step_leaves_the_callers_thread_count() -> None:
    """With NUMBA_NUM_THREADS = 3 the caller's thread runs 3 numba threads; a step on 2
    threads sets 2 for its call only (also when it rejects an action)."""
    env = {**os.environ, "NUMBA_NUM_THREADS": "3"}
    out = subprocess.run(
        [sys.executable, "-c", LEAVES_THREADS], env=env, capture_output=True, text=True, check=True
    )
    assert out.stdout.split() == ["3", "3"], out.stderr


def test_default_thread_count() -> None:
    small = ArmVectorEnv(THREADED_MIN_ROWS - 1, task="khan-tracking")
    assert small.sim.num_threads == 1  # serial below the threshold
    large = ArmVectorEnv(THREADED_MIN_ROWS, task="khan-tracking")
    assert large.sim.num_threads == usable_threads()
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    assert usable_threads() == min(cpus or 1, numba.config.NUMBA_NUM_THREADS)


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, numba.config.NUMBA_NUM_THREADS + 1])
def test_bad_thread_counts_are_rejected(bad: Any) -> None:
    with pytest.raises(ValueError, match=r"num_threads must be an integer in \[1, NUMBA_NUM"):
        ArmVectorEnv(4, task="khan-tracking", num_threads=bad)


def test_the_serial_and_threaded_kernels_are_one_source_compiled_twice() -> None:
    """One row loop, written once: the two dispatchers compile the same code object, one with
    ``parallel=True``, under two names, so numba's cache keeps them apart (its cache files are
    named by the function and keyed without the compile flags)."""
    assert step_batch.py_func.__code__ is step_batch_threaded.py_func.__code__
    assert step_batch_threaded.targetoptions.get("parallel") is True
    assert not step_batch.targetoptions.get("parallel")
    assert step_batch.py_func.__qualname__ != step_batch_threaded.py_func.__qualname__
