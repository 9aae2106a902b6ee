"""What a control engineer reads off the figures: units on every axis, one style per
controller across a run, readable inputs when one controller saturates, a Pareto front of the
successful controllers only."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

import armbench.evaluate.reporting.figures as figures
from armbench.envs.params import PLANT_QUANTITIES
from armbench.envs.tasks import TASKS
from armbench.evaluate import evaluate
from armbench.evaluate.reporting.figures import input_range, successful_front, write_figures
from armbench.evaluate.reporting.report import unit_files
from armbench.evaluate.reporting.styles import axis_labels, controller_styles
from armbench.evaluate.run.results import read_tables

#: a two-link arm (rad, N m), the Marques arm (V, V) and the CS223A block (m, N)
SCENARIOS = ["khan-quintic", "marques-steps-stable/1V", "block-coulomb-disturbance"]


@pytest.fixture(scope="module")
def drawn(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """Every figure of a small run, with the matplotlib figure captured as it is saved."""
    import json

    out = tmp_path_factory.mktemp("styles")
    evaluate(
        scenarios=SCENARIOS, controllers=["pd", "lqr", "pid"], seeds=1, out_dir=out, jobs=1,
        figures=False,
    )  # fmt: skip
    rows = read_tables(out)
    units = unit_files(out, json.loads((out / "run.json").read_text())["unit_keys"])
    seen: dict[str, Any] = {}
    original = figures._save

    def capture(fig: Any, path: Path, dpi: int) -> None:
        seen[path.name] = {
            "ylabels": [ax.get_ylabel() for ax in fig.axes],
            "lines": {
                ln.get_label(): (ln.get_color(), ln.get_linestyle(), ln.get_marker())
                for ax in fig.axes[:1]
                for ln in ax.lines
            },
        }
        original(fig, path, dpi)

    figures._save = capture  # type: ignore[assignment]
    try:
        write_figures(out, rows, units=units, jobs=1)
    finally:
        figures._save = original  # type: ignore[assignment]
    return seen


def test_every_response_axis_names_the_joint_and_the_plant_unit(drawn: dict[str, Any]) -> None:
    responses = {k: v for k, v in drawn.items() if k.startswith("response_")}
    assert len(responses) == len(SCENARIOS)
    units = {"khan": ("rad", "N m"), "marques": ("V", "V"), "block": ("m", "N")}
    for name, fig in responses.items():
        key = next(k for k in units if k in name)
        out_unit, in_unit = units[key]
        labels = fig["ylabels"]
        n = len(labels) // 2
        assert all(lb.endswith(f"[{out_unit}]") for lb in labels[:n]), labels
        assert all(lb.endswith(f"[{in_unit}]") for lb in labels[n:]), labels
        assert not any("units)" in lb for lb in labels)


def test_axis_labels_of_every_task_carry_its_units() -> None:
    for task, cfg in TASKS.items():
        q = PLANT_QUANTITIES[cfg.plant]
        n = 2 if cfg.plant in ("bhadra", "khan", "textbook-rr") else 1
        labels = axis_labels(task, n)
        assert all(f"[{q.output_unit}]" in lb for lb in labels.outputs)
        assert all(f"[{q.input_unit}]" in lb for lb in labels.inputs)


def test_no_two_controllers_share_a_style_and_each_keeps_it(drawn: dict[str, Any]) -> None:
    styles = controller_styles([f"c{i}" for i in range(45)])  # beyond the 10 colours
    assert len(set(styles.values())) == 45
    seen: dict[str, tuple[Any, ...]] = {}
    for name, fig in drawn.items():
        if not name.startswith("response_"):
            continue
        lines = {k: v for k, v in fig["lines"].items() if k != "reference"}
        assert len(set(lines.values())) == len(lines), (name, lines)
        for ctrl, style in lines.items():
            assert seen.setdefault(ctrl, style) == style  # the same in every figure


def test_a_saturating_controller_leaves_the_input_panel_readable() -> None:
    limit, off = input_range({"lqr": 10.0, "pd": 14.0, "mpc": 9.0, "v0-agent": 200.0})
    assert off == ["v0-agent"] and limit == pytest.approx(1.15 * 14.0)
    assert input_range({"lqr": 10.0, "pd": 14.0}) is None


def test_the_pareto_front_runs_through_successful_controllers_only() -> None:
    pts = {
        "lqr": (1.0, 1.0, 1.0),
        "mpc": (0.5, 2.0, 1.0),
        "hinf-loopshaping": (0.1, 0.1, 0.0),  # dominates both, but missed the band
    }
    assert successful_front(pts) == ["mpc", "lqr"]
    assert figures.pareto_front({c: v[:2] for c, v in pts.items()}) == ["hinf-loopshaping"]
