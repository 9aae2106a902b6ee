"""CLI conventions and the "Benchmark your own controller" examples, run as a user runs them."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from armbench.cli import main

ROOT = Path(__file__).resolve().parents[1]
ARMBENCH = [sys.executable, "-c", "import sys; from armbench.cli import main; sys.exit(main())"]


def run(args: list[str], cwd: Path = ROOT, env: dict[str, str] | None = None) -> Any:
    return subprocess.run(
        [*ARMBENCH, *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, **(env or {})},
    )


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    import armbench

    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.strip() == f"armbench {armbench.__version__}"


def test_output_into_a_closed_pipe_ends_quietly() -> None:
    """``armbench controllers | head -1``: no BrokenPipe traceback, exit 0 (its header line)."""
    cmd = " ".join(f"'{a}'" for a in ARMBENCH) + " controllers | head -n 1"
    out = subprocess.run(
        ["bash", "-o", "pipefail", "-c", cmd], cwd=ROOT, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    assert "Traceback" not in out.stderr and "BrokenPipe" not in out.stderr
    assert out.stdout.startswith("name ")  # the header line


def test_internal_errors_are_not_usage_errors(monkeypatch: pytest.MonkeyPatch) -> None:
    """A bug (TypeError deep inside) keeps its traceback; bad input is exit 2."""
    import armbench.cli as cli

    def broken(args: object) -> int:
        raise TypeError("an internal bug")

    monkeypatch.setattr(cli, "_cmd_envs", broken)
    with pytest.raises(TypeError, match="an internal bug"):
        cli.main(["envs"])
    assert main(["evaluate", "--scenarios", "khan-quintic", "--controllers", "lqrr"]) == 2


def test_controllers_lists_names_kinds_sources_and_tasks(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["controllers", "--json"]) == 0
    entries = {e["name"]: e for e in json.loads(capsys.readouterr().out)}
    assert entries["lqr"]["kind"] == "classical" and entries["lqr"]["source"] == "armbench"
    assert entries["marques-hinf"]["tasks"] == ["marques-stable", "marques-inverted"]
    assert entries["sac-khan-tracking"]["kind"] == "agent"
    assert entries["sac-khan-tracking"]["tasks"] == ["khan-tracking"]


def test_hyperparameter_file_path_for_rl_zoo3(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["agents", "hyperparams", "sac"]) == 0
    path = Path(capsys.readouterr().out.strip())
    assert path.is_file() and "armbench/KhanTracking-v0" in path.read_text()


def test_example_a_pd_class_from_the_cli_and_from_python(tmp_path: Path) -> None:
    """examples/pd_controller.py: by module:attr (run in its folder) and by file path."""
    out = run(
        [
            "evaluate", "--scenarios", "khan-quintic", "--seeds", "1", "--jobs", "1",
            "--controllers", "my-pd=pd_controller:JointPD,lqr", "--no-progress", "--no-figures",
            "--out", str(tmp_path / "a"),
        ],
        cwd=ROOT / "examples",
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "| my-pd |" in (tmp_path / "a" / "report.md").read_text()
    sys.path.insert(0, str(ROOT / "examples"))
    try:
        from pd_controller import JointPD

        from armbench.evaluate import evaluate

        result = evaluate(
            scenarios=["khan-quintic"],
            controllers=[("my-pd", JointPD), "examples/pd_controller.py:make"],
            seeds=1,
            jobs=1,
            out_dir=tmp_path / "b",
            figures=False,
        )
    finally:
        sys.path.remove(str(ROOT / "examples"))
    by = {
        r["controller"]: r["value"]
        for r in result.rows
        if r["metric"] == "success"  # both are the same law with the same gains
    }
    assert by == {"my-pd": 1.0, "pd_controller.py:make": 1.0}
    cli_rows = json.loads((tmp_path / "a" / "results.json").read_text())
    cli_cost = next(
        r["value"] for r in cli_rows if r["controller"] == "my-pd" and r["metric"] == "cost"
    )
    py_cost = next(
        r["value"] for r in result.rows if r["controller"] == "my-pd" and r["metric"] == "cost"
    )
    assert cli_cost == py_cost


def test_example_b_plain_sb3_ppo_is_imported_and_evaluated(tmp_path: Path) -> None:
    sys.path.insert(0, str(ROOT / "examples"))
    try:
        from sb3_ppo import train
    finally:
        sys.path.remove(str(ROOT / "examples"))
    agent = train(timesteps=1024, out=tmp_path / "ppo")
    meta = json.loads((agent / "agent.json").read_text())
    assert meta["import_check"]["max_abs_diff_of_half_range"] <= 1e-6
    out = run(
        ["evaluate", "--scenarios", "khan-quintic", "--seeds", "1", "--jobs", "1",
         "--controllers", f"my-ppo={agent}", "--no-progress", "--no-figures",
         "--out", str(tmp_path / "r")]
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "| my-ppo |" in (tmp_path / "r" / "report.md").read_text()


def test_example_d_a_plugin_package_appears_without_code_in_armbench(tmp_path: Path) -> None:
    """pip-installs examples/plugin (its own pyproject.toml and entry point) into a target
    folder on the test's path; its controller is listed, is among the defaults, runs by name
    on workers and equals the same design made directly."""
    target = tmp_path / "site"
    pip = [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target)]
    try:
        import setuptools  # noqa: F401

        pip.append("--no-build-isolation")  # offline: build with this environment's setuptools
    except ImportError:
        pass
    installed = subprocess.run(
        [*pip, str(ROOT / "examples" / "plugin")], capture_output=True, text=True, timeout=600
    )
    assert installed.returncode == 0, installed.stderr
    env = {"PYTHONPATH": os.pathsep.join([str(target), os.environ.get("PYTHONPATH", "")])}
    listing = run(["controllers", "--json"], env=env)
    assert listing.returncode == 0, listing.stderr
    entry = next(e for e in json.loads(listing.stdout) if e["name"] == "example-lqr-soft")
    assert entry["kind"] == "plugin"
    assert entry["source"].startswith("armbench-example-plugin 0.2.0")
    assert entry["tasks"] == ["marques-stable", "marques-inverted"]
    out = run(
        ["evaluate", "--scenarios", "marques-steps-stable/1V", "--seeds", "1", "--jobs", "2",
         "--controllers", "example-lqr-soft,lqr", "--no-progress", "--no-figures",
         "--out", str(tmp_path / "r"),
         "--format", "json"],
        env=env,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert {r["controller"] for r in json.loads(out.stdout)} == {"example-lqr-soft", "lqr"}
    # by name, it equals the same design made directly
    code = (
        "import json, sys\n"
        "from armbench.evaluate import evaluate\n"
        "from armbench_example_plugin import make_soft_lqr\n"
        "from armbench.evaluate.run.controllers import default_controllers\n"
        "assert 'example-lqr-soft' in [c.name for c in default_controllers()]\n"
        "kw = dict(scenarios=['marques-steps-stable/1V'], seeds=1, jobs=1, figures=False)\n"
        f"a = evaluate(controllers=['example-lqr-soft'], out_dir={str(tmp_path / 'n')!r}, **kw)\n"
        f"b = evaluate(controllers=[('example-lqr-soft', make_soft_lqr)], "
        f"out_dir={str(tmp_path / 'f')!r}, **kw)\n"
        "strip = lambda rows: [(r['metric'], r['joint'], str(r['value'])) for r in rows]\n"
        "sys.exit(0 if strip(a.rows) == strip(b.rows) else 1)\n"
    )
    same = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=600,
        env={**os.environ, **env},
    )  # fmt: skip
    assert same.returncode == 0, same.stderr[-2000:]


def test_psm_input_is_checked(capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 10, finding 9 (and the --n-omega bound of finding 2)."""
    base = ["analyze", "psm", "--plant", "1/1,1", "--controller=-0.1,2/1,3"]
    assert main([*base, "--n-omega", "50"]) == 0
    capsys.readouterr()
    cases = [
        (["analyze", "psm", "--plant", "1,,2/1,2,3", "--controller", "1/1"], "empty entry"),
        (["analyze", "psm", "--plant", "1,0,0/1,1", "--controller", "1/1"], "improper"),
        (["analyze", "psm", "--plant", "1/0,1", "--controller", "1/1"], "leading denominator"),
        ([*base, "--n-omega", "20000000"], "above the limit of 1000000"),
    ]
    for args, message in cases:
        assert main(args) == 2
        assert message in capsys.readouterr().err
