"""PNG figures of an evaluation: leaderboard bars, Pareto plots, time responses, robustness
curves."""

from __future__ import annotations

import functools
import io
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from armbench.analysis.plotting import new_figure, subplots
from armbench.evaluate.reporting.styles import Style, axis_labels, controller_styles
from armbench.evaluate.run.results import CellStats, cell_table, index, wilson
from armbench.evaluate.run.runner import Row, die_with_parent, make_executor
from armbench.evaluate.spec.scenarios import SCENARIOS
from armbench.files import write_atomic

MAX_RESPONSE_FIGURES = 120
#: zlib level of the PNG files: 3 takes about half the encoding time of Pillow's default 6
#: for files about 5 % larger (measured on the 65 response figures of a standard run).
PNG_COMPRESS_LEVEL = 3


def _save(fig: Any, path: Path, dpi: int) -> None:
    """Render ``fig`` as PNG and write it atomically (an interrupted report leaves no torn file)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, pil_kwargs={"compress_level": PNG_COMPRESS_LEVEL})
    write_atomic(path, buf.getvalue())


def _tight_layout(fig: Any) -> None:
    """``fig.tight_layout()``, once: matplotlib leaves a placeholder layout engine behind,
    for which ``savefig`` draws the whole figure once more before it renders it (the PNG is
    the same without that pass)."""
    fig.tight_layout()
    fig.set_layout_engine(None)


def _margins(
    fig: Any, *, left: float, right: float, bottom: float, top: float, wspace: float, hspace: float
) -> None:
    """Fixed subplot margins and gaps [inch] (``tight_layout``'s job, without its layout
    passes: a figure with a layout engine is laid out twice more before it is drawn)."""
    w, h = fig.get_size_inches()
    rows, cols = fig.axes[0].get_subplotspec().get_gridspec().get_geometry()
    ax_w = (w - left - right - wspace * (cols - 1)) / cols
    ax_h = (h - bottom - top - hspace * (rows - 1)) / rows
    fig.subplots_adjust(
        left=left / w,
        right=1 - right / w,
        bottom=bottom / h,
        top=1 - top / h,
        wspace=wspace / ax_w,
        hspace=hspace / ax_h,
    )


def _safe(label: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in label)


def leaderboard_figure(
    path: Path, rows: Sequence[Row], cells: Mapping[tuple[str, str], CellStats] | None = None
) -> Path:
    """Success rate per controller and category (horizontal grouped bars, ordered by overall
    success rate; ``cells``: a :func:`~armbench.evaluate.run.results.cell_table` of ``rows``, to
    reuse)."""
    from armbench.evaluate.reporting.report import category_counts
    from armbench.evaluate.spec.scenarios import CATEGORIES

    # ordered by success rate over every episode (not by the pooled rank: controllers that
    # apply to several tasks ran other cases than the agents, so their ranks do not compare;
    # and no ranking is computed here: the report's statistics are computed once, elsewhere)
    counts = category_counts(cell_table(rows) if cells is None else cells)

    def overall(ctrl: str) -> float:
        succ = sum(s for s, _ in counts[ctrl].values())
        return succ / max(1, sum(n for _, n in counts[ctrl].values()))

    names = sorted(counts, key=lambda c: (-overall(c), c))
    fig, ax = subplots(figsize=(8, 0.45 * len(names) + 1.5))
    height = 0.8 / len(CATEGORIES)
    for k, cat in enumerate(CATEGORIES):
        rates = [
            (counts[c][cat][0] / counts[c][cat][1]) if counts[c][cat][1] else 0.0 for c in names
        ]
        ax.barh(np.arange(len(names)) + k * height, rates, height, label=cat)
    ax.set_yticks(np.arange(len(names)) + 0.4 - height / 2)
    ax.set_yticklabels(names)
    ax.invert_yaxis()
    ax.set_xlim(0, 1)
    ax.set_xlabel("success rate [-] (successful episodes / episodes)")
    ax.set_title("Success rate per category, all tasks pooled (ordered by overall success)")
    ax.legend(loc="lower right", fontsize="small")
    _tight_layout(fig)
    _save(fig, path, 90)
    return path


#: A response figure's layout [inch]: axes per joint, margins (the legend's column is added on
#: the right), and the legend's gap to the top-right axes
RESPONSE_AXES_IN = (5.0, 5.5)
RESPONSE_MARGINS_IN = {"left": 0.9, "right": 0.15, "bottom": 0.5, "top": 0.45}
RESPONSE_GAPS_IN = {"wspace": 0.95, "hspace": 0.15}
RESPONSE_LEGEND_GAP_IN = 0.1
RESPONSE_LEGEND_FONT = "x-small"
RESPONSE_DPI = 80
HEATMAP_DPI = 90


def legend_width_in(labels: Sequence[str], ncol: int, dpi: float) -> float:
    """Width [inch] of a legend of ``labels`` in ``ncol`` columns at
    :data:`RESPONSE_LEGEND_FONT` drawn at ``dpi``, from the labels' measured text widths and
    the legend's rcParams spacings (its layout, without drawing it)."""
    import matplotlib
    from matplotlib.font_manager import FontProperties

    prop = FontProperties(size=RESPONSE_LEGEND_FONT)
    em = prop.get_size_in_points() / 72.0
    text = max(_text_width_in(lb, prop, dpi) for lb in labels)
    rc = matplotlib.rcParams
    column = (rc["legend.handlelength"] + rc["legend.handletextpad"]) * em + text
    spacing = (ncol - 1) * rc["legend.columnspacing"] * em
    frame = 0.05  # the frame's line and pixel rounding
    return float(ncol * column + spacing + 2 * rc["legend.borderpad"] * em + frame)


