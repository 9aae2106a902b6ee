"""Stored results that cannot lie, one run per results directory, bounded runs (issue 10's
findings 1, 2 and 4, reproduced)."""

from __future__ import annotations

import base64
import functools
import json
import subprocess
import sys
import threading
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from armbench.evaluate import evaluate as draw_and_evaluate
from armbench.evaluate.run.notices import EvaluationNotice
from armbench.evaluate.run.storage import (
    ResultsBusyError,
    ResultsLock,
    check_writable,
    decode_trace,
    encode_trace,
)

#: these tests check results, not pictures (the report's figures: test_runner.py's report test)
evaluate = functools.partial(draw_and_evaluate, figures=False)

ROOT = Path(__file__).resolve().parents[3]
KW = {"scenarios": ["khan-quintic"], "controllers": ["pd", "computed-torque"], "seeds": 2}


def _shift_trace(data: dict[str, Any], name: str, by: float) -> None:
    """Add ``by`` to one value of a stored trace array, re-encoded as valid base64."""
    entry = data["trace"]["arrays"][name]
    values = np.frombuffer(base64.b64decode(entry["data"]), dtype="<f8").copy()
    values[3] += by
    entry["data"] = base64.b64encode(values.tobytes()).decode("ascii")


def pd_unit(out: Path) -> Path:
    (path,) = (out / "units").glob("pd__khan-quintic__*.json")
    return path


@pytest.mark.parametrize(
    "tamper",
    [
        lambda d: d.update(rows=[]),  # the "rows": [] edit
        lambda d: next(r for r in d["rows"] if r["metric"] == "success").update(value=7.0),
        lambda d: d["rows"].pop(),  # a row gone
        lambda d: _shift_trace(d, "y", 0.1),  # the figure's curve moved
        lambda d: d.update(trace={k: [0.0] for k in d["trace"]["arrays"]}),  # numbers, no digest
    ],
    ids=["rows-emptied", "success-7", "row-removed", "trace-value", "trace-unencoded"],
)
def test_a_tampered_unit_is_recomputed_not_reused(tmp_path: Path, tamper: object) -> None:
    first = evaluate(out_dir=tmp_path, jobs=1, **KW)  # type: ignore[arg-type]
    before = (tmp_path / "results.csv").read_bytes()
    path = pd_unit(tmp_path)
    data = json.loads(path.read_text())
    tamper(data)  # type: ignore[operator]
    path.write_text(json.dumps(data))
    with pytest.warns(EvaluationNotice, match="failed their integrity check"):
        again = evaluate(out_dir=tmp_path, jobs=1, **KW)  # type: ignore[arg-type]
    assert again.reused == len(first.units) - 1
    assert (tmp_path / "results.csv").read_bytes() == before
    assert "failed their checksum or schema check and were recomputed" in again.report


def test_a_stale_unit_in_an_older_format_is_recomputed_without_a_damage_notice(
    tmp_path: Path,
) -> None:
    first = evaluate(out_dir=tmp_path, jobs=1, **KW)  # type: ignore[arg-type]
    path = pd_unit(tmp_path)
    data = json.loads(path.read_text())
    data["fingerprint"] = "written-by-an-older-armbench"
    data["trace"] = {"t": [0.0, 0.01], "y": [[0.0], [0.1]]}  # number lists, as before
    path.write_text(json.dumps(data))
    with warnings.catch_warnings():
        warnings.simplefilter("error", EvaluationNotice)  # no "integrity check" notice
        again = evaluate(out_dir=tmp_path, jobs=1, **KW)  # type: ignore[arg-type]
    assert again.reused == len(first.units) - 1


