"""The safe on-disk format of a trained agent (no pickle, no code execution on load).

An agent directory holds:

* ``agent.json`` — plain JSON: algorithm, task and env id, observation names, action repeat,
  the actor network as a list of layers, the observation normalisation (mean, variance, clip)
  frozen from training, and the model card's metadata;
* ``weights.npz`` — the actor's weight matrices (``numpy.load(allow_pickle=False)``);
* ``manifest.json`` — SHA-256 of both files; loading refuses a file whose hash differs.

SB3's own ``model.zip`` (which unpickles objects) and ``vecnormalize.pkl`` stay next to it for
resuming training with SB3, but :func:`armbench.agents.load` never opens them.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import re
import stat
import tokenize
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

FORMAT_VERSION = 1
FILES = ("agent.json", "weights.npz")
#: Size limit of ``agent.json`` and ``manifest.json`` [bytes], checked before reading.
MAX_JSON_BYTES = 1 << 20
#: Nesting limit of the JSON files, checked before parsing.
MAX_JSON_DEPTH = 32
#: Size limit of ``weights.npz`` [bytes], checked before hashing or opening it.
MAX_WEIGHTS_BYTES = 64 << 20
#: Limit of the weights of one linear layer (``out * in``).
MAX_ARRAY_ELEMENTS = 1 << 22
#: Limit of the members of ``weights.npz``.
MAX_ARCHIVE_MEMBERS = 256
#: Limit of the magnitude of one actor weight (trained actors stay far below it).
MAX_ABS_WEIGHT = 1e6
#: Limit of a ``.npy`` header [bytes].
NPY_HEADER_MAX = 10_000
#: An agent's ``u_max`` (the scale of its actions) lies within this factor, either way, of its
#: task's actuator limit (``TaskConfig.action_limit``); an agent of a task armbench does not
#: know has ``0 < u_max <= MAX_ABS_SCALE``.
U_MAX_RATIO = 100.0
#: Limit of any scale of an agent file (``u_max`` of an unknown task, normalisation ``mean``
#: and ``var``, ``hardtanh`` bounds).
MAX_ABS_SCALE = 1e6
#: Limit of ``rate_step`` (a normalised input lies in [-1, 1]: a larger step is meaningless).
MAX_RATE_STEP = 2.0
#: Limit of ``obs_normalization.clip`` (SB3's default is 10).
MAX_OBS_CLIP = 1e4
#: Range of ``obs_normalization.epsilon`` (SB3's default is 1e-8).
OBS_EPSILON_RANGE = (1e-12, 1.0)


#: the key of ``agent.json`` that makes an agent residual (:mod:`armbench.agents.residual`)
RESIDUAL_KEY = "residual"
#: a residual agent's base: a controller's registry name
RESIDUAL_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]{0,99}$")


class AgentFileError(ValueError):
    """An agent directory is missing, corrupt, truncated or does not match its manifest."""


@dataclass(frozen=True)
class Layer:
    """One actor layer: ``linear`` (weights ``w`` (out, in), bias ``b``) or an activation."""

    kind: str
    w: npt.NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 0)))
    b: npt.NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    low: float = -1.0
    high: float = 1.0


def sha256(path: Path) -> str:
    """Hex SHA-256 of a file."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def export_actor_layers(module: Any) -> list[Layer]:
    """Layers of a torch ``nn.Sequential``/``nn.Linear`` actor, in evaluation order."""
    import torch.nn as nn

    layers: list[Layer] = []
    mods = list(module) if isinstance(module, nn.Sequential) else [module]
    for m in mods:
        if isinstance(m, nn.Sequential):
            layers += export_actor_layers(m)
        elif isinstance(m, nn.Linear):
            layers.append(
                Layer(
                    "linear",
                    m.weight.detach().double().cpu().numpy(),
                    m.bias.detach().double().cpu().numpy(),
                )
            )
        elif isinstance(m, nn.Tanh):
            layers.append(Layer("tanh"))
        elif isinstance(m, nn.ReLU):
            layers.append(Layer("relu"))
        elif isinstance(m, nn.Hardtanh):
            layers.append(Layer("hardtanh", low=float(m.min_val), high=float(m.max_val)))
        elif isinstance(m, nn.Identity | nn.Flatten):
            continue
        else:
            raise TypeError(f"cannot export actor layer {type(m).__name__}")
    return layers


