"""The pipeline in one call: arm -> derivation -> description -> files, reused by input hash."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from flmgen.derive.description.build import build_description, generator_fingerprint, input_hash
from flmgen.derive.description.schema import validate_description
from flmgen.derive.emit.render import render, write_atomically
from flmgen.derive.modes.shapes import validate_family
from flmgen.derive.spec.arm import ArmSpec
from flmgen.derive.spec.names import default_name, validate_name
from flmgen.derive.spec.parse import load_arm, source_name
from flmgen.derive.spec.support import supported
from flmgen.errors import FlmgenError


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


def resolve_arm(params: ArmSpec | str | Path | None, n_modes: int) -> ArmSpec:
    """The arm of *params* (an :class:`ArmSpec`, a parameter file of either form, or None: the paper's
    Table 1) with every link's modes set (*n_modes* where a link has none).

    Raises
    ------
    ParameterError
        An invalid file, arm or mode count.
    """
    if isinstance(params, ArmSpec):
        return params.with_modes(n_modes)
    return load_arm(params, n_modes)


def _reusable(path: Path, wanted: str, name: str, progress: Callable[[str], None] | None,
              notice: Callable[[str], None] | None) -> dict | None:
    """The description in *path* if it may be reused for (*wanted* input hash, *name*), else None.

    It must parse, have the same input hash and name, and pass
    :func:`flmgen.derive.description.schema.validate_description` (schema and content hash): a
    hand-edited or damaged model.json is never reused, it is derived again with a notice naming
    the file (to *notice*, else *progress*).
    """
    say = progress or (lambda msg: None)
    warn = notice or say
    try:
        old = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        warn(f"{path} failed validation (unreadable: {exc}): deriving again")
        return None
    if not isinstance(old, dict) or old.get("input_hash") != wanted or old.get("name") != name:
        return None  # another model or an older generator: an ordinary re-derivation
    problem = validate_description(old)
    if problem is not None:
        warn(f"{path} failed validation ({problem}): deriving again")
        return None
    say("model.json is up to date (same input hash): derivation reused")
    return old


def derive_model(n_modes: int = 2, params: ArmSpec | str | Path | None = None,
                 family: str = "clamped-free", name: str | None = None,
                 out_dir: str | Path = "generated", force: bool = False,
                 progress: Callable[[str], None] | None = None, parametric: bool = False,
                 notice: Callable[[str], None] | None = None) -> DeriveResult:
    """Derive a model and write the folder ``out_dir/name/``.

    The folder holds ``name.py`` (NumPy module), ``name.h``/``name.c`` (C module),
    ``name_sdre.h``/``name_sdre.c`` (embedded SDRE step) with the CARE solver, and ``model.json``
    (the description every file is rendered from).

    Parameters
    ----------
    n_modes : int
        Assumed modes (0..12) of every link that does not give its own ``modes``.
    params : ArmSpec, path or None
        The arm; a path is read as TOML (``[beam]`` or ``[[link]]`` form); None is the paper's Table 1.
    family : {"clamped-free", "hub-exact"}
    name : str, optional
        Model name; default :func:`flmgen.derive.spec.names.default_name`.
    out_dir : path
    force : bool
        Derive again even if model.json's input hash matches.
    progress : callable, optional
        Receives stage messages.
    parametric : bool
        Emit a parametric model (:mod:`flmgen.derive.parametric`): the physical parameters are
        run-time arguments (``params=None`` in NumPy, ``NAME_params`` / ``NAME_consts`` in C), the
        arm's values their defaults. One link, clamped-free shapes.
    notice : callable, optional
        Receives what a caller should show even when it hides the stage messages: that an
        existing ``model.json`` (named) failed validation and is derived again. Default: *progress*.

    Raises
    ------
    ParameterError
        Invalid parameters, mode count, family or name, or what
        :func:`flmgen.derive.spec.support.supported` refuses (nothing is written).
    DerivationError
        A symbolic check failed (nothing is written).
    """
    t0 = time.perf_counter()
    family = validate_family(family)
    arm = resolve_arm(params, n_modes)
    supported(arm, family, parametric, None if isinstance(params, ArmSpec) else source_name(params))
    name = validate_name(default_name(arm, family, parametric) if name is None else name)
    folder = Path(out_dir) / name
    wanted = input_hash(arm, family, parametric, generator_fingerprint())
    desc, reused = None, False
    existing = folder / "model.json"
    if not force and existing.is_file():
        desc = _reusable(existing, wanted, name, progress, notice)
        reused = desc is not None
    if desc is None:
        desc = build_description(arm, family, name, progress, parametric)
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
