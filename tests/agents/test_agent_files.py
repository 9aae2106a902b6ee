"""Issue 10 item 8: every malformed agent directory is an ``AgentFileError`` at load time.

Each case copies a shipped agent into ``tmp_path``, damages it, and (where the damage is past
the hash check) rewrites ``manifest.json`` with the new hashes, as an attacker or a buggy
exporter would, so that the checks behind the manifest are the ones exercised.
"""

from __future__ import annotations

import io
import json
import shutil
import tracemalloc
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from armbench.agents import AgentFileError, load, pretrained_dir
from armbench.agents.artifact import MAX_JSON_BYTES, MAX_JSON_DEPTH, sha256

SHIPPED = "ppo-khan-tracking"  # 14 observations, layers 64x14, 64x64, 2x64, u_max (200, 200)


def copy_agent(tmp_path: Path, name: str = SHIPPED) -> Path:
    dst = tmp_path / name
    shutil.copytree(pretrained_dir() / name, dst)
    return dst


def rehash(agent: Path) -> None:
    manifest = {f: sha256(agent / f) for f in ("agent.json", "weights.npz")}
    (agent / "manifest.json").write_text(json.dumps(manifest))


def read_meta(agent: Path) -> dict[str, Any]:
    meta: dict[str, Any] = json.loads((agent / "agent.json").read_text())
    return meta


def write_meta(agent: Path, meta: Any) -> None:
    (agent / "agent.json").write_text(json.dumps(meta))
    rehash(agent)


