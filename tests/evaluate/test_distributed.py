"""The optional Dask executor, against a local cluster started by the test."""

from __future__ import annotations

import functools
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
    monkeypatch.chdir(Path(__file__).resolve().parents[2])  # user modules import from here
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
