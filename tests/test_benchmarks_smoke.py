"""Smoke test of ``benchmarks/env_throughput.py``: its ``main`` runs with tiny sizes."""

from __future__ import annotations

import importlib.util
import json
import sys
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "env_throughput.py"


def _load_benchmark(name: str) -> ModuleType:
    """Load ``benchmarks/<name>.py`` as a module."""
    path = SCRIPT.parent / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"_armbench_{name}", path)
    if spec is None or spec.loader is None:
        raise ImportError(path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def bench() -> Iterator[ModuleType]:
    """The benchmark script loaded as a module (``benchmarks/`` is not a package)."""
    spec = importlib.util.spec_from_file_location("_armbench_env_throughput", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while the class is built
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.modules.pop(spec.name, None)


def test_main_runs_and_names_the_anchors(
    bench: ModuleType, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out_json = tmp_path / "bench.json"
    rc = bench.main(["--seconds", "0.05", "--sizes", "64", "--json", str(out_json)])
    out = capsys.readouterr().out
    assert rc == 0
    for name in ("armbench/TwoLinkArm-v0", "Pendulum-v1", "Acrobot-v1", "SyncVectorEnv(16)"):
        assert name in out
    assert "ArmVectorEnv N=64" in out
    assert "kernel only" in out
    assert "SKIP" in out  # the N=4096 targets need N=4096
    data = json.loads(out_json.read_text())
    assert set(data["single"]) == {"armbench/TwoLinkArm-v0", "Pendulum-v1", "Acrobot-v1"}
    assert {"sync16", "native64", "kernel64"} <= set(data["vector"])
    assert all(m["best"] > 0 for m in data["vector"].values())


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
