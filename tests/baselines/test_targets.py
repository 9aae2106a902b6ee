"""Identity of user code: the source-file digest of a controller factory."""

from __future__ import annotations

import hashlib
import sys
import types
from pathlib import Path

import pytest

from armbench.baselines.targets import ControllerSpecError, code_digest, load_target


def test_code_digest_covers_the_defining_file() -> None:
    digest = code_digest(test_code_digest_covers_the_defining_file)
    assert digest is not None and len(digest) == 64
    assert digest != hashlib.sha256(b"").hexdigest()


def write_controller(folder: Path, gain: float) -> None:
    folder.mkdir(exist_ok=True)
    (folder / "gains3.py").write_text(f"KI = {gain}\n")
    (folder / "ctrl.py").write_text(
        "import numpy as np\n"
        "import gains3\n\n"
        "class PI:\n"
        "    def predict(self, obs, state=None, episode_start=None, deterministic=True):\n"
        "        o = np.asarray(obs, dtype=np.float64)\n"
        "        return (np.asarray(gains3.KI * o[..., 12:14], dtype=np.float32), state)\n\n"
        "def make(env):\n"
        "    return PI()\n"
    )


def test_a_change_in_a_sibling_module_changes_the_digest(tmp_path: Path) -> None:
    # before: only ctrl.py was hashed, so a gain changed in gains3.py kept the old identity
    folder = tmp_path / "mine"
    write_controller(folder, 0.0)
    make = load_target(f"{folder / 'ctrl.py'}:make")  # its sibling gains3 imports (finding 12)
    before = code_digest(make)
    (folder / "gains3.py").write_text("KI = 5000.0\n")
    assert code_digest(make) != before
    assert str(folder) not in sys.path  # the folder was on the import path for that import only


def test_a_file_entry_whose_import_is_missing_names_the_folder(tmp_path: Path) -> None:
    (tmp_path / "lonely.py").write_text("import no_such_sibling\n\ndef make(env):\n    pass\n")
    with pytest.raises(ControllerSpecError, match=r"imports a module that is not found .* keep"):
        load_target(f"{tmp_path / 'lonely.py'}:make")


def test_a_class_of_a_main_module_without_a_file_has_no_digest(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # a Jupyter kernel's __main__ has no __file__: inspect raises OSError("source code not
    # available") for the classes defined in its cells (the docs' tutorials define one)
    monkeypatch.setitem(sys.modules, "__main__", types.ModuleType("__main__"))
    cls = type("JointPD", (), {"__module__": "__main__"})
    assert code_digest(cls) is None
    assert code_digest(cls()) is None
