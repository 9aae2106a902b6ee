"""Issue 3/6, finding 7: a rerun with another selection removes the figures armbench drew for
the earlier one (and only those)."""

from __future__ import annotations

from pathlib import Path

from armbench.evaluate import evaluate
from armbench.evaluate.reporting.figures import FIGURE_LIST, prune_stale_figures

KW = {"controllers": ["pd"], "seeds": 1, "jobs": 1}


def test_a_rerun_with_another_selection_leaves_no_stale_figure(tmp_path: Path) -> None:
    evaluate(scenarios=["khan-quintic", "khan-payload"], out_dir=tmp_path, **KW)  # type: ignore[arg-type]
    figures = tmp_path / "figures"
    before = {p.name for p in figures.glob("*.png")}
    assert any("khan-payload" in n for n in before)
    (figures / "my-notes.png").write_bytes(b"a user's own file")
    evaluate(scenarios=["khan-quintic"], out_dir=tmp_path, **KW)  # type: ignore[arg-type]
    after = {p.name for p in figures.glob("*.png")}
    assert not any("khan-payload" in n for n in after)
    assert "my-notes.png" in after  # not armbench's: kept
    report = (tmp_path / "report.md").read_text()
    assert all(f"figures/{n}" in report for n in after - {"my-notes.png"})


def test_prune_removes_only_listed_plain_names(tmp_path: Path) -> None:
    (tmp_path / "a.png").write_bytes(b"")
    (tmp_path / "b.png").write_bytes(b"")
    (tmp_path / FIGURE_LIST).write_text('["a.png", "b.png", "../escape.png"]')
    (tmp_path.parent / "escape.png").write_bytes(b"")
    removed = prune_stale_figures(tmp_path, [tmp_path / "a.png"])
    assert [p.name for p in removed] == ["b.png"]
    assert (tmp_path.parent / "escape.png").is_file()
    assert (tmp_path / FIGURE_LIST).read_text().strip() == '["a.png"]'
