"""``armbench.evaluate.evaluate(...)``: plan, validate, run and report a comparison."""

from __future__ import annotations

import contextlib
import hashlib
import json
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import armbench
from armbench.agents import load
from armbench.baselines.targets import ControllerSpecError
from armbench.evaluate.reporting.figures import prune_stale_figures, start_figures, write_figures
from armbench.evaluate.reporting.report import (
    ReportDocument,
    TaskTables,
    build_report,
    leaderboard_markdown,
    unit_files,
)
from armbench.evaluate.reporting.tables import LeaderboardRow, to_pandas, write_summary_tables
from armbench.evaluate.reporting.timing import DecisionTime
from armbench.evaluate.run.controllers import (
    ControllerSpec,
    default_controllers,
    expand_groups,
    probe,
    resolve,
)
from armbench.evaluate.run.episodes import design_env
from armbench.evaluate.run.notices import notify
from armbench.evaluate.run.results import cell_table, sort_rows, write_tables
from armbench.evaluate.run.runner import (
    Row,
    Unit,
    UnitResult,
    available_cpus,
    notify_jobs_cap,
    run_units,
    stored_results,
    write_atomic,
)
from armbench.evaluate.run.storage import ResultsLock, check_writable
from armbench.evaluate.shipping.residual_cards import residual_markdown
from armbench.evaluate.spec.scenarios import Case, Scenario, select, suite

DEFAULT_OUT = Path("armbench-results")
#: Evaluation seeds are FIRST_SEED, FIRST_SEED + 1, ...: away from the seeds training uses
#: (0 .. n_envs - 1 for the first episodes of a run seeded 0).
FIRST_SEED = 1000
#: Most seeds per case one run takes (memory and time grow with it; 10,000 episodes of a case
#: is a Monte Carlo study's size).
MAX_SEEDS = 10_000


@dataclass(frozen=True)
class Evaluation:
    """What a finished evaluation returns (everything is also in ``out_dir``).

    Attributes
    ----------
    out_dir : Path
        The results directory.
    rows : list of dict
        ``results.csv``'s tidy rows (controller, scenario, seed, metric, joint, value).
    units : list of UnitResult
        Every unit's stored result.
    report : str
        ``report.md``'s markdown.
    wall_time_s : float
        The run's wall time [s].
    reused : int
        Units loaded from an earlier (interrupted or identical) run.
    leaderboard : list of LeaderboardRow
        ``leaderboard.csv``: every task's leaderboard (:mod:`armbench.evaluate.reporting.tables`).
    decision_times : list of DecisionTime
        ``decision_time.csv``: each controller's decision time per task.
    """

    out_dir: Path
    rows: list[Row] = field(repr=False)
    units: list[UnitResult] = field(repr=False)
    report: str = field(repr=False)
    wall_time_s: float
    reused: int
    leaderboard: list[LeaderboardRow] = field(default_factory=list, repr=False)
    decision_times: list[DecisionTime] = field(default_factory=list, repr=False)
    #: the report's per-task statistics of ``rows`` (for printing leaderboards without
    #: computing them again)
    tables: TaskTables | None = field(default=None, repr=False, compare=False)

    def __repr__(self) -> str:
        return (
            f"Evaluation(out_dir={str(self.out_dir)!r}, rows={len(self.rows)}, "
            f"units={len(self.units)}, reused={self.reused}, "
            f"wall_time_s={self.wall_time_s:.1f})"
        )

    @property
    def controller_steps(self) -> int:
        """Controller decisions simulated for the results (stored units included)."""
        return sum(u.controller_steps for u in self.units)

    def to_pandas(self, table: str = "results") -> Any:
        """``results``, ``leaderboard`` or ``decision_time`` as a ``pandas.DataFrame``
        (:func:`armbench.evaluate.reporting.tables.to_pandas`; needs ``armbench[pandas]``)."""
        records: dict[str, Sequence[Any]] = {
            "results": self.rows,
            "leaderboard": self.leaderboard,
            "decision_time": self.decision_times,
        }
        if table not in records:
            raise ValueError(f"unknown table {table!r}; choose one of {', '.join(sorted(records))}")
        return to_pandas(records[table])


