"""The numba cache of the kernels is dropped when any kernel source changes (issue 12)."""

from __future__ import annotations

from pathlib import Path

import armbench.envs.kernels  # importing it purges the package's stale cache
from armbench.envs.jit_cache import KERNEL_SOURCES, STAMP_NAME, purge_stale, source_digest


def fake_package(root: Path) -> Path:
    (root / "__pycache__").mkdir(parents=True)
    (root / "kernels.py").write_text("def f(): return 1\n")
    (root / "stepper.py").write_text("def g(): return 2\n")
    (root / "loop.py").write_text("def h(): return 4\n")
    return root


def cached(root: Path) -> list[str]:
    for name in ("kernels.f-1.py311.nbi", "kernels.f-1.py311.1.nbc", "stepper.g-1.py311.nbi"):
        (root / "__pycache__" / name).write_bytes(b"x")
    (root / "__pycache__" / "other.h-1.py311.nbi").write_bytes(b"x")  # not a kernel file
    return sorted(p.name for p in (root / "__pycache__").iterdir())


def test_a_changed_kernel_source_drops_the_cache_of_every_kernel_file(tmp_path: Path) -> None:
    root = fake_package(tmp_path / "envs")
    cached(root)
    assert len(purge_stale(root)) == 3  # no stamp yet: the cache cannot be trusted
    stamp = root / "__pycache__" / STAMP_NAME
    assert stamp.read_text().strip() == source_digest(root)
    cached(root)
    assert purge_stale(root) == []  # unchanged sources: the cache is kept
    (root / "kernels.py").write_text("def f(): return 3\n")  # an edit of kernels.py alone ...
    removed = sorted(p.name for p in purge_stale(root))
    assert removed == [  # ... drops stepper.py's cache too (it inlines the kernels)
        "kernels.f-1.py311.1.nbc",
        "kernels.f-1.py311.nbi",
        "stepper.g-1.py311.nbi",
    ]
    assert (root / "__pycache__" / "other.h-1.py311.nbi").exists()
    assert purge_stale(tmp_path / "nowhere") == []  # no cache directory: nothing to do


def test_the_package_stamp_matches_its_sources() -> None:
    envs = Path(armbench.envs.kernels.__file__).resolve().parent
    stamp = envs / "__pycache__" / STAMP_NAME
    assert KERNEL_SOURCES == ("kernels.py", "stepper.py", "loop.py")
    assert stamp.read_text().strip() == source_digest(envs)
