"""Fixtures of the agent tests."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def zoo_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``examples/rl_zoo3_run.sh`` (README example (c)), shortened: one rl_zoo3 training on the
    shipped hyperparameters, imported and evaluated. Returns the rl_zoo3 run folder."""
    pytest.importorskip("rl_zoo3", reason="pip install 'armbench[zoo]'")
    work = tmp_path_factory.mktemp("zoo")
    env = {
        **os.environ,
        "PATH": os.pathsep.join([str(Path(sys.executable).parent), os.environ["PATH"]]),
        "STEPS": "512",
        "LOGS": str(work / "logs"),
        "ZOO_ARGS": "--hyperparams n_envs:2 n_steps:128 batch_size:64",
    }
    script = ROOT / "examples" / "rl_zoo3_run.sh"
    out = subprocess.run(
        ["bash", str(script)], cwd=work, env=env, capture_output=True, text=True, timeout=900
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert "| zoo-ppo-khan |" in (work / "zoo-results" / "report.md").read_text()
    (run,) = (work / "logs").glob("ppo/armbench-KhanTracking-v0_*")
    return run
