"""Smoke tests of the scripts in ``benchmarks/`` (tiny sizes) and unit tests of their harness."""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import math
import re
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType

import pytest

BENCH_DIR = Path(__file__).resolve().parents[1] / "benchmarks"


def _load_benchmark(name: str) -> ModuleType:
    """Load ``benchmarks/<name>.py`` as a module, with ``benchmarks/`` on ``sys.path`` as when
    it runs as a script (so its ``import harness`` works)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.syspath_prepend(str(BENCH_DIR))
        if name == "harness":
            return importlib.import_module("harness")
        path = BENCH_DIR / f"{name}.py"
        spec = importlib.util.spec_from_file_location(f"_armbench_{name}", path)
        if spec is None or spec.loader is None:
            raise ImportError(path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module  # dataclasses look their module up while built
        spec.loader.exec_module(module)
        return module


@pytest.fixture(scope="module")
def harness() -> ModuleType:
    """``benchmarks/harness.py``."""
    return _load_benchmark("harness")


@pytest.fixture(scope="module")
def bench() -> Iterator[ModuleType]:
    """``benchmarks/env_throughput.py`` loaded as a module (``benchmarks/`` is not a package)."""
    module = _load_benchmark("env_throughput")
    try:
        yield module
    finally:
        sys.modules.pop(module.__name__, None)


class FakeClock:
    """A clock that only moves when a timed call says how long it took."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now

    def call(self, seconds: float, work: float, log: list[str], name: str) -> Callable[[], float]:
        """A callable that logs ``name``, advances the clock by ``seconds`` and returns ``work``."""

        def fn() -> float:
            log.append(name)
            self.now += seconds
            return work

        return fn


def test_harness_runs_warmups_then_round_robin_rounds(harness: ModuleType) -> None:
    clock, log = FakeClock(), []
    calls = {n: clock.call(1.0, 1.0, log, n) for n in ("a", "b", "c")}
    measured = harness.measure(calls, "s", repeats=3, warmup=2, clock=clock, cpu_clock=clock)
    assert log == ["a", "a", "b", "b", "c", "c", *(["a", "b", "c"] * 3)]
    assert [m.name for m in measured] == ["a", "b", "c"]
    assert all(m.repeats == 3 and m.warmup_s == 2.0 for m in measured)


def test_harness_rates_best_median_and_ratio(harness: ModuleType) -> None:
    clock = FakeClock()

    def timed(durations: list[float]) -> Callable[[], float]:
        """Each call takes the next duration [s] and does 8 units of work."""
        it = iter(durations)

        def fn() -> float:
            clock.now += next(it)
            return 8.0

        return fn

    calls = {"a": timed([1.0, 2.0, 4.0, 1.0]), "b": timed([1.0, 2.0, 8.0, 4.0])}  # warm-up first
    a, b = harness.measure(calls, "steps/s", 3, warmup=1, clock=clock, cpu_clock=clock)
    assert a.samples == (4.0, 2.0, 8.0) and a.wall_s == (2.0, 4.0, 1.0) and a.warmup_s == 1.0
    assert (a.best, a.median, b.best) == (8.0, 4.0, 4.0)  # rates: the largest is the best
    assert harness.ratio(a, b) == 2.0 and harness.ratio(b, a) == 0.5
    [secs] = harness.measure({"x": timed([3.0, 1.0, 2.0])}, "s", 3, warmup=0, clock=clock)
    assert secs.samples == (3.0, 1.0, 2.0) and secs.best == 1.0  # times: the shortest
    with pytest.raises(ValueError, match=r"cannot divide 'a' \[steps/s\] by 'x' \[s\]"):
        harness.ratio(a, secs)


def test_harness_targets_pass_miss_skip(harness: ModuleType) -> None:
    Target = harness.Target
    assert Target("r >= 2", 2.0, 2.0).status == "PASS"
    assert Target("r >= 2", 1.99, 2.0).status == "MISS"
    assert Target("r >= 2", math.nan, 2.0).status == "MISS"
    assert Target("r >= 2", None, 2.0).status == "SKIP"
    assert Target("r >= 2", 3.0, 2.0, "3.0x").line() == "  [    PASS    ] r >= 2: 3.0x"
    assert Target("r", 13.1, 50.0, stretch=True).line().endswith("r: 13.1x, needs >= 50x")
    assert Target("r", None, 50.0).line().endswith("r: not measured, needs >= 50x")
    with pytest.raises(ValueError, match="minimum must be finite"):
        Target("r", 1.0, math.inf)


