"""The stored units' key (issue 30): the package's code, not its text. A docstring or comment
edit keeps the units; a one-character change to a constant does not."""

from __future__ import annotations

import shutil
from pathlib import Path

import armbench
from armbench.evaluate.run.runner import code_digest, source_digest

MODULE = '''"""A module."""

GAIN = 2.0  # the gain


def f(x):
    """Twice x."""
    return GAIN * x
'''


def _package(tmp: Path, text: str) -> Path:
    root = tmp / "pkg"
    shutil.rmtree(root, ignore_errors=True)
    root.mkdir()
    (root / "m.py").write_text(text)
    return root


def test_docstrings_and_comments_keep_the_key_a_constant_changes_it(tmp_path: Path) -> None:
    base = code_digest(_package(tmp_path, MODULE))
    docs = MODULE.replace("Twice x.", "Two times x, documented at length.").replace(
        '"""A module."""', '"""A module with a longer docstring."""'
    )
    assert code_digest(_package(tmp_path, docs)) == base
    comment = MODULE.replace("# the gain", "# the loop gain, from the design")
    assert code_digest(_package(tmp_path, comment)) == base
    layout = MODULE.replace("GAIN * x", "GAIN  *  x")
    assert code_digest(_package(tmp_path, layout)) == base
    assert code_digest(_package(tmp_path, MODULE.replace("2.0", "2.1"))) != base
    assert code_digest(_package(tmp_path, MODULE.replace("GAIN * x", "GAIN + x"))) != base
    renamed = _package(tmp_path, MODULE)
    (renamed / "m.py").rename(renamed / "n.py")
    assert code_digest(renamed) != base  # where the code lives is part of it


def test_the_installed_packages_key_is_its_code_digest() -> None:
    assert source_digest() == code_digest(Path(armbench.__file__).parent)
