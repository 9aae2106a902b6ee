"""The evaluation runner: units of work, parallel execution, atomic and resumable storage.

A **unit** is one controller on one scenario case for all the run's seeds. Each finished unit is
written atomically (a temporary file renamed into place) to ``OUT/units/<key>.json``, so a run
killed at any moment (Ctrl-C or SIGKILL) loses at most the units in flight; running the same
command again loads the finished units whose definition (scenario version, controller, seeds,
armbench version) is unchanged and computes only the rest. A unit whose controller cannot be
designed or raises is stored with ``status="error"`` and its message, and still gets every row
an episode would have had (``error = 1``, ``success = 0``, the others ``nan``): nothing
disappears from the table.

Every unit is a pure function of its definition, so the results do not depend on ``--jobs``
or on the order in which units finish. Units that ended in an error are stored (for the report)
but computed again on the next run: an error may be transient.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import hmac
import json
import math
import os
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, ProcessPoolExecutor, wait
from dataclasses import dataclass, fields, replace
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

import armbench
from armbench.envs.signals import Disturbance
from armbench.evaluate.run.controllers import ControllerSpec
from armbench.evaluate.run.episodes import (
    DecisionTiming,
    design_env,
    joint_metric_names,
    run_case,
    task_band,
)
from armbench.evaluate.run.notices import notify
from armbench.evaluate.run.storage import (
    TRACE_ARRAYS,
    decode_trace,
    decode_value,
    encode_trace,
    encode_value,
    read_unit_file,
    rows_digest,
    rows_mac,
    validate_rows,
)
from armbench.evaluate.spec.metrics import EPISODE_METRICS, Trajectory
from armbench.evaluate.spec.scenarios import Case, Scenario
from armbench.files import write_atomic

Row = dict[str, Any]
COLUMNS = ("controller", "scenario", "seed", "metric", "joint", "value")
TRACE_SEEDS = 1  # time responses of the first seed are kept for the report's figures
SCHEMA = "units-v6"  # bumped when what a unit stores changes (v6: it names its controller,
# scenario and task; v5: solver_failures rows)


@functools.cache
def source_digest() -> str:
    """:func:`code_digest` of the installed package: what stored units are keyed to."""
    return code_digest(Path(armbench.__file__).parent)


def code_digest(root: Path) -> str:
    """SHA-256 over the code of every Python file under ``root``, not its text.

    Each file is parsed and its syntax tree dumped without docstrings (the first string
    statement of a module, class or function) and without positions; comments are not in the
    tree. So an edit of a docstring, a comment or the layout keeps every stored unit, and any
    change that can alter a result (a constant, an operator, a name) invalidates them all. A
    file that does not parse is hashed by its bytes.
    """
    sha = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        sha.update(str(path.relative_to(root)).encode() + b"\0")
        source = path.read_bytes()
        try:
            tree = ast.parse(source, filename=str(path))
        except (SyntaxError, ValueError):
            sha.update(source)
            continue
        sha.update(ast.dump(_without_docstrings(tree), include_attributes=False).encode())
    return sha.hexdigest()


def _without_docstrings(tree: ast.AST) -> ast.AST:
    """``tree`` with the docstring statement of every module, class and function removed."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            body = node.body
            if (
                body
                and isinstance(body[0], ast.Expr)
                and isinstance(body[0].value, ast.Constant)
                and isinstance(body[0].value.value, str)
            ):
                node.body = body[1:] or [ast.Pass()]
    return tree


