"""The static leaderboard site: ``armbench leaderboard BUNDLE [BUNDLE ...] --html SITE`` merges
bundles into it.

The site opens from ``file://`` with no server and no network: every asset is copied into
``SITE/assets`` (the vendored `tablesort <https://github.com/tristen/tablesort>`_ 5.7.1, MIT,
sorts the tables by any column; plotly's JavaScript, when ``plotly`` is installed, makes the
Pareto plot hoverable; without it the bundle's PNG is shown). Pages: ``index.html`` (per task,
the leaderboard and the Pareto plot), one page per entry (its card, response figures, videos,
decision time, provenance and verify status) and one per scenario. All text from a bundle is
HTML-escaped.

The leaderboard numbers come from :mod:`armbench.evaluate.reporting.report`'s
:class:`TaskTables` and :func:`leaderboard` (the same statistics as ``report.md``).
"""

from __future__ import annotations

import contextlib
import html
import json
import math
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from armbench.evaluate.bundles.bundle import Bundle, open_bundle
from armbench.evaluate.bundles.bundlefiles import BundleError, safe_relpath
from armbench.evaluate.reporting.figures import pareto_front, pareto_points
from armbench.evaluate.reporting.report import TaskTables, leaderboard
from armbench.evaluate.reporting.timing import DecisionTime, decision_times
from armbench.evaluate.run.results import wilson
from armbench.evaluate.spec.scenarios import CATEGORIES
from armbench.files import unique_slug

ASSETS = ("tablesort.min.js", "tablesort.number.min.js", "tablesort-LICENCE.txt", "site.css")


@dataclass(frozen=True)
class Site:
    """What :func:`build_site` wrote."""

    index: Path
    pages: int
    entries: list[str]


@dataclass(frozen=True)
class _Entry:
    name: str
    slug: str
    record: dict[str, Any]
    bundle: Bundle
    verdict: dict[str, Any] | None


def esc(value: Any) -> str:
    """HTML-escaped text (quotes too: safe in attributes)."""
    return html.escape(str(value), quote=True)


def _slug(name: str, used: set[str]) -> str:
    return unique_slug(name, used, "x")


def check_compatible(bundles: Sequence[Bundle], names: Sequence[str]) -> None:
    """Refuse bundles whose shared scenarios differ in definition or seeds, naming both.

    Raises
    ------
    BundleError
        A scenario with two definitions (versions and digests named), or other seeds.
    """
    seen: dict[str, tuple[dict[str, Any], list[int], str]] = {}
    for bundle, name in zip(bundles, names, strict=True):
        for s in bundle.meta["suite"]["scenarios"]:
            first = seen.setdefault(s["name"], (s, bundle.seeds, name))
            if first[0]["digest"] != s["digest"]:
                raise BundleError(
                    f"scenario {s['name']!r} differs: v{first[0]['version']} (digest "
                    f"{first[0]['digest'][:12]}) in {first[2]} and v{s['version']} (digest "
                    f"{s['digest'][:12]}) in {name}; merge bundles of one armbench suite version"
                )
            if first[1] != bundle.seeds:
                raise BundleError(
                    f"scenario {s['name']!r} ran seeds {first[1]} in {first[2]} and "
                    f"{bundle.seeds} in {name}; merge bundles of the same seeds"
                )


def merged_rows(bundles: Sequence[Bundle], names: Sequence[str]) -> list[dict[str, Any]]:
    """Every bundle's rows; a controller in two bundles must be the same entry with the same
    rows (kept once), else :class:`BundleError`."""
    rows: list[dict[str, Any]] = []
    owner: dict[str, tuple[str, list[dict[str, Any]]]] = {}
    for bundle, name in zip(bundles, names, strict=True):
        by_ctrl: dict[str, list[dict[str, Any]]] = {}
        for r in bundle.rows():
            by_ctrl.setdefault(r["controller"], []).append(r)
        for ctrl, sel in by_ctrl.items():
            if ctrl in owner:
                if json.dumps(owner[ctrl][1], default=str) != json.dumps(sel, default=str):
                    raise BundleError(
                        f"controller {ctrl!r} is in {owner[ctrl][0]} and {name} with other "
                        "results; give one a new display name (NAME=ENTRY) and submit again"
                    )
                continue
            owner[ctrl] = (name, sel)
            rows += sel
    return rows


