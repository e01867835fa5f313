"""Import a generated model's NumPy module (``NAME.py``) from its folder.

Shared by :mod:`flmgen.model` (the ``numpy`` backend) and :mod:`flmgen.cmodel`
(which takes constants and the functions without a C version from it).
"""

from __future__ import annotations

import hashlib
import importlib.util
import sys
from pathlib import Path
from types import ModuleType

from flmgen.errors import ModelError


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
    sys.modules[modname] = module
    return module