@functools.lru_cache(maxsize=4096)
def _text_width_in(label: str, prop: Any, dpi: float) -> float:
    """Width [inch] of ``label`` in font ``prop`` (a ``FontProperties``; its hash holds the
    resolved size and family, so a change of rcParams is a new entry) as Agg draws it at
    ``dpi``: Agg's own measurement, hinting included, once per label, font and process (the
    figures of a run share their controllers' and cases' names)."""
    from matplotlib.backends.backend_agg import RendererAgg

    width = RendererAgg(1, 1, dpi).get_text_width_height_descent(label, prop, ismath=False)[0]
    return float(width) / dpi


def legend_columns(entries: int) -> int:
    """Columns of a response figure's legend: as many rows as fit beside the output axes
    (the upper half of the figure, less its title and gap)."""
    import matplotlib
    from matplotlib.font_manager import FontProperties

    em = FontProperties(size=RESPONSE_LEGEND_FONT).get_size_in_points() / 72.0
    row = (1.0 + matplotlib.rcParams["legend.labelspacing"]) * em
    rows = max(1, int((RESPONSE_AXES_IN[1] / 2 - 0.3) / row))
    return max(1, math.ceil(entries / rows))


class ResponseCanvases:
    """Response-figure canvases kept between figures, one per joint count: a figure and its
    axes (and their ticks) are built once, and each response figure replaces only the lines,
    the legend and the title (about a third of a response figure's cost; the PNG bytes are
    those of a fresh figure: the colour cycle and the data limits start over). Use one per
    process or drawing loop and :meth:`close` it (or use it as a context manager; a figure
    worker's are released when the worker exits); the legend is replaced by the next
    figure's."""

    def __init__(self) -> None:
        self._figures: dict[int, tuple[Any, Any]] = {}

    def blank(self, n_joints: int, legend_in: float = 0.0) -> tuple[Any, Any]:
        """``(figure, axes (2, n_joints))`` with no lines and fresh data limits, ``legend_in``
        [inch] wider than the axes need (a column on the right for the legend)."""
        if n_joints not in self._figures:
            fig, axes = subplots(2, n_joints, sharex=True, squeeze=False)
            self._figures[n_joints] = (fig, axes)
        fig, axes = self._figures[n_joints]
        w, h = RESPONSE_AXES_IN
        fig.set_size_inches(w * n_joints + legend_in, h)
        margins = {**RESPONSE_MARGINS_IN, "right": RESPONSE_MARGINS_IN["right"] + legend_in}
        _margins(fig, **margins, **RESPONSE_GAPS_IN)
        for ax in axes.flat:
            for line in list(ax.lines):
                line.remove()
            ax.set_prop_cycle(None)  # the first controller's colour again
            ax.ignore_existing_data_limits = True  # limits from the new lines only, as fresh
        return fig, axes

    def close(self) -> None:
        """Release the kept figures."""
        self._figures.clear()

    def __enter__(self) -> ResponseCanvases:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def response_figure(
    path: Path,
    label: str,
    curves: Mapping[str, Mapping[str, Any]],
    canvases: ResponseCanvases | None = None,
    styles: Mapping[str, Style] | None = None,
) -> Path:
    """Outputs vs reference (one row per joint) and inputs of every controller on one case,
    the legend in a column right of the outputs, clear of the curves (``canvases``: kept
    canvases to draw on; None: a figure of its own; ``styles``: the run's
    :func:`~armbench.evaluate.reporting.styles.controller_styles`, default: of these curves).

    Axes carry the plant's joints and units
    (:func:`~armbench.evaluate.reporting.styles.axis_labels`).
    An input panel where a few controllers' inputs are far larger than the others' is scaled
    to the others (:func:`input_range`); the clipped ones are named in the panel."""
    from armbench.evaluate.reporting.report import task_of

    if canvases is None:
        with ResponseCanvases() as own:
            return response_figure(path, label, curves, own, styles)
    styles = controller_styles(curves) if styles is None else styles
    first = next(iter(curves.values()))
    n = np.asarray(first["y"]).shape[1]
    names = [*sorted(curves), "reference"]
    ncol = legend_columns(len(names))
    legend_in = legend_width_in(names, ncol, RESPONSE_DPI) + RESPONSE_LEGEND_GAP_IN
    fig, axes = canvases.blank(n, legend_in)
    labels = axis_labels(task_of(label), n)
    spans = [
        input_range(
            {c: float(np.nanmax(np.abs(np.asarray(tr["u"])[:, j]))) for c, tr in curves.items()}
        )
        for j in range(n)
    ]
    for ctrl, tr in sorted(curves.items()):
        t = np.asarray(tr["t"])
        y, u = np.asarray(tr["y"]), np.asarray(tr["u"])
        kw = styles[ctrl].line_kwargs()
        for j in range(n):
            axes[0, j].plot(t, y[:, j], lw=1.0, label=ctrl, **kw)
            span = spans[j]
            faint = span is not None and ctrl in span[1]  # off scale: drawn faint, behind
            axes[1, j].plot(
                t, u[:, j], lw=0.5 if faint else 0.8, alpha=0.15 if faint else 1.0,
                zorder=1 if faint else 2, **kw,
            )  # fmt: skip
    for j in range(n):
        axes[0, j].plot(
            np.asarray(first["t"]), np.asarray(first["r"])[:, j], "k--", lw=1.0, label="reference"
        )
        axes[0, j].set_ylabel(labels.outputs[j])
        axes[1, j].set_ylabel(labels.inputs[j])
        axes[1, j].set_xlabel("t [s]")
        umax = float(np.asarray(first["u_max"])[j])
        if math.isfinite(umax):
            for sgn in (-1, 1):
                axes[1, j].axhline(sgn * umax, color="grey", lw=0.6, ls=":")
        span = spans[j]
        if span is not None:
            limit, clipped = span
            axes[1, j].set_ylim(-limit, limit)
            axes[1, j].text(
                0.01,
                0.98,
                "off scale (faint): " + ", ".join(clipped),
                transform=axes[1, j].transAxes,
                va="top",
                fontsize="x-small",
                bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8, "pad": 1.0},
                zorder=5,
            )
    top_right = axes[0, n - 1]
    gap = RESPONSE_LEGEND_GAP_IN / top_right.get_position().width / fig.get_size_inches()[0]
    top_right.legend(
        loc="upper left",
        bbox_to_anchor=(1.0 + gap, 1.0),
        borderaxespad=0.0,
        fontsize=RESPONSE_LEGEND_FONT,
        ncol=ncol,
    )
    fig.suptitle(f"{label} (first seed)")
    _save(fig, path, RESPONSE_DPI)
    for ax in axes[1]:  # the kept canvas: the next figure starts without this one's text
        for text in list(ax.texts):
            text.remove()
        ax.set_ylim(auto=True)
    return path


