"""The model description: the one serialised intermediate between derivation and code.

:func:`build_description` runs the derivation (:mod:`flmgen.derive.dynamics.lagrange`,
:mod:`flmgen.derive.dynamics.sdc`) and binds the modal constants (:mod:`flmgen.derive.modes.shapes`), giving a
JSON-ready dict with sorted keys. Templates render only from it
(:mod:`flmgen.derive.emit.render`), and its ``input_hash`` (parameters, mode family, mode count
and the generator's fingerprint) decides whether a derivation can be reused, once
:func:`validate_description` has checked its schema and its ``content_hash`` (SHA-256
of the canonical JSON of everything else, :func:`content_hash`): a hand-edited or
damaged model.json is never reused.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections.abc import Callable
from importlib import resources
from pathlib import Path

import mpmath
import sympy as sp

import flmgen
from flmgen.derive.dynamics.lagrange import Features, derive_equations, feature_constant_names, make_symbols, state_names
from flmgen.derive.dynamics.sdc import equilibrium_symbols, gravity_gamma, numerators, sinc
from flmgen.derive.modes.shapes import ModalData, modal_data
from flmgen.derive.spec.params import BeamParams
from flmgen.errors import DerivationError
from flmgen.templates import DERIVATION_FOLDERS

FORMAT_VERSION = 1

STATE_UNITS = ("rad", "rad/s")
MODE_UNITS = ("m", "m/s")


def generator_fingerprint() -> str:
    """SHA-256 over the derive package's sources, the templates and the copied C solver.

    Any change to the generator changes the fingerprint, hence the input hash,
    so a stale ``generated/`` is detected and a cached derivation is not reused.
    """
    digest = hashlib.sha256(f"flmgen {flmgen.__version__} format {FORMAT_VERSION}\n".encode())
    here = Path(__file__).resolve().parents[1]  # the derive package, every subpackage
    for f in sorted(here.rglob("*.py"), key=lambda p: p.relative_to(here).as_posix()):
        digest.update(f.relative_to(here).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    tmpl = resources.files("flmgen.templates")
    # fmu/ and paper/ are rendered by flmgen export-fmu and the paper preset, never by a derivation
    for folder in DERIVATION_FOLDERS:
        for name in sorted(p.name for p in tmpl.joinpath(folder).iterdir() if p.name.endswith(".j2")):
            digest.update(f"{folder}/{name}".encode() + b"\0" + tmpl.joinpath(folder, name).read_bytes() + b"\0")
    csrc = resources.files("flmgen.csrc")
    for name in ("care.h", "care.c"):  # every model gets a private, prefixed copy (NAME_care.[ch])
        digest.update(name.encode() + b"\0" + csrc.joinpath(name).read_bytes() + b"\0")
    return digest.hexdigest()


def input_hash(params: BeamParams, family: str, n_modes: int, fingerprint: str, parametric: bool = False) -> str:
    """Hash of everything the generated model depends on."""
    body = {"params": params.as_dict(), "family": family, "n_modes": n_modes, "generator": fingerprint}
    if any(params.features.values()):
        body["features"] = params.features
    if parametric:
        body["parametric"] = True
    text = json.dumps(body, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def constant_values(md: ModalData, params: BeamParams) -> dict[str, float]:
    """Values of the symbols of :mod:`flmgen.derive.dynamics.lagrange` for this beam."""
    n = md.n_modes
    values = {"I_H": params.hub_inertia, "J_B": md.j_rigid - params.hub_inertia, "L": params.length}
    for i in range(1, n + 1):
        values[f"S_{i}"] = md.s[i - 1]
        values[f"TIP_{i}"] = md.tip[i - 1]
        for j in range(i, n + 1):
            values[f"M_{i}_{j}"] = md.m[i - 1][j - 1]
            values[f"K_{i}_{j}"] = md.k[i - 1][j - 1]
    feats = Features(**params.features)
    wanted = set(feature_constant_names(n, feats))
    extra = {"MP": params.payload_mass, "JP": params.payload_inertia, "GRAV": params.gravity,
             "SR": md.rho_a * params.length**2 / 2}
    for i in range(1, n + 1):
        extra[f"SLOPE_{i}"] = md.slope[i - 1]
        extra[f"S0_{i}"] = md.s0[i - 1]
        for j in range(i, n + 1):
            extra[f"FS_{i}_{j}"] = md.fs[i - 1][j - 1]
            extra[f"G_{i}_{j}"] = md.g_cent[i - 1][j - 1]
            extra[f"TG_{i}_{j}"] = md.tg[i - 1][j - 1]
            if feats.damping == "kelvin_voigt":
                extra[f"D_{i}_{j}"] = params.kelvin_voigt * md.k[i - 1][j - 1]
        if feats.damping == "modal":
            extra[f"D_{i}_{i}"] = 2.0 * params.damping_ratios[i - 1] * math.sqrt(
                md.k[i - 1][i - 1] * md.m[i - 1][i - 1])
    for name in sorted(wanted):
        values[name] = float(extra[name])
    return values


def linearised_frequencies_hz(md: ModalData, params: BeamParams | None = None) -> tuple[float, ...]:
    """Flexible natural frequencies (Hz) of the model linearised at rest.

    With theta free (no stiffness) they are the roots of
    det(K_dd - w^2 (M_dd - S S^T / J)) = 0; computed in 50-digit arithmetic so
    the numbers are platform-independent.
    """
    if params is not None and (params.payload_mass or params.payload_inertia or params.gravity):
        return _linearised_with_features(md, params)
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


def _linearised_with_features(md: ModalData, params: BeamParams) -> tuple[float, ...]:
    """Flexible frequencies (Hz) at rest (hanging, with gravity) with payload and gravity (50 digits).

    Mass matrix at rest: [[J + m_p L^2 + J_p, (S + m_p L TIP + J_p SLOPE)^T], [., M + m_p TIP TIP^T +
    J_p SLOPE SLOPE^T]]; stiffness: K_dd, plus about the hanging state the gravity Hessian
    g [[rho A L^2/2 + m_p L, (S0 + m_p TIP)^T], [., TG + m_p FS (foreshortening only)]].
    Without gravity theta is free and is condensed out; with gravity its zero frequency is kept
    out only when it is zero (never: the pendulum mode is reported first).
    """
    n = md.n_modes
    mp_, jp = params.payload_mass or 0.0, params.payload_inertia or 0.0
    with mpmath.workdps(50):
        f = mpmath.mpf
        L = f(params.length)
        nq = n + 1
        M = mpmath.matrix(nq, nq)
        K = mpmath.matrix(nq, nq)
        M[0, 0] = f(md.j_rigid) + f(mp_) * L**2 + f(jp)
        for i in range(n):
            M[0, i + 1] = M[i + 1, 0] = f(md.s[i]) + f(mp_) * L * f(md.tip[i]) + f(jp) * f(md.slope[i])
            for j in range(n):
                M[i + 1, j + 1] = (f(md.m[i][j]) + f(mp_) * f(md.tip[i]) * f(md.tip[j])
                                   + f(jp) * f(md.slope[i]) * f(md.slope[j]))
                K[i + 1, j + 1] = f(md.k[i][j])
        if params.gravity:
            g = f(params.gravity)
            K[0, 0] = g * (f(md.rho_a) * L**2 / 2 + f(mp_) * L)
            for i in range(n):
                K[0, i + 1] = K[i + 1, 0] = g * (f(md.s0[i]) + f(mp_) * f(md.tip[i]))
                if params.foreshortening:
                    for j in range(n):
                        K[i + 1, j + 1] += g * (f(md.tg[i][j]) + f(mp_) * f(md.fs[i][j]))
        else:
            # condense the free theta: M_eff = M_dd - m m^T / M_00
            Mc = mpmath.matrix(n, n)
            Kc = mpmath.matrix(n, n)
            for i in range(n):
                for j in range(n):
                    Mc[i, j] = M[i + 1, j + 1] - M[0, i + 1] * M[0, j + 1] / M[0, 0]
                    Kc[i, j] = K[i + 1, j + 1]
            M, K = Mc, Kc
        Lc = mpmath.cholesky(M)
        Li = mpmath.inverse(Lc)
        S = Li * K * Li.T
        S = (S + S.T) / 2
        eig = mpmath.eigsy(S, eigvals_only=True)
        w2 = sorted(eig[i] for i in range(S.rows))
        if params.gravity:
            # n + 1 oscillation frequencies; the lowest (the pendulum mode) is left out, so the
            # tuple holds the n flexible ones like without gravity
            w2 = w2[1:]
        return tuple(float(mpmath.sqrt(max(v, 0)) / (2 * mpmath.pi)) for v in w2)


def _matrix_strings(m: sp.Matrix) -> list[list[str]]:
    return [[str(m[i, j]) for j in range(m.shape[1])] for i in range(m.shape[0])]


def build_description(params: BeamParams, family: str, n_modes: int, name: str,
                      progress: Callable[[str], None] | None = None, parametric: bool = False) -> dict:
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
    parametric : bool
        Add the ``parametric`` section (:mod:`flmgen.derive.parametric`): the parameters become
        run-time arguments of the generated code, *params* their defaults (clamped-free only).
    """
    say = progress or (lambda msg: None)
    extra_section = {}
    if parametric:
        from flmgen.derive.parametric import check_family, parametric_section

        check_family(family)
        say("dimensionless modal table (50-digit)")
        extra_section["parametric"] = parametric_section(params, family, n_modes)
    fingerprint = generator_fingerprint()
    say("mode shapes and modal integrals (50-digit)")
    md = modal_data(params, family, n_modes)
    say("Euler-Lagrange equations")
    feats = Features(**params.features)
    eqs = derive_equations(n_modes, feats)
    say("SDC factorisations and their proof")
    nums = numerators(eqs)
    say("Jacobians and equilibrium")
    extra = feature_expressions(eqs)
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
        **{k: (_matrix_strings(v) if FEATURE_EXPRESSIONS[k] in ("qq", "qx", "nn") else
               [str(e) for e in v] if FEATURE_EXPRESSIONS[k] else str(v)) for k, v in extra.items()},
    }
    return with_content_hash({
        "format": FORMAT_VERSION,
        "name": name,
        "generator": {"name": "flmgen", "version": flmgen.__version__, "fingerprint": fingerprint},
        "input_hash": input_hash(params, family, n_modes, fingerprint, parametric),
        "params": params.as_dict(),
        "params_units": params.units(),
        "features": params.features,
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
        "natural_frequencies_hz": list(linearised_frequencies_hz(md, params)),
        "exact_frequencies_hz": list(md.exact_hz),
        "sdc_parameterisations": {"alpha=1": "christoffel", "alpha=0": "paper"},
        "expressions": expressions,
        **extra_section,
    })


