"""Import a generated model's NumPy module (``NAME.py``) from its folder.

Shared by :mod:`flmgen.model.loader` (the ``numpy`` backend) and :mod:`flmgen.model.compiled`
(which takes constants and the functions without a C version from it).

A generated module imports numpy only, so it defines its own ``ModelValidityError``
(the state left the model's validity region: M(q) is not positive definite). On import
that name in the module is bound to a subclass of both the module's class and
:class:`flmgen.errors.ModelValidityError`, which the module's functions then raise: every
caller inside flmgen (:class:`flmgen.model.loader.Model`, the loops, the bound functions of
:mod:`flmgen.model.compiled` and :mod:`flmgen.sim.parametric_loop`) gets flmgen's error with no wrapper on the
hot path, and code that catches the module's own class still does.
"""

from __future__ import annotations

import hashlib
import importlib.util
import sys
from pathlib import Path
from types import ModuleType

from flmgen.errors import ModelError, ModelValidityError


def import_numpy_module(folder: Path, name: str) -> ModuleType:
    """Import ``folder/name.py`` under a module name unique to its path and content."""
    source = folder / f"{name}.py"
    if not source.is_file():
        raise ModelError(f"{folder} is not a generated model folder: {source.name} is missing")
    digest = hashlib.sha256(str(source.resolve()).encode() + source.read_bytes()).hexdigest()[:16]
    modname = f"flmgen._generated_{name}_{digest}"
    if modname in sys.modules:
        return sys.modules[modname]
    spec = importlib.util.spec_from_file_location(modname, source)
    if spec is None or spec.loader is None:  # pragma: no cover - defensive
        raise ModelError(f"cannot import {source}")
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except Exception as exc:  # a broken generated file: report which one
        raise ModelError(f"importing {source} failed: {type(exc).__name__}: {exc}") from exc
    _bind_validity_error(module)
    sys.modules[modname] = module
    return module


def _bind_validity_error(module: ModuleType) -> None:
    """Make *module* raise a subclass of its ``ModelValidityError`` and of flmgen's (see the module docstring)."""
    own = getattr(module, "ModelValidityError", None)
    if not (isinstance(own, type) and issubclass(own, Exception)) or issubclass(own, ModelValidityError):
        return
    module.ModelValidityError = type("ModelValidityError", (ModelValidityError, own),
                                     {"__module__": module.__name__, "__qualname__": "ModelValidityError",
                                      "__doc__": own.__doc__})