def plan(
    cases: Sequence[tuple[Scenario, Case]],
    controllers: Sequence[ControllerSpec],
    seeds: Sequence[int],
    explicit: bool,
) -> list[Unit]:
    """Every applicable (controller, case) pair as a unit, in a stable order.

    User code is checked against the controller contract on the design env of each task it
    applies to (the first case of the task), and its actions there join its identity. With
    ``explicit`` controllers (named by the user), a failed check and a controller that applies
    to none of the cases are errors; a default (plugin) controller that fails is left out of
    that task with a notice.
    """
    envs: dict[tuple[str, str], Any] = {}
    for scenario, case in cases:
        envs.setdefault((scenario.name, case.label), design_env(scenario.design_config(case)))
    specs, skip = [], {}
    for ctrl in controllers:
        checked, skip[ctrl.name] = _check_user_code(ctrl, cases, envs, explicit)
        specs.append(checked)
    units = []
    used = dict.fromkeys((c.name for c in specs), False)
    for scenario, case in cases:
        env = envs[(scenario.name, case.label)]
        for ctrl in specs:
            if scenario.task in skip[ctrl.name] or not ctrl.applies(scenario.task, env):
                continue
            if ctrl.kind == "agent" and not used[ctrl.name]:
                ctrl.build(env)  # the observation layout must match, checked up front
            used[ctrl.name] = True
            run_seeds = tuple(seeds) if scenario.kind == "episode" else (0,)
            units.append(Unit(ctrl, scenario, case, run_seeds))
    unused = [name for name, ok in used.items() if not ok]
    if explicit and unused:
        tasks = sorted({s.task for s, _ in cases})
        detail = {c.name: c.agent_task for c in specs if c.name in unused and c.agent_task}
        raise ValueError(
            f"controller(s) {unused} apply to none of the selected scenarios (tasks {tasks}); "
            f"agents run only on their training task's scenarios ({detail}), user code where "
            "its applies_to says. Choose scenarios of that task or drop the controller"
        )
    return units


def _check_user_code(
    ctrl: ControllerSpec,
    cases: Sequence[tuple[Scenario, Case]],
    envs: dict[tuple[str, str], Any],
    explicit: bool,
) -> tuple[ControllerSpec, set[str]]:
    """Probe user code once per task; its spec with the probes in its digest, and the tasks it
    is left out of."""
    if ctrl.kind != "user":
        return ctrl, set()
    first: dict[str, Any] = {}
    for scenario, case in cases:
        env = envs[(scenario.name, case.label)]
        if scenario.task not in first and ctrl.applies(scenario.task, env):
            first[scenario.task] = env
    digests, batched, skipped = [ctrl.digest], True, set()
    for task, env in sorted(first.items()):
        try:
            digest, ok = probe(ctrl, env)
        except ControllerSpecError as exc:
            if explicit:
                raise
            notify(f"controller {ctrl.name!r} is left out of task {task!r}: {exc}")
            skipped.add(task)
            continue
        digests.append(f"{task}:{digest}")
        batched &= ok
    identity = hashlib.sha256("|".join(digests).encode()).hexdigest()
    return replace(ctrl, digest=identity, batched=batched), skipped


def residual_pairs(specs: Sequence[ControllerSpec]) -> list[list[str]]:
    """``[agent, base, task]`` of every residual agent of the run whose base runs too (by its
    registry name, as the base's display name)."""
    names = {s.name for s in specs if s.kind == "classical"}
    out = []
    for spec in specs:
        if spec.kind != "agent" or spec.agent_task is None:
            continue
        record = load(spec.base).meta.get("residual")
        if record is not None and record["base"] in names:
            out.append([spec.name, str(record["base"]), spec.agent_task])
    return out


