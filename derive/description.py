"""The model description: the one serialised intermediate between derivation and code.

:func:`build_description` runs the derivation (:mod:`flmgen.derive.lagrange`,
:mod:`flmgen.derive.sdc`) and binds the modal constants (:mod:`flmgen.derive.modes`), giving a
JSON-ready dict with sorted keys. Templates render only from it
(:mod:`flmgen.derive.emit`), and its ``input_hash`` (parameters, mode family, mode count
and the generator's fingerprint) decides whether a derivation can be reused, once
:func:`validate_description` has checked its schema and its ``content_hash`` (SHA-256
of the canonical JSON of everything else, :func:`content_hash`): a hand-edited or
damaged model.json is never reused.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from importlib import resources
from pathlib import Path

import mpmath
import sympy as sp

import flmgen
from flmgen.derive.lagrange import derive_equations, make_symbols, state_names
from flmgen.derive.modes import ModalData, modal_data
from flmgen.derive.params import UNITS, BeamParams
from flmgen.derive.sdc import numerators

FORMAT_VERSION = 1

STATE_UNITS = ("rad", "rad/s")
MODE_UNITS = ("m", "m/s")


def generator_fingerprint() -> str:
    """SHA-256 over the derive package's sources, the templates and the copied C solver.

    Any change to the generator changes the fingerprint, hence the input hash,
    so a stale ``generated/`` is detected and a cached derivation is not reused.
    """
    digest = hashlib.sha256(f"flmgen {flmgen.__version__} format {FORMAT_VERSION}\n".encode())
    here = Path(__file__).parent
    files = sorted(here.glob("*.py"))
    tmpl = resources.files("flmgen.templates")
    for f in files:
        digest.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
    for name in sorted(p.name for p in tmpl.iterdir() if p.name.endswith(".j2")):
        digest.update(name.encode() + b"\0" + tmpl.joinpath(name).read_bytes() + b"\0")
    csrc = resources.files("flmgen.csrc")
    for name in ("care.h", "care.c"):  # every model gets a private, prefixed copy (NAME_care.[ch])
        digest.update(name.encode() + b"\0" + csrc.joinpath(name).read_bytes() + b"\0")
    return digest.hexdigest()


def input_hash(params: BeamParams, family: str, n_modes: int, fingerprint: str) -> str:
    """Hash of everything the generated model depends on."""
    text = json.dumps({"params": params.as_dict(), "family": family, "n_modes": n_modes,
                       "generator": fingerprint}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def constant_values(md: ModalData, params: BeamParams) -> dict[str, float]:
    """Values of the symbols of :mod:`flmgen.derive.lagrange` for this beam."""
    n = md.n_modes
    values = {"I_H": params.hub_inertia, "J_B": md.j_rigid - params.hub_inertia, "L": params.length}
    for i in range(1, n + 1):
        values[f"S_{i}"] = md.s[i - 1]
        values[f"TIP_{i}"] = md.tip[i - 1]
        for j in range(i, n + 1):
            values[f"M_{i}_{j}"] = md.m[i - 1][j - 1]
            values[f"K_{i}_{j}"] = md.k[i - 1][j - 1]
    return values


def linearised_frequencies_hz(md: ModalData) -> tuple[float, ...]:
    """Flexible natural frequencies (Hz) of the model linearised at rest.

    With theta free (no stiffness) they are the roots of
    det(K_dd - w^2 (M_dd - S S^T / J)) = 0; computed in 50-digit arithmetic so
    the numbers are platform-independent.
    """
    n = md.n_modes
    with mpmath.workdps(50):
        J = mpmath.mpf(md.j_rigid)
        Meff = mpmath.matrix(n, n)
        Kd = mpmath.matrix(n, n)
        for i in range(n):
            for j in range(n):
                Meff[i, j] = mpmath.mpf(md.m[i][j]) - mpmath.mpf(md.s[i]) * mpmath.mpf(md.s[j]) / J
                Kd[i, j] = mpmath.mpf(md.k[i][j])
        Lc = mpmath.cholesky(Meff)
        Li = mpmath.inverse(Lc)
        S = Li * Kd * Li.T
        S = (S + S.T) / 2
        eig = mpmath.eigsy(S, eigvals_only=True)
        w2 = sorted(eig[i] for i in range(n))
        return tuple(float(mpmath.sqrt(v) / (2 * mpmath.pi)) for v in w2)


def _matrix_strings(m: sp.Matrix) -> list[list[str]]:
    return [[str(m[i, j]) for j in range(m.shape[1])] for i in range(m.shape[0])]


def build_description(params: BeamParams, family: str, n_modes: int, name: str,
                      progress: Callable[[str], None] | None = None) -> dict:
    """Derive the model and return its description (JSON-ready, see module docstring).

    Parameters
    ----------
    params : BeamParams
    family : {"clamped-free", "hub-exact"}
    n_modes : int
    name : str
        Model name (module and C prefix).
    progress : callable, optional
        Called with a short message at each stage.
    """
    say = progress or (lambda msg: None)
    fingerprint = generator_fingerprint()
    say("mode shapes and modal integrals (50-digit)")
    md = modal_data(params, family, n_modes)
    say("Euler-Lagrange equations")
    eqs = derive_equations(n_modes)
    say("SDC factorisations and their proof")
    nums = numerators(eqs)
    names = state_names(n_modes)
    units = {}
    for k, nm in enumerate(names):
        units[nm] = (STATE_UNITS if k < 2 else MODE_UNITS)[k % 2]
    expressions = {
        "mass_matrix": _matrix_strings(eqs.M),
        "coriolis_vector": [str(e) for e in eqs.h],
        "coriolis_matrix": _matrix_strings(eqs.C),
        "stiffness": _matrix_strings(eqs.K),
        "sdc_numerator": {k: _matrix_strings(v) for k, v in nums.items()},
        "output": str(eqs.output),
        "tip_deflection": str(eqs.tip),
        "energy": str(eqs.energy),
    }
    return with_content_hash({
        "format": FORMAT_VERSION,
        "name": name,
        "generator": {"name": "flmgen", "version": flmgen.__version__, "fingerprint": fingerprint},
        "input_hash": input_hash(params, family, n_modes, fingerprint),
        "params": params.as_dict(),
        "params_units": dict(UNITS),
        "params_hash": params.digest(),
        "mode_family": family,
        "n_modes": n_modes,
        "n_coords": n_modes + 1,
        "n_states": 2 * n_modes + 2,
        "state_names": list(names),
        "state_units": units,
        "coord_names": [str(s) for s in eqs.syms.q],
        "input": {"name": "tau", "unit": "N m", "acts_on": "theta"},
        "modes": [{"beta": sh.beta, "coeffs": list(sh.coeffs)} for sh in md.shapes],
        "constants": constant_values(md, params),
        "natural_frequencies_hz": list(linearised_frequencies_hz(md)),
        "exact_frequencies_hz": list(md.exact_hz),
        "sdc_parameterisations": {"alpha=1": "christoffel", "alpha=0": "paper"},
        "expressions": expressions,
    })


def parse_expressions(desc: dict) -> dict:
    """Rebuild the sympy expressions of a description (inverse of the str() above)."""
    syms = make_symbols(desc["n_modes"])
    table = {str(s): s for s in syms.x + syms.q + syms.qd}
    table.update({name: s for name, s in syms.constants.items()})

    def parse(text: str) -> sp.Expr:
        return sp.parse_expr(text, local_dict=table)

    def matrix(rows) -> sp.Matrix:
        return sp.Matrix([[parse(e) for e in row] for row in rows])

    ex = desc["expressions"]
    return {
        "syms": syms,
        "mass_matrix": matrix(ex["mass_matrix"]),
        "coriolis_vector": sp.Matrix([parse(e) for e in ex["coriolis_vector"]]),
        "coriolis_matrix": matrix(ex["coriolis_matrix"]),
        "stiffness": matrix(ex["stiffness"]),
        "sdc_numerator": {k: matrix(v) for k, v in ex["sdc_numerator"].items()},
        "output": parse(ex["output"]),
        "tip_deflection": parse(ex["tip_deflection"]),
        "energy": parse(ex["energy"]),
    }


def dumps(desc: dict) -> str:
    """Canonical JSON text of a description (sorted keys, 1-space indent, final newline)."""
    return json.dumps(desc, sort_keys=True, indent=1) + "\n"


# --- integrity of a stored description ---------------------------------------------
#: key -> JSON type(s) every description has (checked by :func:`validate_description`)
SCHEMA: dict[str, type | tuple[type, ...]] = {
    "format": int, "name": str, "generator": dict, "input_hash": str, "params": dict,
    "params_units": dict, "params_hash": str, "mode_family": str, "n_modes": int, "n_coords": int,
    "n_states": int, "state_names": list, "state_units": dict, "coord_names": list, "input": dict,
    "modes": list, "constants": dict, "natural_frequencies_hz": list, "exact_frequencies_hz": list,
    "sdc_parameterisations": dict, "expressions": dict, "content_hash": str,
}


def content_hash(desc: dict) -> str:
    """SHA-256 of the canonical JSON (sorted keys, no spaces) of *desc* without ``content_hash``."""
    body = {k: v for k, v in desc.items() if k != "content_hash"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(text.encode()).hexdigest()


def with_content_hash(desc: dict) -> dict:
    """*desc* with its ``content_hash`` set (:func:`content_hash`)."""
    return {**desc, "content_hash": content_hash(desc)}


def _is_number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and v == v and abs(v) != float("inf")


def _strings(rows: object, shape: tuple[int, ...]) -> bool:
    if len(shape) == 0:
        return isinstance(rows, str) and rows != ""
    return isinstance(rows, list) and len(rows) == shape[0] and all(_strings(r, shape[1:]) for r in rows)


def _numbers(values: object, count: int) -> bool:
    return isinstance(values, list) and len(values) == count and all(_is_number(v) for v in values)


def validate_description(desc: object) -> str | None:
    """Why *desc* may not be reused (schema, dimensions, content hash), or None when it may.

    Checks every key of :data:`SCHEMA` and its type, the format version, that
    the dimensions (states, coordinates, modes, constants, expression
    matrices) agree with ``n_modes``, that the parameters are valid
    :class:`BeamParams`, and that ``content_hash`` matches the payload.
    """
    if not isinstance(desc, dict):
        return "not a JSON object"
    for key, kind in SCHEMA.items():
        if key not in desc:
            return f"missing key {key!r}"
        if not isinstance(desc[key], kind) or isinstance(desc[key], bool):
            return f"key {key!r} is not a {getattr(kind, '__name__', kind)}"
    extra = sorted(set(desc) - set(SCHEMA))
    if extra:
        return f"unknown key {extra[0]!r}"
    if desc["format"] != FORMAT_VERSION:
        return f"format {desc['format']} (this flmgen writes {FORMAT_VERSION})"
    n = desc["n_modes"]
    if not 1 <= n <= 64:
        return f"n_modes = {n}"
    nq, ns = n + 1, 2 * n + 2
    if desc["n_coords"] != nq or desc["n_states"] != ns:
        return "n_coords / n_states disagree with n_modes"
    if not _strings(desc["state_names"], (ns,)) or sorted(desc["state_units"]) != sorted(desc["state_names"]):
        return "state_names / state_units do not match n_states"
    if not _strings(desc["coord_names"], (nq,)):
        return "coord_names do not match n_coords"
    modes = desc["modes"]
    if len(modes) != n or not all(isinstance(m, dict) and _is_number(m.get("beta")) and _numbers(m.get("coeffs"), 5)
                                  for m in modes):
        return "modes do not match n_modes"
    for key in ("natural_frequencies_hz", "exact_frequencies_hz"):
        if not _numbers(desc[key], n):
            return f"{key} does not have n_modes finite numbers"
    wanted = {"I_H", "J_B", "L"} | {f"{p}_{i}" for p in ("S", "TIP") for i in range(1, n + 1)}
    wanted |= {f"{p}_{i}_{j}" for p in ("M", "K") for i in range(1, n + 1) for j in range(i, n + 1)}
    if set(desc["constants"]) != wanted or not all(_is_number(v) for v in desc["constants"].values()):
        return "constants do not match n_modes"
    try:
        params = BeamParams(**desc["params"])
    except (TypeError, ValueError) as exc:
        return f"params: {exc}"
    if params.digest() != desc["params_hash"]:
        return "params_hash does not match params"
    ex = desc["expressions"]
    shapes = {"mass_matrix": (nq, nq), "coriolis_vector": (nq,), "coriolis_matrix": (nq, nq),
              "stiffness": (nq, nq), "output": (), "tip_deflection": (), "energy": ()}
    for key, shape in shapes.items():
        if not _strings(ex.get(key), shape):
            return f"expression {key!r} is missing or has the wrong shape"
    nums = ex.get("sdc_numerator")
    if not isinstance(nums, dict) or not nums or not all(_strings(v, (nq, ns)) for v in nums.values()):
        return "expression 'sdc_numerator' is missing or has the wrong shape"
    if set(ex) != set(shapes) | {"sdc_numerator"}:
        return "unknown or missing expressions"
    if content_hash(desc) != desc["content_hash"]:
        return "content hash does not match: the file was edited or damaged"
    return None