#: An input panel leaves off scale the controllers whose largest input is more than this many
#: times the median of the controllers' largest inputs.
OFF_SCALE_RATIO = 3.0


def input_range(peaks: Mapping[str, float]) -> tuple[float, list[str]] | None:
    """The half-range of an input panel that keeps the typical controllers readable.

    ``peaks``: each controller's largest ``|u|`` on the joint (input units). The controllers
    whose peak exceeds :data:`OFF_SCALE_RATIO` times the median peak (a saturating or
    chattering input) are drawn off scale, named in the panel; the panel spans 1.15 times the
    largest peak of the others. None: no controller is that far out, the full range is
    readable.

    Examples
    --------
    >>> input_range({"a": 10.0, "b": 12.0, "c": 200.0})
    (13.799999999999999, ['c'])
    >>> input_range({"a": 10.0, "b": 12.0}) is None
    True
    """
    finite = {c: p for c, p in peaks.items() if math.isfinite(p)}
    if len(finite) < 2:
        return None
    median = float(np.median(list(finite.values())))
    loud = sorted(c for c, p in finite.items() if p > OFF_SCALE_RATIO * median)
    quiet = [p for c, p in finite.items() if c not in loud]
    if not loud or not quiet or max(quiet) <= 0.0:
        return None
    return 1.15 * max(quiet), loud


