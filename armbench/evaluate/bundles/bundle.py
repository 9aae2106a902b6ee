"""Submission bundles: a finished evaluation as a self-contained folder others can verify.

``armbench submit --controllers ENTRY[,ENTRY...] [--suite S | --scenarios ...] [--seeds N]
--out BUNDLE [--results OUT] [--zip]`` runs the evaluation (into ``--results OUT`` when given:
its finished units are reused, so a finished ``armbench evaluate --out OUT`` of the same
entries costs nothing more) and writes ``BUNDLE/``::

    bundle.json         schema, the commands, the seeds, the suite and its scenarios'
                        definitions with their digests, the entries, the units, provenance
    manifest.json       SHA-256 of every other file, and of that listing
    results.csv         the tidy results table
    decision_time.csv   the decision-time table (controller, task, median, p99, period)
    units/<key>.json    every unit's rows (checksummed), its timing and first-seed trace
    run.json, report.md, figures/, videos/   as ``armbench evaluate`` wrote them
    entries/<name>/     agents in the pickle-free format; a code entry's source file

A bundle is data: :func:`open_bundle` checks every checksum, then the bundle's consistency
(each unit's rows belong to its controller, scenario and the bundle's seeds; ``results.csv`` is
the units' rows), and never unpickles or imports anything. :mod:`armbench.evaluate.bundles.verify`
re-executes the units.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import shutil
import tempfile
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from armbench.evaluate.bundles.bundlefiles import (
    SCHEMA,
    BundleError,
    BundleTamperedError,
    check_manifest,
    read_json,
    safe_relpath,
    unpack_zip,
    write_manifest,
    write_zip,
)
from armbench.evaluate.run.controllers import ALIASES, ControllerSpec, default_controllers, resolve
from armbench.evaluate.run.results import from_csv, sort_rows, to_csv
from armbench.evaluate.run.storage import decode_value, rows_digest
from armbench.evaluate.spec.scenarios import SCENARIOS, Scenario
from armbench.files import unique_slug

#: The files of an agent directory a bundle carries (never SB3's pickles).
AGENT_FILES = ("agent.json", "weights.npz", "manifest.json", "card.md")


@dataclass(frozen=True)
class SubmitResult:
    """What :func:`make_bundle` wrote."""

    bundle: Path
    archive: Path | None
    files: int
    size_bytes: int
    units: int
    wall_time_s: float


def scenario_definition(scenario: Scenario) -> dict[str, Any]:
    """A scenario's definition as a bundle records it: name, version, task, kind, cases, the
    definition text (the runner's fingerprint of it) and its SHA-256."""
    text = scenario.fingerprint()
    return {
        "name": scenario.name,
        "version": scenario.version,
        "task": scenario.task,
        "kind": scenario.kind,
        "cases": [c.label for c in scenario.cases],
        "definition": text,
        "digest": hashlib.sha256(text.encode()).hexdigest(),
    }


def suite_digest(scenarios: Sequence[dict[str, Any]]) -> str:
    """SHA-256 over the ``name@version:digest`` of a bundle's scenarios (its suite version)."""
    parts = sorted(f"{s['name']}@v{s['version']}:{s['digest']}" for s in scenarios)
    return hashlib.sha256("|".join(parts).encode()).hexdigest()


def _slug(name: str, used: set[str]) -> str:
    return unique_slug(name, used, "entry")


def _agent_dir(spec: ControllerSpec) -> Path:
    from armbench.agents import pretrained_dir

    path = Path(spec.base)
    return path if path.is_dir() else pretrained_dir() / spec.base


def _code_file(spec: ControllerSpec) -> tuple[Path, str]:
    """The source file and attribute of a code entry (bundled with the other files of its
    folder or package: :func:`_copy_sources`)."""
    import inspect

    from armbench.baselines.targets import load_target

    target = spec.target or ""
    attr = target.rpartition(":")[2]
    code = spec.obj if spec.obj is not None else (load_target(target) if target else None)
    holder = code if inspect.isfunction(code) or inspect.isclass(code) else type(code)
    try:
        source = inspect.getsourcefile(holder) if code is not None else None
    except (TypeError, OSError):
        source = None
    if not attr or source is None or not Path(source).is_file():
        raise BundleError(
            f"cannot bundle controller {spec.name!r}: it has no source file and module:attr "
            "path; define it in a .py file and pass it as path/file.py:attr"
        )
    return Path(source), attr


def entry_record(spec: ControllerSpec, root: Path, used: set[str]) -> dict[str, Any]:
    """Copy an entry's files into ``root/entries/`` and describe it for ``bundle.json``."""
    record: dict[str, Any] = {"name": spec.name, "kind": spec.kind, "source": spec.source}
    if spec.kind == "classical":
        kwargs = dict(spec.design_kwargs)
        entry = next(
            (a for a, (base, kw) in ALIASES.items() if base == spec.base and kw == kwargs),
            spec.base,
        )
        return {**record, "entry": entry, "design_kwargs": dict(spec.design_kwargs)}
    folder = root / "entries" / _slug(spec.name, used)
    folder.mkdir(parents=True)
    if spec.kind == "agent":
        src = _agent_dir(spec)
        for name in AGENT_FILES:
            if (src / name).is_file():
                shutil.copyfile(src / name, folder / name)
        rel = folder.relative_to(root).as_posix()
        return {**record, "entry": rel, "agent_task": spec.agent_task, "digest": spec.digest}
    source, attr = _code_file(spec)
    copied = _copy_sources(source, folder)
    version = getattr(spec.obj, "version", None) if spec.obj is not None else None
    rel = copied.relative_to(root).as_posix()
    return {**record, "entry": f"{rel}:{attr}", "code": True, "version": version}


def _copy_sources(source: Path, folder: Path) -> Path:
    """Copy the Python files of ``source``'s folder, or of its whole top-level package, into
    ``folder`` (what the entry's identity hashes: :func:`armbench.baselines.targets.
    source_files`), keeping the package's layout; the copy of ``source``."""
    from armbench.baselines.targets import package_root, source_files

    source = source.resolve()
    base, files = source_files(source)
    top = package_root(source)
    dest = folder / top.name if top is not None else folder  # a package keeps its name
    for file in files:
        target = dest / file.relative_to(base)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(file, target)
    return dest / source.relative_to(base)


def make_bundle(
    out: str | Path,
    controllers: Sequence[Any] | None = None,
    suite_name: str | None = None,
    scenarios: Sequence[str] | None = None,
    seeds: int | None = None,
    results_dir: str | Path | None = None,
    jobs: int | None = None,
    scheduler: str | None = None,
    video: bool = False,
    traces: bool = True,
    archive: bool = False,
    command: str = "",
    progress: Callable[[int, int, Any], None] | None = None,
) -> SubmitResult:
    """Evaluate ``controllers`` and write a submission bundle to ``out``.

    Parameters
    ----------
    out : path
        The bundle folder (must not exist, or be empty).
    controllers, suite_name, scenarios, seeds, jobs, scheduler, video
        As :func:`armbench.evaluate.evaluate`'s.
    results_dir : path, optional
        Evaluate into this results folder (finished units there are reused); default: a
        temporary one.
    traces : bool
        Keep each unit's first-seed trace (default True; False makes a smaller bundle).
    archive : bool
        Also write ``out.zip``.
    command : str
        The command line, recorded.

    Raises
    ------
    BundleError
        ``out`` is not empty, or an entry cannot be bundled (user code without a source file).

    Examples
    --------
    >>> make_bundle("my-bundle", ["lqr"], scenarios=["khan-quintic"], seeds=1)  # doctest: +SKIP
    """
    from armbench.evaluate.api import evaluate

    bundle = Path(out)
    if bundle.exists() and (not bundle.is_dir() or any(bundle.iterdir())):
        raise BundleError(f"{bundle} exists and is not an empty folder; choose a new --out")
    with contextlib.ExitStack() as stack:
        work = (
            Path(results_dir)
            if results_dir is not None
            else Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="armbench-submit-")))
        )
        result = evaluate(
            suite_name=suite_name,
            scenarios=scenarios,
            controllers=controllers,
            seeds=seeds,
            out_dir=work,
            jobs=jobs,
            scheduler=scheduler,
            command=command,
            video=video,
            progress=progress,
        )
        specs = (
            [resolve(c, work / "imported") for c in controllers]
            if controllers
            else default_controllers()
        )
        selection = {"suite": suite_name, "scenarios": list(scenarios) if scenarios else None}
        bundle.mkdir(parents=True, exist_ok=True)
        write_bundle(bundle, work, specs, selection, command, traces)
    size = sum(p.stat().st_size for p in bundle.rglob("*") if p.is_file())
    files = sum(1 for p in bundle.rglob("*") if p.is_file())
    zipped = write_zip(bundle, bundle.with_suffix(".zip")) if archive else None
    return SubmitResult(bundle, zipped, files, size, len(result.units), result.wall_time_s)


