"""The open evaluator: every kind of user entry on the leaderboard, identity, workers, errors."""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from armbench.baselines import ControllerSpecError, make, register, unregister
from armbench.evaluate import evaluate as draw_and_evaluate
from armbench.evaluate import get_scenario
from armbench.evaluate.reporting.timing import DecisionTime, decision_time_markdown, decision_times
from armbench.evaluate.run.controllers import resolve
from armbench.evaluate.run.episodes import design_env
from armbench.evaluate.run.notices import EvaluationNotice

#: these tests check results, not pictures (the report's figures: test_runner.py's report test)
evaluate = functools.partial(draw_and_evaluate, figures=False)

ROOT = Path(__file__).resolve().parents[3]
SCEN = ["khan-quintic"]
TARGET = "tests.evaluate.user_code:make_lqr"


@pytest.fixture(autouse=True)
def _repo_root(monkeypatch: pytest.MonkeyPatch) -> None:
    """User modules are imported from the working directory, as for ``python -m``."""
    monkeypatch.chdir(ROOT)


@pytest.fixture
def registry() -> Iterator[list[str]]:
    """Names registered by a test, removed afterwards."""
    names: list[str] = []
    yield names
    for name in names:
        unregister(name)


def by_controller(rows: list[dict[str, Any]]) -> dict[str, list[tuple[Any, ...]]]:
    """Rows per controller, without the controller column, in table order."""
    out: dict[str, list[tuple[Any, ...]]] = {}
    for r in rows:
        key = (r["scenario"], r["seed"], r["metric"], r["joint"], r["value"])
        out.setdefault(r["controller"], []).append(key)
    return out


def same(a: list[tuple[Any, ...]], b: list[tuple[Any, ...]]) -> bool:
    """Row lists equal (nan equal to nan)."""
    if len(a) != len(b):
        return False
    for x, y in zip(a, b, strict=True):
        if x[:4] != y[:4]:
            return False
        if not (x[4] == y[4] or (np.isnan(x[4]) and np.isnan(y[4]))):
            return False
    return True


def test_every_python_entry_kind_gives_the_registry_numbers(
    tmp_path: Path, registry: list[str]
) -> None:
    """A factory, a class, an object, module:attr and a registered name that all run the
    shipped LQR give exactly the lqr rows, under their display names in report.md."""
    sc = get_scenario(SCEN[0])
    obj = make("lqr", design_env(sc.design_config(sc.cases[0])))
    register("lqr-registered", lambda env: make("lqr", env))
    registry.append("lqr-registered")
    entries = [
        "lqr",
        ("lqr-factory", lambda env: make("lqr", env)),
        ("lqr-object", obj),
        "lqr-class=tests.evaluate.user_code:LQRWrapper",
        TARGET,
        "lqr-registered",
        ("lqr-single", "tests.evaluate.user_code:SingleOnly"),
    ]
    result = evaluate(scenarios=SCEN, controllers=entries, seeds=2, out_dir=tmp_path, jobs=1)
    rows = by_controller(result.rows)
    names = ["lqr-factory", "lqr-object", "lqr-class", TARGET, "lqr-registered", "lqr-single"]
    assert set(rows) == {"lqr", *names}
    for name in names:
        assert same(rows[name], rows["lqr"]), name
    report = result.report
    for name in names:
        assert f"| {name} |" in report
    single = [u for u in result.units if u.key.startswith("lqr-single")]
    assert single and single[0].status == "ok"


def test_entry_kinds_are_resolved_with_display_names(tmp_path: Path) -> None:
    from armbench.agents import pretrained_dir

    agent = resolve(str(pretrained_dir() / "sac-khan-tracking"))
    assert agent.name == "sac-khan-tracking" and agent.kind == "agent"
    assert resolve(TARGET).name == TARGET and resolve(TARGET).target == TARGET
    assert resolve(("mine", TARGET)).name == "mine"
    assert resolve("mine=" + TARGET).name == "mine"
    with pytest.raises(ControllerSpecError, match="display name"):
        resolve(("bad name!", TARGET))


def test_a_reused_name_never_returns_the_old_numbers(tmp_path: Path, registry: list[str]) -> None:
    """The stale-result case: the same name, a different controller, the same --out."""

    def gentle(env: Any) -> Any:
        return make("pd", env, omega_n=2.0)

    def stiff(env: Any) -> Any:
        return make("pd", env, omega_n=10.0)

    register("mine", gentle)
    registry.append("mine")
    first = evaluate(scenarios=SCEN, controllers=["mine"], seeds=1, out_dir=tmp_path, jobs=1)
    register("mine", stiff, replace=True)
    second = evaluate(scenarios=SCEN, controllers=["mine"], seeds=1, out_dir=tmp_path, jobs=1)
    fresh = evaluate(
        scenarios=SCEN, controllers=[("mine", stiff)], seeds=1, out_dir=tmp_path / "f", jobs=1
    )
    cost = {
        k: next(r["value"] for r in res.rows if r["metric"] == "cost")
        for k, res in (("first", first), ("second", second), ("fresh", fresh))
    }
    assert cost["second"] != cost["first"]
    assert cost["second"] == cost["fresh"]
    assert second.reused == 0
    # the same controller again is reused from disk
    third = evaluate(scenarios=SCEN, controllers=["mine"], seeds=1, out_dir=tmp_path, jobs=1)
    assert third.reused == len(third.units) == 1


