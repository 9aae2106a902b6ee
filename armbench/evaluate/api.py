"""``armbench.evaluate.evaluate(...)``: plan, validate, run and report a comparison."""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import armbench
from armbench.evaluate.controllers import ControllerSpec, default_controllers, resolve
from armbench.evaluate.episodes import design_env
from armbench.evaluate.report import build_report, leaderboard_markdown
from armbench.evaluate.results import sort_rows, write_tables
from armbench.evaluate.runner import (
    Row,
    Unit,
    UnitResult,
    load_finished,
    run_units,
    write_atomic,
)
from armbench.evaluate.scenarios import Case, Scenario, select, suite

DEFAULT_OUT = Path("armbench-results")
#: Evaluation seeds are FIRST_SEED, FIRST_SEED + 1, ...: away from the seeds training uses
#: (0 .. n_envs - 1 for the first episodes of a run seeded 0).
FIRST_SEED = 1000


@dataclass(frozen=True)
class Evaluation:
    """What a finished evaluation returns (everything is also in ``out_dir``)."""

    out_dir: Path
    rows: list[Row]
    units: list[UnitResult]
    report: str
    wall_time_s: float
    reused: int  # units loaded from an earlier (interrupted or identical) run

    @property
    def controller_steps(self) -> int:
        """Controller decisions simulated for the results (stored units included)."""
        return sum(u.controller_steps for u in self.units)