def _fmt(x: float, digits: int = 3) -> str:
    if math.isnan(x):
        return "–"
    if math.isinf(x):
        return "∞"
    return f"{x:.{digits}g}"


#: The ``data-sort`` value of an undefined number (sorted after every defined one).
UNDEFINED = "999999999999999"


def _num(x: float) -> str:
    """A ``data-sort`` value in fixed notation (tablesort's number sort drops exponents);
    undefined numbers sort last."""
    return UNDEFINED if not math.isfinite(x) else f"{float(x):.12f}"


def _cell(text: str, sort: float | str | None = None) -> str:
    attr = "" if sort is None else f' data-sort="{esc(sort)}"'
    return f"<td{attr}>{text}</td>"


def _pct(successes: int, n: int) -> tuple[str, float]:
    if n == 0:
        return "–", -1.0
    lo, hi = wilson(successes, n)
    return f"{100 * successes / n:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]", successes / n


def _page(title: str, body: str, depth: int, plotly: bool = False) -> str:
    up = "../" * depth
    scripts = [f'<script src="{up}assets/{n}"></script>' for n in ASSETS if n.endswith(".js")]
    if plotly:
        scripts.insert(0, f'<script src="{up}assets/plotly.min.js"></script>')
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{esc(title)}</title>"
        f'<link rel="stylesheet" href="{up}assets/site.css">{"".join(scripts)}</head>\n'
        f'<body><nav><a href="{up}index.html">armbench leaderboard</a></nav>\n'
        f"<h1>{esc(title)}</h1>\n{body}\n"
        f'<script src="{up}assets/sort.js"></script></body></html>\n'
    )


def _leader_table(
    task: str,
    tables: TaskTables,
    entries: dict[str, _Entry],
    times: dict[tuple[str, str], DecisionTime],
) -> str:
    rows, stats = tables.tasks[task], tables.statistics[task]
    head = [
        "controller",
        "position [95 % CI]",
        "≈ best",
        "mean score rank",
        "score IQM / best [95 % CI]",
        "success [95 % CI]",
        *CATEGORIES,
        "decision time median [µs]",
        "p99 [µs]",
        "real time",
    ]
    out = [f'<table class="sortable" id="leaderboard-{esc(task)}"><thead><tr>']
    out += [f"<th>{esc(h)}</th>" for h in head]
    out.append("</tr></thead><tbody>")
    for ld in leaderboard(rows, tables.cells):
        e = entries.get(ld.controller)
        link = (
            f'<a href="entries/{esc(e.slug)}.html">{esc(ld.controller)}</a>'
            if e is not None
            else esc(ld.controller)
        )
        pos = "–" if not ld.position else str(ld.position)
        if ld.position and ld.position_ci is not None:
            pos += f" [{ld.position_ci[0]}, {ld.position_ci[1]}]"
        mark = (
            "best"
            if ld.controller == stats.best
            else ("yes" if ld.controller in stats.group else "")
        )
        q = stats.iqm.get(ld.controller)
        iqm = f"{_fmt(q[0])} [{_fmt(q[1])}, {_fmt(q[2])}]" if q else "–"
        success, rate = _pct(ld.successes, ld.episodes)
        cells = [
            _cell(link, ld.controller),
            _cell(esc(pos), ld.position or UNDEFINED),
            _cell(esc(mark), {"best": 0, "yes": 1}.get(mark, 2)),
            _cell(_fmt(ld.mean_rank), _num(ld.mean_rank)),
            _cell(esc(iqm), _num(q[0]) if q else UNDEFINED),
            _cell(esc(success), rate),
        ]
        for cat in CATEGORIES:
            text, frac = _pct(*ld.by_category[cat])
            cells.append(_cell(esc(text), frac))
        t = times.get((ld.controller, task))
        if t is None:
            cells += [_cell("–", UNDEFINED), _cell("–", UNDEFINED), _cell("–", "")]
        else:
            cells += [
                _cell(_fmt(t.median_us), _num(t.median_us)),
                _cell(_fmt(t.p99_us), _num(t.p99_us)),
                _cell(
                    "yes" if t.real_time else "<strong>not real-time</strong>", int(not t.real_time)
                ),
            ]
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</tbody></table>")
    return "\n".join(out)


