"""Which model a run used: what ``metrics.json`` records to identify it.

``metrics.json``'s ``model`` entry records the model's folder (``path``,
absolute; None for the built-in ``paper`` preset) and its description hash
(``description_hash``, the ``content_hash`` of the folder's ``model.json``),
besides its name and ``source_hash`` (the module's ``SOURCE_HASH``).
:func:`model_identity` gives the first two for a loaded model.
"""

from __future__ import annotations

import json
import os
from pathlib import Path


def description_hash(folder: str | os.PathLike | None) -> str | None:
    """The ``content_hash`` of ``folder/model.json`` (the model description's hash), or None without one."""
    if folder is None:
        return None
    try:
        desc = json.loads((Path(folder) / "model.json").read_text())
    except (OSError, ValueError):
        return None
    h = desc.get("content_hash") if isinstance(desc, dict) else None
    return h if isinstance(h, str) and h else None


def model_identity(model) -> dict:
    """What ``metrics.json`` records to identify *model*: its folder and its description hash.

    Returns
    -------
    dict
        ``{"path": str or None, "description_hash": str or None}``: the model's
        folder made absolute (not resolving symlinks, whose names are the model's
        name; None for a model without folder, the built-in ``paper`` preset) and
        :func:`description_hash` of it.
    """
    folder = getattr(model, "folder", None)
    if folder is None:
        return {"path": None, "description_hash": None}
    folder = os.path.abspath(os.fspath(folder))
    return {"path": folder, "description_hash": description_hash(folder)}
