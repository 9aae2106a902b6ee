"""Issue 3/6, findings 8 and 9: unit files nested too deep, unreadable, or not files at all are
damage to recompute or a clear error before any work, never a raw traceback after it."""

from __future__ import annotations

import builtins
import json
import os
import shutil
from pathlib import Path
from typing import Any

import pytest

from armbench.evaluate import evaluate
from armbench.evaluate.run.notices import EvaluationNotice

KW = {"scenarios": ["khan-quintic"], "controllers": ["pd"], "seeds": 1, "jobs": 1, "figures": False}


def unit_path(out: Path) -> Path:
    (path,) = (out / "units").glob("pd__khan-quintic__*.json")
    return path


def test_a_unit_nested_200000_deep_is_damaged_and_recomputed(tmp_path: Path) -> None:
    # before: a raw RecursionError from runner.stored_results
    evaluate(out_dir=tmp_path, **KW)  # type: ignore[arg-type]
    path = unit_path(tmp_path)
    path.write_text("[" * 200_000 + "]" * 200_000)
    with pytest.warns(EvaluationNotice, match=r"the file is damaged \(RecursionError\)"):
        again = evaluate(out_dir=tmp_path, **KW)  # type: ignore[arg-type]
    assert again.reused == 0 and json.loads(path.read_text())["status"] == "ok"


def test_a_unit_that_is_a_directory_fails_before_any_work(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # before: "[Errno 21] Is a directory" only after all the units had been computed
    evaluate(out_dir=tmp_path, **KW)  # type: ignore[arg-type]
    path = unit_path(tmp_path)
    path.unlink()
    path.mkdir()
    import armbench.evaluate.run.runner as runner

    def never(unit: Any) -> Any:
        raise AssertionError("a unit ran before the unwritable path was reported")

    monkeypatch.setattr(runner, "run_unit", never)
    with pytest.raises(
        ValueError, match=r"is a directory or special file, not a unit file.*remove"
    ):
        evaluate(out_dir=tmp_path, **KW)  # type: ignore[arg-type]
    shutil.rmtree(path)


def test_an_unreadable_unit_is_recomputed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # before: a mode-000 unit (PermissionError) aborted the run. Root reads any mode, so the
    # denial is simulated by a patched open where the test runs as root.
    evaluate(out_dir=tmp_path, **KW)  # type: ignore[arg-type]
    path = unit_path(tmp_path)
    os.chmod(path, 0)
    if os.geteuid() == 0:
        real_open = builtins.open

        def denying_open(file: Any, *args: Any, **kwargs: Any) -> Any:
            if Path(str(file)) == path and os.stat(path).st_mode & 0o777 == 0:
                raise PermissionError(13, "Permission denied", str(file))
            return real_open(file, *args, **kwargs)

        monkeypatch.setattr(builtins, "open", denying_open)
    with pytest.warns(EvaluationNotice, match=r"the file cannot be read \(Permission denied\)"):
        again = evaluate(out_dir=tmp_path, **KW)  # type: ignore[arg-type]
    assert again.reused == 0
    monkeypatch.undo()
    assert json.loads(path.read_text())["status"] == "ok"  # replaced by the atomic rename