def read_arrays(agent: Path) -> dict[str, np.ndarray]:
    with np.load(agent / "weights.npz", allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def write_arrays(agent: Path, arrays: dict[str, np.ndarray]) -> None:
    np.savez(agent / "weights.npz", allow_pickle=False, **arrays)
    rehash(agent)


def test_the_copied_agent_loads_and_acts(tmp_path: Path) -> None:
    agent = load(copy_agent(tmp_path))
    assert agent.actions(np.zeros((1, 14))).shape == (1, 2)


def test_deeply_nested_agent_json_is_refused_before_parsing(tmp_path: Path) -> None:
    # before: json.loads raised RecursionError (a traceback) at about 1000 levels
    agent = copy_agent(tmp_path)
    (agent / "agent.json").write_text("[" * 100_000 + "]" * 100_000)
    rehash(agent)
    with pytest.raises(AgentFileError, match=f"nests JSON deeper than {MAX_JSON_DEPTH}"):
        load(agent)


def test_nesting_inside_strings_is_not_depth(tmp_path: Path) -> None:
    agent = copy_agent(tmp_path)
    meta = read_meta(agent)
    meta["note"] = "[" * 1000 + '\\"{'
    write_meta(agent, meta)
    load(agent)


def test_oversized_agent_json_is_refused_before_reading(tmp_path: Path) -> None:
    agent = copy_agent(tmp_path)
    meta = read_meta(agent)
    meta["padding"] = "x" * MAX_JSON_BYTES
    write_meta(agent, meta)
    with pytest.raises(AgentFileError, match="above the limit of 1048576 bytes"):
        load(agent)


@pytest.mark.parametrize("where", [0.3, 0.6, -30])
def test_flipped_byte_in_weights_with_updated_manifest(tmp_path: Path, where: float) -> None:
    # before: zipfile.BadZipFile escaped (a flip in a member's data: "Bad CRC-32")
    agent = copy_agent(tmp_path)
    raw = bytearray((agent / "weights.npz").read_bytes())
    pos = int(where * len(raw)) if where > 0 else len(raw) + int(where)
    raw[pos] ^= 0xFF
    (agent / "weights.npz").write_bytes(bytes(raw))
    rehash(agent)
    with pytest.raises(AgentFileError, match=r"weights\.npz"):
        load(agent)


MetaEdit = Callable[[dict[str, Any]], Any]


def _set(key: str, value: Any) -> MetaEdit:
    def edit(meta: dict[str, Any]) -> dict[str, Any]:
        meta[key] = value
        return meta

    return edit


def _layer(i: int, **fields: Any) -> MetaEdit:
    def edit(meta: dict[str, Any]) -> dict[str, Any]:
        meta["layers"][i].update(fields)
        return meta

    return edit


def _norm(**fields: Any) -> MetaEdit:
    def edit(meta: dict[str, Any]) -> dict[str, Any]:
        meta["obs_normalization"].update(fields)
        return meta

    return edit


def _drop(key: str) -> MetaEdit:
    def edit(meta: dict[str, Any]) -> dict[str, Any]:
        del meta[key]
        return meta

    return edit


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda meta: [meta], "agent.json must be a JSON object"),
        (_set("format_version", "1"), "unsupported agent format '1'"),
        (_set("format_version", True), "unsupported agent format True"),
        (_drop("layers"), "'layers' must be a non-empty list"),
        (_set("layers", {"kind": "linear"}), "'layers' must be a non-empty list"),
        (_set("layers", [1, 2]), "'layers' must be a non-empty list"),
        (_set("layers", [{"kind": "tanh"}]), "no linear layer"),
        (_layer(1, kind="gelu"), "unknown layer kind 'gelu' in layer 1"),
        (_layer(1, kind=None), "unknown layer kind None"),
        (_layer(0, shape="64x14"), r"layer 0: 'shape' must be \[out, in\]"),
        (_layer(0, shape=[64, 14.0]), r"layer 0: 'shape' must be \[out, in\]"),
        (_layer(0, shape=[64, -14]), r"layer 0: 'shape' must be \[out, in\]"),
        (_layer(0, shape=[8000, 8000]), "exceeds 4194304 weights per layer"),
        (_layer(2, shape=[64, 32]), "layer 2 takes 32 inputs but the layer before gives 64"),
        (_layer(1, kind="hardtanh", low=1.0, high=-1.0), "hardtanh needs numbers -1e"),
        (_layer(1, kind="hardtanh", low=-1e300, high=1.0), r"<= low < high <= 1e\+06"),
        (_layer(1, kind="hardtanh", low="a", high=1.0), "hardtanh needs numbers"),
        (_drop("obs_names"), "'obs_names' must be a list of str"),
        (_set("obs_names", ["q1"] * 13), "'obs_names' has 13 entries but the first layer takes"),
        (_set("u_max", [200.0, 200.0, 200.0]), "'u_max' has 3 entries but the actor has 2"),
        (_set("u_max", "200"), "'u_max' must be a list of 2 numbers"),
        (_set("u_max", [200.0, float("nan")]), "'u_max' entries must be finite and between"),
        (_set("u_max", [200.0, 0.0]), "'u_max' entries must be finite and between"),
        # the crafted agent of issue 3 finding 1: every action would be inf in float32
        (_set("u_max", [1e300, 1e300]), r"between \[2, 2\] and \[20000, 20000\] per entry"),
        (_set("u_max", [200.0, 1.0]), r"100 times either side of task 'khan-tracking'"),
        (_set("squash", None), "'squash' must be 'tanh' or 'clip'"),
        (_set("action_repeat", 0), "'action_repeat' must be an integer >= 1"),
        (_set("action_repeat", "2"), "'action_repeat' must be an integer >= 1"),
        (_set("name", ["x"]), "'name' must be a str"),
        (_set("obs_normalization", [0.0]), "'obs_normalization' must be an object or null"),
        (_norm(mean=[0.0] * 13), "'obs_normalization.mean' has 13 entries but the actor has 14"),
        (_norm(var=[1.0] * 13 + [-1e-3]), r"'obs_normalization.var' .* within \[0, "),
        (_norm(var=[1.0] * 13 + [float("inf")]), "'obs_normalization.var' entries must be fin"),
        (_norm(mean=None), "'obs_normalization.mean' must be a list of 14 numbers"),
        (_norm(epsilon="small"), r"'obs_normalization.epsilon' must be a number within \[1e-12"),
        (_norm(epsilon=1e-300), r"'obs_normalization.epsilon' must be a number within"),
        (_norm(clip=-10.0), r"'obs_normalization.clip' must be a number within \[1e-06, 10000\]"),
        (_norm(clip=1e300), r"'obs_normalization.clip' must be a number within"),
        (_norm(mean=[1e300] * 14), r"'obs_normalization.mean' entries must be .* within"),
        (_norm(var=[1e300] * 14), r"'obs_normalization.var' entries must be .* within"),
        (_drop("obs_normalization"), None),  # absent = no normalisation: a valid agent
    ],
)
def test_malformed_agent_json_fields(tmp_path: Path, edit: MetaEdit, match: str | None) -> None:
    # before: KeyError / AttributeError / TypeError, or nothing until predict()
    agent = copy_agent(tmp_path)
    write_meta(agent, edit(read_meta(agent)))
    if match is None:
        load(agent).actions(np.zeros((1, 14)))
        return
    with pytest.raises(AgentFileError, match=match):
        load(agent)