def write_bundle(
    bundle: Path,
    work: Path,
    specs: Sequence[ControllerSpec],
    selection: dict[str, Any],
    command: str,
    traces: bool = True,
) -> None:
    """Write the bundle of the finished evaluation in ``work`` into the empty ``bundle``."""
    from armbench.evaluate.bundles.provenance import provenance
    from armbench.evaluate.reporting.timing import decision_times

    run = json.loads((work / "run.json").read_text())
    keys: list[str] = run["unit_keys"]
    (bundle / "units").mkdir()
    units, docs = [], []
    for key in keys:
        doc = json.loads((work / "units" / f"{key}.json").read_text())
        if not traces:
            doc["trace"] = None
        (bundle / "units" / f"{key}.json").write_text(json.dumps(doc))
        units.append(
            {
                "key": key,
                "controller": doc["controller"],
                "scenario": doc["scenario"],
                "status": doc["status"],
            }
        )
        docs.append(doc)
    planned = {u["controller"] for u in units}
    used: set[str] = set()
    entries = [entry_record(s, bundle, used) for s in specs if s.name in planned]
    names = {u["scenario"].partition("/")[0] for u in units}
    scenario_defs = [scenario_definition(SCENARIOS[n]) for n in SCENARIOS if n in names]
    first_seed, n_seeds = int(run["first_seed"]), int(run["seeds"])
    meta = {
        "schema": SCHEMA,
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "command": command,
        "evaluate_command": run.get("command", ""),
        "selection": selection,
        "seeds": list(range(first_seed, first_seed + n_seeds)),
        "suite": {
            "name": selection.get("suite"),
            "digest": suite_digest(scenario_defs),
            "scenarios": scenario_defs,
        },
        "entries": entries,
        "units": units,
        "videos": run.get("videos", []),
        "provenance": provenance(),
    }
    (bundle / "bundle.json").write_text(json.dumps(meta, indent=1, sort_keys=True) + "\n")
    for name in ("results.csv", "run.json", "report.md"):
        if (work / name).is_file():
            shutil.copyfile(work / name, bundle / name)
    for folder in ("figures", "videos"):
        if (work / folder).is_dir():
            shutil.copytree(work / folder, bundle / folder)
    times = decision_times(docs)
    lines = ["controller,task,median_us,p99_us,period_us,real_time"]
    lines += [
        f"{t.controller},{t.task},{t.median_us!r},{t.p99_us!r},{t.period_us!r},{int(t.real_time)}"
        for t in times
    ]
    (bundle / "decision_time.csv").write_text("\n".join(lines) + "\n")
    write_manifest(bundle)