def _yerr(values: np.ndarray, ci: np.ndarray) -> np.ndarray:
    """Asymmetric error bars ``(2, n)`` from intervals ``(n, 2)``; none where not finite (a
    lost controller's infinite cost and interval: no bar, and no warning for ``inf - inf``)."""
    with np.errstate(invalid="ignore"):
        lo, hi = values - ci[:, 0], ci[:, 1] - values
    ok = np.isfinite(lo) & np.isfinite(hi)
    return np.where(ok, np.vstack([lo, hi]), 0.0).clip(min=0.0)


def robustness_figure(
    path: Path,
    name: str,
    rows: Sequence[Row],
    cells: Mapping[tuple[str, str], CellStats] | None = None,
) -> Path | None:
    """Success rate and mean cost along the cases of a sweep, per controller (``cells``: as
    :func:`leaderboard_figure`'s)."""
    scenario = SCENARIOS.get(name)
    if scenario is None:
        return None
    labels = scenario.case_names()
    groups = index(rows)
    ctrls = sorted({c for c, lb in groups if lb in labels})
    if not ctrls or len(labels) < 2:
        return None
    cells = cell_table(rows) if cells is None else cells
    fig, (a1, a2) = subplots(1, 2, figsize=(11, 4))
    x = np.arange(len(labels))
    for ctrl in ctrls:
        stats = [cells[(ctrl, lb)] if (ctrl, lb) in groups else None for lb in labels]
        rate = np.array([s.success_rate if s else np.nan for s in stats])
        ci = np.array([wilson(s.successes, s.episodes) if s else (np.nan,) * 2 for s in stats])
        a1.errorbar(x, rate, yerr=_yerr(rate, ci), fmt="o-", capsize=2, elinewidth=0.7, label=ctrl)
        cost = np.array([s.cost_mean if s else np.nan for s in stats])
        cost_ci = np.array([s.cost_ci if s else (np.nan,) * 2 for s in stats])
        a2.errorbar(
            x, cost, yerr=_yerr(cost, cost_ci), fmt="o-", capsize=2, elinewidth=0.7, label=ctrl
        )
    for ax in (a1, a2):
        ax.set_xticks(x)
        ax.set_xticklabels([lb.partition("/")[2] for lb in labels], rotation=30, fontsize="small")
    a1.set_ylabel("success rate (Wilson 95 %)")
    a1.set_ylim(-0.05, 1.05)
    a2.set_ylabel("mean cost (bootstrap 95 %)")
    a2.set_yscale("log")
    a1.legend(fontsize="x-small")
    fig.suptitle(name)
    _tight_layout(fig)
    _save(fig, path, 80)
    return path


