"""A small submission bundle shared by the bundle, verify and site tests (one per xdist
worker group: ``tests/conftest.py`` keeps its users on one worker)."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
#: a code entry imported by path (bundled with the other Python files of its folder)
USER_ENTRY = f"{ROOT / 'tests' / 'evaluate' / 'user_code.py'}:LQRWrapper"
AGENT = "sac-khan-tracking-v2"
BUNDLE_ENTRIES = ["lqr", "pd", USER_ENTRY, AGENT]


@pytest.fixture(scope="session")
def small_bundle(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """lqr, pd, a code entry and an agent on one scenario and seed, with figures, a video and
    a zip."""
    from armbench.evaluate.bundles.bundle import make_bundle

    out = tmp_path_factory.mktemp("bundle") / "b"
    make_bundle(
        out,
        controllers=BUNDLE_ENTRIES,
        scenarios=["khan-quintic"],
        seeds=1,
        jobs=1,
        archive=True,
        video=True,
        command="test",
    )
    return out


@pytest.fixture(scope="session")
def site_dir(small_bundle: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The leaderboard site of :func:`small_bundle`."""
    from armbench.evaluate.bundles.site import build_site

    site = tmp_path_factory.mktemp("site") / "site"
    build_site([small_bundle], site)
    return site
