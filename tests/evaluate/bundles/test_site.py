"""The leaderboard site: merging bundles, refusing incompatible ones, escaping, and the site
in a real browser (the system Chromium driven by Playwright; .ci/run installs both)."""

from __future__ import annotations

import json
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from armbench.cli import main
from armbench.evaluate.bundles.bundle import Bundle
from armbench.evaluate.bundles.bundlefiles import BundleError, write_manifest
from armbench.evaluate.bundles.site import build_site
from armbench.evaluate.run.results import to_csv
from armbench.evaluate.run.storage import decode_value, rows_digest

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def _rename(bundle: Path, dest: Path, old: str, new: str) -> Path:
    """A copy of ``bundle`` with controller ``old`` renamed ``new`` everywhere, re-hashed."""
    shutil.copytree(bundle, dest)
    meta = json.loads((dest / "bundle.json").read_text())
    for e in meta["entries"]:
        e["name"] = new if e["name"] == old else e["name"]
    for u in meta["units"]:
        u["controller"] = new if u["controller"] == old else u["controller"]
    (dest / "bundle.json").write_text(json.dumps(meta))
    units = {}
    for u in meta["units"]:
        path = dest / "units" / f"{u['key']}.json"
        doc = json.loads(path.read_text())
        for r in doc["rows"]:
            r["controller"] = new if r["controller"] == old else r["controller"]
        doc["controller"] = new if doc["controller"] == old else doc["controller"]
        doc["rows_sha256"] = rows_digest(
            [{**r, "value": decode_value(r["value"])} for r in doc["rows"]]
        )
        path.write_text(json.dumps(doc))
        units[u["key"]] = doc
    (dest / "results.csv").write_text(to_csv(Bundle(dest, meta, units).rows()))
    write_manifest(dest)
    return dest


def test_site_pages(site_dir: Path) -> None:
    index = (site_dir / "index.html").read_text()
    assert 'id="leaderboard-khan-tracking"' in index and "plotly" in index
    assert "http://" not in index.replace("http://www.w3.org", "") and "https://" not in index
    for name in ("lqr", "pd", "sac-khan-tracking-v2"):
        assert f'href="entries/{name}.html"' in index
    agent = (site_dir / "entries" / "sac-khan-tracking-v2.html").read_text()
    assert "<h2>Card</h2>" in agent and "<video" in agent and "Provenance" in agent
    assert (site_dir / "scenarios" / "khan-quintic.html").is_file()
    assert (site_dir / "assets" / "tablesort-LICENCE.txt").is_file()


def test_crafted_names_are_escaped(small_bundle: Path, tmp_path: Path) -> None:
    evil = "<script>alert(1)</script>"
    crafted = _rename(small_bundle, tmp_path / "evil", "pd", evil)
    site = build_site([crafted], tmp_path / "site")
    pages = [p.read_text() for p in site.index.parent.rglob("*.html")]
    assert not any(evil in page for page in pages)
    assert any("&lt;script&gt;alert(1)&lt;/script&gt;" in page for page in pages)


def test_merge_and_refusals(small_bundle: Path, tmp_path: Path) -> None:
    other = _rename(small_bundle, tmp_path / "other", "pd", "pd-renamed")
    site = build_site([small_bundle, other], tmp_path / "merged")
    assert "pd-renamed" in site.entries and "pd" in site.entries
    # one name, other results: refused
    meta = json.loads((other / "bundle.json").read_text())
    key = next(u["key"] for u in meta["units"] if u["controller"] == "lqr")
    doc = json.loads((other / "units" / f"{key}.json").read_text())
    next(r for r in doc["rows"] if r["metric"] == "cost")["value"] *= 2.0
    doc["rows_sha256"] = rows_digest(
        [{**r, "value": decode_value(r["value"])} for r in doc["rows"]]
    )
    (other / "units" / f"{key}.json").write_text(json.dumps(doc))
    units = {
        u["key"]: json.loads((other / "units" / f"{u['key']}.json").read_text())
        for u in meta["units"]
    }
    (other / "results.csv").write_text(to_csv(Bundle(other, meta, units).rows()))
    write_manifest(other)
    with pytest.raises(BundleError, match=r"controller 'lqr' is in .* with other results"):
        build_site([small_bundle, other], tmp_path / "m2")
    # another definition of a scenario: refused, naming it
    third = _rename(small_bundle, tmp_path / "third", "pd", "pd-3")
    meta = json.loads((third / "bundle.json").read_text())
    meta["suite"]["scenarios"][0]["digest"] = "f" * 64
    meta["suite"]["scenarios"][0]["version"] = 99
    (third / "bundle.json").write_text(json.dumps(meta))
    write_manifest(third)
    assert main(["leaderboard", str(small_bundle), str(third), "--html", str(tmp_path / "m3")]) == 2
    with pytest.raises(BundleError, match=r"scenario 'khan-quintic' differs: v\d+ .* and v99"):
        build_site([small_bundle, third], tmp_path / "m3")


