"""How the report's figures tell controllers and quantities apart: one style per controller
for a whole run, and axis labels with the plant's joints and units.

:func:`controller_styles` gives every controller of a run a distinct (colour, line style,
marker) from its place in the run's sorted controller list, so the same controller looks the
same in every figure of the run, whatever subset a figure shows. Ten colours (matplotlib's
``tab10``) times four line styles cover 40 controllers; beyond that a marker is added.

:func:`axis_labels` names each joint's output and input with the plant's physical quantity
and unit (:data:`armbench.envs.params.PLANT_QUANTITIES`): ``q1 [rad]``/``tau1 [N m]`` for the
two-link arms, ``y [V]``/``u [V]`` for the [Marques] arm (potentiometer and motor voltage),
``x [m]``/``f [N]`` for the [CS223A] block.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from armbench.envs.params import plant_quantities
from armbench.envs.tasks import TASKS

#: matplotlib's ``tab10`` colours, in order
COLOURS = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
    "#bcbd22",
    "#17becf",
)
LINESTYLES = ("-", "--", "-.", ":")
MARKERS = ("", "o", "s", "^", "v", "D", "x", "+")


@dataclass(frozen=True)
class Style:
    """One controller's look: a colour, a line style and a marker (``""``: none)."""

    colour: str
    linestyle: str
    marker: str = ""

    def line_kwargs(self) -> dict[str, object]:
        """Keyword arguments for ``Axes.plot`` (a marker every tenth of the line)."""
        kw: dict[str, object] = {"color": self.colour, "linestyle": self.linestyle}
        if self.marker:
            kw |= {"marker": self.marker, "markevery": 0.1, "markersize": 4}
        return kw


def controller_styles(names: Iterable[str]) -> dict[str, Style]:
    """A distinct :class:`Style` for every name, from its place among the sorted names.

    Examples
    --------
    >>> s = controller_styles(["lqr", "pd"])
    >>> s["lqr"] != s["pd"]
    True
    """
    out = {}
    for i, name in enumerate(sorted(set(names))):
        colour = COLOURS[i % len(COLOURS)]
        combo = i // len(COLOURS)
        linestyle = LINESTYLES[combo % len(LINESTYLES)]
        marker = MARKERS[(combo // len(LINESTYLES)) % len(MARKERS)]
        out[name] = Style(colour, linestyle, marker)
    return out


@dataclass(frozen=True)
class AxisLabels:
    """Per joint, the label of its output axis and of its input axis."""

    outputs: tuple[str, ...]
    inputs: tuple[str, ...]


def axis_labels(task: str, n_joints: int) -> AxisLabels:
    """The output and input axis labels of ``task``'s joints, with the plant's units (generic
    ``y``/``u`` labels without a unit for a task armbench does not know)."""
    if task not in TASKS:
        return AxisLabels(
            tuple(f"y{j + 1}" for j in range(n_joints)), tuple(f"u{j + 1}" for j in range(n_joints))
        )
    q = plant_quantities(TASKS[task].plant)
    if q.output_unit == "V":
        out_sym, in_sym = "potentiometer y", "motor voltage u"
    elif q.motion == "linear":
        out_sym, in_sym = "position x", "force f"
    else:
        out_sym, in_sym = "angle q", "torque τ"
    suffix = (lambda j: str(j + 1)) if n_joints > 1 else (lambda j: "")
    return AxisLabels(
        tuple(f"{out_sym}{suffix(j)} [{q.output_unit}]" for j in range(n_joints)),
        tuple(f"{in_sym}{suffix(j)} [{q.input_unit}]" for j in range(n_joints)),
    )
