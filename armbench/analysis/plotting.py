"""Figures without pyplot: armbench draws on ``matplotlib.figure.Figure`` objects.

``matplotlib.use("Agg")`` or pyplot's figure manager in a library call would switch a notebook
user's backend or keep figures alive in pyplot's registry. A ``Figure`` made directly is
rendered by ``Figure.savefig`` (the Agg canvas for PNG) and freed when it is no longer
referenced; the caller's backend and pyplot state are left as they were.
"""

from __future__ import annotations

from typing import Any

from matplotlib.figure import Figure


def new_figure(figsize: tuple[float, float] | None = None, **kwargs: Any) -> Figure:
    """A figure of ``figsize`` [inch], drawn by Agg, not registered with pyplot."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = Figure(figsize=figsize, **kwargs)
    FigureCanvasAgg(fig)
    return fig


def subplots(
    nrows: int = 1, ncols: int = 1, *, figsize: tuple[float, float] | None = None, **kwargs: Any
) -> tuple[Figure, Any]:
    """``pyplot.subplots`` on a :func:`new_figure`: the figure and its axes (same squeezing)."""
    fig = new_figure(figsize)
    return fig, fig.subplots(nrows, ncols, **kwargs)