def _available_cpus() -> int:
    """CPUs this process may run on (the affinity mask, not the machine's count)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def _check_out_dir(out_dir: Path) -> None:
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        probe = out_dir / ".armbench-write-test"
        probe.write_text("ok")
        probe.unlink()
    except OSError as exc:
        raise ValueError(
            f"cannot write the results directory {out_dir} ({exc.strerror}); pass a writable "
            "--out DIR"
        ) from exc


def plan(
    cases: Sequence[tuple[Scenario, Case]],
    controllers: Sequence[ControllerSpec],
    seeds: Sequence[int],
    explicit: bool,
) -> list[Unit]:
    """Every applicable (controller, case) pair as a unit, in a stable order.

    With ``explicit`` controllers (named by the user), one that applies to none of the cases
    is an error (e.g. an agent trained for another task).
    """
    units = []
    used = dict.fromkeys((c.name for c in controllers), False)
    envs: dict[tuple[str, str], Any] = {}
    for scenario, case in cases:
        key = (scenario.name, case.label)
        env = envs.setdefault(key, design_env(scenario.design_config(case)))
        for ctrl in controllers:
            if ctrl.applies_to(scenario.task, env):
                if ctrl.kind == "agent" and not used[ctrl.name]:
                    ctrl.build(env)  # the observation layout must match, checked up front
                used[ctrl.name] = True
                run_seeds = tuple(seeds) if scenario.kind == "episode" else (0,)
                units.append(Unit(ctrl, scenario, case, run_seeds))
    unused = [name for name, ok in used.items() if not ok]
    if explicit and unused:
        tasks = sorted({s.task for s, _ in cases})
        detail = {c.name: c.agent_task for c in controllers if c.name in unused}
        raise ValueError(
            f"controller(s) {unused} apply to none of the selected scenarios (tasks {tasks}); "
            f"agents run only on their training task's scenarios ({detail}). Choose scenarios "
            "of that task or drop the controller"
        )
    return units


def evaluate(
    suite_name: str | None = None,
    scenarios: Sequence[str] | None = None,
    controllers: Sequence[str] | None = None,
    seeds: int | None = None,
    out_dir: str | Path = DEFAULT_OUT,
    jobs: int | None = None,
    progress: Callable[[int, int, UnitResult], None] | None = None,
    executor: Executor | None = None,
    scheduler: str | None = None,
    command: str = "",
    video: bool = False,
) -> Evaluation:
    """Run a comparison and write ``results.csv``, ``results.json``, ``report.md``, figures.

    Parameters
    ----------
    suite_name : str, optional
        ``quick`` (the default when no scenarios are given), ``standard`` or ``robustness``.
    scenarios : sequence of str, optional
        Scenario names (every case) or ``name/case`` entries.
    controllers : sequence of str, optional
        Registry names, aliases, shipped agents or agent directories; default every classical
        baseline and every shipped agent, each where it applies.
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
        side by side, drawn from the stored traces (:mod:`armbench.evaluate.video`;
        ``armbench[render]``), linked from ``report.md``. Default False.
    """
    start = time.perf_counter()
    if scenarios and suite_name is not None:
        raise ValueError("give either a suite or a list of scenarios, not both")
    if scenarios:
        cases = select(list(scenarios))
        default_seeds = 10
        selection = ",".join(scenarios)
    else:
        cases, default_seeds = suite(suite_name or "quick")
        selection = f"suite {suite_name or 'quick'}"
    n_seeds = default_seeds if seeds is None else seeds
    if not isinstance(n_seeds, int) or n_seeds < 1:
        raise ValueError(f"seeds must be an integer >= 1, got {seeds!r}")
    n_jobs = _available_cpus() if jobs is None else jobs
    if not isinstance(n_jobs, int) or n_jobs < 1:
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    if controllers and len(set(controllers)) != len(controllers):
        twice = sorted({c for c in controllers if list(controllers).count(c) > 1})
        raise ValueError(f"controller(s) {twice} named more than once; name each once")
    specs = [resolve(c) for c in controllers] if controllers else default_controllers()
    # an agent is its weights (a shipped name and its directory are the same agent); a
    # classical controller is its registry name and design options
    identities = {
        ("agent", s.digest)
        if s.kind == "agent"
        else (s.base, repr(sorted(s.design_kwargs.items())))
        for s in specs
    }
    if len(identities) != len(specs):
        raise ValueError(
            "two controller entries name the same agent or the same controller with the same "
            "design options; name each once"
        )
    if video:
        from armbench.evaluate.video import require_video_dependencies

        require_video_dependencies()
    seed_list = range(FIRST_SEED, FIRST_SEED + n_seeds)
    units = plan(cases, specs, seed_list, explicit=bool(controllers))
    out = Path(out_dir)
    _check_out_dir(out)
    reused = len(load_finished(out / "units", units))
    if scheduler is not None:
        from armbench.evaluate.distributed import dask_executor

        with dask_executor(scheduler) as remote:
            results = run_units(units, out, n_jobs, progress, remote)
    else:
        results = run_units(units, out, n_jobs, progress, executor)
    rows = sort_rows(r for res in results for r in res.rows)
    meta = {
        "command": command,
        "armbench_version": armbench.__version__,
        "selection": selection,
        "seeds": n_seeds,
        "first_seed": FIRST_SEED,
        "controllers": [c.name for c in specs],
        "units": len(units),
        "unit_keys": [u.key for u in units],
        "python": sys.version.split()[0],
        "executor": scheduler or ("custom" if executor is not None else f"{n_jobs} processes"),
    }
    if video:
        from armbench.evaluate.video import write_videos

        meta["videos"] = [v.to_json() for v in write_videos(out, units, results, jobs=n_jobs)]
    write_atomic(out / "run.json", json.dumps(meta, indent=1) + "\n")
    write_tables(rows, out)
    text = build_report(out, rows, meta)
    return Evaluation(out, rows, results, text, time.perf_counter() - start, reused)


def report(out_dir: str | Path) -> str:
    """Rebuild ``report.md`` and the figures of a finished run from its stored results."""
    from armbench.evaluate.results import read_tables

    out = Path(out_dir)
    rows = read_tables(out)
    meta_path = out / "run.json"
    meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
    return build_report(out, rows, meta)


__all__ = ["Evaluation", "evaluate", "leaderboard_markdown", "plan", "report"]