@dataclass(frozen=True)
class Unit:
    """One controller on one scenario case, for ``seeds``."""

    controller: ControllerSpec
    scenario: Scenario
    case: Case
    seeds: tuple[int, ...]

    @property
    def label(self) -> str:
        """The reported scenario name (``name`` or ``name/case``)."""
        return self.scenario.label(self.case)

    def fingerprint(self) -> str:
        """Hash of everything the unit's numbers depend on: the scenario's definition and the
        task configurations it runs and designs on, the success band, delay and seeds, the
        controller (agent weights included) and the source code of the package (computed
        once per unit, as a run asks for it about eight times: a unit's scenario, case and
        controller spec are not to be changed in place after it is made)."""
        return self._fingerprint

    @functools.cached_property
    def _fingerprint(self) -> str:
        sc, case = self.scenario, self.case
        text = "|".join(
            (
                armbench.__version__,
                SCHEMA,
                source_digest(),
                sc.fingerprint(),
                repr(case),
                repr(sc.config(case)),
                repr(sc.design_config(case)),
                repr((sc.band(case), task_band(sc.task), sc.success_window_s, case.delay_steps)),
                self.controller.fingerprint(),
                repr(self.seeds),
            )
        )
        return hashlib.sha256(text.encode()).hexdigest()

    def result(
        self,
        status: str,
        message: str,
        rows: list[Row],
        wall_time_s: float,
        controller_steps: int,
        trace: dict[str, np.ndarray] | None,
        timing: dict[str, float] | None = None,
    ) -> UnitResult:
        """This unit's :class:`UnitResult` (its key, fingerprint and names filled in)."""
        return UnitResult(
            self.key,
            self.fingerprint(),
            status,
            message,
            rows,
            wall_time_s,
            controller_steps,
            trace,
            timing,
            self.controller.name,
            self.label,
            self.scenario.task,
        )

    @property
    def key(self) -> str:
        """File-name-safe unique key."""
        readable = f"{self.controller.name}__{self.label}".replace("/", "_").replace(" ", "_")
        safe = "".join(c if c.isalnum() or c in "._-+" else "_" for c in readable)
        return f"{safe[:80]}__{self.fingerprint()[:12]}"


@dataclass(frozen=True)
class UnitResult:
    """What a finished unit stored: tidy rows, status, timing, a trace of the first seed."""

    key: str
    fingerprint: str
    status: str  # "ok" or "error"
    message: str
    rows: list[Row]
    wall_time_s: float
    controller_steps: int
    trace: dict[str, np.ndarray] | None  # the first seed's t, y, r, u and u_max
    timing: dict[str, float] | None = None
    controller: str = ""  # the unit's controller, scenario label and task, named in its file
    scenario: str = ""
    task: str = ""

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict (non-finite values as strings, see :func:`encode_value`)."""
        return {
            "key": self.key,
            "fingerprint": self.fingerprint,
            "controller": self.controller,
            "scenario": self.scenario,
            "task": self.task,
            "status": self.status,
            "message": self.message,
            "wall_time_s": self.wall_time_s,
            "controller_steps": self.controller_steps,
            "rows": [{**r, "value": encode_value(r["value"])} for r in self.rows],
            "rows_sha256": rows_digest(self.rows),
            "rows_hmac": rows_mac(self.rows),
            "trace": None if self.trace is None else encode_trace(self.trace),
            "timing": self.timing,
        }

    def as_dict(self) -> dict[str, Any]:
        """The fields as a dict (shared, not copied): what the report reads from a unit file,
        without the JSON round trip."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> UnitResult:
        """Inverse of :meth:`to_json`."""
        rows = [{**r, "value": decode_value(r["value"])} for r in data["rows"]]
        return cls(
            data["key"],
            data["fingerprint"],
            data["status"],
            data["message"],
            rows,
            float(data["wall_time_s"]),
            int(data["controller_steps"]),
            None if data.get("trace") is None else decode_trace(data["trace"]),
            data.get("timing"),
            str(data["controller"]),
            str(data["scenario"]),
            str(data["task"]),
        )


def _rows(unit: Unit, raw: Iterable[tuple[int | None, str, int | None, float]]) -> list[Row]:
    return [
        {
            "controller": unit.controller.name,
            "scenario": unit.label,
            "seed": seed,
            "metric": metric,
            "joint": joint,
            "value": value,
        }
        for seed, metric, joint, value in raw
    ]


