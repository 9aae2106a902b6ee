"""Stored results that are checked before reuse, and one run at a time per results directory.

A stored unit is reused only when its definition's fingerprint matches *and* the unit passes
:func:`validate_unit`: the SHA-256 of its rows (written with them) matches (accidents), their
HMAC-SHA-256 under this user's secret key (:func:`results_key`, made on first use in
:func:`config_dir`) matches (edits: a unit edited and re-checksummed without the key, or
written by another user or machine, is recomputed), and the rows are
exactly the ones the unit's definition implies — one per controller x case x seed x metric x
joint, the right controller and scenario, real numbers, flags in {0, 1}, non-negative
quantities non-negative. A unit that fails is recomputed, and the report counts it.

Threat model: the key guards against anyone who cannot read the user's key file (another
user, a results folder copied from elsewhere, a script that edits rows and recomputes
:func:`rows_digest`). Code running as the user can read the key and forge a unit; a
submission's ``verify`` rests on re-execution, not on these checks.

:class:`ResultsLock` (:class:`armbench.files.DirectoryLock`) holds an OS file lock
(``fcntl.flock``) on ``OUT/.armbench.lock`` for the whole command (``evaluate`` and ``report``):
a second command into the same directory fails at once, naming the holder's PID and command.
"""

from __future__ import annotations

import base64
import binascii
import contextlib
import hashlib
import hmac
import json
import math
import os
import secrets
import tempfile
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from armbench.evaluate.spec.metrics import FLAG_METRICS, FRACTION_METRICS, NONNEGATIVE_METRICS
from armbench.files import DirectoryBusyError, DirectoryLock

RowKey = tuple[int | None, str, int | None]


def encode_value(value: float) -> float | str | None:
    """JSON encoding of a metric value: finite floats as numbers, ``nan`` as null, ``+-inf`` as
    the strings ``"inf"``/``"-inf"`` (strict JSON has no infinities)."""
    if math.isnan(value):
        return None
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return value


def decode_value(value: float | str | None) -> float:
    """Inverse of :func:`encode_value`."""
    if value is None:
        return math.nan
    return float(value)


def _canonical_rows(rows: Iterable[dict[str, Any]]) -> bytes:
    encoded = [{**r, "value": encode_value(float(r["value"]))} for r in rows]
    return json.dumps(encoded, sort_keys=True).encode()


def rows_digest(rows: Iterable[dict[str, Any]]) -> str:
    """SHA-256 of the rows as stored (JSON, sorted keys; non-finite values encoded): catches
    accidents (a truncated or bit-flipped file), not edits: anyone can recompute it."""
    return hashlib.sha256(_canonical_rows(rows)).hexdigest()


def rows_mac(rows: Iterable[dict[str, Any]], key: bytes | None = None) -> str:
    """HMAC-SHA-256 of the rows as stored under this user's results key (:func:`results_key`):
    a unit edited and re-checksummed by anyone without that key fails it and is recomputed."""
    return hmac.new(key or results_key(), _canonical_rows(rows), hashlib.sha256).hexdigest()


#: Environment variable naming the directory of armbench's per-user configuration (default
#: ``$XDG_CONFIG_HOME/armbench``, else ``~/.config/armbench``).
CONFIG_DIR_VAR = "ARMBENCH_CONFIG_DIR"
#: The file of the per-user results key, in that directory (32 random bytes, hex, mode 0600).
KEY_FILE = "results-key"


def config_dir() -> Path:
    """armbench's per-user configuration directory (see :data:`CONFIG_DIR_VAR`)."""
    explicit = os.environ.get(CONFIG_DIR_VAR)
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "armbench"


def results_key() -> bytes:
    """This user's secret key of the stored units, made on first use (32 random bytes in
    ``config_dir()/results-key``, mode 0600; two processes making it at once agree on one).

    Raises
    ------
    ResultsKeyError
        The key file cannot be made or read, or is not a key (the message names the file).
    """
    path = config_dir() / KEY_FILE
    cached = _KEY_CACHE.get(str(path))
    if cached is not None:
        return cached
    try:
        if not path.is_file():
            _make_key(path)
        with open(path, "rb") as f:
            text = f.read(1024).strip()
        key = bytes.fromhex(text.decode("ascii"))
    except (OSError, ValueError) as exc:
        raise ResultsKeyError(
            f"cannot use the results key {path} ({exc}); delete it to make a new one (stored "
            f"units are then recomputed once), or set {CONFIG_DIR_VAR} to a writable directory"
        ) from exc
    if len(key) < 16:
        raise ResultsKeyError(f"the results key {path} is too short; delete it to make a new one")
    _KEY_CACHE[str(path)] = key
    return key


_KEY_CACHE: dict[str, bytes] = {}


class ResultsKeyError(ValueError):
    """The per-user results key cannot be made or read."""


def _make_key(path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".results-key.")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(secrets.token_hex(32) + "\n")
        with contextlib.suppress(FileExistsError):  # another process made it first: theirs
            os.link(tmp, path)  # atomic, and never over another process's key
    finally:
        os.unlink(tmp)