def _pareto_html(task: str, rows: list[dict[str, Any]], png: str | None) -> tuple[str, bool]:
    """The Pareto plot (plotly, hover names the controller), else the bundle's PNG."""
    try:
        import plotly.graph_objects as go
    except ImportError:
        return (f'<img src="{esc(png)}" alt="Pareto plot of {esc(task)}">' if png else ""), False
    pts = {
        c: v
        for c, v in pareto_points(rows).items()
        if all(math.isfinite(x) and x > 0 for x in v[:2])
    }
    if not pts:
        return "", False
    front = pareto_front({c: (v[0], v[1]) for c, v in pts.items()})
    names = sorted(pts)
    fig = go.Figure()
    fig.add_trace(
        go.Scatter(
            x=[pts[c][0] for c in names],
            y=[pts[c][1] for c in names],
            mode="markers",
            text=names,
            name="controllers",
            customdata=[[_fmt(pts[c][2])] for c in names],
            hovertemplate="%{text}<br>tracking %{x:.3g}<br>rate %{y:.3g}<br>robust success "
            "%{customdata[0]}<extra></extra>",
            marker={
                "size": 11,
                "color": [0 if math.isnan(pts[c][2]) else pts[c][2] for c in names],
                "colorscale": "Viridis",
                "cmin": 0,
                "cmax": 1,
                "showscale": True,
                "colorbar": {"title": "robust success"},
            },
        )
    )
    fig.add_trace(
        go.Scatter(
            x=[pts[c][0] for c in front],
            y=[pts[c][1] for c in front],
            mode="lines",
            name="Pareto front",
            hoverinfo="skip",
        )
    )
    fig.update_layout(
        title=f"{task}: tracking against input rate (lower left is better)",
        xaxis={"type": "log", "title": "tracking"},
        yaxis={"type": "log", "title": "input rate"},
        height=480,
        legend={"orientation": "h", "y": -0.2},
    )
    div = fig.to_html(full_html=False, include_plotlyjs=False, div_id=f"pareto-{task}")
    return div, True


def _copy_figure(bundle: Bundle, rel: str, site: Path, prefix: str) -> str | None:
    """Copy a bundle's file into the site (its path there, relative to the site root)."""
    src = bundle.root / safe_relpath(rel)
    if not src.is_file():
        return None
    dest = site / "media" / prefix / rel
    dest.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src, dest)
    return dest.relative_to(site).as_posix()


