"""The runner: determinism across --jobs, kill-and-resume, failures recorded, bad input."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from armbench.baselines.policies import DiscreteLTIPolicy
from armbench.baselines.protocol import ObservationMap
from armbench.evaluate import evaluate
from armbench.evaluate.controllers import ControllerSpec, resolve
from armbench.evaluate.episodes import design_env, simulate
from armbench.evaluate.results import from_csv, read_tables, to_csv
from armbench.evaluate.runner import Unit, run_units
from armbench.evaluate.scenarios import get_scenario

SMALL = ["marques-steps-stable/1V", "marques-steps-stable/2V", "bhadra-step-q1"]


def test_same_numbers_regardless_of_jobs(tmp_path: Path) -> None:
    kw = {"scenarios": SMALL, "controllers": ["pd", "lqr", "ppo-marques-stable"], "seeds": 2}
    one = evaluate(out_dir=tmp_path / "j1", jobs=1, **kw)  # type: ignore[arg-type]
    two = evaluate(out_dir=tmp_path / "j2", jobs=2, **kw)  # type: ignore[arg-type]
    a = (tmp_path / "j1" / "results.csv").read_bytes()
    assert a == (tmp_path / "j2" / "results.csv").read_bytes()
    assert to_csv(one.rows) == to_csv(two.rows)
    # every unit x seed has its whole-loop rows; nothing was dropped
    keys = {
        (r["controller"], r["scenario"], r["seed"]) for r in one.rows if r["metric"] == "success"
    }
    assert len(keys) == (2 * 2 + 2 * 1 + 1 * 2) * 2  # pd, lqr on 3 cases; agent on 2; 2 seeds
    assert to_csv(from_csv(a.decode())) == a.decode()


def test_results_tables_round_trip(tmp_path: Path) -> None:
    res = evaluate(scenarios=["rr-hold-disturbance"], controllers=["pd"], seeds=1, out_dir=tmp_path)
    rows = read_tables(tmp_path)
    assert to_csv(rows) == to_csv(res.rows)
    data = json.loads((tmp_path / "results.json").read_text())
    assert set(data[0]) == {"controller", "scenario", "seed", "metric", "joint", "value"}
    whole = [r for r in data if r["metric"] in ("success", "diverged", "cost", "error")]
    assert all(r["joint"] is None for r in whole)
    assert {r["joint"] for r in data if r["metric"] == "iae"} == {1, 2}
    assert (tmp_path / "report.md").read_text().startswith("# armbench evaluation report")
    assert (tmp_path / "figures" / "leaderboard.png").is_file()


def test_a_failing_controller_is_recorded_and_the_suite_goes_on(tmp_path: Path) -> None:
    sc = get_scenario("khan-quintic")
    bad = ControllerSpec("ct-bad", "classical", "computed-torque", {"bogus_option": 1.0})
    units = [Unit(bad, sc, sc.cases[0], (0, 1)), Unit(resolve("pd"), sc, sc.cases[0], (0, 1))]
    results = run_units(units, tmp_path, jobs=1)
    assert [r.status for r in results] == ["error", "ok"]
    assert "unknown design options" in results[0].message
    err = {(r["seed"], r["metric"]): r["value"] for r in results[0].rows}
    assert err[(0, "error")] == 1.0 and err[(1, "success")] == 0.0
    assert np.isnan(err[(0, "cost")])


def test_a_diverging_controller_state_marks_the_episode() -> None:
    sc = get_scenario("marques-steps-stable")
    env = design_env(sc.design_config(sc.cases[0]))
    unstable = DiscreteLTIPolicy(ObservationMap.from_env(env), [[1e200]], [[1.0]], [[1.0]], [[0.0]])
    ep = simulate(unstable, sc.config(sc.cases[0]), [0, 1])
    assert ep.controller_diverged.tolist() == [True, True]
    assert all(t.diverged for t in ep.trajectories)


def test_bad_input_fails_before_any_work(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unknown scenario"):
        evaluate(scenarios=["no-such-scenario"], out_dir=tmp_path / "a")
    with pytest.raises(ValueError, match="unknown controller"):
        evaluate(scenarios=SMALL, controllers=["lqrr"], out_dir=tmp_path / "b")
    with pytest.raises(ValueError, match="apply to none of the selected scenarios"):
        evaluate(scenarios=["khan-quintic"], controllers=["ppo-marques-stable"], out_dir=tmp_path)
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if os.access(locked, os.W_OK):  # root ignores permissions: use a path under a file
            target = tmp_path / "file"
            target.write_text("x")
            bad_out = target / "out"
        else:
            bad_out = locked / "out"
        with pytest.raises(ValueError, match="cannot write the results directory"):
            evaluate(scenarios=SMALL, controllers=["pd"], out_dir=bad_out)
    finally:
        locked.chmod(0o700)
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
    with pytest.raises(ValueError, match="seeds must be"):
        evaluate(scenarios=SMALL, seeds=0, out_dir=tmp_path / "c")


def test_kill_and_resume_completes_only_what_is_missing(tmp_path: Path) -> None:
    out = tmp_path / "run"
    args = [
        sys.executable,
        "-m",
        "armbench",
        "evaluate",
        "--scenarios",
        "marques-steps-stable,marques-steps-inverted",
        "--controllers",
        "pd,pid,lqr,marques-hinf",
        "--seeds",
        "2",
        "--jobs",
        "1",
        "--no-progress",
        "--out",
        str(out),
    ]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    units = out / "units"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(units.glob("*.json"))) < 3:
        assert proc.poll() is None, "the evaluation ended before it could be killed"
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    before = {p.name: p.stat().st_mtime_ns for p in units.glob("*.json")}
    assert 3 <= len(before) < 28, "the run must be killed midway"
    res = evaluate(
        scenarios=["marques-steps-stable", "marques-steps-inverted"],
        controllers=["pd", "pid", "lqr", "marques-hinf"],
        seeds=2,
        out_dir=out,
        jobs=1,
    )
    after = {p.name: p.stat().st_mtime_ns for p in units.glob("*.json")}
    assert all(after[k] == v for k, v in before.items()), "finished units were recomputed"
    assert res.reused == len(before) and len(res.units) == 28
    fresh = evaluate(
        scenarios=["marques-steps-stable", "marques-steps-inverted"],
        controllers=["pd", "pid", "lqr", "marques-hinf"],
        seeds=2,
        out_dir=tmp_path / "fresh",
        jobs=2,
    )
    assert to_csv(res.rows) == to_csv(fresh.rows)
