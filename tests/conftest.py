"""Shared test configuration.

The suite runs on pytest-xdist workers (``-n auto --dist loadgroup`` in ``pyproject.toml``).
A session fixture runs once per worker, so the tests that share an expensive one (the rl_zoo3
training of ``tests/agents/conftest.py``) are kept on one worker by an ``xdist_group`` mark.
"""

import os

import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

#: session fixtures too expensive to build on every worker -> the group that shares them
SHARED_FIXTURES = {"zoo_run": "zoo"}


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark the tests that use a shared expensive fixture with that fixture's xdist group."""
    for item in items:
        for fixture, group in SHARED_FIXTURES.items():
            if fixture in getattr(item, "fixturenames", ()):
                item.add_marker(pytest.mark.xdist_group(group))
