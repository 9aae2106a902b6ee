"""The runner: determinism across --jobs, kill-and-resume, failures recorded, bad input."""

from __future__ import annotations

import functools
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from armbench.baselines.policies import DiscreteLTIPolicy
from armbench.baselines.protocol import ObservationMap
from armbench.evaluate import evaluate as draw_and_evaluate
from armbench.evaluate.run.controllers import ControllerSpec, resolve
from armbench.evaluate.run.episodes import design_env, simulate
from armbench.evaluate.run.results import from_csv, read_tables, to_csv
from armbench.evaluate.run.runner import Unit, run_units
from armbench.evaluate.spec.scenarios import get_scenario

#: these tests check results, not pictures (the report's figures: test_runner.py's report test)
evaluate = functools.partial(draw_and_evaluate, figures=False)

SMALL = ["marques-steps-stable/1V", "marques-steps-stable/2V", "bhadra-step-q1"]


def test_same_numbers_regardless_of_jobs(tmp_path: Path) -> None:
    scenarios = ["marques-steps-stable/1V", "bhadra-step-q1", "khan-quintic"]
    kw = {"scenarios": scenarios, "controllers": ["pd", "lqr", "ppo-marques-stable"], "seeds": 2}
    one = evaluate(out_dir=tmp_path / "j1", jobs=1, **kw)  # type: ignore[arg-type]
    two = evaluate(out_dir=tmp_path / "j2", jobs=2, **kw)  # type: ignore[arg-type]
    a = (tmp_path / "j1" / "results.csv").read_bytes()
    assert a == (tmp_path / "j2" / "results.csv").read_bytes()
    assert to_csv(one.rows) == to_csv(two.rows)
    # every unit x seed has its whole-loop rows; nothing was dropped
    keys = {
        (r["controller"], r["scenario"], r["seed"]) for r in one.rows if r["metric"] == "success"
    }
    assert len(keys) == (2 * 3 + 1 * 1) * 2  # pd, lqr on 3 cases; the agent on 1; 2 seeds
    assert to_csv(from_csv(a.decode())) == a.decode()


def test_results_tables_round_trip(tmp_path: Path) -> None:
    res = draw_and_evaluate(
        scenarios=["rr-hold-disturbance"], controllers=["pd"], seeds=1, out_dir=tmp_path
    )
    rows = read_tables(tmp_path)
    assert to_csv(rows) == to_csv(res.rows)
    data = json.loads((tmp_path / "results.json").read_text())
    assert set(data[0]) == {"controller", "scenario", "seed", "metric", "joint", "value"}
    whole = [r for r in data if r["metric"] in ("success", "diverged", "cost", "error")]
    assert all(r["joint"] is None for r in whole)
    assert {r["joint"] for r in data if r["metric"] == "iae"} == {1, 2}
    assert (tmp_path / "report.md").read_text().startswith("# armbench evaluation report")
    assert (tmp_path / "figures" / "leaderboard.png").is_file()
    # without figures the report says where to get them, and names none
    plain = evaluate(
        scenarios=["rr-hold-disturbance"], controllers=["pd"], seeds=1, out_dir=tmp_path / "plain"
    )
    assert to_csv(plain.rows) == to_csv(res.rows)
    assert not (tmp_path / "plain" / "figures").exists()
    assert "`armbench report DIR` draws them" in plain.report
    assert "figures/" not in plain.report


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


#: 11 cases x 3 controllers of short (5 s, 500-step) episodes: the kill lands mid-run
KILL_SCENARIOS = ("khan-delay", "khan-friction-sweep", "khan-payload-sweep")
KILL_CONTROLLERS = ("pd", "pid", "lqr")
KILL_UNITS = 33


