"""The model description: the one serialised intermediate between derivation and code.

:func:`build_description` runs the derivation (:mod:`flmgen.derive.lagrange`,
:mod:`flmgen.derive.sdc`) and binds the modal constants (:mod:`flmgen.derive.modes`), giving a
JSON-ready dict with sorted keys. Templates render only from it
(:mod:`flmgen.derive.emit`), and its ``input_hash`` (parameters, mode family, mode count
and the generator's fingerprint) decides whether a derivation can be reused.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from importlib import resources
from pathlib import Path

import mpmath
import sympy as sp
from flmgen.derive.lagrange import derive_equations, make_symbols, state_names
from flmgen.derive.modes import ModalData, modal_data
from flmgen.derive.params import UNITS, BeamParams
from flmgen.derive.sdc import numerators

import flmgen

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
    return {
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
    }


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
