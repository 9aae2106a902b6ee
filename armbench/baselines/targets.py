"""Import paths of user code: Gymnasium's ``module:attr`` form, and the identity of user code.

``load_target("mylab.mpc:make")`` imports a factory, ``import_path(obj)`` finds the path that
imports an object back (how a worker process rebuilds a user's controller), ``code_digest(obj)``
hashes the source file that defines it (how stored results of user code are kept fresh).
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import sys
from pathlib import Path
from typing import Any


class ControllerSpecError(ValueError):
    """A user controller entry cannot be used (import, attribute, contract); the message names
    the entry and the fix."""


def is_target(text: str) -> bool:
    """Whether ``text`` has the ``module:attr`` (or ``file.py:attr``) form."""
    module, sep, attr = text.rpartition(":")
    return bool(sep and module and attr and attr.replace(".", "_").isidentifier())


def load_target(target: str) -> Any:
    """Import ``module:attr`` (``attr`` may be dotted) or ``path/to/file.py:attr``.

    The current directory is importable, as for ``python -m``.

    Raises
    ------
    ControllerSpecError
        Malformed target, module not found, or attribute missing (the message says which).
    """
    module_name, sep, attr = target.rpartition(":")
    if not (sep and module_name and attr):
        raise ControllerSpecError(
            f"{target!r} is not an import path; use the module:attr form, e.g. mylab.mpc:make"
        )
    if module_name.endswith(".py"):
        module = _import_file(Path(module_name), target)
    else:
        if "" not in sys.path and str(Path.cwd()) not in sys.path:
            sys.path.insert(0, str(Path.cwd()))
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            raise ControllerSpecError(
                f"controller {target!r}: module {module_name!r} not found ({exc}); install the "
                "package or run from the directory that holds the module"
            ) from exc
    obj: Any = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            names = [n for n in dir(module) if not n.startswith("_")]
            raise ControllerSpecError(
                f"controller {target!r}: module {module_name!r} has no attribute {attr!r} "
                f"(it has: {', '.join(names[:20])})"
            )
        obj = getattr(obj, part)
    return obj


def _import_file(path: Path, target: str) -> Any:
    if not path.is_file():
        raise ControllerSpecError(f"controller {target!r}: file {path} does not exist")
    resolved = path.resolve()
    top = package_root(resolved)
    if top is not None:
        return _import_package_file(resolved, top, target)
    name = "armbench_user_" + hashlib.sha256(str(resolved).encode()).hexdigest()[:12]
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, resolved)
    if spec is None or spec.loader is None:
        raise ControllerSpecError(f"controller {target!r}: {path} is not a Python file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    folder = str(resolved.parent)
    added = folder not in sys.path
    if added:  # its sibling modules import, for this import only
        sys.path.insert(0, folder)
    try:
        spec.loader.exec_module(module)
    except ModuleNotFoundError as exc:
        del sys.modules[name]
        raise ControllerSpecError(
            f"controller {target!r}: {path} imports a module that is not found ({exc}); keep "
            f"its modules beside it in {resolved.parent}, or install the package it needs"
        ) from exc
    except BaseException:
        del sys.modules[name]
        raise
    finally:
        if added and folder in sys.path:
            sys.path.remove(folder)
    return module


def package_root(path: Path) -> Path | None:
    """The top-level package folder that holds the file ``path`` (None outside a package)."""
    folder = path.resolve().parent
    if not (folder / "__init__.py").is_file():
        return None
    while (folder.parent / "__init__.py").is_file():
        folder = folder.parent
    return folder


def _import_package_file(resolved: Path, top: Path, target: str) -> Any:
    """A file of the package ``top``, imported as its module of that package (so that its
    relative and package imports work), with the package's parent folder importable for this
    import only."""
    parts = [*resolved.relative_to(top.parent).with_suffix("").parts]
    name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
    loaded = sys.modules.get(name)
    if loaded is not None:
        where = getattr(loaded, "__file__", None)
        if where is not None and Path(where).resolve() == resolved:
            return loaded
        raise ControllerSpecError(
            f"controller {target!r}: a module {name!r} is already imported from {where}, not "
            f"from {resolved}; run the entry in a fresh process"
        )
    folder = str(top.parent)
    added = folder not in sys.path
    if added:
        sys.path.insert(0, folder)
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        raise ControllerSpecError(
            f"controller {target!r}: {resolved} imports a module that is not found ({exc}); "
            "install the package it needs"
        ) from exc
    finally:
        if added and folder in sys.path:
            sys.path.remove(folder)


def import_path(obj: Any) -> str | None:
    """``module:qualname`` of a module-level function or class that imports back to ``obj``.

    None for lambdas, closures, instances and anything defined in ``__main__`` (which a fresh
    worker process cannot import).
    """
    module = getattr(obj, "__module__", None)
    qualname = getattr(obj, "__qualname__", None)
    if not module or not qualname or module == "__main__" or "<" in qualname:
        return None
    if module.startswith("armbench_user_"):
        return None  # imported from a file path: its module name is not importable
    try:
        found: Any = importlib.import_module(module)
        for part in qualname.split("."):
            found = getattr(found, part)
    except (ImportError, AttributeError):
        return None
    return f"{module}:{qualname}" if found is obj else None


#: Limits of the sources :func:`code_digest` hashes beside the defining file (beyond either,
#: only the modules of the same folder or package that are loaded are hashed).
MAX_SOURCE_FILES = 2000
MAX_SOURCE_BYTES = 64 << 20


def code_digest(obj: Any) -> str | None:
    """SHA-256 of the sources that define ``obj`` (a function, a class, or an instance's
    class): its file and every other Python file its own folder (a plain folder: its ``*.py``
    files) or its top-level package (every ``*.py`` under it) contributes, so a change in a
    sibling module (a gain kept in ``gains.py``) changes the digest. None when there is no
    source file (a notebook cell, the interactive prompt)."""
    target = obj if inspect.isfunction(obj) or inspect.isclass(obj) else type(obj)
    target = getattr(target, "func", target)  # functools.partial
    try:
        path = inspect.getsourcefile(target)
    except (TypeError, OSError):  # built-ins; a class of a __main__ without a file (Jupyter)
        return None
    if path is None or not Path(path).is_file():
        return None
    own = Path(path).resolve()
    root, files = source_files(own)
    sha = hashlib.sha256()
    for file in files:
        try:
            data = file.read_bytes()
        except OSError:  # a file that vanished or cannot be read: its name still counts
            data = b"<unreadable>"
        sha.update(str(file.relative_to(root)).encode() + b"\0" + data + b"\0")
    return sha.hexdigest()


def source_files(own: Path) -> tuple[Path, list[Path]]:
    """The root and the sorted Python files of ``own``'s package or folder (``own`` always):
    what :func:`code_digest` hashes and a submission bundle carries of a code entry."""
    root = own.parent
    recursive = (root / "__init__.py").is_file()
    while (root.parent / "__init__.py").is_file():
        root = root.parent
    pattern = "**/*.py" if recursive else "*.py"
    files: set[Path] = {own}
    size = 0
    for file in root.glob(pattern):
        if len(files) > MAX_SOURCE_FILES or size > MAX_SOURCE_BYTES:
            files = {own} | _loaded_files(root)
            break
        if file.is_file():
            files.add(file.resolve() if file.is_symlink() else file)
            size += file.stat().st_size
    inside = sorted(f for f in files if f.is_relative_to(root))
    return root, inside


def _loaded_files(root: Path) -> set[Path]:
    """The source files under ``root`` of the modules this process has loaded."""
    found = set()
    for module in list(sys.modules.values()):
        name = getattr(module, "__file__", None)
        if isinstance(name, str) and name.endswith(".py"):
            path = Path(name).resolve()
            if path.is_relative_to(root):
                found.add(path)
    return found