def evaluate(
    suite_name: str | None = None,
    scenarios: Sequence[str] | None = None,
    controllers: Sequence[Any] | None = None,
    seeds: int | None = None,
    out_dir: str | Path = DEFAULT_OUT,
    jobs: int | None = None,
    progress: Callable[[int, int, UnitResult], None] | None = None,
    executor: Executor | None = None,
    scheduler: str | None = None,
    command: str = "",
    video: bool = False,
    figures: bool = True,
) -> Evaluation:
    """Run a comparison and write ``results.csv``, ``results.json``, ``report.md``, figures.

    Parameters
    ----------
    suite_name : str, optional
        ``quick`` (the default when no scenarios are given), ``standard`` or ``robustness``.
    scenarios : sequence of str, optional
        Scenario names (every case) or ``name/case`` entries.
    controllers : sequence, optional
        Freely mixed: registry names and aliases (shipped baselines, registered and plugin
        controllers), shipped agents, agent directories, ``module:attr`` import paths,
        controller objects (SB3's ``predict``), factories ``env -> controller``, SB3 models or
        :class:`armbench.agents.SB3Model`; each optionally as a ``(display_name, entry)`` pair
        (or ``"NAME=SPEC"``), and the agent groups ``agents`` (the newest generation),
        ``agents-v0``, ``agents-v2``, ``agents-all`` (:func:`armbench.agents.agent_groups`).
        Default: every classical baseline, every registered or plugin controller and the newest
        generation of every shipped agent, each where it applies. See
        :mod:`armbench.evaluate.run.controllers` and the contract in
        :mod:`armbench.baselines.catalog`.
    seeds : int, optional
        Number of seeds per case, ``FIRST_SEED`` (1000) onwards (default: the suite's, 10 for
        a list of scenarios).
    out_dir : path
        Results directory; finished units there are reused (resumable).
    jobs : int, optional
        Worker processes (default: the machine's CPU count).
    executor : concurrent.futures.Executor, optional
        Run units on this executor instead of a local process pool.
    scheduler : str, optional
        Address of a Dask ``distributed`` scheduler to run the units on (``armbench[dist]``).
    video : bool, optional
        Also write ``videos/<case>.mp4``: the first seed of each episode case, every controller
        side by side, drawn from the stored traces (:mod:`armbench.evaluate.reporting.video`;
        ``armbench[render]``), linked from ``report.md``. Default False.
    figures : bool, optional
        Draw the report's PNG figures (default True). Without them the report says so;
        :func:`report` (``armbench report OUT``) draws them later from the stored results.
    """
    start = time.perf_counter()
    cases, n_seeds, selection = _selection(suite_name, scenarios, seeds)
    n_jobs = _job_count(jobs, local=executor is None and scheduler is None)
    out = Path(out_dir)
    specs = _controller_specs(controllers, out)
    if video:
        from armbench.evaluate.reporting.video import require_video_dependencies

        require_video_dependencies()
    units = plan(cases, specs, range(FIRST_SEED, FIRST_SEED + n_seeds), explicit=bool(controllers))
    check_writable(out)
    specs = _planned_specs(specs, units)
    unversioned = sorted({c.name for c in specs if not c.reusable})
    if unversioned:
        notify(
            f"controller(s) {unversioned} have neither a version nor a source file: their "
            "results are recomputed on every run (give them a version attribute to reuse them)"
        )
    with ResultsLock(out, command):
        results, rejected, reused = _run(units, out, n_jobs, progress, executor, scheduler)
        rows = sort_rows(r for res in results for r in res.rows)
        meta = {
            "command": command,
            "armbench_version": armbench.__version__,
            "selection": selection,
            "seeds": n_seeds,
            "first_seed": FIRST_SEED,
            "controllers": [c.name for c in specs],
            "controller_sources": {c.name: c.source for c in specs},
            "unversioned": unversioned,
            "residual_pairs": residual_pairs(specs),
            "recomputed_invalid": sorted(rejected),
            "units": len(units),
            "unit_keys": [u.key for u in units],
            "python": sys.version.split()[0],
            "executor": scheduler or ("custom" if executor is not None else f"{n_jobs} processes"),
        }
        if video:
            from armbench.evaluate.reporting.video import write_videos

            meta["videos"] = [v.to_json() for v in write_videos(out, units, results, jobs=n_jobs)]
        write_atomic(out / "run.json", json.dumps(meta, indent=1) + "\n")
        finished = [r.as_dict() for r in results]
        text, tables = _write_outputs(out, rows, meta, finished, n_jobs if figures else 0)
        board, times = write_summary_tables(out, tables, finished)
    return Evaluation(
        out, rows, results, text, time.perf_counter() - start, reused, board, times, tables
    )