def _trace(traj: Trajectory) -> dict[str, np.ndarray]:
    """The arrays :data:`~armbench.evaluate.run.storage.TRACE_ARRAYS` of a first-seed episode."""
    step = max(1, traj.t.size // 1000)  # at most ~1000 points per figure
    arrays = (np.round(traj.t[::step], 6), traj.y[::step], traj.r[::step], traj.u[::step])
    values = (*arrays, traj.u_max)
    return {k: np.array(v, dtype=np.float64) for k, v in zip(TRACE_ARRAYS, values, strict=True)}


def run_unit(unit: Unit) -> UnitResult:
    """Execute one unit (never raises for a controller's failure: it is recorded), with one
    BLAS thread (:func:`single_threaded_blas`: the same arithmetic in every process, and no
    oversubscription by the parallel workers)."""
    with _blas_libraries().limit(limits=1):
        return _run_unit(unit)


#: The process's ``threadpoolctl.ThreadpoolController`` and the ``len(sys.modules)`` it was
#: made at (finding the loaded BLAS/OpenMP libraries takes milliseconds: once per unit was
#: about 3 % of a standard suite's CPU time).
_BLAS_LIBRARIES: list[tuple[int, Any]] = []


def _blas_libraries() -> Any:
    """The thread-pool libraries loaded in this process, found again after any new import (a
    new extension module may bring its own BLAS). A library loaded without an import (by
    ``ctypes`` from a unit's code) is found only at the next import: a heuristic, which a
    unit that loads one itself must not rely on."""
    from threadpoolctl import ThreadpoolController

    loaded = len(sys.modules)
    if not _BLAS_LIBRARIES or _BLAS_LIBRARIES[0][0] != loaded:
        _BLAS_LIBRARIES[:] = [(loaded, ThreadpoolController())]
    return _BLAS_LIBRARIES[0][1]


def _run_unit(unit: Unit) -> UnitResult:
    start = time.perf_counter()
    try:
        if unit.scenario.kind == "linear":
            from armbench.evaluate.linear.analysis import linear_rows

            env = design_env(unit.scenario.design_config(unit.case))
            lin: list[tuple[int | None, str, int | None, float]] = [
                (None, m, None, v)
                for m, v in linear_rows(
                    unit.controller.build(env), env, input_weight=unit.scenario.input_uncertainty
                )
            ]
            rows = _rows(unit, [*lin, (None, "error", None, 0.0)])
            return unit.result("ok", "", rows, time.perf_counter() - start, 0, None)
        policy = unit.controller.build(design_env(unit.scenario.design_config(unit.case)))
        raw_rows, episodes = run_case(policy, unit.scenario, unit.case, unit.seeds)
        raw_rows += [(s, "error", None, 0.0) for s in unit.seeds]
        return unit.result(
            "ok",
            "",
            _rows(unit, raw_rows),
            time.perf_counter() - start,
            episodes.steps,
            _trace(episodes.first),
            decision_timing(episodes.timing),
        )
    except Exception as exc:  # any failure of a controller is a result of its unit
        message = f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=4)}"
        return error_result(unit, message, time.perf_counter() - start)


def decision_timing(timing: DecisionTiming) -> dict[str, float] | None:
    """Median and 99th percentile of the controller's single-observation decision time [us],
    its decision period [us], the number of decisions timed and the share of their wall time
    the process waited for a CPU (None when nothing was timed)."""
    if timing.times_s.size == 0:
        return None
    median, p99 = np.percentile(timing.times_s, [50.0, 99.0]) * 1e6
    return {
        "decision_time_us_median": float(median),
        "decision_time_us_p99": float(p99),
        "decision_period_us": float(timing.decision_period_s * 1e6),
        "decisions_timed": int(timing.times_s.size),
        "wait_share": float(timing.wait_share),
    }


