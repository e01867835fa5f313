"""The pipeline in one call: parameters -> derivation -> description -> files."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from flmgen.derive.description.single import build_description, generator_fingerprint, input_hash, validate_description
from flmgen.derive.emit.render import render, write_atomically
from flmgen.derive.modes.shapes import validate_modes
from flmgen.derive.spec.chain_params import ChainParams
from flmgen.derive.spec.names import validate_name
from flmgen.derive.spec.params import BeamParams, load_params
from flmgen.errors import FlmgenError, ParameterError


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


def default_name(n_modes: int, family: str, parametric: bool = False) -> str:
    """``flm<N>`` for clamped-free shapes, ``flm<N>_hub`` for hub-exact ones, ``flm<N>p`` parametric."""
    return f"flm{n_modes}" + ("" if family == "clamped-free" else "_hub") + ("p" if parametric else "")


def _reusable(path: Path, wanted: str, name: str, progress: Callable[[str], None] | None,
              notice: Callable[[str], None] | None) -> dict | None:
    """The description in *path* if it may be reused for (*wanted* input hash, *name*), else None.

    It must parse, have the same input hash and name, and pass
    :func:`flmgen.derive.description.single.validate_description` (schema and content
    hash): a hand-edited or damaged model.json is never reused, it is derived
    again with a notice naming the file (to *notice*, else *progress*).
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


def derive_model(n_modes: int = 2, params: BeamParams | str | Path | None = None,
                 family: str = "clamped-free", name: str | None = None,
                 out_dir: str | Path = "generated", force: bool = False,
                 progress: Callable[[str], None] | None = None, parametric: bool = False,
                 notice: Callable[[str], None] | None = None) -> DeriveResult:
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
    notice : callable, optional
        Receives what a caller should show even when it hides the stage messages: that an
        existing ``model.json`` (named) failed validation and is derived again. Default: *progress*.
    parametric : bool
        Emit a parametric model (:mod:`flmgen.derive.parametric`): the physical parameters are
        run-time arguments (``params=None`` in NumPy, ``NAME_params`` / ``NAME_consts`` in C),
        *params* their defaults; default name ``flm<N>p``. Clamped-free shapes only.

    Raises
    ------
    ParameterError
        Invalid parameters, mode count, family or name (nothing is written).
    DerivationError
        A symbolic check failed (nothing is written).
    """
    t0 = time.perf_counter()
    n_modes, family = validate_modes(n_modes, family)
    if parametric:
        from flmgen.derive.parametric import check_family

        check_family(family)
    if not isinstance(params, (BeamParams, ChainParams)):
        params = load_params(params, n_modes)
    if isinstance(params, ChainParams):
        if parametric:
            raise ParameterError("--parametric is not supported for chains: parametric models are single links "
                                 "with clamped-free shapes")
        return _derive_chain(params, n_modes, family, name, out_dir, force, progress, notice, t0)
    name = validate_name(default_name(n_modes, family, parametric) if name is None else name)
    wanted = input_hash(params, family, n_modes, generator_fingerprint(), parametric)
    return _derive_or_reuse(Path(out_dir) / name, wanted, force, progress, notice, t0,
                            lambda: build_description(params, family, n_modes, name, progress, parametric=parametric))


def _derive_or_reuse(folder: Path, wanted: str, force: bool, progress, notice, t0: float,
                     build: Callable[[], dict]) -> DeriveResult:
    """Reuse ``folder/model.json`` if it is valid and has the *wanted* input hash (unless *force*),
    else ``build()`` the description; then render and write the folder."""
    desc, reused = None, False
    existing = folder / "model.json"
    if not force and existing.is_file():
        desc = _reusable(existing, wanted, folder.name, progress, notice)
        reused = desc is not None
    if desc is None:
        desc = build()
    return _write(desc, folder, reused, progress, t0)


def chain_default_name(chain: ChainParams) -> str:
    """``arm<n>`` for a chain of n links."""
    return f"arm{chain.n_links}"


def _derive_chain(chain: ChainParams, n_modes: int, family: str, name: str | None, out_dir, force: bool,
                  progress, notice, t0: float) -> DeriveResult:
    """derive_model for a serial chain: links without ``modes`` get *n_modes*."""
    from flmgen.derive.description.chain import build_chain_description, chain_input_hash

    if family != "clamped-free":
        raise ParameterError(f"--shapes {family} is not supported for chains (clamped-free shapes per link)")
    chain = chain.with_modes(n_modes)
    name = validate_name(chain_default_name(chain) if name is None else name)
    fingerprint = generator_fingerprint()
    return _derive_or_reuse(Path(out_dir) / name, chain_input_hash(chain, family, fingerprint), force, progress,
                            notice, t0,
                            lambda: build_chain_description(chain, family, name, fingerprint, progress))


def _write(desc: dict, folder: Path, reused: bool, progress, t0: float) -> DeriveResult:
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