#: expressions added for the optional physics and the Jacobians: name -> shape kind
#: ("q": (NQ,), "qq": (NQ, NQ), "qx": (NQ, NS), "n": (N,), "nn": (N, N), "2": (2,), "": scalar)
FEATURE_EXPRESSIONS = {"damping": "qq", "gravity_force": "q", "gravity_gamma": "qq", "tip_position": "2",
                       "jacobian_rhs": "qx", "mass_derivative_qdd": "qq", "equilibrium_matrix": "nn",
                       "equilibrium_vector": "n", "equilibrium_torque": ""}


def feature_expressions(eqs) -> dict:
    """Damping, gravity force and its divided differences, tip position, Jacobian parts, equilibrium.

    * jacobian_rhs = d r / d x with r = -h - K q - D q' - F(q) (the acceleration numerator);
    * mass_derivative_qdd[i, k] = sum_j dM_ij/dq_k qdd_j (qdd the accelerations' symbols), so that
      d qdd / dx = M^-1 (d r/dx - [mass_derivative_qdd on the position columns]);
    * equilibrium: dV/d delta = K_dd delta + F_delta(theta_e, delta) = 0 is linear in delta:
      equilibrium_matrix(theta_eq) delta = equilibrium_vector(theta_eq); the holding torque is
      equilibrium_torque = F_theta(theta_eq, delta_eq).
    """
    syms = eqs.syms
    n = syms.n
    nq = n + 1
    q, qd = sp.Matrix(syms.q), sp.Matrix(syms.qd)
    r = -eqs.h - eqs.K * q - eqs.D * qd - eqs.F
    jac = r.jacobian(sp.Matrix(syms.x)).applyfunc(sp.expand)
    dmq = sp.zeros(nq, nq)
    for k in range(nq):
        col = (eqs.M.diff(syms.q[k]) * sp.Matrix(syms.qdd)).applyfunc(sp.expand)
        for i in range(nq):
            dmq[i, k] = col[i]
    qe = equilibrium_symbols(eqs)
    at_eq = dict(zip(syms.q, qe))
    force = (eqs.K * q + eqs.F)[1:, 0]
    force_eq = force.xreplace({syms.q[0]: qe[0]})
    deltas = sp.Matrix(syms.q[1:])
    emat = force_eq.jacobian(deltas).applyfunc(sp.expand)
    evec = (-force_eq.xreplace({d: 0 for d in syms.q[1:]})).applyfunc(sp.expand)
    if (emat * deltas - evec - force_eq).applyfunc(sp.expand) != sp.zeros(n, 1):
        raise DerivationError("the static equilibrium equations are not linear in delta")
    gam = gravity_gamma(eqs) if eqs.features.gravity else sp.zeros(nq, nq)
    return {
        "damping": eqs.D,
        "gravity_force": eqs.F,
        "gravity_gamma": gam,
        "tip_position": eqs.tip_position.applyfunc(sp.expand),
        "jacobian_rhs": jac,
        "mass_derivative_qdd": dmq,
        "equilibrium_matrix": emat,
        "equilibrium_vector": evec,
        "equilibrium_torque": sp.expand(eqs.F[0].xreplace(at_eq)),
    }