def cost_heatmap(
    path: Path, rows: Sequence[Row], cells: Mapping[tuple[str, str], CellStats] | None = None
) -> Path | None:
    """Mean cost of every controller on every case relative to the case's best (log colour),
    with the success fraction written in each cell (``cells``: as
    :func:`leaderboard_figure`'s)."""
    from armbench.evaluate.reporting.report import category

    groups = index(rows)
    cells = cell_table(rows) if cells is None else cells
    labels = sorted({lb for _, lb in groups if category(lb) != "linear"})
    ctrls = sorted({c for c, lb in groups if lb in labels})
    if not labels or not ctrls:
        return None
    ratio = np.full((len(labels), len(ctrls)), np.nan)
    lost = np.zeros((len(labels), len(ctrls)), dtype=bool)
    text = [["" for _ in ctrls] for _ in labels]
    for i, lb in enumerate(labels):
        stats = {c: cells[(c, lb)] for c in ctrls if (c, lb) in groups}
        costs = [s.cost_mean for s in stats.values() if math.isfinite(s.cost_mean)]
        best = min(costs) if costs else math.nan
        for j, c in enumerate(ctrls):
            if c in stats:
                st = stats[c]
                rel = "–"
                if best > 0 and math.isfinite(st.cost_mean):
                    ratio[i, j] = st.cost_mean / best
                    rel = f"{ratio[i, j]:.3g}x"
                elif math.isinf(st.cost_mean):
                    lost[i, j] = True
                    rel = "lost"
                text[i][j] = f"{st.successes}/{st.episodes}\n{rel}"
    finite = ratio[np.isfinite(ratio)]
    # the colour scale spans the data (at least 1 to 100x): 10^4x no longer looks like 100x
    top = max(2.0, math.ceil(math.log10(finite.max()))) if finite.size else 2.0
    shown = np.log10(ratio)
    shown[lost] = top + 1.0  # above the scale: the colour bar's "lost" end
    # fixed margins [inch] from the measured widths of the names (a layout engine would lay out
    # every cell's text twice more): case names on the left, controller names below at 60 deg,
    # then the colour bar and its label on the right
    from matplotlib.font_manager import FontProperties

    case_font, name_font = FontProperties(size="x-small"), FontProperties(size="small")
    left = max(_text_width_in(lb, case_font, HEATMAP_DPI) for lb in labels) + 0.25
    names = max(_text_width_in(c, name_font, HEATMAP_DPI) for c in ctrls)
    bottom = names * math.sin(math.radians(60)) + 0.35
    width, height = 0.75 * len(ctrls) + 2.2, 0.45 * len(labels) + 1.2
    w, h = left + width + 1.3, bottom + height + 0.4
    fig = new_figure(figsize=(w, h))
    ax = fig.add_axes((left / w, bottom / h, width / w, height / h))
    cax = fig.add_axes(((left + width + 0.2) / w, bottom / h, 0.2 / w, height / h))
    from matplotlib import colormaps
    from matplotlib.colors import Normalize

    cmap = colormaps["YlOrRd"].with_extremes(over="black", bad="white")
    norm = Normalize(0.0, top)
    im = ax.imshow(shown, aspect="auto", cmap=cmap, norm=norm)
    for i in range(len(labels)):
        for j in range(len(ctrls)):
            v = shown[i, j]
            r, g, b, _ = cmap(norm(v)) if math.isfinite(v) else (1.0, 1.0, 1.0, 1.0)
            dark = 0.299 * r + 0.587 * g + 0.114 * b < 0.5  # the cell's luminance
            ax.text(
                j, i, text[i][j], ha="center", va="center", fontsize=7,
                color="white" if dark else "black", linespacing=1.1,
            )  # fmt: skip
    ax.set_xticks(range(len(ctrls)))
    ax.set_xticklabels(ctrls, rotation=60, ha="right", fontsize="small")
    ax.set_yticks(range(len(labels)))
    ax.set_yticklabels(labels, fontsize="x-small")
    bar = fig.colorbar(im, cax=cax, extend="max")
    bar.set_label("log10(mean cost / best) [-]")
    ax.set_title("Cost / best per case (black: lost); text: successes/episodes, cost / best")
    _save(fig, path, HEATMAP_DPI)
    return path


def is_learned(controller: str) -> bool:
    """A shipped agent or an agent directory (``runs/x/agent``), as the evaluator resolves them."""
    from armbench.agents import shipped_agents

    return controller in shipped_agents() or "/" in controller or Path(controller).is_dir()


def pareto_points(rows: Sequence[Row]) -> dict[str, tuple[float, float, float]]:
    """Per controller: mean tracking and rate terms of the score over its finished episodes,
    and its success rate over all its episodes of these rows (``nan`` if it has none)."""
    from armbench.evaluate.reporting.report import category

    vals: dict[str, dict[str, list[float]]] = {}
    for r in rows:
        if r["seed"] is None or r["joint"] is not None or category(r["scenario"]) == "linear":
            continue
        per = vals.setdefault(r["controller"], {"score_tracking": [], "score_rate": [], "ok": []})
        v = float(r["value"])
        if r["metric"] in ("score_tracking", "score_rate") and math.isfinite(v):
            per[r["metric"]].append(v)
        elif r["metric"] == "success":
            per["ok"].append(v)
    return {
        c: (
            float(np.mean(p["score_tracking"])) if p["score_tracking"] else math.nan,
            float(np.mean(p["score_rate"])) if p["score_rate"] else math.nan,
            float(np.mean(p["ok"])) if p["ok"] else math.nan,
        )
        for c, p in vals.items()
    }


def pareto_front(points: Mapping[str, tuple[float, float]]) -> list[str]:
    """The controllers no other one beats on both coordinates (lower is better), by x."""
    front = [
        c
        for c, (x, y) in points.items()
        if not any((x2 <= x and y2 <= y) and (x2 < x or y2 < y) for c2, (x2, y2) in points.items())
    ]
    return sorted(front, key=lambda c: points[c])