def _selection(
    suite_name: str | None, scenarios: Sequence[str] | None, seeds: int | None
) -> tuple[list[tuple[Scenario, Case]], int, str]:
    """The cases to run, the seeds per case and how the run names its selection."""
    if scenarios and suite_name is not None:
        raise ValueError("give either a suite or a list of scenarios, not both")
    if scenarios:
        cases, default_seeds, selection = select(list(scenarios)), 10, ",".join(scenarios)
    else:
        cases, default_seeds = suite(suite_name or "quick")
        selection = f"suite {suite_name or 'quick'}"
    n_seeds = default_seeds if seeds is None else seeds
    if isinstance(n_seeds, bool) or not isinstance(n_seeds, int) or n_seeds < 1:
        raise ValueError(f"seeds must be an integer >= 1, got {seeds!r}")
    if n_seeds > MAX_SEEDS:
        raise ValueError(
            f"seeds={n_seeds} is above the limit of {MAX_SEEDS} per case (each seed is an episode "
            "of every case and controller); run several --out directories for more"
        )
    return cases, n_seeds, selection


def _controller_specs(controllers: Sequence[Any] | None, out: Path) -> list[ControllerSpec]:
    """The entries resolved (groups expanded; each named once), or the default controllers."""
    entries = expand_groups(controllers) if controllers else controllers
    texts = [c for c in entries or () if isinstance(c, str)]
    if len(set(texts)) != len(texts):
        twice = sorted({c for c in texts if texts.count(c) > 1})
        raise ValueError(f"controller(s) {twice} named more than once; name each once")
    specs = [resolve(c, out / "imported") for c in entries] if entries else default_controllers()
    _check_unique(specs)
    return specs


def _run(
    units: Sequence[Unit],
    out: Path,
    n_jobs: int,
    progress: Callable[[int, int, UnitResult], None] | None,
    executor: Executor | None,
    scheduler: str | None,
) -> tuple[list[UnitResult], dict[str, str], int]:
    """Every unit's result (the stored ones reused), the stored ones that failed their check
    (key -> why) and how many were reused."""
    stored, rejected = stored_results(out / "units", units)
    if rejected:
        notify(
            f"{len(rejected)} stored unit(s) failed their integrity check and are recomputed "
            f"(e.g. {next(iter(rejected))}: {next(iter(rejected.values()))})"
        )
    if scheduler is not None:
        from armbench.evaluate.run.distributed import dask_executor

        with dask_executor(scheduler) as remote:
            results = run_units(units, out, n_jobs, progress, remote, stored)
    else:
        results = run_units(units, out, n_jobs, progress, executor, stored)
    return list(results), rejected, len(stored)


def _job_count(jobs: int | None, local: bool) -> int:
    """``jobs`` validated (None: the CPUs this process may use); ``local``: the units run in
    this machine's pools, whose cap (:func:`~armbench.evaluate.run.runner.make_executor`) is
    announced once here."""
    n_jobs = available_cpus() if jobs is None else jobs
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, int) or n_jobs < 1:
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    if local:
        notify_jobs_cap(n_jobs)
    return n_jobs


