"""Model presets: models that ship with flmgen as Python modules rather than generated folders.

A preset package registers itself (:func:`register_preset`) with the name
:func:`flmgen.model.loader.load_model` knows it by and the dotted path of its model module (a module
following :mod:`flmgen.model.contract`); the loader imports that module on first use. The paper's
printed model registers ``"paper"`` (:mod:`flmgen.paper`), and :mod:`flmgen` imports its preset
packages, so the registry is filled whenever flmgen is.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from flmgen.errors import ModelError

_PRESETS: dict[str, str] = {}


def register_preset(name: str, module_path: str) -> None:
    """Register the preset *name* as the model module *module_path* (e.g. ``"flmgen.paper.model"``)."""
    if _PRESETS.get(name, module_path) != module_path:
        raise ModelError(f"preset {name!r} is already registered as {_PRESETS[name]}")
    _PRESETS[name] = module_path


def preset_names() -> tuple[str, ...]:
    """The registered presets' names, sorted."""
    return tuple(sorted(_PRESETS))


def preset_module(name: str) -> ModuleType | None:
    """The model module of the preset *name*, or None when no preset has that name.

    Raises
    ------
    ModelError
        The preset's module cannot be imported.
    """
    path = _PRESETS.get(name)
    if path is None:
        return None
    try:
        return importlib.import_module(path)
    except ImportError as exc:
        raise ModelError(f"the preset {name!r} ({path}) is not available: {exc}") from exc