def successful_front(points: Mapping[str, tuple[float, float, float]]) -> list[str]:
    """The Pareto front among the controllers with the task's highest success rate: one that
    missed the band more often is never on it, however low its terms."""
    rates = [v[2] for v in points.values() if math.isfinite(v[2])]
    if not rates:
        return pareto_front({c: (v[0], v[1]) for c, v in points.items()})
    top = max(rates)
    return pareto_front({c: (v[0], v[1]) for c, v in points.items() if v[2] == top})


def pareto_figure(
    path: Path, task: str, rows: Sequence[Row], styles: Mapping[str, Style] | None = None
) -> Path | None:
    """Tracking against input rate (the score's two terms, log-log) of every controller on one
    task: each controller in its run-wide colour (``styles``), circles classical, triangles
    learned, filled where it met the success band on every episode, hollow where it missed
    some; the line joins the Pareto front of the most successful controllers
    (:func:`successful_front`); dotted lines are equal tracking + rate. The names are placed
    clear of each other by adjustText."""
    from adjustText import adjust_text
    from matplotlib.ticker import LogLocator, NullFormatter

    pts = {
        c: v for c, v in pareto_points(rows).items() if math.isfinite(v[0]) and math.isfinite(v[1])
    }
    pts = {c: v for c, v in pts.items() if v[0] > 0 and v[1] > 0}
    if not pts:
        return None
    styles = controller_styles(pts) if styles is None else styles
    # fixed margins [inch] (the size is fixed; a layout engine would measure every log tick
    # label twice more)
    w, h = 7.5, 5.5
    fig = new_figure(figsize=(w, h))
    ax = fig.add_axes((0.85 / w, 0.55 / h, (w - 1.1) / w, (h - 0.95) / h))
    xs = np.array([v[0] for v in pts.values()])
    ys = np.array([v[1] for v in pts.values()])
    x_lo, x_hi = xs.min() / 2, xs.max() * 2
    texts = []
    for c, (x, y, ok) in sorted(pts.items()):
        colour = styles[c].colour if c in styles else "grey"
        full = math.isfinite(ok) and ok == 1.0
        ax.scatter(
            x,
            y,
            s=80,
            marker="^" if is_learned(c) else "o",
            facecolors=colour if full else "white",
            edgecolors=colour,
            linewidths=1.5,
            zorder=3,
        )
        texts.append(ax.text(x, y, c, fontsize=7, zorder=4))
    front = successful_front(pts)
    ax.plot([pts[c][0] for c in front], [pts[c][1] for c in front], "k-", lw=0.8, zorder=2)
    ax.set_xscale("log")
    ax.set_yscale("log")
    lo, hi = min(xs.min(), ys.min()), max(xs.max(), ys.max())
    grid = np.geomspace(lo / 10, hi * 10, 200)
    for level in 10.0 ** np.arange(np.floor(np.log10(lo)), np.ceil(np.log10(hi)) + 1):
        ax.plot(grid, level - grid, ":", color="grey", lw=0.5, zorder=1)
    ax.set_xlim(x_lo, x_hi)
    ax.set_ylim(ys.min() / 2, ys.max() * 2)
    for axis in (ax.xaxis, ax.yaxis):  # labels at 1, 2, 5 x 10^k only: no colliding minors
        axis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
        axis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("tracking term: mean (error / success band)^2 per step [-]")
    ax.set_ylabel("input-rate term: mean |du| / (bandwidth x limit x dt) per step [-]")
    ax.scatter([], [], marker="o", c="grey", label="classical")
    ax.scatter([], [], marker="^", c="grey", label="learned")
    ax.scatter([], [], marker="o", facecolors="white", edgecolors="grey", label="missed the band")
    ax.plot([], [], "k-", lw=0.8, label="Pareto front (most successful)")
    ax.legend(loc="upper right", fontsize="x-small")
    ax.set_title(f"{task}: tracking against input rate (lower left is better)")
    adjust_text(texts, ax=ax, expand=(1.1, 1.3), arrowprops={"arrowstyle": "-", "lw": 0.4})
    _save(fig, path, 90)
    return path


