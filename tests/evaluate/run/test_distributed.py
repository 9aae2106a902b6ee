"""The optional Dask executor, against a local cluster started by the test."""

from __future__ import annotations

import functools
import signal
from pathlib import Path

import pytest

from armbench.evaluate import evaluate as draw_and_evaluate

#: these tests check results, not pictures (the report's figures: test_runner.py's report test)
evaluate = functools.partial(draw_and_evaluate, figures=False)

distributed = pytest.importorskip("distributed")

KW = {
    "scenarios": ["marques-steps-stable/2V", "khan-quintic"],
    "controllers": ["pd", "lqr"],
    "seeds": 2,
}


def test_units_on_a_dask_cluster_give_the_local_numbers(tmp_path: Path) -> None:
    local = evaluate(out_dir=tmp_path / "local", jobs=1, **KW)  # type: ignore[arg-type]
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        remote = evaluate(
            out_dir=tmp_path / "dask",
            scheduler=cluster.scheduler_address,
            **KW,  # type: ignore[arg-type]
        )
    assert (tmp_path / "dask" / "results.csv").read_bytes() == (
        tmp_path / "local" / "results.csv"
    ).read_bytes()
    assert len(remote.units) == len(local.units) == 4


def test_unreachable_scheduler_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="cannot reach the Dask scheduler"):
        evaluate(out_dir=tmp_path, scheduler="tcp://127.0.0.1:9", **KW)  # type: ignore[arg-type]


def test_user_code_runs_on_dask_workers_by_import_path(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A ``module:attr`` entry is imported by the Dask workers and gives the local numbers."""
    monkeypatch.chdir(Path(__file__).resolve().parents[3])  # user modules import from here
    kw = {"scenarios": ["khan-quintic"], "controllers": ["tests.evaluate.user_code:make_lqr"]}
    local = evaluate(out_dir=tmp_path / "local", jobs=1, seeds=1, **kw)  # type: ignore[arg-type]
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        remote = evaluate(
            out_dir=tmp_path / "dask", scheduler=cluster.scheduler_address, seeds=1, **kw
        )  # type: ignore[arg-type]
    assert [u.status for u in remote.units] == ["ok"]
    assert (tmp_path / "dask" / "results.csv").read_bytes() == (
        tmp_path / "local" / "results.csv"
    ).read_bytes()
    assert len(local.units) == 1


def test_a_cluster_whose_last_worker_died_times_out_naming_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # before: evaluate --scheduler waited silently forever once no worker was left
    import armbench.evaluate.run.distributed as dist
    import armbench.evaluate.run.runner as runner

    monkeypatch.setattr(dist, "NO_WORKER_TIMEOUT_S", 1.0)
    monkeypatch.setattr(runner, "WATCH_PERIOD_S", 0.2)
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        for worker in list(cluster.workers.values()):  # the last worker dies
            cluster.sync(worker.close)
        signal.signal(signal.SIGALRM, _hung)  # a regression must fail, not hang the suite
        signal.alarm(120)
        try:
            with pytest.raises(TimeoutError, match=r"at \S+ has had no worker for 1 s with 4 unit"):
                evaluate(out_dir=tmp_path, scheduler=cluster.scheduler_address, **KW)  # type: ignore[arg-type]
        finally:
            signal.alarm(0)
            signal.signal(signal.SIGALRM, signal.SIG_DFL)


def _hung(signum: int, frame: object) -> None:
    raise AssertionError("evaluate --scheduler still waited after 120 s without workers")