def _write_outputs(
    out: Path,
    rows: Sequence[Row],
    meta: dict[str, Any],
    finished: Sequence[dict[str, Any]],
    figure_jobs: int,
) -> tuple[str, TaskTables]:
    """``results.csv``/``.json``, the figures (none when ``figure_jobs`` is 0; drawn by worker
    processes while this one computes the tasks' statistics and writes the tables) and
    ``report.md``; the report's text and the tables it was built from."""
    cells = cell_table(rows)
    drawing = (
        start_figures(out, rows, units=finished, cells=cells, jobs=figure_jobs)
        if figure_jobs
        else None
    )
    if drawing is None and (out / "figures").is_dir():
        prune_stale_figures(out / "figures", [])  # the report links none: none of ours stay
    with drawing if drawing is not None else contextlib.nullcontext():
        tables = TaskTables.build(rows, cells=cells)
        write_tables(rows, out)
        drawn = drawing.result() if drawing is not None else None
    return build_report(
        out,
        rows,
        meta,
        drawn,
        finished,
        tables,
        residual_markdown(rows, meta.get("residual_pairs", ())),
    ).text, tables


def _check_unique(specs: Sequence[ControllerSpec]) -> None:
    """Each controller once, and each display name once."""
    # an agent is its weights (a shipped name and its directory are the same agent); a
    # classical controller is its registry name and design options; user code is its code
    identities = {
        ("agent", s.digest)
        if s.kind == "agent"
        else (s.kind, s.base, repr(sorted(s.design_kwargs.items())), s.digest, id(s.obj))
        for s in specs
    }
    if len(identities) != len(specs):
        raise ValueError(
            "two controller entries name the same agent or the same controller with the same "
            "design options; name each once"
        )
    names = [s.name for s in specs]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(
            f"controller name(s) {twice} named more than once; name each entry once, or give "
            "one a display name: (name, entry) in Python, NAME=SPEC on the command line"
        )


def _planned_specs(specs: Sequence[ControllerSpec], units: Sequence[Unit]) -> list[ControllerSpec]:
    """The specs as planned (user code with its probed identity)."""
    planned = {u.controller.name: u.controller for u in units}
    return [planned.get(s.name, s) for s in specs]


def report(out_dir: str | Path, command: str = "") -> str:
    """Rebuild ``report.md`` and the figures of a finished run from its stored results and
    return the report's markdown (:func:`report_document` gives it by sections).

    Raises
    ------
    ResultsBusyError
        Another armbench command (an ``evaluate`` or ``report``) writes into the folder.
    """
    return report_document(out_dir, command).text


def report_document(out_dir: str | Path, command: str = "") -> ReportDocument:
    """Rebuild ``report.md`` and the figures of a finished run from its stored results,
    holding the folder's lock (:class:`~armbench.evaluate.run.storage.ResultsLock`) throughout,
    and return the report by sections.

    Raises
    ------
    ResultsBusyError
        Another armbench command (an ``evaluate`` or ``report``) writes into the folder.
    """
    from armbench.evaluate.run.results import read_tables

    out = Path(out_dir)
    if not out.is_dir():
        read_tables(out)  # its error names what is missing; the lock would create the folder
    with ResultsLock(out, command or "armbench report"):  # as evaluate: one writer per folder
        rows = read_tables(out)
        meta_path = out / "run.json"
        meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
        units = unit_files(out, meta.get("unit_keys"))
        tables = TaskTables.build(rows)
        drawn = write_figures(out, rows, units=units, cells=tables.cells)
        document = build_report(
            out,
            rows,
            meta,
            drawn,
            units,
            tables,
            residual_markdown(rows, meta.get("residual_pairs", ())),
        )
        write_summary_tables(out, tables, units)
        return document


__all__ = [
    "Evaluation",
    "evaluate",
    "leaderboard_markdown",
    "plan",
    "report",
    "report_document",
]
