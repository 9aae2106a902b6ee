"""Sphinx configuration of the armbench documentation site (see docs/README.md).

Build: ``sphinx-build -W -b html docs docs/_build/html`` (or ``make docs``). The registry pages
(environments, scenarios, baselines, agents) are generated into ``docs/generated/`` by
``docs/_ext/armbench_pages.py`` before the build reads its sources; the tutorials are MyST
notebooks executed by myst-nb during the build.
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import armbench_pages  # noqa: E402

import armbench  # noqa: E402

project = "armbench"
author = "armbench developers"
copyright = "armbench developers"
release = version = armbench.__version__

extensions = [
    "myst_nb",
    "numpydoc",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
]

# .rst first: autosummary writes its stubs with the first suffix (they are reStructuredText)
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = [
    "_build",
    "_site_extra",
    "shipped-bundle",
    "README.md",
    "_ext",
    "_templates",
    "generated/reproduce-toc.md",  # included by index.md
    "**/.ipynb_checkpoints",
    "jupyter_execute",
]
templates_path = ["_templates"]

# MyST: $...$ maths, ::: fences, (label)= targets, heading anchors for cross-page links
myst_enable_extensions = ["dollarmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

# myst-nb: execute every tutorial at every build (fresh results; each takes seconds); a cell
# that raises fails the build (with -W)
nb_execution_mode = os.environ.get("ARMBENCH_DOCS_EXECUTE", "force")
nb_execution_timeout = 300
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_merge_streams = True

# API reference: autosummary pages from the numpydoc docstrings
autosummary_generate = True
autodoc_default_options = {"undoc-members": False, "show-inheritance": False}
autodoc_typehints = "none"  # numpydoc's Parameters sections carry the types
autodoc_member_order = "bysource"
numpydoc_show_class_members = False
numpydoc_xref_param_type = False
numpydoc_validation_checks: set[str] = set()

html_theme = "furo"
html_title = f"armbench {release}"
html_static_path: list[str] = []

# The registry pages: written before Sphinx reads the sources. ARMBENCH_DOCS_FAST=1 skips the
# arm pictures and the margin designs (a quick local preview).
_fast = os.environ.get("ARMBENCH_DOCS_FAST") == "1"
armbench_pages.generate(HERE / "generated", pictures=not _fast, margins=not _fast)
# The shipped controllers' leaderboard site (docs/guide/bundles.md), built from the committed
# bundle and copied into the HTML root as leaderboard/
armbench_pages.leaderboard_page(HERE / "generated", HERE / "shipped-bundle", HERE / "_site_extra")
html_extra_path = ["_site_extra"]


def _markdown_headings(app, what, name, obj, options, lines):  # type: ignore[no-untyped-def]
    """The env classes carry Gymnasium-style docstrings with ``## Section`` headings (read as
    Markdown by ``help()`` and Gymnasium's tooling): render each as a rubric."""
    out = []
    for line in lines:
        stripped = line.strip()
        if stripped.startswith("## "):
            indent = line[: len(line) - len(line.lstrip())]
            out += [f"{indent}.. rubric:: {stripped[3:]}", ""]
        else:
            out.append(line)
    lines[:] = out


_NAN = re.compile(r"(?<![\w.])-?nan(?![\w])", re.IGNORECASE)


def _no_nan_outputs(app, doctree, docname):  # type: ignore[no-untyped-def]
    """An executed page that prints NaN fails the build: a tutorial's number is a claim."""
    from docutils import nodes

    for node in doctree.findall(nodes.literal_block):
        if "output" in node.get("classes", []) and _NAN.search(node.astext()):
            line = next(x for x in node.astext().splitlines() if _NAN.search(x))
            raise RuntimeError(f"{docname}: an executed cell printed NaN: {line.strip()!r}")


def setup(app):  # type: ignore[no-untyped-def]
    app.connect("doctree-resolved", _no_nan_outputs)
    # before numpydoc (priority 500) parses the sections
    app.connect("autodoc-process-docstring", _markdown_headings, priority=400)