def margins_figure(path: Path, label: str, rows: Sequence[Row]) -> Path | None:
    """Disk margin and peak ``|S|`` of every controller on one linear-analysis scenario."""
    from armbench.evaluate.run.results import linear_values

    groups = index(rows)
    vals = {c: linear_values(g) for (c, lb), g in groups.items() if lb == label}
    vals = {c: v for c, v in vals.items() if "disk_margin" in v}
    if not vals:
        return None
    ctrls = sorted(vals)
    fig, (a1, a2) = subplots(1, 2, figsize=(11, 0.35 * len(ctrls) + 1.5), sharey=True)
    y = np.arange(len(ctrls))
    disk = [vals[c]["disk_margin"] if vals[c].get("stable", 1.0) else 0.0 for c in ctrls]
    a1.barh(y, np.nan_to_num(disk, posinf=2.0))
    a1.set_xlabel("disk margin [-] (0: unstable linearisation)")
    peaks = [vals[c].get("peak_sensitivity_db", math.nan) for c in ctrls]
    a2.barh(y, [p if math.isfinite(p) else 0.0 for p in peaks])
    for k, p in enumerate(peaks):  # no bar is not 0 dB: say why there is none
        if not math.isfinite(p):
            a2.text(0.02, k, "no peak |S| (unstable loop)", transform=a2.get_yaxis_transform(),
                    va="center", fontsize="small", color="dimgrey")  # fmt: skip
    a2.set_xlabel("peak |S| [dB] (lower is better)")
    a1.set_yticks(y)
    a1.set_yticklabels(ctrls)
    a1.invert_yaxis()
    fig.suptitle(label)
    _tight_layout(fig)
    _save(fig, path, 80)
    return path


@dataclass(frozen=True)
class FigureInputs:
    """What the figures of one report are drawn from (a figure worker's copy)."""

    fig_dir: Path
    rows: Sequence[Row]
    cells: Mapping[tuple[str, str], CellStats]
    responses: Mapping[str, Mapping[str, Any]]  # scenario label -> controller -> trace

    @functools.cached_property
    def styles(self) -> dict[str, Style]:
        """One style per controller of the run, the same in every figure."""
        return controller_styles({r["controller"] for r in self.rows})


#: A figure worker's inputs and its kept response canvases, set once by its initialiser
#: (:func:`_figure_worker`): with the ``fork`` start method the rows are inherited, not
#: pickled per figure.
_WORKER_INPUTS: list[tuple[FigureInputs, ResponseCanvases]] = []


def _figure_worker(parent_pid: int, inputs: FigureInputs) -> None:
    die_with_parent(parent_pid)
    _WORKER_INPUTS[:] = [(inputs, ResponseCanvases())]


def _draw_in_worker(kind: str, key: str) -> Path | None:
    inputs, canvases = _WORKER_INPUTS[0]
    return draw_figure(inputs, kind, key, canvases)


def figure_list(inputs: FigureInputs) -> list[tuple[str, str]]:
    """The ``(kind, key)`` of every figure of a report, in the report's order."""
    from armbench.evaluate.reporting.report import task_of

    rows = inputs.rows
    out: list[tuple[str, str]] = []
    if any(r["seed"] is not None for r in rows):
        out += [("leaderboard", ""), ("cost_heatmap", "")]
    out += [
        ("pareto", t)
        for t in sorted({task_of(r["scenario"]) for r in rows if r["seed"] is not None})
    ]
    out += [("margins", lb) for lb in sorted({r["scenario"] for r in rows if r["seed"] is None})]
    out += [("response", lb) for lb in sorted(inputs.responses)[:MAX_RESPONSE_FIGURES]]
    out += [("robustness", n) for n, sc in SCENARIOS.items() if "sweep" in sc.tags]
    return out


def draw_figure(
    inputs: FigureInputs, kind: str, key: str, canvases: ResponseCanvases | None = None
) -> Path | None:
    """Draw one figure of :func:`figure_list` (None: it has nothing to show; ``canvases``:
    kept response canvases, see :func:`response_figure`)."""
    from armbench.evaluate.reporting.report import task_of

    d, rows, cells = inputs.fig_dir, inputs.rows, inputs.cells
    if kind == "leaderboard":
        return leaderboard_figure(d / "leaderboard.png", rows, cells)
    if kind == "cost_heatmap":
        return cost_heatmap(d / "cost_heatmap.png", rows, cells)
    if kind == "pareto":
        sel = [r for r in rows if task_of(r["scenario"]) == key]
        return pareto_figure(d / f"pareto_{_safe(key)}.png", key, sel, inputs.styles)
    if kind == "margins":
        return margins_figure(d / f"margins_{_safe(key)}.png", key, rows)
    if kind == "response":
        path = d / f"response_{_safe(key)}.png"
        return response_figure(path, key, inputs.responses[key], canvases, inputs.styles)
    if kind == "robustness":
        return robustness_figure(d / f"robustness_{_safe(key)}.png", key, rows, cells)
    raise ValueError(f"unknown figure kind {kind!r}")


