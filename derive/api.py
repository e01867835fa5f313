"""The pipeline in one call: parameters -> derivation -> description -> files."""

from __future__ import annotations

import json
import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from flmgen.derive.description import build_description, generator_fingerprint, input_hash
from flmgen.derive.emit import render, write_atomically
from flmgen.derive.modes import validate_modes
from flmgen.derive.params import BeamParams, load_params
from flmgen.errors import FlmgenError, ParameterError

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclass(frozen=True)
class DeriveResult:
    """What :func:`derive_model` did.

    Attributes
    ----------
    folder : Path
        ``out_dir/name``.
    files : list of Path
    description : dict
    reused : bool
        True when an existing model.json with the same input hash was reused
        (no new derivation).
    changed : bool
        True when any file on disk changed.
    seconds : float
        Wall time of the call.
    """

    folder: Path
    files: list
    description: dict
    reused: bool
    changed: bool
    seconds: float


def default_name(n_modes: int, family: str) -> str:
    """``flm<N>`` for clamped-free shapes, ``flm<N>_hub`` for hub-exact ones."""
    return f"flm{n_modes}" + ("" if family == "clamped-free" else "_hub")


def validate_name(name: str) -> str:
    """A model name must be a C / Python identifier (it prefixes the C symbols)."""
    if not isinstance(name, str) or not _NAME.match(name):
        raise ParameterError(f"model name {name!r} must be an identifier ([A-Za-z_][A-Za-z0-9_]*)")
    return name


def derive_model(n_modes: int = 2, params: BeamParams | str | Path | None = None,
                 family: str = "clamped-free", name: str | None = None,
                 out_dir: str | Path = "generated", force: bool = False,
                 progress: Callable[[str], None] | None = None) -> DeriveResult:
    """Derive a model and write the folder ``out_dir/name/``.

    The folder holds ``name.py`` (NumPy module), ``name.h``/``name.c`` (C
    module), ``name_sdre.h``/``name_sdre.c`` (embedded SDRE step) with the CARE
    solver, and ``model.json`` (the description every file is rendered from).

    Parameters
    ----------
    n_modes : int
        Number of assumed modes N (1..12).
    params : BeamParams, path or None
        Beam description; a path is read as TOML; None is the paper's Table 1.
    family : {"clamped-free", "hub-exact"}
    name : str, optional
        Model name; default ``flm<N>`` (``flm<N>_hub`` for hub-exact).
    out_dir : path
    force : bool
        Derive again even if model.json's input hash matches.
    progress : callable, optional
        Receives stage messages.

    Raises
    ------
    ParameterError
        Invalid parameters, mode count, family or name (nothing is written).
    DerivationError
        A symbolic check failed (nothing is written).
    """
    t0 = time.perf_counter()
    n_modes, family = validate_modes(n_modes, family)
    if not isinstance(params, BeamParams):
        params = load_params(params)
    name = validate_name(name or default_name(n_modes, family))
    folder = Path(out_dir) / name
    wanted = input_hash(params, family, n_modes, generator_fingerprint())
    desc, reused = None, False
    existing = folder / "model.json"
    if not force and existing.is_file():
        try:
            old = json.loads(existing.read_text())
        except (OSError, ValueError):
            old = None
        if isinstance(old, dict) and old.get("input_hash") == wanted and old.get("name") == name:
            desc, reused = old, True
            if progress:
                progress("model.json is up to date (same input hash): derivation reused")
    if desc is None:
        desc = build_description(params, family, n_modes, name, progress)
    if progress:
        progress("common subexpressions and rendering")
    files = render(desc)
    changed = not (folder.is_dir() and sorted(p.name for p in folder.iterdir()) == sorted(files)
                   and all((folder / k).read_text() == v for k, v in files.items()))
    try:
        paths = write_atomically(files, folder) if changed else [folder / k for k in sorted(files)]
    except OSError as exc:
        raise FlmgenError(f"cannot write model to {folder}: {exc}") from exc
    return DeriveResult(folder, paths, desc, reused, changed, time.perf_counter() - t0)
