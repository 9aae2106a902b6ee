"""File writing shared by every layer (results, reports, training runs)."""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path
from types import TracebackType


def unique_slug(name: str, used: set[str], fallback: str = "entry") -> str:
    """A file name for ``name``: its letters, digits and ``._-+`` (anything else ``_``), at
    most 60 characters (``fallback`` when none is left), made unique among ``used`` with a
    ``-2``, ``-3``... suffix; added to ``used``."""
    base = "".join(c if c.isalnum() or c in "._-+" else "_" for c in name)[:60] or fallback
    slug, n = base, 1
    while slug in used:
        n += 1
        slug = f"{base}-{n}"
    used.add(slug)
    return slug


def write_atomic(path: Path, text: str | bytes) -> None:
    """Write ``text`` (or bytes) to ``path`` via a temporary file in the same directory and a
    rename, so a reader never sees a partly written file."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb" if isinstance(text, bytes) else "w") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, 0o644)  # mkstemp creates 0600; results are ordinary readable files
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


class DirectoryBusyError(ValueError):
    """Another armbench command holds the directory (the message names it)."""


class DirectoryLock:
    """An exclusive OS lock (``fcntl.flock``) on ``DIR/.armbench.lock`` for a whole command.

    Every armbench command that writes into a results or training directory takes it before
    its first write and keeps it until its last (``evaluate``, ``report``, ``train``), so a
    second command into the same directory fails at once, naming the holder's PID and command.
    The lock belongs to the one open file description made here: worker processes forked
    meanwhile share it, and no other open or close of the file in this process releases it
    (``flock``, unlike ``fcntl``'s record locks).
    """

    NAME = ".armbench.lock"

    def __init__(self, directory: Path, command: str = "", what: str = "--out") -> None:
        self.path = Path(directory) / self.NAME
        self.command = command or " ".join(sys.argv)
        self.what = what
        self.fd: int | None = None

    def __enter__(self) -> DirectoryLock:
        import fcntl

        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 4096, 0).decode(errors="replace").strip()
            os.close(fd)
            raise DirectoryBusyError(
                f"{self.path.parent} is in use by another armbench command ({holder or 'unknown'}"
                f"); wait for it to finish or choose another {self.what}"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()}: {self.command}\n".encode(), 0)
        self.fd = fd
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self.fd is not None:
            os.ftruncate(self.fd, 0)
            os.close(self.fd)  # closing releases the lock
            self.fd = None


__all__ = ["DirectoryBusyError", "DirectoryLock", "write_atomic"]