def test_traces_are_stored_exactly_and_checked() -> None:
    rng = np.random.default_rng(3)
    trace = {
        "t": np.round(np.linspace(0.0, 2.0, 7), 6),
        "y": rng.normal(size=(7, 2)),
        "r": rng.normal(size=(7, 2)),
        "u": np.array([[np.nan, np.inf], [-np.inf, 0.0], [5e-324, -0.0]]),
        "u_max": [200.0, 100.0],  # any array-like of numbers
    }
    stored = json.loads(json.dumps(encode_trace(trace), allow_nan=False))  # strict JSON
    back = decode_trace(stored)
    assert set(back) == set(trace)
    for name, value in trace.items():
        want = np.asarray(value, dtype=np.float64)
        assert back[name].shape == want.shape
        assert back[name].tobytes() == want.tobytes()  # bit for bit, nan, inf and -0.0 kept
    back["y"][0, 0] = 1.0  # decoded arrays are the caller's own
    entry = stored["arrays"]["y"]
    entry["shape"] = [2, 7]  # the same bytes under another shape
    with pytest.raises(ValueError, match="checksum"):
        decode_trace(stored)
    entry["shape"], entry["data"] = [7, 2], entry["data"][:-4]
    with pytest.raises(ValueError, match="damaged"):
        decode_trace(stored)
    with pytest.raises(ValueError, match="not a trace"):
        decode_trace({"t": [0.0]})
    for arrays, match in [
        ([], "mapping of name to array"),  # a list where the arrays go
        (None, "mapping of name to array"),
        ({k: v for k, v in stored["arrays"].items() if k != "r"}, r"lacks the arrays \['r'\]"),
        ({**stored["arrays"], "y": [1.0, 2.0]}, "'y' is not an encoded array"),
    ]:
        with pytest.raises(ValueError, match=match):
            decode_trace({**stored, "arrays": arrays})


def test_a_report_leaves_out_a_damaged_trace_and_says_so(tmp_path: Path) -> None:
    from armbench.evaluate import report

    evaluate(out_dir=tmp_path, jobs=1, **KW)  # type: ignore[arg-type]
    path = pd_unit(tmp_path)
    data = json.loads(path.read_text())
    _shift_trace(data, "u", 1.0)
    path.write_text(json.dumps(data))
    with pytest.warns(EvaluationNotice, match="1 stored trace.*damaged.*pd on khan-quintic"):
        report(tmp_path)
    assert (tmp_path / "figures" / "response_khan-quintic.png").is_file()  # the other's curve


@pytest.mark.parametrize(
    "trace",
    [
        {"t": [0.0, 0.01], "y": [[0.0], [0.1]]},  # number lists, not the stored encoding
        {"encoding": "float64-le-base64", "arrays": [], "sha256": ""},
        [1, 2, 3],
    ],
)
def test_a_report_leaves_out_a_malformed_trace_and_says_so(tmp_path: Path, trace: Any) -> None:
    from armbench.evaluate import report

    evaluate(out_dir=tmp_path, jobs=1, **KW)  # type: ignore[arg-type]
    path = pd_unit(tmp_path)
    data = json.loads(path.read_text())
    data["trace"] = trace
    path.write_text(json.dumps(data))
    with pytest.warns(EvaluationNotice, match="1 stored trace.*damaged.*pd on khan-quintic"):
        report(tmp_path)
    assert (tmp_path / "figures" / "response_khan-quintic.png").is_file()  # the other's curve


def test_a_tampered_unit_with_a_forged_checksum_fails_the_schema(tmp_path: Path) -> None:
    from armbench.evaluate.run.storage import rows_digest, rows_mac

    evaluate(out_dir=tmp_path, jobs=1, **KW)  # type: ignore[arg-type]
    path = pd_unit(tmp_path)
    data = json.loads(path.read_text())
    next(r for r in data["rows"] if r["metric"] == "success")["value"] = 7.0
    data["rows_sha256"] = rows_digest(data["rows"])
    data["rows_hmac"] = rows_mac(data["rows"])  # even with the user's key, the schema holds
    path.write_text(json.dumps(data))
    with pytest.warns(EvaluationNotice, match="success = 7.0 is not a 0/1 flag"):
        evaluate(out_dir=tmp_path, jobs=1, **KW)  # type: ignore[arg-type]


def test_an_edited_cost_with_a_recomputed_checksum_is_recomputed(tmp_path: Path) -> None:
    # before: rows_digest is public, so an edited cost re-checksummed with it was reused
    from armbench.evaluate.run.storage import rows_digest

    first = evaluate(out_dir=tmp_path, jobs=1, **KW)  # type: ignore[arg-type]
    path = pd_unit(tmp_path)
    data = json.loads(path.read_text())
    cost = next(r for r in data["rows"] if r["metric"] == "cost")
    true_cost, cost["value"] = cost["value"], 0.0
    data["rows_sha256"] = rows_digest(data["rows"])
    path.write_text(json.dumps(data))
    with pytest.warns(EvaluationNotice, match="not signed with this user's results key"):
        again = evaluate(out_dir=tmp_path, jobs=1, **KW)  # type: ignore[arg-type]
    assert again.reused == first.reused + 1  # the other unit only
    rows = json.loads(path.read_text())["rows"]
    assert next(r for r in rows if r["metric"] == "cost")["value"] == true_cost


