"""numba's cache of the kernels lives in a per-user folder keyed by the kernels' sources, never
inside the package (issues 12 and 30)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from numba.core import config

import armbench
import armbench.envs.kernels  # registers the locator
from armbench.envs import jit_cache
from armbench.envs.jit_cache import (
    KERNEL_SOURCES,
    KernelCacheLocator,
    kernel_cache_dir,
    source_digest,
)


def fake_sources(root: Path) -> Path:
    root.mkdir(parents=True)
    for i, name in enumerate(KERNEL_SOURCES):
        (root / name).write_text(f"def f(): return {i}\n")
    return root


def test_an_edit_of_any_kernel_source_is_a_new_cache_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(config, "CACHE_DIR", "")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    root = fake_sources(tmp_path / "envs")
    folders = {kernel_cache_dir(source_digest(root))}
    for name in KERNEL_SOURCES:  # params.py too: the kernels freeze its constants
        (root / name).write_text((root / name).read_text() + "# edited\n")
        folders.add(kernel_cache_dir(source_digest(root)))
    assert len(folders) == 1 + len(KERNEL_SOURCES)
    assert all(f.parent == tmp_path / "cache" / "armbench" / "numba" for f in folders)
    # numba's own NUMBA_CACHE_DIR is respected, with the same key
    monkeypatch.setattr(config, "CACHE_DIR", str(tmp_path / "numba"))
    digest = source_digest(root)
    assert kernel_cache_dir(digest) == tmp_path / "numba" / f"armbench-kernels-{digest[:16]}"


def test_an_unwritable_cache_home_falls_back_to_the_temporary_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    if os.geteuid() == 0:
        blocked = tmp_path / "a-file"  # root writes anywhere: a file is no folder for it
        blocked.write_text("")
    else:
        blocked = tmp_path / "ro"
        blocked.mkdir(mode=0o500)
    monkeypatch.setattr(config, "CACHE_DIR", "")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocked))
    folder = kernel_cache_dir("f" * 64)
    assert not folder.is_relative_to(blocked) and folder.name == "kernels-" + "f" * 16


def test_the_locator_answers_only_for_the_kernel_files() -> None:
    envs = Path(armbench.envs.kernels.__file__).resolve().parent
    py_func = lambda: None  # noqa: E731 (any function: the locator reads its line number)
    assert KernelCacheLocator.from_function(py_func, str(envs / "core.py")) is None
    assert KernelCacheLocator.from_function(py_func, __file__) is None
    located = KernelCacheLocator.from_function(py_func, str(envs / "stepper.py"))
    assert located is not None
    assert Path(located.get_cache_path()) == kernel_cache_dir()
    assert not Path(located.get_cache_path()).is_relative_to(Path(armbench.__file__).parent)
    impl = next(
        getattr(jit_cache.caching, n)
        for n in ("CacheImpl", "_CacheImpl")
        if hasattr(jit_cache.caching, n)
    )
    assert impl._locator_classes[0] is KernelCacheLocator


def _package_files(root: Path) -> dict[str, int]:
    return {str(p.relative_to(root)): p.stat().st_mtime_ns for p in root.rglob("*") if p.is_file()}


def test_importing_and_compiling_writes_nothing_inside_the_package(tmp_path: Path) -> None:
    """A fresh process (Python's own bytecode writing off, ``-B``: that is the interpreter's,
    not armbench's) imports armbench, makes an env and compiles a kernel: the package's files
    are unchanged and the compiled kernel is in the per-user folder."""
    package = Path(armbench.__file__).resolve().parent
    before = _package_files(package)
    code = textwrap.dedent(
        """
        import gymnasium as gym
        import numpy as np
        import armbench
        from armbench.envs import kernels
        from armbench.envs.jit_cache import kernel_cache_dir
        gym.make("armbench/BhadraUpright-v1")
        kernels.normal(np.uint64(7), np.uint64(0))  # compiled and cached
        print(kernel_cache_dir())
        """
    )
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path / "cache")
    out = subprocess.run(
        [sys.executable, "-B", "-c", code], env=env, capture_output=True, text=True, check=True
    )
    folder = Path(out.stdout.strip().splitlines()[-1])
    assert folder.is_relative_to(tmp_path / "cache" / "armbench" / "numba")
    assert any(folder.glob("kernels.normal-*.nbi")), sorted(folder.iterdir())
    assert _package_files(package) == before