def _entry_page(e: _Entry, site: Path, prefix: str, times: list[DecisionTime]) -> str:
    rec, meta = e.record, e.bundle.meta
    parts = [f"<p>kind: {esc(rec.get('kind'))}; source: {esc(rec.get('source'))}</p>"]
    card = e.bundle.root / str(rec.get("entry", "")) / "card.md"
    if rec.get("kind") == "agent" and card.is_file():
        parts.append(f'<h2>Card</h2><pre class="card">{esc(card.read_text()[:100_000])}</pre>')
    labels = sorted({u["scenario"] for u in meta["units"] if u["controller"] == e.name})
    figs = []
    for label in labels:
        safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in label)
        path = _copy_figure(e.bundle, f"figures/response_{safe}.png", site, prefix)
        if path:
            figs.append(
                f'<figure><img src="../{esc(path)}" alt="response on {esc(label)}">'
                f"<figcaption>{esc(label)}</figcaption></figure>"
            )
    if figs:
        parts += ["<h2>Responses</h2>", *figs]
    vids = []
    for v in meta.get("videos", []):
        if e.name in v.get("controllers", []):
            path = _copy_figure(e.bundle, str(v["path"]), site, prefix)
            if path:
                vids.append(
                    f'<figure><video controls preload="metadata" src="../{esc(path)}">'
                    f"</video><figcaption>{esc(v['scenario'])}</figcaption></figure>"
                )
    if vids:
        parts += ["<h2>Videos</h2>", *vids]
    mine = [t for t in times if t.controller == e.name]
    if mine:
        parts.append(
            '<h2>Decision time</h2><table class="sortable"><thead><tr><th>task</th>'
            "<th>median [µs]</th><th>p99 [µs]</th><th>period [µs]</th><th>real time"
            "</th></tr></thead><tbody>"
        )
        parts += [
            f"<tr><td>{esc(t.task)}</td>{_cell(_fmt(t.median_us), _num(t.median_us))}"
            f"{_cell(_fmt(t.p99_us), _num(t.p99_us))}<td>{t.period_us:.0f}</td>"
            f"<td>{'yes' if t.real_time else 'not real-time'}</td></tr>"
            for t in mine
        ]
        parts.append("</tbody></table>")
    status = "not verified (no `armbench verify --json` verdict given)"
    if e.verdict is not None:
        status = ("verified" if e.verdict.get("verified") else "NOT verified") + (
            f" ({e.verdict.get('rule')}; {len(e.verdict.get('units_checked', []))} of "
            f"{e.verdict.get('units_total')} units re-executed)"
        )
    prov = json.dumps(meta.get("provenance", {}), indent=1, sort_keys=True)
    parts += [
        f"<h2>Provenance</h2><p>verify status: <strong>{esc(status)}</strong></p>",
        f"<p>command: <code>{esc(meta.get('command', ''))}</code>; seeds: "
        f"{esc(meta.get('seeds'))}</p><pre>{esc(prov)}</pre>",
    ]
    return _page(e.name, "\n".join(parts), 1)


def _scenario_page(
    s: dict[str, Any],
    tables: TaskTables,
    bundles: Sequence[Bundle],
    site: Path,
    entries: dict[str, _Entry],
) -> str:
    parts = [
        f"<p>version {esc(s['version'])}; task {esc(s['task'])}; kind {esc(s['kind'])}; "
        f"digest <code>{esc(s['digest'])}</code></p>"
    ]
    labels = sorted({label for _, label in tables.cells if label.partition("/")[0] == s["name"]})
    for label in labels:
        parts.append(
            f'<h2>{esc(label)}</h2><table class="sortable"><thead><tr><th>controller'
            "</th><th>success</th><th>mean score [95 % CI]</th><th>mean cost</th>"
            "</tr></thead><tbody>"
        )
        for (ctrl, lab), st in sorted(tables.cells.items()):
            if lab != label:
                continue
            e = entries.get(ctrl)
            name = f'<a href="../entries/{esc(e.slug)}.html">{esc(ctrl)}</a>' if e else esc(ctrl)
            score = f"{_fmt(st.score_mean)} [{_fmt(st.score_ci[0])}, {_fmt(st.score_ci[1])}]"
            text, rate = _pct(st.successes, st.episodes)
            parts.append(
                f"<tr>{_cell(name, ctrl)}{_cell(esc(text), rate)}"
                f"{_cell(esc(score), _num(st.score_mean))}"
                f"{_cell(_fmt(st.cost_mean), _num(st.cost_mean))}</tr>"
            )
        parts.append("</tbody></table>")
        safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in label)
        for i, bundle in enumerate(bundles):
            path = _copy_figure(bundle, f"figures/response_{safe}.png", site, f"b{i}")
            if path:
                parts.append(f'<img src="../{esc(path)}" alt="responses on {esc(label)}">')
    parts.append(f"<h2>Definition</h2><pre>{esc(s['definition'])}</pre>")
    return _page(f"scenario {s['name']}", "\n".join(parts), 1)


def _write_assets(site: Path, plotly: bool) -> None:
    assets = site / "assets"
    assets.mkdir(parents=True, exist_ok=True)
    src = resources.files("armbench.evaluate.bundles") / "site_assets"
    for name in (*ASSETS, "sort.js"):
        (assets / name).write_bytes((src / name).read_bytes())
    if plotly:
        from plotly.offline import get_plotlyjs

        (assets / "plotly.min.js").write_text(get_plotlyjs(), encoding="utf-8")