def slim_bundle(bundle: Path, drop: Sequence[str]) -> None:
    """Remove the files matching the glob patterns ``drop`` (figures, say) from a bundle just
    made, and write its manifest again. Only for files no check reads (never ``units/``,
    ``results.csv``, ``bundle.json`` or ``entries/``)."""
    kept = ("units/", "entries/", "results.csv", "bundle.json", "manifest.json")
    for pattern in drop:
        for path in bundle.glob(pattern):
            rel = path.relative_to(bundle).as_posix()
            if rel.startswith(kept):
                raise BundleError(f"{rel} is part of what verify checks; it cannot be dropped")
            path.unlink()
    write_manifest(bundle)


@dataclass(frozen=True)
class Bundle:
    """A bundle that passed :func:`open_bundle`'s checks (read-only data)."""

    root: Path
    meta: dict[str, Any]
    units: dict[str, dict[str, Any]]  # key -> the unit file's JSON

    @property
    def digest(self) -> str:
        """The manifest's digest of its file listing (identifies the bundle)."""
        return str(read_json(self.root, "manifest.json")["files_sha256"])

    @property
    def seeds(self) -> list[int]:
        """The evaluation seeds."""
        return [int(s) for s in self.meta["seeds"]]

    def rows(self) -> list[dict[str, Any]]:
        """Every unit's rows (values decoded), in the canonical order."""
        return sort_rows(
            {**r, "value": decode_value(r["value"])} for u in self.units.values() for r in u["rows"]
        )


@contextlib.contextmanager
def open_bundle(path: str | Path) -> Iterator[Bundle]:
    """Check and read a bundle folder or ``.zip`` (a zip is unpacked into a temporary folder,
    removed on exit).

    Raises
    ------
    BundleTamperedError
        A checksum fails or the bundle is inconsistent (the message names the file).
    BundleError
        Not a bundle, another schema, or over the size limits.
    """
    src = Path(path)
    if not src.exists():
        raise FileNotFoundError(f"no bundle at {src}; make one with armbench submit --out {src}")
    with contextlib.ExitStack() as stack:
        root = src
        if src.is_file():
            root = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="armbench-b-")))
            unpack_zip(src, root)
            inner = list(root.iterdir())
            if not (root / "manifest.json").exists() and len(inner) == 1 and inner[0].is_dir():
                root = inner[0]  # a zip of the bundle folder itself
        check_manifest(root)
        meta = read_json(root, "bundle.json")
        if not isinstance(meta, dict) or meta.get("schema") != SCHEMA:
            raise BundleError(f"{src}: bundle.json is not of schema {SCHEMA!r}")
        units = _checked_units(root, meta)
        _check_results(root, units)
        yield Bundle(root, meta, units)


