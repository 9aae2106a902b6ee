"""The report's shared work: figures drawn by worker processes, statistics computed once, one
BLAS thread per unit."""

from __future__ import annotations

import json
import multiprocessing
from pathlib import Path
from typing import Any

import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from armbench.baselines import make
from armbench.evaluate import evaluate
from armbench.evaluate.reporting.figures import start_figures, write_figures
from armbench.evaluate.reporting.report import (
    TaskTables,
    build_report,
    leaderboard_markdown,
    task_leaderboard_markdown,
    task_of,
    unit_files,
)
from armbench.evaluate.run.results import read_tables

#: a tracking case, a sweep (robustness figure) and a linear analysis (margins figure)
SCENARIOS = ["marques-steps-stable/1V", "khan-friction-sweep", "khan-tracking-linear"]


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run")
    evaluate(
        scenarios=SCENARIOS, controllers=["pd", "lqr"], seeds=2, out_dir=out, jobs=1, figures=False
    )
    return out


def _stored(out: Path) -> tuple[list[dict[str, Any]], list[dict[str, Any]], dict[str, Any]]:
    meta = json.loads((out / "run.json").read_text())
    return read_tables(out), unit_files(out, meta["unit_keys"]), meta


def test_figures_drawn_by_workers_are_the_serial_figures(run: Path) -> None:
    rows, units, _ = _stored(run)
    serial = write_figures(run, rows, units=units, jobs=1)
    first = {p.name: p.read_bytes() for p in serial}
    for p in serial:
        p.unlink()
    parallel = write_figures(run, rows, units=units, jobs=2)
    assert [p.name for p in parallel] == [p.name for p in serial]  # the report's order
    assert {p.name: p.read_bytes() for p in parallel} == first
    kinds = {name.split("_")[0].removesuffix(".png") for name in first}
    assert {"leaderboard", "pareto", "margins", "response", "robustness"} <= kinds


def test_an_error_while_the_workers_draw_stops_them(run: Path) -> None:
    rows, units, _ = _stored(run)
    with (
        pytest.raises(RuntimeError, match="writing the tables failed"),
        start_figures(run, rows, units=units, jobs=2),
    ):
        assert multiprocessing.active_children()  # the workers are drawing
        raise RuntimeError("writing the tables failed")
    assert multiprocessing.active_children() == []


@pytest.mark.parametrize("n_joints", [1, 2])
def test_response_figure_keeps_every_label_inside_its_canvas(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, n_joints: int
) -> None:
    """Fixed margins (no tight_layout): long tick labels, axis labels, the legend and the
    title all lie inside the figure, no axes' labels reach into other axes, and the legend
    lies beside the axes, over none of them."""
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from armbench.evaluate.reporting import figures

    t = np.linspace(0.0, 5.0, 200)
    y = 1.5708 + 2.5e-4 * np.sin(np.outer(t, np.arange(1, n_joints + 1)))  # long tick labels
    u = -2000.0 * np.cos(np.outer(t, np.ones(n_joints)))
    trace = {"t": t, "y": y, "u": u, "r": y, "u_max": [2000.0] * n_joints}
    curves = {f"controller-with-a-long-name-{k}": trace for k in range(12)}
    drawn: list[Any] = []
    monkeypatch.setattr(figures, "_save", lambda fig, path, dpi: drawn.append(fig))
    figures.response_figure(tmp_path / "r.png", "bhadra-step-q1", curves)
    fig = drawn[0]
    canvas_agg = FigureCanvasAgg(fig)  # closed by response_figure: draw it again
    canvas_agg.draw()
    renderer = canvas_agg.get_renderer()
    canvas = fig.bbox
    boxes = [ax.get_tightbbox(renderer) for ax in fig.axes]
    for box in [*boxes, fig._suptitle.get_window_extent(renderer)]:
        assert canvas.x0 <= box.x0 and box.x1 <= canvas.x1, (box, canvas)
        assert canvas.y0 <= box.y0 and box.y1 <= canvas.y1, (box, canvas)
    for a in fig.axes:  # no axes' labels reach into another one's frame
        for b, box in zip(fig.axes, boxes, strict=True):
            if b is not a:
                assert not a.get_window_extent(renderer).overlaps(box), (a, b)
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    assert len(legends) == 1  # one legend, in a column of its own: over no curve
    legend_box = legends[0].get_window_extent(renderer)
    assert all(not ax.get_window_extent(renderer).overlaps(legend_box) for ax in fig.axes)
    assert len(legends[0].get_texts()) == len(curves) + 1  # every controller and the reference


def _trace(n_joints: int, scale: float, u_max: float, samples: int) -> dict[str, Any]:
    import numpy as np

    t = np.linspace(0.0, 2.0, samples)
    y = scale * np.sin(np.outer(t, np.arange(1, n_joints + 1)))
    u = scale * 3.0 * np.cos(np.outer(t, np.ones(n_joints)))
    return {"t": t, "y": y, "u": u, "r": 0.5 * y, "u_max": [u_max] * n_joints}