def test_code_without_version_or_source_is_never_reused(tmp_path: Path) -> None:
    namespace: dict[str, Any] = {"make": make}
    exec("def factory(env):\n    return make('pd', env)\n", namespace)  # no source file
    entry = [("notebook-pd", namespace["factory"])]
    with pytest.warns(EvaluationNotice, match="recomputed on every run"):
        first = evaluate(scenarios=SCEN, controllers=entry, seeds=1, out_dir=tmp_path, jobs=1)
    with pytest.warns(EvaluationNotice):
        again = evaluate(scenarios=SCEN, controllers=entry, seeds=1, out_dir=tmp_path, jobs=1)
    assert again.reused == 0 and first.reused == 0
    assert "Recomputed on every run" in again.report and "notebook-pd" in again.report


def test_module_attr_entries_run_on_spawned_workers(tmp_path: Path) -> None:
    """--jobs 2 under the spawn start method: the worker imports the entry by its path."""
    evaluate(scenarios=SCEN, controllers=["lqr", TARGET], seeds=2, out_dir=tmp_path / "a")
    with ProcessPoolExecutor(max_workers=2, mp_context=get_context("spawn")) as pool:
        spawned = evaluate(
            scenarios=SCEN,
            controllers=["lqr", TARGET],
            seeds=2,
            out_dir=tmp_path / "b",
            executor=pool,
        )
    assert (tmp_path / "a" / "results.csv").read_bytes() == (
        tmp_path / "b" / "results.csv"
    ).read_bytes()
    assert all(u.status == "ok" for u in spawned.units)


def test_unsendable_objects_run_in_the_main_process(tmp_path: Path) -> None:
    factory = lambda env: make("lqr", env)  # noqa: E731 (a lambda cannot be pickled)
    with pytest.warns(EvaluationNotice, match="main process"):
        result = evaluate(
            scenarios=SCEN,
            controllers=["lqr", ("lam", factory)],
            seeds=2,
            out_dir=tmp_path,
            jobs=2,
        )
    rows = by_controller(result.rows)
    assert same(rows["lam"], rows["lqr"])


def test_bad_entries_fail_before_any_work(tmp_path: Path) -> None:
    out = tmp_path / "never"
    cases = [
        ("no_such_module_xyz:make", "module 'no_such_module_xyz' not found"),
        ("tests.evaluate.user_code:missing", "has no attribute 'missing'"),
        ("tests.evaluate.user_code:NOT_A_CONTROLLER", "neither a factory"),
        (("obj", object()), "none of"),
    ]
    for entry, message in cases:
        with pytest.raises(ValueError, match=message):
            evaluate(scenarios=SCEN, controllers=[entry], seeds=1, out_dir=out)

    class NoPredict:
        def __init__(self, env: Any) -> None:
            pass

    with pytest.raises(ControllerSpecError, match="no predict"):
        evaluate(scenarios=SCEN, controllers=[("np", NoPredict)], seeds=1, out_dir=out)

    class WrongShape:
        def __init__(self, env: Any) -> None:
            pass

        def predict(
            self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
        ) -> Any:
            return np.zeros(3, np.float32), None

    with pytest.raises(ControllerSpecError, match=r"shape \(3,\).*shape \(2,\)"):
        evaluate(scenarios=SCEN, controllers=[("ws", WrongShape)], seeds=1, out_dir=out)
    assert not out.exists()


def test_decision_time_is_recorded_and_a_slow_controller_is_flagged(tmp_path: Path) -> None:
    import time

    class Slow:
        version = "1"

        def __init__(self, env: Any) -> None:
            self.inner = make("pd", env)

        def predict(
            self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
        ) -> Any:
            time.sleep(0.0012)  # 1.2 ms > the 1 ms period of the marques arm
            return self.inner.predict(obs, state, episode_start, deterministic)

    result = evaluate(
        scenarios=["marques-steps-stable/1V"],
        controllers=["pd", ("slow", Slow)],
        seeds=1,
        out_dir=tmp_path,
        jobs=1,
    )
    timing = {u.key.split("__")[0]: u.timing for u in result.units}
    assert timing["slow"] is not None and timing["pd"] is not None
    assert timing["slow"]["decision_time_us_median"] >= 1200.0
    assert timing["slow"]["decision_period_us"] == pytest.approx(1000.0)
    assert "| slow | marques-stable |" in result.report
    line = next(x for x in result.report.splitlines() if x.startswith("| slow | marques-stable"))
    (slow,) = [
        t for t in decision_times([u.as_dict() for u in result.units if u.key.startswith("slow")])
    ]
    assert (slow.controller, slow.task) == ("slow", "marques-stable")  # as the unit names them
    # a loaded host (the sleeping thread waits for a CPU when it wakes) gives no verdict
    assert ("no verdict: host loaded" if slow.loaded else "**not real-time**") in line
    # results tables stay deterministic: timing is not a row
    assert not any("decision" in r["metric"] for r in result.rows)


