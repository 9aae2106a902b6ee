"""The documentation site: every registered thing has its page, and the package cites only files
inside the repository.

The page generator (``docs/_ext/armbench_pages.py``) is plain Python: these tests run it without
Sphinx (no arm pictures, no margin designs), so they take seconds. The site itself is built,
warnings as errors, by ``.ci/run``.
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path
from types import ModuleType

import gymnasium as gym
import pytest

import armbench
from armbench.baselines.catalog import builtins
from armbench.envs.tasks import TASKS
from armbench.evaluate.spec.scenarios import SCENARIOS

ROOT = Path(__file__).resolve().parents[1]

#: References to the project's reference pages outside the repository (they dangle for every
#: user): the package must cite the documents or the site's pages (docs/reference/) instead.
OUTSIDE_REFERENCES = ("models.md", "controllers.md", "scenarios.md", "../shared", "/work/shared")


def _generator() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "armbench_pages", ROOT / "docs" / "_ext" / "armbench_pages.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> tuple[ModuleType, Path]:
    gen = _generator()
    out = tmp_path_factory.mktemp("generated")
    gen.generate(out, pictures=False, margins=False)
    return gen, out


def _toctree_entries(index: Path) -> set[str]:
    text = index.read_text()
    block = re.search(r"```\{toctree\}\n(.*?)```", text, re.S)
    assert block is not None, f"{index} has no toctree"
    return {line.strip() for line in block.group(1).splitlines()[2:] if line.strip()}


def test_every_registered_env_id_has_its_page(site: tuple[ModuleType, Path]) -> None:
    gen, out = site
    ids = [i for i in gym.registry if i.startswith("armbench/")]
    assert len(ids) == 13  # 2 generic ids, 7 task ids (-v0), 4 score ids (-v1)
    listed = _toctree_entries(out / "envs" / "index.md")
    for env_id in ids:
        entry = next(e for e in gen.env_entries() if e.id == env_id)
        page = out / f"{gen.env_page_name(entry)}.md"
        assert page.exists(), f"{env_id}: no page {page.name}"
        assert f"({gen.slug(env_id)})=" in page.read_text(), f"{env_id}: no anchor on its page"
        assert page.stem in listed, f"{env_id}: its page is not in the environments toctree"


def test_task_pages_have_tables_with_units(site: tuple[ModuleType, Path]) -> None:
    _, out = site
    for task, cfg in TASKS.items():
        if cfg.env_id is None:
            continue
        text = (out / "envs" / f"{task}.md").read_text()
        for section in (
            "## Observation",
            "## Action",
            "## Reward",
            "## Termination",
            "## Defaults",
        ):
            assert section in text, f"{task}: no {section!r}"
    # units from the env docstrings: [Marques] observes volts, the arms radians, the block metres
    marques = (out / "envs" / "marques-stable.md").read_text()
    assert "| `y1` | measured potentiometer voltage | V |" in marques
    assert "| `ie1` |" in marques and "| V s |" in marques
    assert "| `u1` | motor voltage | V | ±10 |" in marques
    khan = (out / "envs" / "khan-tracking.md").read_text()
    assert "| `qd2` | measured velocity | rad/s |" in khan
    assert "| `u1` | joint torque | N m | ±200 |" in khan
    assert "| `u1` | force | N | ±100 |" in (out / "envs" / "cs223a-block.md").read_text()


def test_observation_rows_follow_the_layout() -> None:
    gen = _generator()
    task = TASKS["khan-tracking"].replace(
        angle_encoding="sincos", output_feedback=True, reference_derivatives=0
    )
    names = [row[0].strip("`") for row in gen.observation_rows(task)]
    assert names == ["sin_q1", "cos_q1", "sin_q2", "cos_q2", "r1", "r2", "e1", "e2", "ie1", "ie2"]


def test_every_scenario_has_its_page(site: tuple[ModuleType, Path]) -> None:
    _, out = site
    listed = _toctree_entries(out / "scenarios" / "index.md")
    for name, scenario in SCENARIOS.items():
        page = out / "scenarios" / f"{name}.md"
        assert page.exists(), f"scenario {name}: no page"
        text = page.read_text()
        assert text.startswith(f"# {name}\n")
        for case in scenario.case_names():
            assert f"`{case}`" in text, f"{name}: case {case} missing"
        assert name in listed
    suites = (out / "scenarios" / "index.md").read_text()
    for suite in ("quick", "standard", "robustness"):
        assert f"| `{suite}` |" in suites


def test_every_classical_baseline_has_its_page(site: tuple[ModuleType, Path]) -> None:
    gen, out = site
    names = list(builtins())
    assert {"pd", "lqr", "lqg-ltr", "hinf-mixsyn", "hinf-loopshaping", "marques-hinf"} <= set(names)
    listed = _toctree_entries(out / "baselines" / "index.md")
    for name in names:
        page = out / "baselines" / f"{name}.md"
        assert page.exists(), f"baseline {name}: no page"
        assert name in gen.BASELINE_DESIGN and name in gen.BASELINE_SOURCE
        assert name in listed


def test_every_shipped_agent_has_its_card(site: tuple[ModuleType, Path]) -> None:
    _, out = site
    from armbench.agents import shipped_agents

    for name in shipped_agents():
        assert (out / "agents" / f"{name}.md").exists()


def test_every_document_has_its_reproduce_page(site: tuple[ModuleType, Path]) -> None:
    from armbench.evaluate.papers.reproduce import document_names

    _, out = site
    toc = (out / "reproduce-toc.md").read_text()
    assert "Reproducing the documents" in toc and "guide/reproduce" in toc
    for doc in document_names(None):
        page = (out / "reproduce" / f"{doc}.md").read_text()
        assert f"generated/reproduce/{doc}" in toc
        assert "| match |" in page or "| differs |" in page, doc  # the table is there
        for figure in re.findall(r"\]\(([^)]+\.png)\)", page):  # and every figure it shows
            assert (out / "reproduce" / figure).is_file(), (doc, figure)


def test_the_package_cites_only_files_in_the_repository() -> None:
    package = Path(armbench.__file__).parent
    hits = []
    for path in sorted(package.rglob("*")):
        if path.suffix not in {".py", ".md", ".yml", ".json"} or "__pycache__" in path.parts:
            continue
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            hits += [
                f"{path.relative_to(package.parent)}:{number}: {ref}"
                for ref in OUTSIDE_REFERENCES
                if ref in line
            ]
    assert not hits, "references to files outside the repository:\n" + "\n".join(hits)