# --- in a real browser ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    """Headless Chromium (skipped only when no Chromium or Playwright is installed)."""
    if not CHROMIUM.is_file():
        pytest.skip("no /usr/bin/chromium (apt-get install chromium; .ci/run installs it)")
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        yield chromium
        chromium.close()


@pytest.fixture
def page(browser: Any) -> Iterator[Any]:
    """A page that records console errors and uncaught exceptions (``page.errors``)."""
    context = browser.new_context()
    pg = context.new_page()
    errors: list[str] = []
    pg.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.errors = errors
    yield pg
    context.close()


def _images_loaded(pg: Any) -> list[str]:
    """The images of the page that did not load."""
    return pg.evaluate(
        "Array.from(document.images).filter(i => !(i.complete && i.naturalWidth > 0))"
        ".map(i => i.src)"
    )


def _column(pg: Any, table: str, col: int) -> list[str]:
    return pg.eval_on_selector_all(
        f"{table} tbody tr",
        f"rows => rows.map(r => r.children[{col}].getAttribute('data-sort'))",
    )


def test_site_in_a_browser(site_dir: Path, page: Any) -> None:
    page.goto((site_dir / "index.html").as_uri())
    table = "#leaderboard-khan-tracking"
    headers = page.eval_on_selector_all(f"{table} thead th", "hs => hs.map(h => h.textContent)")
    # sort by the controller's name, then by the median decision time (a number)
    page.click(f"{table} thead th:nth-child(1)")
    names = _column(page, table, 0)
    assert names in (sorted(names), sorted(names, reverse=True)) and len(names) == 4
    col = headers.index("decision time median [µs]")
    page.click(f"{table} thead th:nth-child({col + 1})")
    first = [float(v) for v in _column(page, table, col)]
    page.click(f"{table} thead th:nth-child({col + 1})")
    second = [float(v) for v in _column(page, table, col)]
    assert {tuple(first), tuple(second)} == {
        tuple(sorted(first)),
        tuple(sorted(first, reverse=True)),
    }
    assert first != second  # the click reversed the order
    assert page.evaluate("document.querySelectorAll('.plotly-graph-div .main-svg').length") > 0
    assert _images_loaded(page) == []
    # follow a link to an entry page
    page.click("a[href='entries/sac-khan-tracking-v2.html']")
    page.wait_for_load_state("load")
    assert page.url.endswith("entries/sac-khan-tracking-v2.html")
    assert page.text_content("h1") == "sac-khan-tracking-v2"
    assert page.evaluate("document.images.length") > 0 and _images_loaded(page) == []
    played = page.evaluate(
        """async () => {
            const v = document.querySelector('video');
            v.muted = true;
            await v.play();
            await new Promise(r => setTimeout(r, 500));
            return {time: v.currentTime, error: v.error && v.error.code, width: v.videoWidth};
        }"""
    )
    assert played["error"] is None and played["time"] > 0 and played["width"] > 0, played
    page.goto((site_dir / "scenarios" / "khan-quintic.html").as_uri())
    assert page.evaluate("document.images.length") > 0 and _images_loaded(page) == []
    assert page.errors == []


def test_docs_leaderboard_page(small_bundle: Path, tmp_path: Path) -> None:
    import importlib.util

    root = Path(__file__).resolve().parents[3]
    spec = importlib.util.spec_from_file_location(
        "armbench_pages", root / "docs" / "_ext" / "armbench_pages.py"
    )
    assert spec is not None and spec.loader is not None
    pages = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(pages)
    (page,) = pages.leaderboard_page(tmp_path, small_bundle, tmp_path / "extra")
    assert "../leaderboard/index.html" in page.read_text()
    assert (tmp_path / "extra" / "leaderboard" / "index.html").is_file()
    (page,) = pages.leaderboard_page(tmp_path, tmp_path / "no-bundle", tmp_path / "extra")
    assert "make_shipped_bundle.py" in page.read_text()
    assert (tmp_path / "extra").is_dir() and not any((tmp_path / "extra").iterdir())