def row_keys(unit: Unit) -> list[tuple[int | None, str, int | None]]:
    """The ``(seed, metric, joint)`` of every row an episode unit's result holds."""
    config = unit.scenario.config(unit.case)
    n_joints = len(config.q_bounds)
    per_joint = joint_metric_names(unit.scenario, config.disturbance != Disturbance())
    keys: list[tuple[int | None, str, int | None]] = []
    for s in unit.seeds:
        keys += [(s, "error", None), (s, "success", None)]
        keys += [(s, m, None) for m in EPISODE_METRICS if m != "success"]
        keys += [(s, m, j + 1) for m in per_joint for j in range(n_joints)]
    return keys


def error_result(unit: Unit, message: str, wall_time_s: float = 0.0) -> UnitResult:
    """The result of a unit that failed: every row an episode would have had, undefined."""
    if unit.scenario.kind == "linear":
        raw: list[tuple[int | None, str, int | None, float]] = [(None, "error", None, 1.0)]
    else:
        flags = {"error": 1.0, "success": 0.0}
        raw = [(s, m, j, flags.get(m, math.nan)) for s, m, j in row_keys(unit)]
    return unit.result("error", message, _rows(unit, raw), wall_time_s, 0, None)


def validate_unit(unit: Unit, data: dict[str, Any], result: UnitResult) -> str | None:
    """Why a stored unit cannot be reused (None: it can): checksum, this user's HMAC
    (:func:`~armbench.evaluate.run.storage.rows_mac`), then schema."""
    if data.get("rows_sha256") != rows_digest(result.rows):
        return "its rows do not match their checksum"
    if not hmac.compare_digest(str(data.get("rows_hmac")), rows_mac(result.rows)):
        return (
            "its rows are not signed with this user's results key (edited, or written by "
            "another user)"
        )
    names = (result.controller, result.scenario, result.task)
    if names != (unit.controller.name, unit.label, unit.scenario.task):
        return f"it names {names}, not this unit's controller, scenario and task"
    expected = None if unit.scenario.kind == "linear" else set(row_keys(unit))
    return validate_rows(result.rows, unit.controller.name, unit.label, expected)


def stored_results(
    units_dir: Path, units: Sequence[Unit]
) -> tuple[dict[str, UnitResult], dict[str, str]]:
    """Stored results of ``units`` that can be reused, and why the others that were stored
    cannot (key -> reason: a damaged file, a failed checksum or schema check).

    A unit is reused when its fingerprint matches, it finished without error (errors are
    retried: they may be transient), its controller is reusable, and it passes
    :func:`validate_unit`.
    """
    done: dict[str, UnitResult] = {}
    rejected: dict[str, str] = {}
    for unit in units:
        if not unit.controller.reusable:
            continue  # user code with neither a version nor a source file: always recomputed
        path = units_dir / f"{unit.key}.json"
        if not path.is_file():
            continue
        fingerprint = unit.fingerprint()  # outside the try: its errors are not the file's
        try:
            data = read_unit_file(path)
            if data["fingerprint"] != fingerprint or data["status"] != "ok":
                continue  # stale (another definition or armbench) or an error to retry
            result = UnitResult.from_json(data)
        except (KeyError, TypeError, ValueError, AttributeError, RecursionError) as exc:
            # ValueError: JSONDecodeError, UnicodeDecodeError; RecursionError: JSON nested
            # deeper than Python's recursion limit
            rejected[unit.key] = f"the file is damaged ({type(exc).__name__})"
            continue
        except OSError as exc:  # unreadable (mode 000): recomputed and replaced by rename
            rejected[unit.key] = f"the file cannot be read ({exc.strerror})"
            continue
        reason = validate_unit(unit, data, result)
        if reason is None:
            done[unit.key] = result
        else:
            rejected[unit.key] = reason
    return done, rejected