def test_decision_time_aggregation_by_hand() -> None:
    units = [
        {
            "controller": "c",
            "task": "khan-tracking",
            "timing": {
                "decision_time_us_median": m,
                "decision_time_us_p99": p,
                "decision_period_us": 10000.0,
            },
        }
        for m, p in ((10.0, 50.0), (30.0, 20000.0), (20.0, 40.0))
    ]
    (t,) = decision_times(units)
    assert (t.median_us, t.p99_us, t.units, t.real_time) == (20.0, 20000.0, 3, False)
    assert "**not real-time**: p99 > period (2.0x)" in decision_time_markdown([t])[2]
    slow = dataclasses.replace(t, median_us=30000.0)
    assert "**not real-time**: median > period (3.0x)" in decision_time_markdown([slow])[2]
    fast = dataclasses.replace(t, p99_us=10000.0)
    assert decision_time_markdown([fast])[2].endswith("| yes |")


def test_a_batched_slow_controller_is_flagged(tmp_path: Path) -> None:
    """A controller that takes 3 ms per call and accepts a batch of 4 seeds: divided by the
    rows it looked like 0.75 ms, inside the 1 ms period; timed on one observation at a time
    it is not real-time. It busy-waits, so the process does not wait for a CPU."""
    import time

    class SlowBatch:
        version = "1"

        def __init__(self, env: Any) -> None:
            self.inner = make("pd", env)

        def predict(
            self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
        ) -> Any:
            end = time.perf_counter() + 0.003
            while time.perf_counter() < end:
                pass
            return self.inner.predict(obs, state, episode_start, deterministic)

    result = evaluate(
        scenarios=["marques-steps-stable/1V"],
        controllers=[("slowbatch", SlowBatch)],
        seeds=4,
        out_dir=tmp_path,
        jobs=1,
        figures=False,
    )
    (unit,) = result.units
    assert unit.timing is not None and unit.timing["decision_time_us_median"] >= 3000.0
    (t,) = decision_times([unit.as_dict()])
    assert not t.real_time
    assert t.verdict().startswith("no verdict" if t.loaded else "**not real-time**")


def test_the_verdict_uses_the_decision_period_and_the_host_load() -> None:
    """An agent deciding every 10th step of a 1 ms task has 10 ms: 3 ms fits. A p99 over the
    period while the process waited for a CPU half the time is no verdict."""
    from armbench.agents import load
    from armbench.evaluate.run.episodes import time_decisions
    from armbench.evaluate.spec.scenarios import get_scenario

    agent = load("sac-marques-inverted")
    scenario = get_scenario("marques-steps-inverted")
    config = scenario.config(scenario.cases[0])
    timing = time_decisions(agent, config, [1000, 1001])
    assert agent.action_repeat == 10
    assert timing.decision_period_s == pytest.approx(10 * config.dt)
    assert timing.times_s.size >= 50 and 0.0 <= timing.wait_share <= 1.0
    base = DecisionTime("a", "t", 3000.0, 3000.0, 10000.0, 1, 1000, 0.0)
    assert base.verdict() == "yes"
    over = dataclasses.replace(base, period_us=1000.0)
    assert over.verdict().startswith("**not real-time**")
    loaded = dataclasses.replace(over, wait_share=0.5)
    assert loaded.verdict().startswith("no verdict: host loaded")
    assert loaded.as_row()["real_time"] == "unknown" and over.as_row()["real_time"] == "no"


def test_default_controllers_include_registered_ones(registry: list[str]) -> None:
    from armbench.evaluate import plan, select
    from armbench.evaluate.run.controllers import default_controllers

    register("only-khan", lambda env: make("pd", env), applies_to=("khan-tracking",))
    registry.append("only-khan")
    specs = default_controllers()
    assert "only-khan" in [s.name for s in specs]
    units = plan(select(["khan-quintic", "marques-steps-stable/1V"]), specs, [0], explicit=False)
    ran = {(u.controller.name, u.label) for u in units}
    assert ("only-khan", "khan-quintic") in ran
    assert ("only-khan", "marques-steps-stable/1V") not in ran
    assert ("lqr", "marques-steps-stable/1V") in ran


def test_register_validates_its_input(registry: list[str]) -> None:
    with pytest.raises(ControllerSpecError, match="taken by a shipped baseline"):
        register("lqr", lambda env: None)
    with pytest.raises(ControllerSpecError, match="callable"):
        register("x-not-callable", 3)  # type: ignore[arg-type]
    with pytest.raises(ControllerSpecError, match="applies_to"):
        register("x-bad-rule", lambda env: None, applies_to=3)  # type: ignore[arg-type]
    register("twice", lambda env: None)
    registry.append("twice")
    with pytest.raises(ControllerSpecError, match="already registered"):
        register("twice", lambda env: None)