def _checked_units(root: Path, meta: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Each listed unit's file, checked against its listing, the entries and the seeds."""
    try:
        seeds = {int(s) for s in meta["seeds"]}
        listed = [(str(u["key"]), str(u["controller"]), str(u["scenario"])) for u in meta["units"]]
        entries = {str(e["name"]) for e in meta["entries"]}
        records = list(meta["entries"])
        if not isinstance(meta["suite"]["scenarios"], list) or not isinstance(
            meta["provenance"], dict
        ):
            raise TypeError("suite.scenarios must be a list and provenance a mapping")
    except (KeyError, TypeError, ValueError) as exc:
        raise BundleTamperedError("bundle.json", f"malformed ({exc!r})") from None
    for record in records:
        _check_entry(root, record)
    out = {}
    for key, controller, scenario in listed:
        rel = f"units/{key}.json"
        doc = read_json(root, rel)
        rows = doc.get("rows") if isinstance(doc, dict) else None
        if not isinstance(rows, list) or doc.get("rows_sha256") != rows_digest(
            [{**r, "value": decode_value(r["value"])} for r in rows]
        ):
            raise BundleTamperedError(rel, "its rows do not match their checksum")
        if controller not in entries:
            raise BundleTamperedError(rel, f"controller {controller!r} is not an entry")
        if (doc.get("controller"), doc.get("scenario")) != (controller, scenario):
            raise BundleTamperedError(
                rel,
                f"names {doc.get('controller')!r} on {doc.get('scenario')!r}, listed as "
                f"{controller!r} on {scenario!r} (a unit moved between controllers?)",
            )
        for r in rows:
            if r.get("controller") != controller or r.get("scenario") != scenario:
                raise BundleTamperedError(
                    rel,
                    f"holds rows of {r.get('controller')!r} on {r.get('scenario')!r}, listed "
                    f"as {controller!r} on {scenario!r} (a unit moved between controllers?)",
                )
        base = SCENARIOS.get(scenario.partition("/")[0])
        found = {r.get("seed") for r in rows}
        if (base is None or base.kind == "episode") and found != seeds:
            raise BundleTamperedError(
                rel, f"its seeds {sorted(found, key=str)} are not the bundle's {sorted(seeds)}"
            )
        out[key] = doc
    return out


def _check_entry(root: Path, record: Any) -> None:
    """An entry's record: a known kind, and for agents and code a path inside ``entries/``
    that the bundle holds (so nothing downstream reads outside the bundle)."""
    if not isinstance(record, dict):
        raise BundleTamperedError("bundle.json", f"entry {record!r} is malformed")
    kind, entry = record.get("kind"), record.get("entry")
    if kind not in ("classical", "agent", "user") or not isinstance(entry, str):
        raise BundleTamperedError("bundle.json", f"entry {record.get('name')!r} is malformed")
    if kind == "classical":
        return
    path = entry.rpartition(":")[0] if kind == "user" else entry
    if not safe_relpath(path).startswith("entries/") or not (root / path).exists():
        raise BundleTamperedError(
            "bundle.json",
            f"entry {record.get('name')!r} points to {path!r}, not a folder or file of the "
            "bundle's entries/",
        )


def _check_results(root: Path, units: dict[str, dict[str, Any]]) -> None:
    """``results.csv`` must hold exactly the units' rows."""
    path = root / "results.csv"
    if not path.is_file():
        raise BundleTamperedError("results.csv", "missing")
    try:
        stored = from_csv(path.read_text())
    except (ValueError, KeyError, IndexError) as exc:
        raise BundleTamperedError("results.csv", f"unreadable ({exc})") from None
    rows = sort_rows(
        {**r, "value": decode_value(r["value"])} for u in units.values() for r in u["rows"]
    )
    if to_csv(sort_rows(stored)) != to_csv(rows):
        raise BundleTamperedError("results.csv", "its rows differ from the unit files' rows")


__all__ = [
    "Bundle",
    "BundleError",
    "BundleTamperedError",
    "SubmitResult",
    "make_bundle",
    "open_bundle",
    "slim_bundle",
    "write_bundle",
]