def _verdicts(paths: Sequence[str | Path]) -> dict[str, dict[str, Any]]:
    out = {}
    for p in paths:
        data = json.loads(Path(p).read_text())
        if isinstance(data, dict) and isinstance(data.get("bundle_digest"), str):
            out[data["bundle_digest"]] = data
    return out


def build_site(
    bundle_paths: Sequence[str | Path],
    html_dir: str | Path,
    verify_status: Sequence[str | Path] = (),
) -> Site:
    """Merge ``bundle_paths`` into one leaderboard and write the static site ``html_dir``.

    Parameters
    ----------
    bundle_paths : sequence of path
        Bundle folders or ``.zip`` files (each checked as :func:`open_bundle` does).
    html_dir : path
        The site folder (created; its ``index.html`` opens from ``file://``).
    verify_status : sequence of path
        ``armbench verify --json`` outputs; an entry page shows its bundle's verdict.

    Raises
    ------
    BundleError
        Incompatible bundles (a scenario defined differently, other seeds, one controller
        name with two results), or a tampered bundle.
    """
    if not bundle_paths:
        raise BundleError("name at least one bundle (armbench submit makes one)")
    site = Path(html_dir)
    verdicts = _verdicts(verify_status)
    with contextlib.ExitStack() as stack:
        bundles = [stack.enter_context(open_bundle(p)) for p in bundle_paths]
        names = [str(p) for p in bundle_paths]
        check_compatible(bundles, names)
        rows = merged_rows(bundles, names)
        tables = TaskTables.build(rows)
        site.mkdir(parents=True, exist_ok=True)
        (site / "entries").mkdir(exist_ok=True)
        (site / "scenarios").mkdir(exist_ok=True)
        used: set[str] = set()
        entries: dict[str, _Entry] = {}
        for bundle in bundles:
            digest = bundle.digest
            for rec in bundle.meta["entries"]:
                if rec["name"] not in entries:
                    entries[rec["name"]] = _Entry(
                        rec["name"], _slug(rec["name"], used), rec, bundle, verdicts.get(digest)
                    )
        times = decision_times([u for b in bundles for u in b.units.values()])
        by_key = {(t.controller, t.task): t for t in times}
        body, plotly = [], False
        for task in tables.tasks:
            png = None
            for i, bundle in enumerate(bundles):
                png = png or _copy_figure(bundle, f"figures/pareto_{task}.png", site, f"b{i}")
            pareto, used_plotly = _pareto_html(task, tables.tasks[task], png)
            plotly |= used_plotly
            body += [f"<h2>{esc(task)}</h2>", _leader_table(task, tables, entries, by_key), pareto]
        scen = {s["name"]: s for b in bundles for s in b.meta["suite"]["scenarios"]}
        body.append(
            "<h2>Scenarios</h2><ul>"
            + "".join(
                f'<li><a href="scenarios/{esc(_slug(n, set()))}.html">{esc(n)}</a></li>'
                for n in sorted(scen)
            )
            + "</ul>"
        )
        body.append(
            "<h2>Bundles</h2><ul>"
            + "".join(
                f"<li>{esc(n)}: armbench {esc(b.meta['provenance'].get('armbench_version'))}, "
                f"{len(b.units)} units, seeds {esc(b.meta['seeds'])}</li>"
                for n, b in zip(names, bundles, strict=True)
            )
            + "</ul>"
        )
        _write_assets(site, plotly)
        (site / "index.html").write_text(_page("armbench leaderboard", "\n".join(body), 0, plotly))
        index = {id(b): i for i, b in enumerate(bundles)}
        for e in entries.values():
            page = _entry_page(e, site, f"b{index[id(e.bundle)]}", times)
            (site / "entries" / f"{e.slug}.html").write_text(page)
        for name, s in scen.items():
            page = _scenario_page(s, tables, bundles, site, entries)
            (site / "scenarios" / f"{_slug(name, set())}.html").write_text(page)
    return Site(site / "index.html", 1 + len(entries) + len(scen), list(entries))
