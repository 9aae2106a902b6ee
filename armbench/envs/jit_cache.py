"""Where numba caches the compiled kernels: a per-user folder keyed by the kernels' sources.

numba's ``cache=True`` keys a cached function on its own file only, but the kernels of
:mod:`armbench.envs.kernels` are inlined into :mod:`armbench.envs.stepper`, both into the
closed loops of :mod:`armbench.envs.loop`, and all of them freeze the layout constants of
:mod:`armbench.envs.params` into their machine code: an edit of one file would leave the
others' cached code stale. So the cache of these files lives in a folder named by a SHA-256
over all of them (:func:`kernel_cache_dir`): a changed source is a new folder, and nothing is
ever deleted or written inside the installed package (a read-only install works, and a
packager finds no files it did not ship).

The folder is ``$NUMBA_CACHE_DIR/armbench-kernels-<digest>`` when the user set numba's
``NUMBA_CACHE_DIR``, else ``$XDG_CACHE_HOME/armbench/numba/kernels-<digest>`` (default
``~/.cache``), else, when that cannot be written, one under the system's temporary folder (and
as a last resort a fresh temporary folder of the process).
:class:`KernelCacheLocator` points numba there; it is registered in front of numba's own
locators (:func:`register`) and answers only for the kernel files, so every other function of
the process keeps numba's own rules.
"""

from __future__ import annotations

import functools
import hashlib
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from numba.core import caching, config

#: the files whose compiled functions depend on each other's source
KERNEL_SOURCES = ("kernels.py", "stepper.py", "loop.py", "params.py")
#: the folder of those files
ENVS_DIR = Path(__file__).resolve().parent


def source_digest(directory: Path = ENVS_DIR, sources: Sequence[str] = KERNEL_SOURCES) -> str:
    """SHA-256 over the named source files of ``directory``, in order (names included)."""
    digest = hashlib.sha256()
    for name in sources:
        digest.update(name.encode() + b"\0" + (directory / name).read_bytes() + b"\0")
    return digest.hexdigest()


def _writable(path: Path) -> bool:
    try:
        path.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
    except OSError:
        return False
    return True


@functools.cache
def installed_digest() -> str:
    """:func:`source_digest` of the installed kernel sources (read once per process)."""
    return source_digest()


def kernel_cache_dir(digest: str | None = None) -> Path:
    """The folder numba caches the kernels in (see the module's docstring); ``digest``: the
    kernels' :func:`source_digest` (default: :func:`installed_digest`). Created on first use;
    decided once per digest, ``NUMBA_CACHE_DIR`` and cache home (numba asks for every kernel).
    """
    numba_dir = str(getattr(config, "CACHE_DIR", "") or "")  # NUMBA_CACHE_DIR
    home = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return _cache_dir((digest or installed_digest())[:16], numba_dir, home)


@functools.cache
def _cache_dir(key: str, numba_dir: str, home: str) -> Path:
    if numba_dir:
        return Path(numba_dir) / f"armbench-kernels-{key}"
    wanted = Path(home) / "armbench" / "numba" / f"kernels-{key}"
    if _writable(wanted):
        return wanted
    user = os.getuid() if hasattr(os, "getuid") else os.getpid()
    return Path(tempfile.gettempdir()) / f"armbench-{user}" / f"kernels-{key}"


@functools.cache
def _process_dir() -> str:
    """A temporary folder of this process: the last resort for the kernels' cache."""
    return tempfile.mkdtemp(prefix="armbench-kernels-")


def is_kernel_source(py_file: str) -> bool:
    """Whether ``py_file`` is one of the kernel files of this installation."""
    path = Path(py_file).resolve()
    return path.parent == ENVS_DIR and path.name in KERNEL_SOURCES


class KernelCacheLocator(caching._SourceFileBackedLocatorMixin, caching._CacheLocator):
    """numba's cache locator for the kernel files: :func:`kernel_cache_dir`."""

    def __init__(self, py_func: Any, py_file: str) -> None:
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        self._cache_path = str(kernel_cache_dir())

    def get_cache_path(self) -> str:
        """The folder of the cached kernels."""
        return self._cache_path

    @classmethod
    def from_function(cls, py_func: Any, py_file: str) -> KernelCacheLocator | None:
        """A locator for a function of a kernel file (None for any other file: numba's own
        locators decide). When :func:`kernel_cache_dir` cannot be written, one temporary
        folder of this process: never numba's in-tree ``__pycache__`` of the package."""
        if not is_kernel_source(py_file):
            return None
        locator: KernelCacheLocator | None = super().from_function(py_func, py_file)
        if locator is None:
            locator = cls(py_func, py_file)
            locator._cache_path = _process_dir()
        return locator


def register() -> None:
    """Put :class:`KernelCacheLocator` in front of numba's locators (once per process).

    numba asks its locators in order and takes the first that answers; this one answers only
    for the kernel files, so the other functions of the process are cached as before. numba
    < 0.60 names the class that holds the list ``_CacheImpl``."""
    impl = next(getattr(caching, n) for n in ("CacheImpl", "_CacheImpl") if hasattr(caching, n))
    classes = impl._locator_classes
    if KernelCacheLocator not in classes:
        classes.insert(0, KernelCacheLocator)
