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
    name = "armbench_user_" + hashlib.sha256(str(resolved).encode()).hexdigest()[:12]
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, resolved)
    if spec is None or spec.loader is None:
        raise ControllerSpecError(f"controller {target!r}: {path} is not a Python file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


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


def code_digest(obj: Any) -> str | None:
    """SHA-256 of the source file that defines ``obj`` (a function, a class, or an instance's
    class); None when there is no such file (a notebook cell, the interactive prompt)."""
    target = obj if inspect.isfunction(obj) or inspect.isclass(obj) else type(obj)
    target = getattr(target, "func", target)  # functools.partial
    try:
        path = inspect.getsourcefile(target)
    except (TypeError, OSError):  # built-ins; a class of a __main__ without a file (Jupyter)
        return None
    if path is None or not Path(path).is_file():
        return None
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
