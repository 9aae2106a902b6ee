"""Each task's leaderboard statistics are computed once per run (issue 29): the bootstrap of
the positions (``rank_intervals``) once per task and once pooled, the paired tests once per
task, however many sections, tables and figures read them."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from armbench.evaluate import evaluate
from armbench.evaluate.reporting import report


def test_statistics_are_computed_once_per_task(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls = {"rank_intervals": 0, "pairwise_tests": 0}

    def counted(name: str) -> Any:
        original = getattr(report, name)

        def wrapper(*args: Any, **kwargs: Any) -> Any:
            calls[name] += 1
            return original(*args, **kwargs)

        return wrapper

    for name in calls:
        monkeypatch.setattr(report, name, counted(name))
    result = evaluate(
        scenarios=["khan-quintic", "marques-steps-stable/1V", "block-coulomb-disturbance"],
        controllers=["pd", "lqr"],
        seeds=2,
        out_dir=tmp_path,
        jobs=1,  # figures drawn in this process, so that they are counted too
    )
    tasks = {r.task for r in result.leaderboard}
    assert len(tasks) == 3
    assert calls == {"rank_intervals": len(tasks) + 1, "pairwise_tests": len(tasks)}
    assert (tmp_path / "figures" / "leaderboard.png").is_file()
