"""--jobs is capped in one place (make_executor) for every pool the evaluator starts: units,
figures and videos never get more worker processes than CPUs or tasks."""

from __future__ import annotations

import multiprocessing
from concurrent.futures import Future, ProcessPoolExecutor
from pathlib import Path
from typing import Any

import pytest

from armbench.evaluate import evaluate
from armbench.evaluate.run import runner
from armbench.evaluate.run.notices import EvaluationNotice
from armbench.evaluate.run.runner import available_cpus, worker_count


class CountingPool(ProcessPoolExecutor):
    """A process pool that records the workers it is asked for and the child processes alive
    after each submit (a fork pool starts all its workers on the first one). It refuses,
    before starting any process, a pool larger than the CPUs: a broken cap fails the test
    instead of forking thousands of processes."""

    asked: list[int | None] = []  # noqa: RUF012 (the record of one test)
    children: list[int] = []  # noqa: RUF012

    def __init__(self, max_workers: int | None = None, **kwargs: Any) -> None:
        self.asked.append(max_workers)
        if max_workers is None or max_workers > available_cpus():
            raise AssertionError(f"a pool of {max_workers} workers on {available_cpus()} CPUs")
        super().__init__(max_workers=max_workers, **kwargs)

    def submit(self, fn: Any, /, *args: Any, **kwargs: Any) -> Future[Any]:
        future = super().submit(fn, *args, **kwargs)
        self.children.append(len(multiprocessing.active_children()))
        return future


def test_jobs_10000_on_one_unit_starts_no_more_processes_than_cpus(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    CountingPool.asked, CountingPool.children = [], []
    monkeypatch.setattr(runner, "ProcessPoolExecutor", CountingPool)
    with pytest.warns(EvaluationNotice, match=r"--jobs 10000 is capped at the \d+ CPUs"):
        result = evaluate(
            scenarios=["khan-quintic"], controllers=["lqr"], seeds=1, jobs=10_000, out_dir=tmp_path
        )
    assert len(result.units) == 1 and (tmp_path / "figures").is_dir()
    cpus = available_cpus()
    # the unit's pool (one task: one worker) and the figure pool (capped at the CPUs)
    assert len(CountingPool.asked) == 2, CountingPool.asked
    assert CountingPool.asked[0] == 1
    assert all(n is not None and 1 <= n <= cpus for n in CountingPool.asked)
    assert CountingPool.children and max(CountingPool.children) <= cpus


def test_worker_count_caps_at_cpus_and_tasks() -> None:
    cpus = available_cpus()
    assert worker_count(10_000, 3) == min(3, cpus)
    assert worker_count(10_000, 10_000) == cpus
    assert worker_count(2, 1) == 1  # never more workers than tasks
    assert worker_count(1, 0) == 1