def write_agent(directory: Path, meta: dict[str, Any], layers: list[Layer]) -> Path:
    """Write ``agent.json``, ``weights.npz`` and ``manifest.json`` into ``directory``."""
    directory.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, npt.NDArray[np.float64]] = {}
    spec = []
    for i, layer in enumerate(layers):
        entry: dict[str, Any] = {"kind": layer.kind}
        if layer.kind == "linear":
            arrays[f"w{i}"], arrays[f"b{i}"] = layer.w, layer.b
            entry["shape"] = list(layer.w.shape)
        if layer.kind == "hardtanh":
            entry.update(low=layer.low, high=layer.high)
        spec.append(entry)
    np.savez(directory / "weights.npz", allow_pickle=False, **arrays)
    doc = {"format_version": FORMAT_VERSION, **meta, "layers": spec}
    (directory / "agent.json").write_text(json.dumps(doc, indent=2, sort_keys=True))
    manifest = {name: sha256(directory / name) for name in FILES}
    (directory / "manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=True))
    return directory


def read_agent(directory: Path) -> tuple[dict[str, Any], list[Layer]]:
    """Read and verify an agent directory: file kinds, sizes, hashes, format, layers and their
    chaining.

    Raises
    ------
    AgentFileError
        For every malformed directory: a missing file, a file that is not a regular file inside
        the directory (a FIFO, a device, a symlink leading out of it), a file above its size
        limit (:data:`MAX_JSON_BYTES`, :data:`MAX_WEIGHTS_BYTES`), JSON nested deeper than
        :data:`MAX_JSON_DEPTH` or not of the documented schema, a hash that differs from
        ``manifest.json``, an unreadable archive, an array above :data:`MAX_ARRAY_ELEMENTS` or
        of another shape or dtype than its layer states, layers that do not chain, an
        observation normalisation or ``u_max`` of the wrong length or out of its range,
        non-finite numbers or negative variances. Every file is read once, with its size
        limit, and parsed from what was hashed.
    """
    if not directory.is_dir():
        raise AgentFileError(f"agent directory {directory} does not exist")
    manifest = parse_json(directory / "manifest.json", read_bounded(directory, "manifest.json"))
    if not isinstance(manifest, dict):
        raise AgentFileError(f"{directory}/manifest.json must be a JSON object of file -> hash")
    data = {}
    for name in FILES:
        data[name] = read_bounded(directory, name)
        if manifest.get(name) != hashlib.sha256(data[name]).hexdigest():
            raise AgentFileError(
                f"{directory / name}: SHA-256 does not match manifest.json (corrupt, truncated "
                "or modified file); re-export the agent or restore the file"
            )
    return _parse_agent(directory, data["agent.json"], data["weights.npz"])


def read_verified(directory: Path) -> tuple[dict[str, Any], list[Layer]]:
    """Read an agent directory without its manifest check (see :func:`read_agent`)."""
    return _parse_agent(
        directory, read_bounded(directory, "agent.json"), read_bounded(directory, "weights.npz")
    )


def _limit(name: str) -> int:
    return MAX_WEIGHTS_BYTES if name == "weights.npz" else MAX_JSON_BYTES


def read_bounded(directory: Path, name: str) -> bytes:
    """The bytes of ``directory/name``, which must be a regular file inside ``directory`` (a
    symlink may point within it), read with its size limit; never blocks on a FIFO.

    Raises
    ------
    AgentFileError
        Missing, not a regular file, outside the directory, above the limit, or unreadable.
    """
    path = directory / name
    limit = _limit(name)
    try:
        real = path.resolve(strict=True)
    except (OSError, RuntimeError):  # missing, a dangling or looping symlink
        raise AgentFileError(f"{directory}: {name} is missing") from None
    if not real.is_relative_to(directory.resolve()):
        raise AgentFileError(
            f"{path} is a symlink to {real}, outside the agent directory; an agent's files "
            "are regular files inside it: copy the file in"
        )
    try:
        fd = os.open(real, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as e:
        raise AgentFileError(f"{path}: missing or unreadable ({e.strerror})") from e
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise AgentFileError(
                f"{path} is not a regular file (a FIFO, device or directory); an agent's files "
                "are regular files: re-export the agent"
            )
        if info.st_size > limit:
            _too_big(path, info.st_size, limit)
        with os.fdopen(fd, "rb", closefd=False) as f:
            data = f.read(info.st_size + 1)  # read(n) allocates n bytes: the size, not the limit
    except OSError as e:
        raise AgentFileError(f"{path}: unreadable ({e.strerror})") from e
    finally:
        os.close(fd)
    if len(data) != info.st_size:
        raise AgentFileError(f"{path} changed while it was read; load the agent again")
    return data


def _too_big(path: Path, size: int, limit: int) -> None:
    raise AgentFileError(
        f"{path} is {size} bytes, above the limit of {limit} bytes for this file; it is "
        "not an armbench agent (or a corrupt one): re-export the agent"
    )


def _parse_agent(
    directory: Path, meta_bytes: bytes, weights: bytes
) -> tuple[dict[str, Any], list[Layer]]:
    meta = parse_json(directory / "agent.json", meta_bytes)
    if not isinstance(meta, dict):
        raise AgentFileError(f"{directory}/agent.json must be a JSON object")
    version = meta.get("format_version")
    if type(version) is not int or version != FORMAT_VERSION:
        raise AgentFileError(
            f"{directory}: unsupported agent format {version!r} (this armbench reads "
            f"format_version {FORMAT_VERSION})"
        )
    try:
        specs = layer_specs(meta)
        check_metadata(meta, specs)
        arrays = read_weights(io.BytesIO(weights), specs)
    except AgentFileError as e:
        raise AgentFileError(f"{directory}: {e}") from e
    layers = []
    for i, spec in enumerate(specs):
        kind = spec["kind"]
        if kind == "linear":
            layers.append(Layer("linear", arrays[f"w{i}"], arrays[f"b{i}"]))
        elif kind == "hardtanh":
            layers.append(Layer(kind, low=float(spec["low"]), high=float(spec["high"])))
        else:
            layers.append(Layer(kind))
    return meta, layers


def json_depth_exceeds(text: str, limit: int) -> bool:
    """True if the JSON text nests arrays/objects deeper than ``limit`` (strings skipped)."""
    depth = 0
    in_string = escaped = False
    for ch in text:
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        elif ch in "[{":
            depth += 1
            if depth > limit:
                return True
        elif ch in "]}":
            depth -= 1
    return False


def read_json(path: Path) -> Any:
    """Parse a JSON file of an agent directory (:func:`read_bounded`, :func:`parse_json`)."""
    return parse_json(path, read_bounded(path.parent, path.name))


def parse_json(path: Path, data: bytes) -> Any:
    """Parse JSON bytes read from ``path`` after checking their nesting depth
    (``AgentFileError``)."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise AgentFileError(f"{path}: missing or unreadable ({e})") from e
    if json_depth_exceeds(text, MAX_JSON_DEPTH):
        raise AgentFileError(
            f"{path} nests JSON deeper than {MAX_JSON_DEPTH} levels; an agent file never does "
            "(corrupt or hostile file): re-export the agent"
        )
    try:
        return json.loads(text)
    except (ValueError, RecursionError) as e:  # JSONDecodeError is a ValueError
        raise AgentFileError(f"{path}: not valid JSON ({e})") from e


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def layer_specs(meta: dict[str, Any]) -> list[dict[str, Any]]:
    """The checked ``layers`` entries of ``agent.json`` (kinds, shapes, chaining)."""
    specs = meta.get("layers")
    if not isinstance(specs, list) or not specs or not all(isinstance(e, dict) for e in specs):
        raise AgentFileError("'layers' must be a non-empty list of layer objects")
    width: int | None = None
    for i, entry in enumerate(specs):
        kind = entry.get("kind")
        if kind == "linear":
            shape = entry.get("shape")
            if not (
                isinstance(shape, list)
                and len(shape) == 2
                and all(type(d) is int and d > 0 for d in shape)
            ):
                raise AgentFileError(
                    f"layer {i}: 'shape' must be [out, in] (two integers > 0), got {shape!r}"
                )
            if shape[0] * shape[1] > MAX_ARRAY_ELEMENTS:
                raise AgentFileError(
                    f"layer {i}: shape {shape} exceeds {MAX_ARRAY_ELEMENTS} weights per layer"
                )
            if width is not None and shape[1] != width:
                raise AgentFileError(
                    f"layer {i} takes {shape[1]} inputs but the layer before gives {width}: "
                    "the layers do not chain"
                )
            width = shape[0]
        elif kind == "hardtanh":
            low, high = entry.get("low"), entry.get("high")
            if not (
                _is_number(low)
                and _is_number(high)
                and -MAX_ABS_SCALE <= low < high <= MAX_ABS_SCALE
            ):
                raise AgentFileError(
                    f"layer {i}: hardtanh needs numbers -{MAX_ABS_SCALE:g} <= low < high <= "
                    f"{MAX_ABS_SCALE:g}, got {low!r}, {high!r}"
                )
        elif kind not in ("tanh", "relu"):
            raise AgentFileError(
                f"unknown layer kind {kind!r} in layer {i} (linear, tanh, relu, hardtanh)"
            )
    if width is None:
        raise AgentFileError("the actor has no linear layer")
    return specs


def _linear_shapes(specs: list[dict[str, Any]]) -> list[list[int]]:
    return [e["shape"] for e in specs if e["kind"] == "linear"]


def check_metadata(meta: dict[str, Any], specs: list[dict[str, Any]]) -> None:
    """Check the fields a policy reads against the layers (``AgentFileError``)."""
    shapes = _linear_shapes(specs)
    n_in, n_out = shapes[0][1], shapes[-1][0]
    names = meta.get("obs_names")
    if not isinstance(names, list) or not all(isinstance(x, str) for x in names):
        raise AgentFileError(f"'obs_names' must be a list of str, got {names!r}")
    if len(names) != n_in:
        raise AgentFileError(
            f"'obs_names' has {len(names)} entries but the first layer takes {n_in} inputs"
        )
    low, high = u_max_range(meta.get("task"), n_out)
    _number_list(
        meta.get("u_max"),
        "u_max",
        n_out,
        f"between {_fmt(low)} and {_fmt(high)} per entry ({_u_max_basis(meta.get('task'), n_out)})",
        lambda a: bool(np.all((a >= low) & (a <= high))),
    )
    if meta.get("squash") not in ("tanh", "clip"):
        raise AgentFileError(f"'squash' must be 'tanh' or 'clip', got {meta.get('squash')!r}")
    repeat = meta.get("action_repeat", 1)
    if type(repeat) is not int or repeat < 1:
        raise AgentFileError(f"'action_repeat' must be an integer >= 1, got {repeat!r}")
    if "name" in meta and not isinstance(meta["name"], str):
        raise AgentFileError(f"'name' must be a str, got {meta['name']!r}")
    _check_action_mode(meta, names, n_out, repeat)
    _check_residual(meta)
    norm = meta.get("obs_normalization")
    if norm is None:
        return
    if not isinstance(norm, dict):
        raise AgentFileError(f"'obs_normalization' must be an object or null, got {norm!r}")
    big = MAX_ABS_SCALE
    _number_list(
        norm.get("mean"),
        "obs_normalization.mean",
        n_in,
        f"within [-{big:g}, {big:g}]",
        lambda a: bool(np.all(np.abs(a) <= big)),
    )
    _number_list(
        norm.get("var"),
        "obs_normalization.var",
        n_in,
        f"within [0, {big * big:g}]",
        lambda a: bool(np.all((a >= 0) & (a <= big * big))),
    )
    bounds = {"epsilon": OBS_EPSILON_RANGE, "clip": (1e-6, MAX_OBS_CLIP)}
    for key, (lo, hi) in bounds.items():
        value: Any = norm.get(key)
        if not (_is_number(value) and math.isfinite(value) and lo <= value <= hi):
            raise AgentFileError(
                f"'obs_normalization.{key}' must be a number within [{lo:g}, {hi:g}], got {value!r}"
            )


def _check_residual(meta: dict[str, Any]) -> None:
    """Check the ``residual`` entry of an agent file, if it has one
    (:mod:`armbench.agents.residual`)."""
    rec = meta.get(RESIDUAL_KEY)
    if rec is None:
        return
    if not isinstance(rec, dict):
        raise AgentFileError(f"'{RESIDUAL_KEY}' must be an object, got {rec!r}")
    base = rec.get("base")
    if not isinstance(base, str) or not RESIDUAL_NAME.match(base):
        raise AgentFileError(
            f"'{RESIDUAL_KEY}.base' must be a controller's registry name, got {base!r}"
        )
    version = rec.get("base_version")
    if version is not None and not (isinstance(version, str) and len(version) <= 200):
        raise AgentFileError(
            f"'{RESIDUAL_KEY}.base_version' must be a str or null, got {version!r}"
        )
    fraction: Any = rec.get("fraction")
    if not (_is_number(fraction) and math.isfinite(fraction) and 0 < fraction <= 1):
        raise AgentFileError(
            f"'{RESIDUAL_KEY}.fraction' must be a number in (0, 1], got {fraction!r}"
        )
    if meta.get("action_mode", "input") != "input":
        raise AgentFileError("a residual agent's correction is an input: 'action_mode' 'input'")
    if meta.get("action_repeat", 1) != 1:
        raise AgentFileError(
            "a residual agent decides every control period, as its base acts: 'action_repeat' 1"
        )


def _fmt(values: npt.NDArray[np.float64]) -> str:
    return "[" + ", ".join(f"{x:.6g}" for x in values) + "]"


def _task_limits(task: Any, n: int) -> npt.NDArray[np.float64] | None:
    """The actuator limits of a task armbench knows, when it has ``n`` inputs."""
    from armbench.envs.tasks import TASKS

    if not isinstance(task, str) or task not in TASKS:
        return None
    limits = np.atleast_1d(np.asarray(TASKS[task].action_limit, dtype=np.float64))
    if limits.size == 1:
        limits = np.repeat(limits, n)
    return limits if limits.shape == (n,) else None


def _u_max_basis(task: Any, n: int) -> str:
    if _task_limits(task, n) is not None:
        return f"{U_MAX_RATIO:g} times either side of task {task!r}'s actuator limits"
    return f"task {task!r} is not an armbench task with {n} inputs: at most {MAX_ABS_SCALE:g}"


def u_max_range(task: Any, n: int) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The accepted ``u_max`` of an agent of ``task`` with ``n`` inputs: within
    :data:`U_MAX_RATIO` either way of the task's actuator limits (an agent's action scale is
    the limit it was trained with), or ``(0, MAX_ABS_SCALE]`` for a task armbench does not
    know. A scale of 1e300 would turn every action into ``inf`` in float32."""
    limits = _task_limits(task, n)
    if limits is None:
        return np.full(n, np.nextafter(0.0, 1.0)), np.full(n, MAX_ABS_SCALE)
    return limits / U_MAX_RATIO, limits * U_MAX_RATIO


#: the observation entries a rate agent adds, per joint: its previous input / u_max
RATE_INPUT_PREFIX = "u_prev"


def _check_action_mode(meta: dict[str, Any], names: list[str], n_out: int, repeat: int) -> None:
    """``action_mode`` ("input", the default, or "rate": :mod:`armbench.agents.rate`)."""
    mode = meta.get("action_mode", "input")
    if mode not in ("input", "rate"):
        raise AgentFileError(f"'action_mode' must be 'input' or 'rate', got {mode!r}")
    if mode == "input":
        return
    _number_list(
        meta.get("rate_step"),
        "rate_step",
        n_out,
        f"within (0, {MAX_RATE_STEP:g}]",
        lambda a: bool(np.all((a > 0) & (a <= MAX_RATE_STEP))),
    )
    tail = [f"{RATE_INPUT_PREFIX}{j + 1}" for j in range(n_out)]
    if names[-n_out:] != tail:
        raise AgentFileError(
            f"a rate agent's last observation entries must be {tail} (its previous input), "
            f"got {names[-n_out:]}"
        )
    if repeat != 1:
        raise AgentFileError(f"a rate agent decides every period: 'action_repeat' 1, got {repeat}")


def _number_list(
    value: Any, what: str, length: int, allowed: str, ok: Callable[[npt.NDArray[Any]], bool]
) -> None:
    if not isinstance(value, list) or not all(_is_number(v) for v in value):
        raise AgentFileError(f"'{what}' must be a list of {length} numbers, got {value!r}")
    if len(value) != length:
        raise AgentFileError(
            f"'{what}' has {len(value)} entries but the actor has {length} "
            f"{'outputs' if what == 'u_max' else 'inputs'}"
        )
    arr = np.asarray(value, dtype=np.float64)
    if not (np.all(np.isfinite(arr)) and ok(arr)):
        raise AgentFileError(f"'{what}' entries must be finite and {allowed}, got {value!r}")


def read_weights(
    path: Path | io.BytesIO, specs: list[dict[str, Any]]
) -> dict[str, npt.NDArray[np.float64]]:
    """Read only the arrays the layers name, each checked (size, header, shape) before reading."""
    wanted: dict[str, tuple[int, ...]] = {}
    for i, entry in enumerate(specs):
        if entry["kind"] == "linear":
            out, inp = entry["shape"]
            wanted[f"w{i}"], wanted[f"b{i}"] = (out, inp), (out,)
    try:
        with zipfile.ZipFile(path) as archive:
            infos = archive.infolist()
            if len(infos) > MAX_ARCHIVE_MEMBERS:
                raise AgentFileError(f"weights.npz has {len(infos)} members, not an actor")
            members = {info.filename: info for info in infos}
            arrays = {}
            for name, shape in wanted.items():
                info = members.get(f"{name}.npy")
                if info is None:
                    raise AgentFileError(f"weights.npz has no array {name!r} (a linear layer)")
                arrays[name] = _read_member(archive, info, shape)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, zlib.error) as e:
        raise AgentFileError(f"weights.npz cannot be read ({type(e).__name__}: {e})") from e
    except (ValueError, NotImplementedError) as e:  # bad .npy header, unsupported compression
        raise AgentFileError(f"weights.npz cannot be read ({type(e).__name__}: {e})") from e
    except (tokenize.TokenError, SyntaxError) as e:  # numpy tokenises and parses the header
        raise AgentFileError(f"weights.npz has a corrupt array header ({e})") from e
    return arrays


def _read_member(
    archive: zipfile.ZipFile, info: zipfile.ZipInfo, shape: tuple[int, ...]
) -> npt.NDArray[np.float64]:
    name = info.filename
    n = math.prod(shape)
    if info.file_size > n * 8 + NPY_HEADER_MAX:
        raise AgentFileError(
            f"{name} declares {info.file_size} bytes uncompressed, more than a {shape} float "
            "array needs"
        )
    with archive.open(info) as f:
        version = np.lib.format.read_magic(f)
        if version == (1, 0):
            header = np.lib.format.read_array_header_1_0(f, max_header_size=NPY_HEADER_MAX)
        elif version in ((2, 0), (3, 0)):
            header = np.lib.format.read_array_header_2_0(f, max_header_size=NPY_HEADER_MAX)
        else:
            raise AgentFileError(f"{name}: unsupported .npy version {version}")
        found, fortran, dtype = header
        if tuple(found) != shape:
            raise AgentFileError(f"{name} has shape {tuple(found)}, its layer needs {shape}")
        if dtype.kind != "f" or dtype.hasobject or dtype.itemsize > 8:
            raise AgentFileError(f"{name} has dtype {dtype}, a float array is needed")
        data = f.read(n * dtype.itemsize)
        if len(data) != n * dtype.itemsize:
            raise AgentFileError(f"{name} is truncated ({len(data)} of {n * dtype.itemsize} bytes)")
        if f.read(1):  # reading to the end also makes zipfile check the member's CRC-32
            raise AgentFileError(f"{name} has data after its {shape} array")
    arr = np.frombuffer(data, dtype=dtype).reshape(shape, order="F" if fortran else "C")
    out = np.array(arr, dtype=np.float64)
    if not np.all(np.isfinite(out)):
        raise AgentFileError(f"{name} holds non-finite weights (NaN/inf)")
    if out.size and float(np.max(np.abs(out))) > MAX_ABS_WEIGHT:
        raise AgentFileError(
            f"{name} holds a weight of magnitude {float(np.max(np.abs(out))):.3g}, above "
            f"{MAX_ABS_WEIGHT:g}: a trained actor never does (corrupt file)"
        )
    return out
