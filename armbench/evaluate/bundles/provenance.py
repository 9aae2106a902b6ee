"""Where a set of results was computed: armbench, its dependencies, the machine.

A submission bundle (:mod:`armbench.evaluate.bundles.bundle`) carries :func:`provenance`;
:mod:`armbench.evaluate.bundles.verify` compares it with the verifying machine's
(:func:`differences`) to decide whether rows must agree bit for bit or within tolerances.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

import armbench

#: Distributions whose versions a bundle records (import name in brackets where it differs):
#: the numerics of a unit depend on each.
PACKAGES = (
    "numpy",
    "scipy",
    "numba",
    "torch",
    "stable-baselines3",
    "gymnasium",
    "control",
    "slycot",
)
#: The provenance keys that must agree for rows to be expected bit-identical (the CPU model,
#: the core count and the git commit are recorded but do not change the arithmetic: the
#: runner uses one BLAS thread and the source digest covers the code).
SAME_PLATFORM_KEYS = ("armbench_version", "source_digest", "python", "system", "machine")


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux, else :func:`platform.processor`)."""
    info = Path("/proc/cpuinfo")
    if info.is_file():
        for line in info.read_text(errors="replace").splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name":
                return value.strip()
    return platform.processor() or "unknown"


def git_commit() -> str | None:
    """The commit of the git checkout armbench is imported from (None: not a checkout, or
    no git)."""
    root = Path(armbench.__file__).resolve().parent.parent
    if not (root / ".git").exists():
        return None
    try:
        done = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
        )
    except (OSError, subprocess.TimeoutExpired):
        return None
    commit = done.stdout.strip()
    return commit if done.returncode == 0 and commit else None


def provenance() -> dict[str, Any]:
    """This process's armbench (version, source digest, git commit), the versions of
    :data:`PACKAGES` (None: not installed), Python, the platform, CPU model and core count."""
    from armbench.evaluate.run.runner import source_digest

    return {
        "armbench_version": armbench.__version__,
        "source_digest": source_digest(),
        "git_commit": git_commit(),
        "python": sys.version.split()[0],
        "packages": {name: _version(name) for name in PACKAGES},
        "platform": platform.platform(),
        "system": platform.system(),
        "machine": platform.machine(),
        "cpu_model": cpu_model(),
        "cpu_count": os.cpu_count(),
    }


def differences(recorded: dict[str, Any], here: dict[str, Any]) -> list[str]:
    """What differs between a recorded provenance and this machine's, as ``key: a != b``
    (the keys of :data:`SAME_PLATFORM_KEYS` and every package version); empty: the same
    platform and versions."""
    out = []
    for key in SAME_PLATFORM_KEYS:
        if recorded.get(key) != here.get(key):
            out.append(f"{key}: {recorded.get(key)!r} != {here.get(key)!r}")
    theirs, ours = recorded.get("packages") or {}, here.get("packages") or {}
    for name in sorted(set(theirs) | set(ours)):
        if theirs.get(name) != ours.get(name):
            out.append(f"{name}: {theirs.get(name)!r} != {ours.get(name)!r}")
    return out