def check_unit_paths(units_dir: Path, units: Sequence[Unit]) -> None:
    """Before any work: ``units_dir`` is writable and every unit to compute can be written
    (its path is free or a regular file, which the atomic rename replaces whatever its mode).

    Raises
    ------
    ValueError
        The folder is not writable, or a unit's path is a directory or another non-file.
    """
    from armbench.evaluate.run.storage import check_writable

    check_writable(units_dir)
    for unit in units:
        path = units_dir / f"{unit.key}.json"
        if path.is_symlink() or (path.exists() and not path.is_file()):
            kind = "a symlink" if path.is_symlink() else "a directory or special file"
            raise ValueError(
                f"{path} is {kind}, not a unit file, so its result could not be stored; "
                "remove it and run the command again"
            )


def load_finished(units_dir: Path, units: Sequence[Unit]) -> dict[str, UnitResult]:
    """Stored results of ``units`` that can be reused (see :func:`stored_results`)."""
    return stored_results(units_dir, units)[0]


def available_cpus() -> int:
    """CPUs this process may run on (the affinity mask, not the machine's count)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def worker_count(jobs: int, tasks: int) -> int:
    """Worker processes of a pool for ``tasks`` tasks: ``min(jobs, tasks, CPUs)``, at least 1
    (CPUs: :func:`available_cpus`). The one cap of every pool the evaluator starts
    (:func:`make_executor` applies it)."""
    return max(1, min(jobs, tasks, available_cpus()))


def notify_jobs_cap(jobs: int) -> None:
    """The notice, once per command, that ``jobs`` asks for more processes than this process
    may run on CPUs (every pool is capped by :func:`worker_count`)."""
    cpus = available_cpus()
    if jobs > cpus:
        notify(f"--jobs {jobs} is capped at the {cpus} CPUs this process may use")


#: Environment variables that set the thread count of BLAS/OpenMP libraries loaded later.
_BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def single_threaded_blas() -> None:
    """Make this (worker) process's BLAS single-threaded: the libraries already loaded
    (``threadpoolctl``) and those loaded later (their environment variables); and numba's
    threaded kernels (a vector env of many seeds) run on one thread in this worker.

    The evaluator runs one worker per CPU; with each worker's OpenBLAS also using every CPU,
    the small dense solves of the designs (slycot's H-infinity synthesis, Riccati equations)
    spin on each other's cores: measured 116 s against 13.5 s for ``hinf-mixsyn`` on the
    standard suite with 2 workers on 2 cores.
    """
    import numba
    from threadpoolctl import threadpool_limits

    for var in _BLAS_THREAD_VARS:
        os.environ[var] = "1"
    threadpool_limits(limits=1)
    numba.set_num_threads(1)  # a worker runs beside one worker per CPU: no threads of its own


def die_with_parent(parent_pid: int) -> None:
    """Worker initialiser: end this worker when the process that started it dies (Linux's
    ``PR_SET_PDEATHSIG``), so a ``kill -9`` of ``armbench evaluate`` leaves no worker behind;
    and one BLAS thread per worker (:func:`single_threaded_blas`)."""
    single_threaded_blas()
    if sys.platform.startswith("linux"):
        import ctypes
        import signal

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL))  # 1 = PR_SET_PDEATHSIG
    if os.getppid() != parent_pid:  # the parent died before the line above
        os._exit(1)


def make_executor(
    jobs: int,
    tasks: int,
    initializer: Callable[..., None] = die_with_parent,
    initargs: tuple[Any, ...] = (),
) -> Executor:
    """A process pool of :func:`worker_count` ``(jobs, tasks)`` workers: at most ``jobs``,
    the CPUs this process may use and the ``tasks`` to do (fork where available: workers share
    the import, and inherit ``initargs`` without pickling); the workers die with this process.

    Every pool of the evaluator (units, figures, videos) is made here, so ``--jobs`` is capped
    in one place. ``initializer(parent_pid, *initargs)`` runs in each worker; a custom one must
    call :func:`die_with_parent` with ``parent_pid``."""
    methods = ("fork", "spawn") if os.name == "posix" else ("spawn",)
    return ProcessPoolExecutor(
        max_workers=worker_count(jobs, tasks),
        mp_context=get_context(methods[0]),
        initializer=initializer,
        initargs=(os.getpid(), *initargs),
    )


#: How often a run on a cluster checks that the cluster still has workers [s].
WATCH_PERIOD_S = 2.0


def _run_remote(
    units: Sequence[Unit],
    executor: Executor | None,
    jobs: int,
    finish: Callable[[UnitResult], None],
) -> list[tuple[Unit, BaseException]]:
    """Run ``units`` on ``executor`` (or a fresh local pool of at most ``jobs`` workers); the
    units whose worker failed, with the failure."""
    pool = executor if executor is not None else make_executor(jobs, len(units))
    crashed: list[tuple[Unit, BaseException]] = []
    try:
        futures = {
            pool.submit(run_unit, replace(u, controller=u.controller.for_worker())): u
            for u in units
        }
        pending: set[Any] = set(futures)
        check = getattr(pool, "check_progress", None)  # a cluster's watch (distributed.py)
        while pending:
            done, pending = wait(
                pending, timeout=None if check is None else WATCH_PERIOD_S,
                return_when=FIRST_COMPLETED,
            )  # fmt: skip
            for fut in done:
                try:
                    result = fut.result()
                except Exception as exc:  # a worker crash is this unit's failure, not the run's
                    crashed.append((futures[fut], exc))
                    continue
                finish(result)
            if not done and check is not None:
                check(len(pending))
    finally:
        if executor is None:
            pool.shutdown(cancel_futures=True)
    return crashed


def run_units(
    units: Sequence[Unit],
    out_dir: Path,
    jobs: int = 1,
    progress: Callable[[int, int, UnitResult], None] | None = None,
    executor: Executor | None = None,
    stored: dict[str, UnitResult] | None = None,
) -> list[UnitResult]:
    """Run every unit not yet stored in ``out_dir/units``; return all results in unit order.
    ``stored``: the reusable stored results of ``units`` (:func:`stored_results`), when the
    caller has already read them."""
    units_dir = out_dir / "units"
    units_dir.mkdir(parents=True, exist_ok=True)
    done = load_finished(units_dir, units) if stored is None else dict(stored)
    todo = [u for u in units if u.key not in done]
    check_unit_paths(units_dir, todo)
    total, count = len(units), len(done)

    expected = {u.key: u.fingerprint() for u in todo}

    def finish(result: UnitResult) -> None:
        nonlocal count
        if result.fingerprint != expected[result.key]:
            raise RuntimeError(
                f"unit {result.key} came back with another fingerprint: the worker runs a "
                "different armbench (code or version); install the same one everywhere"
            )
        write_atomic(units_dir / f"{result.key}.json", json.dumps(result.to_json()))
        done[result.key] = result
        count += 1
        if progress is not None:
            progress(count, total, result)

    local = list(todo)
    if todo and (jobs > 1 or executor is not None):
        ok = {
            c.name: c.sendable() for c in {u.controller.name: u.controller for u in todo}.values()
        }
        remote = [u for u in todo if ok[u.controller.name]]
        local = [u for u in todo if not ok[u.controller.name]]
        for name in sorted({u.controller.name for u in local}):
            notify(
                f"controller {name!r} cannot be sent to a worker process (it is neither "
                "importable as module:attr nor picklable): its units run in the main process"
            )
        crashed = _run_remote(remote, executor, jobs, finish)
        if crashed and executor is None:  # once more, on a fresh pool
            notify(
                f"{len(crashed)} unit(s) lost their worker process; retrying them once on "
                "fresh workers"
            )
            again = [u for u, _ in crashed]
            crashed = _run_remote(again, None, jobs, finish)
        for unit, exc in crashed:
            finish(error_result(unit, f"the worker running it failed: {exc!r}"))
    for unit in local:
        finish(run_unit(unit))
    return [done[u.key] for u in units]
