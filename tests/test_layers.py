"""The package's layers point one way, read from the source with :mod:`ast` (issue 12).

Layers, bottom up: ``armbench.errors``, ``armbench._names``, ``armbench.predict_adapter`` and
``armbench.files`` (shared by all); ``analysis``
(python-control, numpy, scipy only); ``envs``; ``baselines`` and ``agents`` (independent of
each other); ``evaluate``; the CLI on top. Imports inside functions count as much as imports at
module level: a lazy import hides a dependency, it does not remove it.
"""

from __future__ import annotations

import ast
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

PACKAGE = Path(__file__).resolve().parents[1] / "armbench"

#: each subpackage's rank: a module may import modules of a lower rank or its own subpackage
RANK = {
    "errors": 0,
    "_names": 0,
    "predict_adapter": 0,
    "files": 0,
    "analysis": 1,
    "envs": 2,
    "baselines": 3,
    "agents": 3,
}
RANK |= {"evaluate": 4, "cli": 5, "__main__": 6}
#: the evaluator's rooms, bottom up: a module of ``armbench.evaluate`` may import its own room
#: and the rooms of a lower rank (``api`` runs the evaluation; ``bundles`` sits on top of it;
#: the package's ``__init__`` re-exports the public names)
ROOMS = {
    "spec": 0,
    "linear": 0,
    "papers": 1,
    "run": 2,
    "reporting": 3,
    "shipping": 4,
    "api": 5,
    "bundles": 6,
}
#: third-party packages the linear analysis may use (matplotlib for its optional figures)
ANALYSIS_THIRD_PARTY = {"numpy", "scipy", "control", "slycot", "matplotlib"}


@dataclass(frozen=True)
class Edge:
    source: str  # importing module
    target: str  # imported armbench module (or package)
    names: tuple[str, ...]  # names taken from it (``from target import names``)
    line: int