def validate_rows(
    rows: Sequence[dict[str, Any]],
    controller: str,
    scenario: str,
    expected: set[RowKey] | None,
) -> str | None:
    """Why ``rows`` are not a valid unit result (None: they are).

    ``expected`` is the exact set of ``(seed, metric, joint)`` keys (None: not checked, e.g.
    for linear-analysis units, whose metrics depend on the loop).
    """
    keys = []
    for row in rows:
        if row.get("controller") != controller or row.get("scenario") != scenario:
            return f"a row of {row.get('controller')!r} on {row.get('scenario')!r}"
        value, metric = row.get("value"), row.get("metric")
        if isinstance(value, bool) or not isinstance(value, float | int):
            return f"{metric}: value {value!r} is not a real number"
        v = float(value)
        if metric in FLAG_METRICS and v not in (0.0, 1.0):
            return f"{metric} = {v} is not a 0/1 flag"
        if metric in NONNEGATIVE_METRICS and v < 0.0:
            return f"{metric} = {v} is negative"
        if metric in FRACTION_METRICS and v > 1.0:
            return f"{metric} = {v} is above 1"
        keys.append((row.get("seed"), str(metric), row.get("joint")))
    if expected is not None:
        if len(keys) != len(set(keys)):
            return "duplicate rows"
        if set(keys) != expected:
            missing, extra = len(expected - set(keys)), len(set(keys) - expected)
            return f"{missing} rows missing and {extra} unexpected"
    return None


#: Size limit of a unit file read back [bytes] (a unit of 10,000 seeds is a few MB).
MAX_UNIT_BYTES = 256 << 20


def read_unit_file(path: Path) -> dict[str, Any]:
    """The JSON object of the unit file ``path``, read with a size bound: the one reader of
    unit files (the runner checks what it reuses, the report what it draws).

    Raises
    ------
    ValueError
        Above :data:`MAX_UNIT_BYTES`, not JSON (also ``UnicodeDecodeError``) or not an object.
    RecursionError
        JSON nested deeper than Python's recursion limit.
    OSError
        The file cannot be read.
    """
    with open(path, "rb") as f:  # bounded: a unit file is far below the limit
        raw = f.read(MAX_UNIT_BYTES + 1)
    if len(raw) > MAX_UNIT_BYTES:
        raise ValueError(f"{path.name} is above {MAX_UNIT_BYTES} bytes")
    data = json.loads(raw)
    if not isinstance(data, dict):
        raise ValueError(f"{path.name} holds a JSON {type(data).__name__}, not a unit object")
    return data


def check_writable(directory: Path) -> None:
    """Create ``directory`` and check that a file can be written in it (a private probe file
    per call, so concurrent checks cannot disturb each other)."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=directory, prefix=".armbench-write-test-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ValueError(
            f"cannot write the results directory {directory} ({exc.strerror}); pass a "
            "writable --out DIR"
        ) from exc


ResultsBusyError = DirectoryBusyError
ResultsLock = DirectoryLock


#: How a stored trace's arrays are written: float64, little-endian, C order, base64.
TRACE_ENCODING = "float64-le-base64"
#: The arrays of a unit's trace: time [s], outputs, references, inputs, input limits.
TRACE_ARRAYS = ("t", "y", "r", "u", "u_max")


def _trace_digest(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = arrays[name]
        h.update(f"{name}:{list(a.shape)}:".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _float64_le(value: Any, name: str) -> np.ndarray:
    try:
        a = np.ascontiguousarray(value, dtype="<f8")
    except (TypeError, ValueError) as exc:
        raise ValueError(f"trace array {name!r} is not an array of numbers: {exc}") from None
    return a


def encode_trace(trace: dict[str, Any]) -> dict[str, Any]:
    """JSON form of a unit's trace (name -> array of numbers): each array's float64 bytes in
    base64 with its shape, and a SHA-256 over names, shapes and bytes (exact, and about 20x
    cheaper to write and read than JSON number lists; non-finite values survive)."""
    arrays = {k: _float64_le(v, k) for k, v in trace.items()}
    return {
        "encoding": TRACE_ENCODING,
        "sha256": _trace_digest(arrays),
        "arrays": {
            k: {"shape": list(a.shape), "data": base64.b64encode(a.tobytes()).decode("ascii")}
            for k, a in arrays.items()
        },
    }


def decode_trace(data: dict[str, Any]) -> dict[str, np.ndarray]:
    """Inverse of :func:`encode_trace`.

    Raises
    ------
    ValueError
        Not an encoded trace, a damaged array, or arrays that do not match their checksum.
    """
    if not isinstance(data, dict) or data.get("encoding") != TRACE_ENCODING:
        raise ValueError(f"not a trace written as {TRACE_ENCODING!r}")
    entries = data.get("arrays")
    if not isinstance(entries, dict):
        raise ValueError("a trace's arrays must be a mapping of name to array")
    missing = [name for name in TRACE_ARRAYS if name not in entries]
    if missing:
        raise ValueError(f"the trace lacks the arrays {missing}")
    arrays: dict[str, np.ndarray] = {}
    try:
        for name, entry in entries.items():
            if not isinstance(entry, dict) or not isinstance(entry.get("data"), str):
                raise ValueError(f"array {name!r} is not an encoded array")
            raw = base64.b64decode(entry["data"], validate=True)
            arrays[name] = (
                np.frombuffer(raw, dtype="<f8").reshape(entry["shape"]).astype(np.float64)
            )
    except (KeyError, TypeError, ValueError, binascii.Error) as exc:
        raise ValueError(f"a trace array is damaged: {exc}") from None
    if _trace_digest(arrays) != data.get("sha256"):
        raise ValueError("the trace does not match its checksum")
    return arrays
