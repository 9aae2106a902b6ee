"""The files of a submission bundle: the manifest, bounded and safe reading, zip archives.

A bundle is data: reading one opens regular files inside it and parses JSON and CSV; it never
unpickles or imports anything, follows no symlink and reads no path outside the bundle. A zip
is unpacked member by member into a temporary folder after the same checks (no absolute or
``..`` names, no links, bounded sizes and counts: zip-slip and zip-bomb safe).
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
import zipfile
from pathlib import Path, PurePosixPath
from typing import Any

#: Schema of a bundle (``bundle.json`` and ``manifest.json``).
SCHEMA = "armbench-bundle-2"  # 2: unit files name their controller, scenario and task
MANIFEST = "manifest.json"
#: Limits checked before reading: one file, the whole bundle, the number of files [bytes].
MAX_FILE_BYTES = 256 << 20
MAX_TOTAL_BYTES = 2 << 30
MAX_FILES = 100_000
#: Limit of a JSON or CSV file that is parsed (unit files, bundle.json, results.csv) [bytes].
MAX_PARSED_BYTES = 128 << 20


class BundleError(ValueError):
    """A bundle cannot be made or read (the message names the problem and the fix)."""


class BundleTamperedError(BundleError):
    """A bundle's file does not match its manifest, or the bundle is inconsistent.

    Attributes
    ----------
    path : str
        The file (relative to the bundle) that failed.
    """

    def __init__(self, path: str, problem: str) -> None:
        super().__init__(
            f"bundle refused: {path}: {problem}; the bundle was changed after it was made "
            "(make it again with `armbench submit`)"
        )
        self.path = path


def sha256_file(path: Path) -> str:
    """Hex SHA-256 of a file, read in blocks."""
    h = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _files_digest(files: dict[str, str]) -> str:
    return hashlib.sha256(json.dumps(files, sort_keys=True).encode()).hexdigest()


def safe_relpath(name: str) -> str:
    """``name`` as a relative POSIX path inside a bundle, or :class:`BundleTamperedError`
    (absolute paths, ``..``, backslashes, drive letters, empty parts)."""
    pure = PurePosixPath(name)
    if (
        not name
        or "\\" in name
        or pure.is_absolute()
        or any(part in ("", ".", "..") for part in name.split("/"))
        or ":" in pure.parts[0]
    ):
        raise BundleTamperedError(name or "(empty name)", "a path that leaves the bundle")
    return name


def list_files(root: Path) -> dict[str, int]:
    """Every file under ``root`` (relative POSIX path -> size), refusing links and special
    files and checking the limits before anything is read."""
    out: dict[str, int] = {}
    total = 0
    for dirpath, dirnames, filenames in os.walk(root, followlinks=False):
        base = Path(dirpath)
        for name in [*dirnames, *filenames]:
            path = base / name
            rel = path.relative_to(root).as_posix()
            info = os.lstat(path)
            if stat.S_ISLNK(info.st_mode):
                raise BundleTamperedError(rel, "a symbolic link (a bundle holds regular files)")
            if stat.S_ISDIR(info.st_mode):
                continue
            if not stat.S_ISREG(info.st_mode):
                raise BundleTamperedError(rel, "not a regular file")
            if info.st_size > MAX_FILE_BYTES:
                raise BundleTamperedError(rel, f"larger than {MAX_FILE_BYTES} bytes")
            total += info.st_size
            out[rel] = info.st_size
            if len(out) > MAX_FILES or total > MAX_TOTAL_BYTES:
                raise BundleError(
                    f"bundle {root} holds more than {MAX_FILES} files or {MAX_TOTAL_BYTES} "
                    "bytes; a bundle is a results folder, not a data set"
                )
    return out


def write_manifest(root: Path) -> dict[str, Any]:
    """Write ``manifest.json``: the schema, the SHA-256 of every other file, and the SHA-256
    of that listing (so an edit of the manifest alone is caught)."""
    files = {rel: sha256_file(root / rel) for rel in sorted(list_files(root)) if rel != MANIFEST}
    manifest = {"schema": SCHEMA, "files": files, "files_sha256": _files_digest(files)}
    (root / MANIFEST).write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    return manifest


def read_json(root: Path, rel: str, limit: int = MAX_PARSED_BYTES) -> Any:
    """Parse the JSON file ``rel`` of a bundle (size-bounded; plain JSON only)."""
    path = root / safe_relpath(rel)
    try:
        info = os.lstat(path)
    except FileNotFoundError:
        raise BundleTamperedError(rel, "missing") from None
    if not stat.S_ISREG(info.st_mode):
        raise BundleTamperedError(rel, "not a regular file")
    if info.st_size > limit:
        raise BundleTamperedError(rel, f"larger than {limit} bytes")
    try:
        return json.loads(path.read_bytes())
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise BundleTamperedError(rel, f"not valid JSON ({exc})") from None


def check_manifest(root: Path) -> dict[str, str]:
    """Check every file of the bundle against ``manifest.json`` (before anything else is
    parsed); the listing (relative path -> SHA-256).

    Raises
    ------
    BundleTamperedError
        A file missing, added, changed, or the manifest edited (the message names the file).
    """
    on_disk = list_files(root)
    if MANIFEST not in on_disk:
        raise BundleError(f"{root} has no {MANIFEST}: not an armbench bundle (armbench submit)")
    manifest = read_json(root, MANIFEST, limit=64 << 20)
    if not isinstance(manifest, dict):
        raise BundleTamperedError(MANIFEST, "not a JSON object")
    if manifest.get("schema") != SCHEMA:
        raise BundleError(
            f"{root}/{MANIFEST} has schema {manifest.get('schema')!r}, this armbench reads "
            f"{SCHEMA!r}; verify it with the armbench that made it"
        )
    files = manifest.get("files")
    if not isinstance(files, dict) or not all(
        isinstance(k, str) and isinstance(v, str) for k, v in files.items()
    ):
        raise BundleTamperedError(MANIFEST, "its file listing is not a mapping of path to hash")
    if _files_digest(files) != manifest.get("files_sha256"):
        raise BundleTamperedError(MANIFEST, "edited (its listing does not match its checksum)")
    for rel in files:
        safe_relpath(rel)
    extra = sorted(set(on_disk) - set(files) - {MANIFEST})
    if extra:
        raise BundleTamperedError(extra[0], "not listed in the manifest")
    for rel, digest in sorted(files.items()):
        if rel not in on_disk:
            raise BundleTamperedError(rel, "listed in the manifest but missing")
        if sha256_file(root / rel) != digest:
            raise BundleTamperedError(rel, "does not match its SHA-256 in the manifest")
    return dict(files)


#: Compression methods of :func:`write_zip`: ``deflate`` (every unzip tool reads it) and
#: ``lzma`` (about a fifth smaller on a bundle's rows; Python's :mod:`zipfile` and 7-Zip read
#: it, Info-ZIP's ``unzip`` 6 does not).
ZIP_METHODS = {"deflate": zipfile.ZIP_DEFLATED, "lzma": zipfile.ZIP_LZMA}


def write_zip(root: Path, archive: Path, method: str = "deflate") -> Path:
    """Pack the bundle folder ``root`` into ``archive`` (stored paths relative, sorted;
    ``method``: one of :data:`ZIP_METHODS`)."""
    if method not in ZIP_METHODS:
        raise BundleError(f"zip method {method!r} is none of {sorted(ZIP_METHODS)}")
    with zipfile.ZipFile(archive, "w", compression=ZIP_METHODS[method]) as zf:
        for rel in sorted(list_files(root)):
            zf.write(root / rel, rel)
    return archive


def unpack_zip(archive: Path, dest: Path) -> None:
    """Unpack a bundle zip into the empty folder ``dest`` after checking every member's name,
    type and size (no links, no names leaving ``dest``, bounded sizes and counts)."""
    try:
        zf = zipfile.ZipFile(archive)
    except (zipfile.BadZipFile, OSError) as exc:
        raise BundleError(f"{archive} is not a readable zip ({exc})") from None
    with zf:
        members = zf.infolist()
        if len(members) > MAX_FILES:
            raise BundleError(f"{archive} has more than {MAX_FILES} members")
        total = 0
        for info in members:
            rel = safe_relpath(info.filename.rstrip("/") if info.is_dir() else info.filename)
            mode = info.external_attr >> 16
            if stat.S_ISLNK(mode):
                raise BundleTamperedError(rel, "a symbolic link (a bundle holds regular files)")
            if info.is_dir():
                continue
            if info.file_size > MAX_FILE_BYTES:
                raise BundleTamperedError(rel, f"larger than {MAX_FILE_BYTES} bytes")
            total += info.file_size
            if total > MAX_TOTAL_BYTES:
                raise BundleError(f"{archive} unpacks to more than {MAX_TOTAL_BYTES} bytes")
            target = dest / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            with zf.open(info) as src:
                data = src.read(MAX_FILE_BYTES + 1)
            if len(data) > MAX_FILE_BYTES or len(data) != info.file_size:
                raise BundleTamperedError(rel, "its size differs from the zip's directory")
            try:
                fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
            except FileExistsError:
                raise BundleTamperedError(rel, "stored twice in the zip") from None
            with os.fdopen(fd, "wb") as out:
                out.write(data)