def module_name(path: Path, root: Path) -> str:
    parts = path.relative_to(root.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules(root: Path) -> dict[str, Path]:
    return {module_name(p, root): p for p in sorted(root.rglob("*.py"))}


def imports(name: str, path: Path, known: set[str]) -> Iterator[Edge | str]:
    """Every import of ``path``: an :class:`Edge` for armbench modules, the top-level name of
    anything else."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "armbench":
                    yield Edge(name, alias.name, (), node.lineno)
                else:
                    yield alias.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join([*base, *([node.module] if node.module else [])])
            else:
                target = node.module or ""
            if target.split(".")[0] != "armbench":
                yield target.split(".")[0]
                continue
            for alias in node.names:  # ``from pkg import submodule`` imports the submodule
                sub = f"{target}.{alias.name}"
                if sub in known:
                    yield Edge(name, sub, (), node.lineno)
                else:
                    yield Edge(name, target, (alias.name,), node.lineno)


def graph(root: Path) -> tuple[dict[str, Path], list[Edge], dict[str, set[str]]]:
    mods = modules(root)
    edges: list[Edge] = []
    third: dict[str, set[str]] = {}
    for name, path in mods.items():
        for item in imports(name, path, set(mods)):
            if isinstance(item, Edge):
                edges.append(item)
            else:
                third.setdefault(name, set()).add(item)
    return mods, edges, third


def cycles(nodes: set[str], edges: list[Edge]) -> list[list[str]]:
    """Strongly connected components of more than one module (scipy's csgraph), and
    self-imports."""
    order = sorted(nodes)
    pos = {n: i for i, n in enumerate(order)}
    pairs = {(pos[e.source], pos[e.target]) for e in edges if e.target in pos}
    adj = np.zeros((len(order), len(order)))
    for i, j in pairs:
        adj[i, j] = 1.0
    _, label = connected_components(csr_matrix(adj), directed=True, connection="strong")
    groups: dict[int, list[str]] = {}
    for name, lab in zip(order, label, strict=True):
        groups.setdefault(int(lab), []).append(name)
    found = [g for g in groups.values() if len(g) > 1]
    return found + [[order[i]] for i, j in sorted(pairs) if i == j]


def layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "armbench"


def room(module: str) -> str | None:
    """The evaluator room of ``module`` (``None`` outside ``armbench.evaluate`` and for the
    package itself)."""
    parts = module.split(".")
    return parts[2] if len(parts) > 2 and parts[1] == "evaluate" else None


def room_violation(e: Edge) -> str | None:
    src, dst = room(e.source), room(e.target)
    if layer(e.source) != "evaluate" or layer(e.target) != "evaluate" or src is None:
        return None
    if dst is None:  # ``armbench.evaluate`` itself: its __init__ imports every room
        return f"a room imports the package armbench.evaluate: {e.source}:{e.line}"
    if src not in ROOMS or dst not in ROOMS:
        unknown = src if src not in ROOMS else dst
        return f"{unknown!r} is no room of the evaluator (add it to ROOMS): {e.source}"
    if src != dst and ROOMS[dst] >= ROOMS[src]:
        return f"upward or sideways import between rooms: {e.source}:{e.line} imports {e.target}"
    return None


def violations(root: Path) -> list[str]:
    """Every broken rule, one line each (empty: the layers hold)."""
    mods, edges, third = graph(root)
    out = [f"import cycle: {' <-> '.join(c)}" for c in cycles(set(mods), edges)]
    for e in edges:
        src, dst = layer(e.source), layer(e.target)
        where = f"{e.source}:{e.line} imports {e.target}"
        if dst == "armbench" or src == "armbench":
            continue  # the package's own __init__ (registration) and ``armbench.__version__``
        if src != dst and RANK.get(dst, 99) >= RANK.get(src, -1):
            out.append(f"upward or sideways import: {where}")
        if (wrong := room_violation(e)) is not None:
            out.append(wrong)
        private = [n for n in e.names if n.startswith("_") and not n.startswith("__")]
        if private and e.target != e.source:
            out.append(f"private name(s) {private} across modules: {where}")
    for name, packages in third.items():
        if layer(name) == "analysis":
            extra = packages - ANALYSIS_THIRD_PARTY - set(sys.stdlib_module_names) - {"__future__"}
            if extra:
                out.append(
                    f"{name} imports {sorted(extra)}: analysis/ may use only {ANALYSIS_THIRD_PARTY}"
                )
        if layer(name) == "analysis" and any(
            layer(e.target) not in ("analysis", "errors") for e in edges if e.source == name
        ):
            out.append(f"{name} imports armbench beyond analysis/ and errors")
    return out


def test_the_package_s_layers_point_one_way() -> None:
    assert violations(PACKAGE) == []


def write(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        path = root / "armbench" / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root / "armbench"


@pytest.mark.parametrize(
    ("files", "expected"),
    [
        (  # a cycle hidden in a function-level import
            {
                "evaluate/run/a.py": "from armbench.evaluate.run import b\n",
                "evaluate/run/b.py": "def f():\n    from armbench.evaluate.run.a import x\n",
            },
            "import cycle: armbench.evaluate.run.a <-> armbench.evaluate.run.b",
        ),
        (  # the runner must not reach up into the report
            {"evaluate/run/runner.py": "def f():\n    import armbench.evaluate.reporting.report\n"},
            "upward or sideways import between rooms: armbench.evaluate.run.runner:2",
        ),
        (  # nor the linear analysis sideways into the scenarios
            {"evaluate/linear/jacobian.py": "from armbench.evaluate.spec.scenarios import X\n"},
            "upward or sideways import between rooms: armbench.evaluate.linear.jacobian:1",
        ),
        (  # a room below the api must not import the package (its __init__ loads the api)
            {"evaluate/spec/stats.py": "from armbench.evaluate import SCENARIOS\n"},
            "a room imports the package armbench.evaluate",
        ),
        (  # a new folder must be given its place
            {"evaluate/misc/x.py": "import armbench.evaluate.spec.stats\n"},
            "'misc' is no room of the evaluator",
        ),
        (  # analysis must not load the baselines
            {"analysis/loops.py": "from armbench.baselines.errors import DesignError\n"},
            "upward or sideways import: armbench.analysis.loops:1 imports armbench.baselines",
        ),
        (  # agents and baselines are siblings
            {"agents/x.py": "def f():\n    import armbench.baselines.registry\n"},
            "upward or sideways import: armbench.agents.x:2",
        ),
        (
            {
                "evaluate/linear/fragility.py": (
                    "from armbench.evaluate.linear.closedloop import _closed_loop\n"
                )
            },
            "private name(s) ['_closed_loop'] across modules",
        ),
        ({"analysis/psm.py": "import torch\n"}, "analysis.psm imports ['torch']"),
    ],
)
def test_each_rule_catches_its_violation(
    tmp_path: Path, files: dict[str, str], expected: str
) -> None:
    root = write(tmp_path, {"__init__.py": "", "errors.py": "", **files})
    found = violations(root)
    assert any(expected in v for v in found), found
    clean = write(tmp_path / "clean", {"__init__.py": "", "analysis/psm.py": "import numpy\n"})
    assert violations(clean) == []