def test_manifest_that_is_not_an_object(tmp_path: Path) -> None:
    agent = copy_agent(tmp_path)
    (agent / "manifest.json").write_text("[1, 2]")
    with pytest.raises(AgentFileError, match=r"manifest\.json must be a JSON object"):
        load(agent)


def test_agent_json_that_is_not_utf8(tmp_path: Path) -> None:
    agent = copy_agent(tmp_path)
    (agent / "agent.json").write_bytes(b"\xff\xfe{}")
    rehash(agent)
    with pytest.raises(AgentFileError, match="unreadable"):
        load(agent)


ArrayEdit = Callable[[dict[str, np.ndarray]], dict[str, np.ndarray]]


def _arr(name: str, value: Callable[[np.ndarray], np.ndarray]) -> ArrayEdit:
    def edit(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        arrays[name] = value(arrays[name])
        return arrays

    return edit


def _nan_at_0(a: np.ndarray) -> np.ndarray:
    a = a.copy()
    a.flat[0] = np.nan
    return a


def _huge_at_0(a: np.ndarray) -> np.ndarray:
    a = a.copy()
    a.flat[0] = 1e300
    return a


def _without(name: str) -> ArrayEdit:
    def edit(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        del arrays[name]
        return arrays

    return edit


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (_arr("w2", _nan_at_0), r"w2.npy holds non-finite weights"),
        (_arr("b4", lambda a: np.full_like(a, np.inf)), r"b4.npy holds non-finite weights"),
        (_arr("w0", _huge_at_0), r"w0.npy holds a weight of magnitude 1e\+300"),
        (_arr("w0", lambda a: a.T.copy()), r"w0.npy has shape \(14, 64\), its layer needs"),
        (_arr("b0", lambda a: a[:10]), r"b0.npy has shape \(10,\), its layer needs \(64,\)"),
        (_arr("w4", lambda a: a.astype(np.int64)), r"w4.npy has dtype int64"),
        (_arr("w4", lambda a: a.astype(complex)), r"w4.npy has dtype complex128"),
        (_arr("w4", lambda a: a.astype(object)), r"weights.npz cannot be read"),
        (_without("b2"), r"weights.npz has no array 'b2'"),
    ],
)
def test_malformed_weights(tmp_path: Path, edit: ArrayEdit, match: str) -> None:
    agent = copy_agent(tmp_path)
    arrays = edit(read_arrays(agent))
    if any(a.dtype == object for a in arrays.values()):
        # np.savez refuses object arrays without pickle; write the pickled member by hand
        with zipfile.ZipFile(agent / "weights.npz", "w") as zf:
            for k, a in arrays.items():
                buf = io.BytesIO()
                np.lib.format.write_array(buf, a, allow_pickle=True)
                zf.writestr(f"{k}.npy", buf.getvalue())
        rehash(agent)
    else:
        write_arrays(agent, arrays)
    with pytest.raises(AgentFileError, match=match):
        load(agent)


def write_padded_arrays(agent: Path, member: str, padding: int) -> None:
    """Rewrite ``weights.npz`` with ``padding`` zero bytes after ``member``'s array (hashes
    updated, so only the reader's own checks can refuse it)."""
    arrays = read_arrays(agent)
    with zipfile.ZipFile(agent / "weights.npz", "w") as zf:
        for k, a in arrays.items():
            buf = io.BytesIO()
            np.lib.format.write_array(buf, a)
            zf.writestr(f"{k}.npy", buf.getvalue() + (b"\0" * padding if k == member else b""))
    rehash(agent)