_SAFE = re.compile(r"[A-Za-z0-9_ +\-*/().]*")
_INT = re.compile(r"(?<![A-Za-z0-9_.])(\d+)(?![A-Za-z0-9_.])")


def parse_expressions(desc: dict) -> dict:
    """Rebuild the sympy expressions of a description (inverse of the str() above)."""
    feats = Features(**desc.get("features", {}))
    syms = make_symbols(desc["n_modes"], feats)
    table = {str(s): s for s in syms.x + syms.q + syms.qd + syms.qdd}
    table.update({f"{s.name}_eq": sp.Symbol(f"{s.name}_eq", real=True) for s in syms.q})
    table.update({name: s for name, s in syms.constants.items()})
    table["sinc"] = sinc

    namespace = {**table, "sin": sp.sin, "cos": sp.cos, "Integer": sp.Integer, "__builtins__": {}}

    def parse(text: str) -> sp.Expr:
        # What sympy.parse_expr does for this restricted grammar (names from the table, integer
        # literals as sympy Integers, * / + - ** and calls of sin, cos, sinc), without its tokenizer:
        # much faster on the long expressions of big models. Anything else goes to parse_expr.
        if _SAFE.fullmatch(text):
            return sp.sympify(eval(_INT.sub(r"Integer(\1)", text), namespace))  # noqa: S307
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
        "features": feats,
        **{k: (matrix(ex[k]) if kind in ("qq", "qx", "nn") else
               sp.Matrix([parse(e) for e in ex[k]]) if kind else parse(ex[k]))
           for k, kind in FEATURE_EXPRESSIONS.items()},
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
    "sdc_parameterisations": dict, "expressions": dict, "content_hash": str, "features": dict,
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
    if desc.get("kind") == "chain":  # a serial chain (issue 11): its own schema
        from flmgen.derive.description.chain import validate_chain_description

        return validate_chain_description(desc)
    for key, kind in SCHEMA.items():
        if key not in desc:
            return f"missing key {key!r}"
        if not isinstance(desc[key], kind) or isinstance(desc[key], bool):
            return f"key {key!r} is not a {getattr(kind, '__name__', kind)}"
    extra = sorted(set(desc) - set(SCHEMA) - {"parametric"})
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
    try:
        feats = Features(**desc["features"])
    except TypeError as exc:
        return f"features: {exc}"
    wanted |= set(feature_constant_names(n, feats))
    if set(desc["constants"]) != wanted or not all(_is_number(v) for v in desc["constants"].values()):
        return "constants do not match n_modes"
    try:
        params = BeamParams(**desc["params"])
        if params.features != desc["features"]:
            return "features do not match params"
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
    kinds = {"q": (nq,), "qq": (nq, nq), "qx": (nq, ns), "n": (n,), "nn": (n, n), "2": (2,), "": ()}
    for key, kind in FEATURE_EXPRESSIONS.items():
        if not _strings(ex.get(key), kinds[kind]):
            return f"expression {key!r} is missing or has the wrong shape"
    if set(ex) != set(shapes) | {"sdc_numerator"} | set(FEATURE_EXPRESSIONS):
        return "unknown or missing expressions"
    par = desc.get("parametric")
    if par is not None and not (isinstance(par, dict) and isinstance(par.get("params"), list)
                                and isinstance(par.get("formulas"), dict)
                                and isinstance(par.get("structural_zeros"), list)
                                and set(par["formulas"]) == set(desc["constants"])):
        return "the parametric section is malformed"
    if content_hash(desc) != desc["content_hash"]:
        return "content hash does not match: the file was edited or damaged"
    return None