def test_harness_run_json_ratios_and_check(
    harness: ModuleType, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    clock, log = FakeClock(), []
    run = harness.Run("demo", {"repeats": 2})
    calls = {"fast": clock.call(1.0, 10.0, log, "f"), "anchor": clock.call(2.0, 10.0, log, "a")}
    run.add(harness.measure(calls, "steps/s", 2, clock=clock, cpu_clock=clock))
    assert run.ratio("fast", "anchor") == 2.0
    with pytest.raises(harness.MissingAnchorError, match=r"'nope'.*not measured in this run"):
        run.ratio("fast", "nope")
    with pytest.raises(ValueError, match="'fast' is already in this run"):
        run.add([run.measurements["fast"]])
    run.targets += [
        harness.Target("fast >= 3x anchor", 2.0, 3.0, stretch=True),
        harness.Target("fast >= 1x anchor", 2.0, 1.0),
    ]
    assert run.finish(check=True) == 0  # a missed stretch target never fails --check
    run.targets.append(harness.Target("no NaN in JSON", math.nan, 1.0))
    out = tmp_path / "run.json"
    assert run.finish(str(out), check=False) == 0
    assert run.finish(check=True) == 1
    assert "--check: 1 target(s) missed" in capsys.readouterr().out
    data = json.loads(out.read_text())
    assert data["ratios"] == {"fast / anchor": 2.0}
    assert data["measurements"]["anchor"]["samples"] == [5.0, 5.0]
    assert data["measurements"]["fast"]["best"] == 10.0
    assert [t["status"] for t in data["targets"]] == ["MISS", "PASS", "MISS"]
    assert data["targets"][2]["value"] is None  # NaN is written as null
    assert {"python", "numpy", "numba", "torch", "cpu", "cpu_count"} <= set(data["environment"])


def test_harness_rejects_bad_input(harness: ModuleType) -> None:
    with pytest.raises(ValueError, match="repeats must be an int >= 1, got 0"):
        harness.measure({"a": lambda: 1.0}, "s", repeats=0)
    with pytest.raises(ValueError, match="warmup must be an int >= 0, got True"):
        harness.measure({"a": lambda: 1.0}, "s", repeats=1, warmup=True)
    with pytest.raises(ValueError, match="needs >= 1 sample"):
        harness.Measurement("a", "s", (), (), ())
    with pytest.raises(ValueError, match="every row needs 2 cells"):
        harness.format_table(["a", "b"], [["1"]])
    parser = harness.add_common_args(argparse.ArgumentParser(), repeats=3, seconds=1.0)
    assert parser.parse_args([]).repeats == 3 and parser.parse_args([]).json is None
    for bad in (["--repeats", "0"], ["--seconds", "nan"], ["--repeats", "1.5"]):
        with pytest.raises(SystemExit):
            parser.parse_args(bad)


def test_harness_docstring_examples(harness: ModuleType) -> None:
    import doctest

    result = doctest.testmod(harness)
    assert result.attempted > 0 and result.failed == 0


def test_harness_rate_entries_return_their_work(harness: ModuleType) -> None:
    with pytest.raises(TypeError, match="'a' must return the work it did for 'steps/s', not None"):
        harness.measure({"a": lambda: None}, "steps/s", repeats=1, warmup=0)


def test_harness_table_aligns_columns(harness: ModuleType) -> None:
    assert harness.format_table(["a", "b"], [], left=2) == "| a | b |\n|---|---|"
    text = harness.format_table(["arm", "ms"], [["bhadra", "1.5"], ["k", "12.25"]])
    assert text.splitlines() == [
        "| arm    |    ms |",
        "|--------|------:|",
        "| bhadra |   1.5 |",
        "| k      | 12.25 |",
    ]


def test_main_runs_and_names_the_anchors(
    bench: ModuleType, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out_json = tmp_path / "bench.json"
    argv = ["--seconds", "0.05", "--sizes", "64", "--curve", "1,4", "--json", str(out_json)]
    rc = bench.main(argv)
    out = capsys.readouterr().out
    assert rc == 0
    for name in ("armbench/TwoLinkArm-v0", "Pendulum-v1", "Acrobot-v1", "SyncVectorEnv(16)"):
        assert name in out
    assert "ArmVectorEnv N=64" in out
    assert "kernel only" in out
    assert "SKIP" in out  # the N=4096 targets need N=4096
    data = json.loads(out_json.read_text())
    ms = data["measurements"]
    vector = {"SyncVectorEnv(16)", "ArmVectorEnv N=64", "kernel only: sim.step(), N=64"}
    threads = bench.usable_threads()
    curve = {f"curve N={n} {k}" for n in (1, 4) for k in ("serial", f"{threads} threads")}
    assert set(ms) == {
        *("armbench/TwoLinkArm-v0", "Pendulum-v1", "Acrobot-v1", "curve N=1 default"),
        *vector,
        *curve,
    }
    assert "3. scaling curve" in out and "N=1: the default path is" in out
    assert "bit-identical with the serial kernel" in out and ": yes" in out
    assert "4. cost of one env-step" in out and "host load average" in out
    assert data["environment"]["bit_identical"] is True
    assert all(ms[n]["best"] > 0 and ms[n]["unit"] == "env-steps/s" for n in vector)
    assert "ArmVectorEnv N=64 / SyncVectorEnv(16)" in data["ratios"]
    assert [t["status"] for t in data["targets"]][1:] == ["SKIP", "SKIP"]


def test_sizes_are_validated(bench: ModuleType) -> None:
    assert bench.parse_sizes("4096,1024,1024") == [1024, 4096]
    with pytest.raises(SystemExit):
        bench.main(["--sizes", "0"])


def test_train_throughput_benchmark_runs(capsys: pytest.CaptureFixture[str]) -> None:
    mod = _load_benchmark("train_throughput")
    args = ["--steps-ppo", "256", "--steps-sac", "64", "--n-envs", "2"]
    small = ["--breakdown-steps", "32", "--learning-starts", "16", "--batch-size", "16"]
    assert mod.main([*args, *small]) == 0
    out = capsys.readouterr().out
    assert "ppo: native vector env" in out and "sac: native vector env" in out
    rows = [ln for ln in out.splitlines() if ln.startswith("| n_envs")]
    assert len(rows) == 4
    for row in rows:  # env + gradient steps + rest = the whole run
        shares = [float(c.strip().rstrip("%")) for c in row.split("|")[4:7]]
        assert sum(shares) == pytest.approx(100.0, abs=2.0) and min(shares) >= 0.0


def test_design_time_benchmark_runs(capsys: pytest.CaptureFixture[str]) -> None:
    mod = _load_benchmark("design_time")
    assert mod.main(["--repeats", "1"]) == 0
    out = capsys.readouterr().out
    assert "anchor control.lqr" in out and "PSM sweep, 1e5 frequencies" in out


def test_eval_suite_benchmark_runs(capsys: pytest.CaptureFixture[str]) -> None:
    # a smoke test: it runs and prints its table. Whether the suite fits its wall-time budget
    # (exit status 1 and "OVER BUDGET" otherwise) depends on the machine's load, so it is the
    # benchmark's verdict to read, not a unit test's assertion
    module = _load_benchmark("eval_suite")
    rc = module.main(["--suite", "quick", "--seeds", "1", "--controllers", "pd", "--jobs", "1"])
    out = capsys.readouterr().out
    assert rc == (1 if "OVER BUDGET" in out else 0)
    assert "suite quick:" in out and "wall time" in out and "(budget 60 s)" in out
    assert "controller-steps/s" in out and "ratio evaluator / anchor" in out
    assert "in the same rounds:" in out and "(per round: " in out
    cpu = re.search(r"CPU time \(the suite's processes, median of the rounds\): ([0-9.]+) s", out)
    assert cpu is not None and float(cpu.group(1)) > 0.0  # the child's CPU seconds were counted


def test_eval_suite_checks_out_the_revision_it_is_compared_against() -> None:
    module = _load_benchmark("eval_suite")
    with module.worktree("HEAD") as root:
        assert (root / "armbench" / "__init__.py").is_file()
    assert not root.exists()  # removed afterwards
    with pytest.raises(ValueError, match="cannot check it out"), module.worktree("no-such-ref"):
        pass


def test_monte_carlo_benchmark_runs(capsys: pytest.CaptureFixture[str]) -> None:
    module = _load_benchmark("monte_carlo")
    assert module.main(["--seeds", "2", "--jobs", "1"]) == 0
    out = capsys.readouterr().out
    assert "2 seeds x 8 controllers" in out and "ratio Monte Carlo / anchor" in out
    for name in module.CLASSICAL:
        assert f"| {name}" in out  # every controller's compute time