class FigureDrawing:
    """Figures being drawn by worker processes while the caller does other work (e.g. writes
    the results tables): :meth:`result` waits for them. A context manager: leaving it stops
    the workers (cancelling what is not drawn yet when the caller failed)."""

    def __init__(self, inputs: FigureInputs, jobs: int) -> None:
        self._inputs = inputs
        self._todo = figure_list(inputs)
        self._pool: Any = None
        self._futures: list[Any] = []
        self._parallel = jobs > 1 and len(self._todo) >= 2
        self._closed = False
        if self._parallel:
            self._pool = make_executor(jobs, len(self._todo), _figure_worker, (inputs,))
            try:
                self._futures = [
                    self._pool.submit(_draw_in_worker, k, key) for k, key in self._todo
                ]
            except BaseException:
                self.close()
                raise

    def result(self) -> list[Path]:
        """The drawn figures' paths, in the report's order (all drawn here without workers).

        Raises
        ------
        RuntimeError
            The drawing was closed (or its result taken) already.
        """
        if self._closed:
            raise RuntimeError("these figures were stopped or collected already: start anew")
        if not self._parallel:
            self._closed = True
            with ResponseCanvases() as canvases:
                drawn = [draw_figure(self._inputs, k, key, canvases) for k, key in self._todo]
        else:
            try:
                drawn = [f.result() for f in self._futures]
            finally:
                self.close()
        paths = [p for p in drawn if p is not None]
        prune_stale_figures(self._inputs.fig_dir, paths)
        return paths

    def close(self) -> None:
        """Stop the workers (what is not drawn yet is cancelled)."""
        self._closed = True
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None

    def __enter__(self) -> FigureDrawing:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


#: The list of the figures armbench drew last into a ``figures/`` folder (JSON, names only).
FIGURE_LIST = ".armbench-figures.json"


def prune_stale_figures(fig_dir: Path, drawn: Sequence[Path]) -> list[Path]:
    """Delete the figures an earlier run drew into ``fig_dir`` that this one did not (a rerun
    with another selection), and record this run's: only files armbench listed as its own
    are removed, never a file a user put there. Returns the removed files."""
    listing = fig_dir / FIGURE_LIST
    names = {p.name for p in drawn}
    try:
        earlier = json.loads(listing.read_text()) if listing.is_file() else []
    except (OSError, ValueError):
        earlier = []
    removed = []
    for name in earlier if isinstance(earlier, list) else []:
        path = fig_dir / str(name)
        if str(name) not in names and Path(str(name)).name == str(name) and path.is_file():
            path.unlink(missing_ok=True)
            removed.append(path)
    write_atomic(listing, json.dumps(sorted(names)) + "\n")
    return removed


def start_figures(
    out_dir: Path,
    rows: Sequence[Row],
    unit_keys: Sequence[str] | None = None,
    *,
    units: Sequence[dict[str, Any]] | None = None,
    cells: Mapping[tuple[str, str], CellStats] | None = None,
    jobs: int = 1,
) -> FigureDrawing:
    """Start drawing every figure of the report into ``out_dir/figures`` (see
    :func:`write_figures`; with ``jobs > 1`` in that many worker processes, which draw while
    the caller goes on)."""
    from armbench.evaluate.reporting.report import traces, unit_files

    if units is None:
        units = unit_files(out_dir, unit_keys)
    by_label: dict[str, dict[str, Any]] = {}
    for (ctrl, label), tr in traces(units).items():
        by_label.setdefault(label, {})[ctrl] = tr
    inputs = FigureInputs(
        out_dir / "figures", rows, cell_table(rows) if cells is None else cells, by_label
    )
    inputs.fig_dir.mkdir(parents=True, exist_ok=True)
    return FigureDrawing(inputs, jobs)


def write_figures(
    out_dir: Path,
    rows: Sequence[Row],
    unit_keys: Sequence[str] | None = None,
    *,
    units: Sequence[dict[str, Any]] | None = None,
    cells: Mapping[tuple[str, str], CellStats] | None = None,
    jobs: int = 1,
) -> list[Path]:
    """Every figure of the report into ``out_dir/figures``; returns their paths.

    The response figures are drawn from the traces of ``units`` (as
    :func:`armbench.evaluate.reporting.report.unit_files` reads them; None: the units stored in
    ``out_dir``, those of ``unit_keys`` only when given: the run's own units). With
    ``jobs > 1`` the figures are drawn by that many worker processes (the same PNG bytes).
    ``cells``: a :func:`~armbench.evaluate.run.results.cell_table` of ``rows``, to reuse."""
    with start_figures(out_dir, rows, unit_keys, units=units, cells=cells, jobs=jobs) as drawing:
        return drawing.result()