def test_kill_and_resume_completes_only_what_is_missing(tmp_path: Path) -> None:
    out = tmp_path / "run"
    args = [
        sys.executable,
        "-m",
        "armbench",
        "evaluate",
        "--scenarios",
        ",".join(KILL_SCENARIOS),
        "--controllers",
        ",".join(KILL_CONTROLLERS),
        "--seeds",
        "1",
        "--jobs",
        "1",
        "--no-progress",
        "--no-figures",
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
    assert 3 <= len(before) < KILL_UNITS, "the run must be killed midway"
    res = evaluate(
        scenarios=list(KILL_SCENARIOS),
        controllers=list(KILL_CONTROLLERS),
        seeds=1,
        out_dir=out,
        jobs=1,
    )
    after = {p.name: p.stat().st_mtime_ns for p in units.glob("*.json")}
    assert all(after[k] == v for k, v in before.items()), "finished units were recomputed"
    assert res.reused == len(before) and len(res.units) == KILL_UNITS
    fresh = evaluate(
        scenarios=list(KILL_SCENARIOS),
        controllers=list(KILL_CONTROLLERS),
        seeds=1,
        out_dir=tmp_path / "fresh",
        jobs=2,
    )
    assert to_csv(res.rows) == to_csv(fresh.rows)


def test_lost_episodes_cost_infinity_and_error_units_keep_every_row(tmp_path: Path) -> None:
    sc = get_scenario("khan-quintic")
    bad = ControllerSpec("ct-bad", "classical", "computed-torque", {"bogus_option": 1.0})
    ok, err = run_units(
        [Unit(resolve("pd"), sc, sc.cases[0], (0,)), Unit(bad, sc, sc.cases[0], (0,))], tmp_path
    )
    assert {(r["metric"], r["joint"]) for r in ok.rows} == {
        (r["metric"], r["joint"]) for r in err.rows
    }
    # a constant full-scale input throws the arm out of its safe region: cost inf
    sc2 = get_scenario("marques-steps-stable")
    env = design_env(sc2.design_config(sc2.cases[0]))
    obs_map = ObservationMap.from_env(env)
    kick = DiscreteLTIPolicy(obs_map, [[0.0]], [[0.0]], [[0.0]], [[0.0]], u_ff=np.array([10.0]))
    from armbench.evaluate.run.episodes import score

    ep = simulate(kick, sc2.config(sc2.cases[0]), [0])
    rows = {(m, j): v for _, m, j, v in score(sc2, sc2.cases[0], ep, None)}
    assert ep.trajectories[0].diverged and rows[("cost", None)] == float("inf")
    assert rows[("success", None)] == 0.0 and np.isnan(rows[("iae", 1)])


def test_error_units_are_retried_and_ok_units_reused(tmp_path: Path) -> None:
    sc = get_scenario("khan-quintic")
    bad = ControllerSpec("ct-bad", "classical", "computed-torque", {"bogus_option": 1.0})
    units = [Unit(resolve("pd"), sc, sc.cases[0], (0,)), Unit(bad, sc, sc.cases[0], (0,))]
    run_units(units, tmp_path)
    stamps = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "units").glob("*.json")}
    time.sleep(0.01)
    run_units(units, tmp_path)
    after = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "units").glob("*.json")}
    assert after[f"{units[0].key}.json"] == stamps[f"{units[0].key}.json"]  # reused
    assert after[f"{units[1].key}.json"] != stamps[f"{units[1].key}.json"]  # retried


def test_a_crashed_worker_is_recorded_as_that_units_error(tmp_path: Path) -> None:
    from concurrent.futures import Executor, Future

    class Crashing(Executor):
        def submit(self, fn, /, *args, **kwargs):  # type: ignore[no-untyped-def, override]
            fut: Future[object] = Future()
            fut.set_exception(RuntimeError("worker killed"))
            return fut

    sc = get_scenario("khan-quintic")
    (res,) = run_units(
        [Unit(resolve("pd"), sc, sc.cases[0], (0, 1))], tmp_path, executor=Crashing()
    )
    assert res.status == "error" and "worker killed" in res.message
    assert sum(r["metric"] == "success" for r in res.rows) == 2


def test_selection_errors(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="named more than once"):
        evaluate(scenarios=SMALL, controllers=["pd", "pd"], out_dir=tmp_path)
    # two variants of one registry controller differ by their design options: both run
    variants = evaluate(
        scenarios=["marques-steps-stable/1V"],
        controllers=["marques-hinf-perturbed", "marques-hinf-continuous"],
        seeds=1,
        out_dir=tmp_path / "variants",
        progress=None,
    )
    assert {r["controller"] for r in variants.rows} == {
        "marques-hinf-perturbed",
        "marques-hinf-continuous",
    }
    from armbench.agents import pretrained_dir

    same_agent = ["sac-khan-tracking", str(pretrained_dir() / "sac-khan-tracking")]
    with pytest.raises(ValueError, match="the same agent"):
        evaluate(scenarios=["khan-quintic"], controllers=same_agent, out_dir=tmp_path / "dup")
    with pytest.raises(ValueError, match="not both"):
        evaluate(suite_name="quick", scenarios=SMALL, out_dir=tmp_path)
    with pytest.raises(ValueError, match="jobs must be"):
        evaluate(scenarios=SMALL, jobs=0, out_dir=tmp_path)


class Still:
    """A controller that applies no input (the reference does not depend on the controller)."""

    def __init__(self, shape: tuple[int, ...]) -> None:
        self.shape = shape

    def predict(self, obs: Any, state: Any = None, episode_start: Any = None, **kw: Any) -> Any:
        return np.zeros((len(obs), *self.shape), dtype=np.float32), state


def test_episodes_end_before_a_setpoint_switch() -> None:
    # the square wave and the random steps switch every 3 s; the last sample must not see one
    for name in ("marques-square", "marques-random-steps", "marques-uncertainty"):
        sc = get_scenario(name)
        cfg = sc.config(sc.cases[0])
        traj = simulate(Still(design_env(cfg).action_space.shape), cfg, [0])
        r = traj.trajectories[0].r
        assert r[-1, 0] == r[-2, 0], name