def test_the_results_key_is_made_once_private_and_shared(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from armbench.evaluate.run import storage

    monkeypatch.setenv(storage.CONFIG_DIR_VAR, str(tmp_path / "cfg"))
    key = storage.results_key()
    path = tmp_path / "cfg" / storage.KEY_FILE
    assert len(key) == 32 and path.stat().st_mode & 0o077 == 0
    storage._KEY_CACHE.clear()
    assert storage.results_key() == key  # read back, not made anew
    rows = [{"controller": "a", "scenario": "s", "seed": 1, "metric": "cost", "joint": None,
             "value": 1.0}]  # fmt: skip
    assert storage.rows_mac(rows) != storage.rows_mac(rows, b"another user's key" * 2)
    path.write_text("not hex")
    storage._KEY_CACHE.clear()
    with pytest.raises(storage.ResultsKeyError, match="delete it to make a new one"):
        storage.results_key()
    storage._KEY_CACHE.clear()


def test_a_second_run_into_a_locked_directory_fails_at_once(tmp_path: Path) -> None:
    with ResultsLock(tmp_path, "armbench evaluate --suite standard"):
        with pytest.raises(ResultsBusyError, match=r"pid \d+: armbench evaluate --suite standard"):
            evaluate(out_dir=tmp_path, jobs=1, **KW)  # type: ignore[arg-type]
        # another process sees the lock too (flock is per open file)
        code = (
            "import sys; from pathlib import Path\n"
            "from armbench.evaluate.run.storage import ResultsLock, ResultsBusyError\n"
            "try:\n"
            f"    ResultsLock(Path({str(tmp_path)!r})).__enter__()\n"
            "except ResultsBusyError as e:\n"
            "    print(e); sys.exit(3)\n"
        )
        other = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        assert other.returncode == 3 and "in use by another armbench command" in other.stdout
    with ResultsLock(tmp_path):  # released
        pass


def test_concurrent_writability_checks_never_fail_falsely(tmp_path: Path) -> None:
    errors: list[Exception] = []

    def check() -> None:
        for _ in range(100):
            try:
                check_writable(tmp_path)
            except ValueError as exc:
                errors.append(exc)

    threads = [threading.Thread(target=check) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert list(tmp_path.iterdir()) == []  # no probe left behind


def test_seeds_and_jobs_are_bounded(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="above the limit of 10000"):
        evaluate(out_dir=tmp_path / "a", scenarios=["khan-quintic"], seeds=1_000_000_000)
    with pytest.raises(ValueError, match="seeds must be"):
        evaluate(out_dir=tmp_path / "a", scenarios=["khan-quintic"], seeds=True)  # type: ignore[arg-type]
    from armbench.evaluate.run.runner import available_cpus, worker_count

    assert worker_count(10_000, 3) == min(3, available_cpus())  # the notice: test_jobs_cap.py
    assert worker_count(2, 1) == 1  # never more workers than units


def test_an_unwritable_results_file_is_a_one_line_error(tmp_path: Path) -> None:
    """Finding 5: ``OUT/results.csv`` a directory -> one line naming the path, units kept."""
    out = tmp_path / "out"
    (out / "results.csv").mkdir(parents=True)
    cmd = [
        sys.executable, "-c", "import sys; from armbench.cli import main; sys.exit(main())",
        "evaluate", "--scenarios", "khan-quintic", "--controllers", "pd", "--seeds", "1",
        "--jobs", "1", "--no-progress", "--no-figures", "--out", str(out),
    ]  # fmt: skip
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 1
    assert "Traceback" not in res.stderr
    assert res.stderr.strip().startswith("armbench: error:")
    assert "results.csv" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert list((out / "units").glob("pd__khan-quintic__*.json"))  # the finished unit is kept


def test_a_crashed_worker_s_units_are_retried_once_on_fresh_workers(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Finding 3: a worker killed with SIGKILL no longer turns the pending units into errors."""
    monkeypatch.chdir(tmp_path)  # the marker file goes here
    monkeypatch.syspath_prepend(str(ROOT))
    with pytest.warns(EvaluationNotice, match="retrying them once"):
        result = evaluate(
            scenarios=["khan-quintic"],
            controllers=["lqr", "pd", "tests.evaluate.user_code:kill_worker_once"],
            seeds=1,
            out_dir=tmp_path / "out",
            jobs=2,
        )
    assert [u.status for u in result.units] == ["ok", "ok", "ok"]
    with pytest.warns(EvaluationNotice, match="retrying them once"):
        lost = evaluate(
            scenarios=["khan-quintic"],
            controllers=["tests.evaluate.user_code:always_kill_worker"],
            seeds=1,
            out_dir=tmp_path / "out2",
            jobs=2,
        )
    assert [u.status for u in lost.units] == ["error"]
    assert "the worker running it failed" in lost.units[0].message


def test_workers_die_with_a_killed_evaluate(tmp_path: Path) -> None:
    """Finding 3: ``kill -9`` of the main process leaves no worker blocked forever."""
    import os
    import signal
    import time

    cmd = [
        sys.executable, "-c", "import sys; from armbench.cli import main; sys.exit(main())",
        "evaluate", "--scenarios", "khan-quintic,khan-payload", "--seeds", "1", "--jobs", "2",
        "--controllers", "tests.evaluate.user_code:Slow", "--no-progress", "--no-figures",
        "--out", str(tmp_path / "out"),
    ]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def children() -> list[int]:
        path = Path(f"/proc/{proc.pid}/task/{proc.pid}/children")
        return [int(p) for p in path.read_text().split()] if path.exists() else []

    deadline = time.monotonic() + 120
    workers: list[int] = []
    while time.monotonic() < deadline and len(workers) < 2:
        workers = children()
        time.sleep(0.2)
    assert len(workers) >= 2, "the workers never started"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 30
    alive = workers
    while time.monotonic() < deadline and alive:
        alive = [w for w in alive if Path(f"/proc/{w}").exists() and _not_zombie(w)]
        time.sleep(0.2)
    assert alive == [], f"workers {alive} outlived their parent"


def _not_zombie(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_a_run_with_error_units_exits_non_zero_and_says_how_many(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Finding 3: scripts notice a run whose table holds error rows."""
    from armbench.cli import main

    monkeypatch.chdir(ROOT)
    args = ["evaluate", "--scenarios", "khan-quintic", "--seeds", "1", "--jobs", "1",
            "--controllers", "tests.evaluate.user_code:FailsMidEpisode,pd", "--no-progress",
            "--no-figures", "--out", str(tmp_path)]  # fmt: skip
    assert main(args) == 1
    err = capsys.readouterr().err
    assert "1 of 2 unit(s) ended in an error" in err
    assert "a bug in the user's controller" in (tmp_path / "report.md").read_text()


def test_a_unit_simulates_its_seeds_in_chunks_with_identical_rows(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Memory of a unit does not grow with its seeds: at most ``chunk`` episodes (and their
    disturbance-free twins) are simulated at once, and the rows do not depend on the chunk."""
    from armbench.evaluate.run import episodes
    from armbench.evaluate.run.controllers import resolve
    from armbench.evaluate.spec.scenarios import get_scenario

    sc = get_scenario("khan-sine-disturbance")  # has a twin
    case = sc.cases[0]
    lqr = resolve("lqr").build(episodes.design_env(sc.design_config(case)))

    class StepByStep:  # a user's policy object: run step by step
        def predict(self, *args: object, **kwargs: object) -> object:
            return lqr.predict(*args, **kwargs)

    policy = StepByStep()
    seeds = [1000, 1001, 1002, 1003, 1004]
    whole, run = episodes.run_case(policy, sc, case, seeds, chunk=len(seeds))
    batches: list[int] = []
    real = episodes.simulate

    def spy(policy_: object, config: object, part: list[int], delay: int = 0) -> object:
        batches.append(len(part))
        return real(policy_, config, part, delay)  # type: ignore[arg-type]

    monkeypatch.setattr(episodes, "simulate", spy)
    chunked, run2 = episodes.run_case(policy, sc, case, seeds, chunk=2)
    assert batches == [2, 2, 2, 2, 1, 1]  # 3 chunks, each with its twin
    assert chunked == whole
    assert run2.steps == run.steps == 2 * 5 * sc.config(case).max_episode_steps
    # the decision time is timed once per unit, after the episodes, however they are chunked
    assert run.timing.times_s.size >= episodes.MIN_TIMED_DECISIONS
    assert run2.timing.times_s.size >= episodes.MIN_TIMED_DECISIONS
    assert np.array_equal(run2.first.y, run.first.y)
    assert episodes.SEED_CHUNK <= 256  # the default bounds a unit's memory
    with pytest.raises(ValueError, match="chunk must be"):
        episodes.run_case(policy, sc, case, seeds, chunk=0)
