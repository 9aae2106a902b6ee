"""Identity of user code: the source-file digest of a controller factory."""

from __future__ import annotations

import hashlib
import sys
import types
from pathlib import Path

import pytest

from armbench.baselines.targets import code_digest


def test_code_digest_is_the_sha256_of_the_defining_file() -> None:
    expected = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()
    assert code_digest(test_code_digest_is_the_sha256_of_the_defining_file) == expected


def test_a_class_of_a_main_module_without_a_file_has_no_digest(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # a Jupyter kernel's __main__ has no __file__: inspect raises OSError("source code not
    # available") for the classes defined in its cells (the docs' tutorials define one)
    monkeypatch.setitem(sys.modules, "__main__", types.ModuleType("__main__"))
    cls = type("JointPD", (), {"__module__": "__main__"})
    assert code_digest(cls) is None
    assert code_digest(cls()) is None
