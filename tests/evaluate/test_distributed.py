"""The optional Dask executor, against a local cluster started by the test."""

from __future__ import annotations

from pathlib import Path

import pytest

from armbench.evaluate import evaluate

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
