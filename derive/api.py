"""The pipeline in one call: parameters -> derivation -> description -> files."""

from __future__ import annotations

import json
import keyword
import re
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from flmgen.derive.description.single import build_description, generator_fingerprint, input_hash, validate_description
from flmgen.derive.emit.render import TARGETS, render, write_atomically
from flmgen.derive.modes.shapes import validate_modes
from flmgen.derive.spec.chain_params import ChainParams
from flmgen.derive.spec.params import BeamParams, load_params
from flmgen.errors import FlmgenError, ParameterError

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
#: longest accepted model name (it prefixes every C symbol and file name)
NAME_MAX = 64
#: The top-level modules of flmgen, of its runtime dependencies, of its optional extras (control, fmu,
#: sweep, test), of everything those install, and of the build tools: what installs them -> distribution ->
#: modules. A model name must not be one of them (the generated NAME.py is importable as NAME and would
#: shadow the module for anyone who imports it from the folder that holds NAME.py). tests/test_derive_inputs.py
#: checks this table against the installed dependency closure; add a new dependency's modules here.
DEPENDENCY_MODULES: dict[str, dict[str, tuple[str, ...]]] = {
    "flmgen itself": {"flmgen": ("flmgen",)},
    "installed with flmgen's runtime dependencies": {
        "sympy": ("sympy", "isympy"), "mpmath": ("mpmath",), "numpy": ("numpy",), "scipy": ("scipy",),
        "jinja2": ("jinja2",), "markupsafe": ("markupsafe",), "click": ("click",), "colorama": ("colorama",),
        "matplotlib": ("matplotlib", "mpl_toolkits", "pylab"), "contourpy": ("contourpy",), "cycler": ("cycler",),
        "fonttools": ("fontTools",), "kiwisolver": ("kiwisolver",), "packaging": ("packaging",),
        "pillow": ("PIL",), "pyparsing": ("pyparsing",), "python-dateutil": ("dateutil",), "six": ("six",),
        "tzdata": ("tzdata",), "threadpoolctl": ("threadpoolctl",),
    },
    "installed with flmgen's control extra": {"control": ("control",)},
    "installed with flmgen's fmu extra": {
        "fmpy": ("fmpy",), "attrs": ("attr", "attrs"), "cmake": ("cmake",), "lark": ("lark",), "lxml": ("lxml",),
        "msgpack": ("msgpack",), "nbformat": ("nbformat",), "fastjsonschema": ("fastjsonschema",),
        "jsonschema": ("jsonschema",), "jsonschema-specifications": ("jsonschema_specifications",),
        "referencing": ("referencing",), "rpds-py": ("rpds",), "jupyter-core": ("jupyter", "jupyter_core"),
        "traitlets": ("traitlets",), "platformdirs": ("platformdirs",), "typing-extensions": ("typing_extensions",),
    },
    "installed with flmgen's sweep extra": {
        "dask": ("dask",), "distributed": ("distributed",), "cloudpickle": ("cloudpickle",), "fsspec": ("fsspec",),
        "partd": ("partd",), "locket": ("locket",), "pyyaml": ("yaml", "_yaml"), "toolz": ("toolz", "tlz"),
        "importlib-metadata": ("importlib_metadata",), "zipp": ("zipp",), "lazy-importer": ("lazy_importer",),
        "psutil": ("psutil",), "sortedcontainers": ("sortedcontainers",), "tblib": ("tblib",),
        "tornado": ("tornado",), "zict": ("zict",),
    },
    "installed with flmgen's test extra": {
        "pytest": ("pytest", "_pytest", "py"), "pluggy": ("pluggy",), "iniconfig": ("iniconfig",),
        "pygments": ("pygments",), "ruff": ("ruff",),
        "hypothesis": ("hypothesis", "_hypothesis_ftz_detector", "_hypothesis_globals", "_hypothesis_pytestplugin"),
    },
    "one of the build tools": {"setuptools": ("setuptools", "pkg_resources", "_distutils_hack"),
                               "pip": ("pip",), "wheel": ("wheel",)},
}
#: module -> where it comes from ("distribution tornado, installed with flmgen's sweep extra")
_SHADOW_ORIGIN: dict[str, str] = {
    module: why if dist == "flmgen" else f"distribution {dist}, {why}"
    for why, dists in DEPENDENCY_MODULES.items() for dist, modules in dists.items() for module in modules}
#: third-party modules a model name must not shadow (every module of :data:`DEPENDENCY_MODULES`)
SHADOWED = frozenset(_SHADOW_ORIGIN)
#: suffixes of the generated companion files and cached libraries
RESERVED_SUFFIXES = ("_sdre", "_care", "_fastloop")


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


def validate_name(name: str) -> str:
    """Check a model name; return it unchanged.

    A model name must be a C / Python identifier of at most :data:`NAME_MAX`
    characters (it prefixes the C symbols and names ``NAME.py``). It must not
    be empty, a Python keyword, the name of a standard-library module or of
    a top-level module of flmgen's dependencies, optional extras and build tools
    (:data:`DEPENDENCY_MODULES`; the generated ``NAME.py`` would shadow it for
    anyone who imports it), the stem of a file copied into every model folder
    (``care``, in any letter case: ``care.c`` would be overwritten), or end in
    one of :data:`RESERVED_SUFFIXES` (the companion files ``NAME_sdre.c`` /
    cached ``NAME_fastloop`` libraries of another model).

    Raises
    ------
    ParameterError
        Naming the rule that the name breaks.
    """
    if not isinstance(name, str):
        raise ParameterError(f"model name must be a string, got {name!r}")
    if name == "":
        raise ParameterError("model name (--name) must not be empty")
    if not _NAME.match(name):
        raise ParameterError(f"model name {name!r} must be an identifier ([A-Za-z_][A-Za-z0-9_]*)")
    if len(name) > NAME_MAX:
        raise ParameterError(f"model name {name[:20]!r}... is {len(name)} characters long (at most {NAME_MAX})")
    if keyword.iskeyword(name) or keyword.issoftkeyword(name):
        raise ParameterError(f"model name {name!r} is a Python keyword: NAME.py could not be imported")
    if name in sys.stdlib_module_names or name in SHADOWED:
        origin = "the standard library" if name in sys.stdlib_module_names else _SHADOW_ORIGIN[name]
        raise ParameterError(f"model name {name!r} would shadow the Python module {name!r} ({origin}) "
                             "for anyone importing the generated NAME.py; choose another name")
    if name.lower() == "care":
        raise ParameterError(f"model name {name!r} is reserved: it is the name of the CARE solver whose "
                             f"private copy (NAME_care.c) and identifiers (care_*) every model folder "
                             "carries; choose another name")
    for suffix in RESERVED_SUFFIXES:
        if name.lower().endswith(suffix):
            raise ParameterError(f"model name {name!r} ends in {suffix!r}, reserved for generated companion "
                                 f"files (e.g. NAME{suffix}.c); choose another name")
    generated = {pattern.format(name=name) for _, pattern in TARGETS} | {"model.json"}
    if len(generated) != len(TARGETS) + 1:
        raise ParameterError(f"model name {name!r} collides with a generated file name; choose another name")
    return name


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
