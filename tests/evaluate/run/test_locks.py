"""Issue 3/6, findings 2-4: every command that writes into a folder holds its lock from its
first check to its last file (``evaluate``, ``report``, ``train``)."""

from __future__ import annotations

import fcntl
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from armbench.agents.config import TrainConfig
from armbench.agents.training import run_directory, train
from armbench.evaluate import evaluate
from armbench.evaluate.api import report
from armbench.evaluate.run.storage import ResultsBusyError, ResultsLock
from armbench.files import DirectoryBusyError, DirectoryLock

KW = {"scenarios": ["khan-quintic"], "controllers": ["pd"], "seeds": 1, "jobs": 1}


def lock_is_free(path: Path) -> bool:
    """Whether another open file description can take the lock (what ``flock -n`` does)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    finally:
        os.close(fd)  # also releases it when taken
    return True


def test_evaluate_holds_its_lock_until_the_last_file_is_written(tmp_path: Path) -> None:
    # before: the brief's poll saw the lock free for most of a run and a second run go through
    out = tmp_path / "out"
    cmd = [
        sys.executable, "-m", "armbench", "evaluate", "--scenarios", "khan-quintic,khan-payload",
        "--seeds", "3", "--jobs", "2", "--out", str(out),
    ]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    lock, last = out / ResultsLock.NAME, out / "report.md"
    samples: list[tuple[bool, bool]] = []  # (lock held, report.md written), every 0.1 s
    second: subprocess.Popen[str] | None = None
    deadline = time.monotonic() + 300
    while proc.poll() is None and time.monotonic() < deadline:
        if lock.is_file():
            samples.append((not lock_is_free(lock), last.is_file()))
            if second is None and samples[-1] == (True, False):
                second = subprocess.Popen(
                    cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
                )
        time.sleep(0.1)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    held = [h for h, written in samples if not written]
    assert len(held) > 20 and all(held), f"the lock was let go mid-run: {samples}"
    assert second is not None
    _, err2 = second.communicate(timeout=120)
    assert second.returncode == 2 and "in use by another armbench command" in err2, err2


def test_report_refuses_a_folder_another_command_writes(tmp_path: Path) -> None:
    # before: report took no lock and rewrote report.md and figures/ beside an evaluate
    evaluate(out_dir=tmp_path, figures=False, **KW)  # type: ignore[arg-type]
    with (
        ResultsLock(tmp_path, "armbench evaluate --suite standard"),
        pytest.raises(ResultsBusyError, match="armbench evaluate --suite standard"),
    ):
        report(tmp_path)
    report(tmp_path)  # released: fine
    assert lock_is_free(tmp_path / ResultsLock.NAME)


def test_report_of_a_missing_folder_creates_nothing(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"holds no results\.json"):
        report(tmp_path / "missing")
    assert not (tmp_path / "missing").exists()


def test_a_second_train_into_the_same_run_is_refused_from_the_start(tmp_path: Path) -> None:
    # before: a second train started 1 s after the first (no checkpoint yet) overwrote it
    config = TrainConfig(algo="ppo", task="khan-tracking", out=str(tmp_path), timesteps=64)
    run = run_directory(config)
    with (
        DirectoryLock(run, "armbench train --algo ppo --task khan-tracking"),
        pytest.raises(DirectoryBusyError, match="armbench train --algo ppo"),
    ):
        train(config)
    assert sorted(p.name for p in run.iterdir()) == [DirectoryLock.NAME]  # nothing written