def test_member_declaring_more_bytes_than_its_array_is_refused(tmp_path: Path) -> None:
    agent = copy_agent(tmp_path)
    write_padded_arrays(agent, "w0", 50_000)
    with pytest.raises(AgentFileError, match=r"w0.npy declares 57\d+ bytes uncompressed"):
        load(agent)


def test_data_after_the_array_is_refused(tmp_path: Path) -> None:
    agent = copy_agent(tmp_path)
    write_padded_arrays(agent, "b0", 8)
    with pytest.raises(AgentFileError, match=r"b0.npy has data after its \(64,\) array"):
        load(agent)


def test_unused_huge_compressed_member_is_never_read(tmp_path: Path) -> None:
    # before: np.load read every member: a 124 KB file with an unused compressed 8000 x 8000
    # float64 array cost +550 MB at load
    agent = copy_agent(tmp_path)
    archive = zipfile.ZipFile(agent / "weights.npz", "a", compression=zipfile.ZIP_DEFLATED)
    with archive, archive.open("junk.npy", "w", force_zip64=True) as f:
        header = {"descr": "<f8", "fortran_order": False, "shape": (8000, 8000)}
        np.lib.format.write_array_header_1_0(f, header)
        chunk = b"\0" * (8 << 20)
        for _ in range(8000 * 8000 * 8 // len(chunk)):
            f.write(chunk)
    rehash(agent)
    assert (agent / "weights.npz").stat().st_size < 1_000_000
    tracemalloc.start()
    try:
        load(agent)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 20 << 20, f"loading allocated {peak / 2**20:.0f} MB"


# --------------------------------------------------------------------------- property tests
FILES = ("agent.json", "weights.npz")


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    which=st.sampled_from(FILES),
    flips=st.lists(
        st.tuples(st.floats(0.0, 1.0, exclude_max=True), st.integers(1, 255)),
        min_size=1,
        max_size=4,
    ),
    truncate=st.one_of(st.none(), st.floats(0.0, 1.0)),
)
# found by hypothesis in CI: a flipped byte in an .npy header that numpy's parser tokenises
@example(which="weights.npz", flips=[(0.00390625, 123)], truncate=None)
def test_random_byte_corruption_is_an_agent_file_error(
    tmp_path_factory: pytest.TempPathFactory,
    which: str,
    flips: list[tuple[float, int]],
    truncate: float | None,
) -> None:
    agent = copy_agent(tmp_path_factory.mktemp("fuzz"))
    raw = bytearray((agent / which).read_bytes())
    for where, mask in flips:
        raw[int(where * len(raw))] ^= mask
    if truncate is not None:
        raw = raw[: int(truncate * len(raw))]
    (agent / which).write_bytes(bytes(raw))
    rehash(agent)
    _load_or_agent_file_error(agent)


JSON_VALUES = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(10**6), 10**6)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner),
    max_leaves=8,
)


def _paths(doc: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix]
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out += _paths(v, (*prefix, i))
    return out


@settings(
    max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data(), value=JSON_VALUES)
def test_random_agent_json_values_are_an_agent_file_error(
    tmp_path_factory: pytest.TempPathFactory, data: st.DataObject, value: Any
) -> None:
    agent = copy_agent(tmp_path_factory.mktemp("fuzz"))
    meta = read_meta(agent)
    paths = [p for p in _paths(meta) if p and p[0] != "hyperparameters"]
    path = data.draw(st.sampled_from(paths))
    node = meta
    for key in path[:-1]:
        node = node[key]
    if data.draw(st.booleans()) and isinstance(node, dict):
        del node[path[-1]]
    else:
        node[path[-1]] = value
    write_meta(agent, meta)
    _load_or_agent_file_error(agent)


def _load_or_agent_file_error(agent: Path) -> None:
    """Loading either works (and the policy's actions are finite) or is an AgentFileError."""
    try:
        policy = load(agent)
    except AgentFileError:
        return
    obs = np.zeros((3, len(policy.obs_names)))
    obs[1] = 1.0
    obs[2] = -5.0
    a = policy.actions(obs)
    assert a.shape == (3, len(policy.u_max)) and np.all(np.isfinite(a))
    assert np.all(np.isfinite(policy.predict(obs)[0]))
