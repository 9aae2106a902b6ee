"""``armbench reproduce``: every document's published numbers, one table shared with the tests."""

from __future__ import annotations

import contextlib
import io
import json
import re
from pathlib import Path

import pytest

from armbench.cli import main
from armbench.evaluate.papers.published import DOCUMENTS, PUBLISHED, Published, published
from armbench.evaluate.papers.reproduce import ROW_KEYS, row

TESTS = Path(__file__).resolve().parents[2]
#: how the document tests read the table: published("key") / value("key") / PUBLISHED["key"]
USE = re.compile(r"""(?:\bpublished|\bvalue|PUBLISHED\[)\(?\s*["']([a-z0-9]+/[^"']+)["']""")
#: ... and a whole printed [Marques] controller: marques_table("1ms")
TABLE = re.compile(r"""\bmarques_table\(\s*["'](\w+)["']""")


def _used_keys() -> set[str]:
    used: set[str] = set()
    for path in TESTS.rglob("test_*.py"):
        if path.name == Path(__file__).name:
            continue
        text = path.read_text()
        used |= set(USE.findall(text))
        for variant in TABLE.findall(text):
            used |= {k for k in PUBLISHED if k.startswith(f"marques/{variant}_")}
    return used


def _cli(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(argv))
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def rows() -> list[dict]:
    code, out, _ = _cli("reproduce", "--json")
    assert code == 0
    return json.loads(out)


def _entry(r: dict) -> Published:
    (entry,) = [
        p for p in PUBLISHED.values() if p.document == r["document"] and p.quantity == r["quantity"]
    ]
    return entry


def test_every_document_has_rows_and_every_published_number_a_row(rows: list[dict]) -> None:
    assert {r["document"] for r in rows} == set(DOCUMENTS)
    assert sorted(_entry(r).key for r in rows) == sorted(PUBLISHED)


def test_json_rows_have_exactly_the_documented_keys(rows: list[dict]) -> None:
    for r in rows:
        extra = {"reason"} if r["status"] == "differs" else set()
        assert set(r) == set(ROW_KEYS) | extra, r
        assert r["status"] in ("match", "differs")


def test_verdicts_follow_rel_error_and_printed_precision(rows: list[dict]) -> None:
    for r in rows:
        entry = _entry(r)
        assert r["published"] == entry.value
        assert (r["status"] == "match") == entry.agrees(r["measured"]), r
        if entry.bound == "value" and entry.value != 0:
            within = r["rel_error"] <= entry.tolerance / abs(entry.value) * (1 + 1e-9)
            assert within == (r["status"] == "match"), r


def test_differs_rows_carry_their_documented_reason(rows: list[dict]) -> None:
    differs = [r for r in rows if r["status"] == "differs"]
    assert differs  # [Bhadra]'s LQG/LTR, the 20 ms [Marques] controller, ...
    for r in differs:
        assert r["reason"] == _entry(r).reason and r["reason"], r
    keys = {_entry(r).key for r in differs}
    assert {"bhadra/ltr_overshoot_q1", "marques/20ms_holds_stable"} <= keys


def test_rows_agree_with_what_the_document_tests_assert(rows: list[dict]) -> None:
    """The document tests read the same table: every key they use is a row with that value,
    and a number they assert is reproduced is a ``match`` here."""
    used = _used_keys()
    assert len(used) > 100, sorted(set(PUBLISHED) - used)
    by_key = {_entry(r).key: r for r in rows}
    for key in sorted(used):
        assert key in by_key, key
        assert by_key[key]["published"] == published(key).value
        if published(key).reason is None:
            assert by_key[key]["status"] == "match", by_key[key]


def test_a_row_can_fail() -> None:
    entry = published("keel/rho")
    assert row(entry, entry.value).status == "match"
    bad = row(entry, entry.value + 3 * entry.tolerance)
    assert bad.status == "differs" and bad.reason == "no documented reason (a regression?)"
    assert row(published("bhadra/ltr_overshoot_q1"), 9.0).status == "match"
    assert row(published("khan/epsilon_ok"), 0.2).status == "differs"


def test_unknown_document_is_a_clear_error() -> None:
    code, _, err = _cli("reproduce", "bhadar")
    assert code == 2
    assert "unknown document 'bhadar'" in err and "did you mean 'bhadra'" in err
    assert "bhadra, cs223a, keel, khan, marques" in err


def test_out_writes_tables_and_figures(tmp_path: Path) -> None:
    code, out, _ = _cli("reproduce", "keel", "--out", str(tmp_path))
    assert code == 0 and "rho" in out
    md = (tmp_path / "reproduce.md").read_text()
    assert "![keel-psm-sweep](figures/keel-psm-sweep.png)" in md and "*Original:*" in md
    data = json.loads((tmp_path / "reproduce.json").read_text())
    assert [r["document"] for r in data] == ["keel", "keel"]
    assert (tmp_path / "figures" / "keel-psm-sweep.png").stat().st_size > 1000