def test_response_figures_on_kept_canvases_are_fresh_figures_byte_for_byte(
    tmp_path: Path,
) -> None:
    """One canvas drawn on again and again (another joint count in between, a larger then a
    smaller data range, fewer controllers, an unlimited input) gives each figure's PNG as a
    figure of its own: no line, legend, colour or data limit carries over."""
    from armbench.evaluate.reporting import figures

    cases = [
        ("wide", {f"c{k}": _trace(2, 100.0, 400.0, 300) for k in range(5)}),
        ("one-joint", {"a": _trace(1, 1.0, 2.0, 200), "b": _trace(1, 2.0, 2.0, 200)}),
        ("narrow", {f"d{k}": _trace(2, 0.01, float("inf"), 150) for k in range(2)}),
        ("again-wide", {"z": _trace(2, 50.0, 60.0, 300)}),
    ]
    with figures.ResponseCanvases() as canvases:
        for name, curves in cases:
            kept = figures.response_figure(tmp_path / f"kept-{name}.png", name, curves, canvases)
            alone = figures.response_figure(tmp_path / f"alone-{name}.png", name, curves)
            assert kept.read_bytes() == alone.read_bytes(), name


def test_pareto_figure_keeps_every_label_inside_its_canvas(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Fixed margins (no layout engine): the axes' labels, the title and long controller names
    at the far right and far left stay inside the figure, and no two names overlap (adjustText
    places them)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from armbench.evaluate.reporting import figures

    rows: list[dict[str, Any]] = []
    points = [(1e-3, 5.0), (1e3, 1e-4), (3.0, 0.2), (999.0, 80.0), (0.86, 1.0), (3.93, 2.0)]
    for k, (tracking, rate) in enumerate(points):  # the last two at 49 % and 59 % of the axis
        name = f"a-controller-with-a-long-name-{k}" + ("-and-more-to-it" if k >= 4 else "")
        for scenario, metric, value in [
            ("khan-quintic", "score_tracking", tracking),
            ("khan-quintic", "score_rate", rate),
            ("khan-friction-sweep/x0.5", "success", float(k % 2)),
        ]:
            row = {"scenario": scenario, "controller": name, "seed": 1000, "joint": None}
            rows.append(row | {"metric": metric, "value": value})
    drawn: list[Any] = []
    monkeypatch.setattr(figures, "_save", lambda fig, path, dpi: drawn.append(fig))
    figures.pareto_figure(tmp_path / "p.png", "khan-tracking", rows)
    fig = drawn[0]
    canvas_agg = FigureCanvasAgg(fig)
    canvas_agg.draw()
    renderer = canvas_agg.get_renderer()
    (ax,) = fig.axes  # no colour bar: each controller has its run-wide colour
    names = [t for t in ax.texts if t.get_text().startswith("a-controller")]
    assert len(names) == 6
    boxes = [t.get_window_extent(renderer) for t in names]
    for box in [ax.get_tightbbox(renderer), *boxes]:
        assert fig.bbox.x0 <= box.x0 and box.x1 <= fig.bbox.x1, box
        assert fig.bbox.y0 <= box.y0 and box.y1 <= fig.bbox.y1, box
    for i, a in enumerate(boxes):
        assert not any(a.overlaps(b) for b in boxes[i + 1 :]), names[i].get_text()


def test_cost_heatmap_keeps_every_name_inside_its_canvas(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Fixed margins from the measured names (no layout engine): long case names on the
    left, long rotated controller names below, the title and the colour bar with its label
    lie inside the figure at the saved resolution, and the colour bar is clear of the map."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from armbench.evaluate.reporting import figures

    rows: list[dict[str, Any]] = []
    cases = ["khan-quintic", "marques-interval-vertices/Km+J+B+-and-a-much-longer-case-name"]
    for k in range(4):
        name = f"a-controller-with-a-long-name-{k}" + ("-and-more-to-it" * (k % 2))
        for scenario in cases:
            for metric, value in [("cost", 1.0 + k), ("success", 1.0)]:
                row = {"scenario": scenario, "controller": name, "seed": 1000, "joint": None}
                rows.append(row | {"metric": metric, "value": value})
    drawn: list[tuple[Any, int]] = []
    monkeypatch.setattr(figures, "_save", lambda fig, path, dpi: drawn.append((fig, dpi)))
    figures.cost_heatmap(tmp_path / "h.png", rows)
    fig, dpi = drawn[0]
    fig.set_dpi(dpi)
    canvas_agg = FigureCanvasAgg(fig)
    canvas_agg.draw()
    renderer = canvas_agg.get_renderer()
    ax, cax = fig.axes
    assert [t.get_text() for t in ax.get_yticklabels()] == cases
    for box in [ax.get_tightbbox(renderer), cax.get_tightbbox(renderer)]:
        assert fig.bbox.x0 <= box.x0 and box.x1 <= fig.bbox.x1, box
        assert fig.bbox.y0 <= box.y0 and box.y1 <= fig.bbox.y1, box
    assert not ax.get_window_extent(renderer).overlaps(cax.get_tightbbox(renderer))


def test_a_report_from_shared_tables_is_the_report_computed_alone(run: Path) -> None:
    rows, units, meta = _stored(run)
    alone = build_report(run, rows, meta, None).text
    document = build_report(run, rows, meta, None, units, TaskTables.build(rows))
    shared = document.text
    assert shared == alone
    assert shared == (run / "report.md").read_text()
    # the summary is the report's head, up to the pooled leaderboard, found by name
    assert document.summary == shared.split("## All tasks pooled")[0].rstrip()
    assert document.section("pooled").lines[0] == "## All tasks pooled"
    with pytest.raises(KeyError, match="no section 'nope'"):
        document.section("nope")
    # each task's table as computed from that task's rows only, without shared cells
    tasks = {task_of(r["scenario"]) for r in rows}
    assert {"khan-tracking", "marques-stable"} <= tasks
    for task in tasks:
        sel = [r for r in rows if task_of(r["scenario"]) == task]
        assert f"### {task}\n\n{task_leaderboard_markdown(sel)}\n" in shared
    assert leaderboard_markdown(rows) in shared


class ThreadProbe:
    """A controller that records how many threads the loaded BLAS libraries may use."""

    version = "probe-1"

    def __init__(self, env: Any) -> None:
        self.inner = make("lqr", env)
        self.seen: set[int] = set()

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> Any:
        self.seen |= {lib["num_threads"] for lib in threadpool_info()}
        return self.inner.predict(observation, state, episode_start, deterministic)


def test_units_run_with_one_blas_thread_and_restore_the_callers(tmp_path: Path) -> None:
    probes: list[ThreadProbe] = []

    def factory(env: Any) -> ThreadProbe:
        probes.append(ThreadProbe(env))
        return probes[-1]

    with threadpool_limits(limits=2):  # the caller's setting, to be restored
        evaluate(
            scenarios=["marques-steps-stable/1V"],
            controllers=[("probe", factory)],
            seeds=1,
            out_dir=tmp_path,
            jobs=1,
            figures=False,
        )
        after = {lib["num_threads"] for lib in threadpool_info()}
    # the unit's instance is built last (the planner may build one to probe the code first,
    # outside any unit: it sees the caller's 2 threads)
    assert probes[-1].seen == {1}
    assert after == {2}
    errors = [r["value"] for r in read_tables(tmp_path) if r["metric"] == "error"]
    assert errors == [0.0]


def test_error_bars_of_a_lost_controller_are_none_and_raise_no_warning() -> None:
    import warnings

    import numpy as np

    from armbench.evaluate.reporting import figures

    values = np.array([2.0, np.inf, np.nan])
    ci = np.array([[1.0, 4.0], [np.inf, np.inf], [np.nan, np.nan]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        bars = figures._yerr(values, ci)
    assert bars.tolist() == [[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]


@pytest.mark.parametrize("jobs", [1, 2])
def test_figures_are_collected_once_and_not_after_they_were_stopped(run: Path, jobs: int) -> None:
    rows, units, _ = _stored(run)
    with start_figures(run, rows, units=units, jobs=jobs) as drawing:
        assert drawing.result()
        with pytest.raises(RuntimeError, match="collected already"):
            drawing.result()  # not drawn again in this process
    stopped = start_figures(run, rows, units=units, jobs=jobs)
    stopped.close()
    with pytest.raises(RuntimeError, match="stopped"):
        stopped.result()


def test_leaderboard_and_decision_time_csv_agree_with_the_report(run: Path) -> None:
    """The tables as data: every task's leaderboard line and every decision-time line of
    report.md is a row of leaderboard.csv / decision_time.csv, in the same order."""
    import csv

    from armbench.evaluate.reporting.tables import to_pandas

    report = (run / "report.md").read_text()
    board = list(csv.DictReader((run / "leaderboard.csv").open()))
    times = list(csv.DictReader((run / "decision_time.csv").open()))
    assert board and times
    section = report.split("## Leaderboard by task")[1].split("## All tasks pooled")[0]
    printed = [
        line
        for line in section.splitlines()
        if line.startswith("| ") and not line.startswith("| controller")
    ]
    assert [x.split("|")[1].strip() for x in printed] == [r["controller"] for r in board]
    for line, r in zip(printed, board, strict=True):
        cells = [c.strip() for c in line.split("|")]
        assert cells[2].split(" ")[0] == r["position"]
        mark = {"no": ""}.get(r["versus_best"], r["versus_best"])
        assert cells[3] == mark
        assert int(cells[7]) == int(r["episodes"])
        assert float(r["success_rate"]) == int(r["successes"]) / int(r["episodes"])
    timing = report.split("## Decision time")[1]
    for t in times:
        line = next(
            x for x in timing.splitlines() if x.startswith(f"| {t['controller']} | {t['task']} |")
        )
        assert f"| {int(t['decisions_timed'])} |" in line
        assert float(t["decision_period_us"]) > 0
    frame = to_pandas([{"controller": r["controller"], "task": r["task"]} for r in board])
    assert list(frame.columns) == ["controller", "task"] and len(frame) == len(board)
