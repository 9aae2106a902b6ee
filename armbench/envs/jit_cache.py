"""numba's on-disk cache of the kernels, invalidated when any kernel source changes.

numba keys a cached function on the timestamp and size of the file it is defined in. The
kernels of :mod:`armbench.envs.kernels` are inlined into :mod:`armbench.envs.stepper`, and both
into the closed loops of :mod:`armbench.envs.loop`, so an edit of ``kernels.py`` alone would
leave the other files' cached machine code stale. At import
:func:`purge_stale` compares a SHA-256 of every kernel source with the stamp written next to
the cache (``__pycache__/armbench-kernels.sha256``) and, when they differ, deletes the cached
functions of those files (``*.nbi`` index and ``*.nbc`` code files) before numba can load them.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Sequence
from pathlib import Path

#: the files whose compiled functions depend on each other's source
KERNEL_SOURCES = ("kernels.py", "stepper.py", "loop.py")
STAMP_NAME = "armbench-kernels.sha256"


def source_digest(directory: Path, sources: Sequence[str] = KERNEL_SOURCES) -> str:
    """SHA-256 over the named source files of ``directory``, in order (names included)."""
    digest = hashlib.sha256()
    for name in sources:
        digest.update(name.encode() + b"\0" + (directory / name).read_bytes() + b"\0")
    return digest.hexdigest()


def purge_stale(directory: Path, sources: Sequence[str] = KERNEL_SOURCES) -> list[Path]:
    """Delete ``directory/__pycache__``'s numba cache of ``sources`` if any source changed.

    Returns the deleted files (empty when the stamp matches, or when the cache directory is
    absent or not writable: numba then caches elsewhere, keyed by its own rules).
    """
    cache = directory / "__pycache__"
    if not cache.is_dir() or not os.access(cache, os.W_OK):
        return []
    digest = source_digest(directory, sources)
    stamp = cache / STAMP_NAME
    if stamp.is_file() and stamp.read_text().strip() == digest:
        return []
    removed = []
    for stem in (Path(s).stem for s in sources):
        for path in sorted(cache.glob(f"{stem}.*.nb[ic]")):
            try:
                path.unlink()
            except FileNotFoundError:  # another process purged it first
                continue
            removed.append(path)
    tmp = cache / f"{STAMP_NAME}.{os.getpid()}.tmp"
    tmp.write_text(digest + "\n")
    os.replace(tmp, stamp)
    return removed
