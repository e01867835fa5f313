"""The description (model.json) of a serial chain (issue 11): symbolic expressions + constants table.

Like a single-link description (:mod:`flmgen.derive.description.single`): the derivation
(:mod:`flmgen.derive.dynamics.chain`) gives the expressions, the per-link modal constants
(:mod:`flmgen.derive.modes.shapes`, clamped-free shapes, 50-digit) are bound in ``constants``, and
``input_hash`` / ``content_hash`` decide reuse. ``kind = "chain"`` tells the two apart.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable

import mpmath
import sympy as sp

import flmgen
from flmgen.derive.dynamics.chain import ChainFeatures, constant_names, derive_chain, make_symbols, state_names
from flmgen.derive.modes.shapes import modal_data
from flmgen.derive.spec.chain_params import ChainParams, chain_from_dict
from flmgen.errors import DerivationError

FORMAT_VERSION = 1
KIND = "chain"


def chain_features(chain: ChainParams) -> ChainFeatures:
    """The derivation's features of a chain (modes resolved)."""
    return ChainFeatures(modes=chain.modes,
                         joint_mass=tuple(i for i, lk in enumerate(chain.links, 1) if lk.joint_mass is not None),
                         payload_mass=chain.payload_mass is not None,
                         payload_inertia=chain.payload_inertia is not None,
                         damped=tuple(i for i, lk in enumerate(chain.links, 1) if lk.damping_ratios is not None))


def _features_dict(f: ChainFeatures) -> dict:
    return {"modes": list(f.modes), "joint_mass": list(f.joint_mass), "payload_mass": f.payload_mass,
            "payload_inertia": f.payload_inertia, "damped": list(f.damped)}


def features_from_dict(d: dict) -> ChainFeatures:
    return ChainFeatures(modes=tuple(d["modes"]), joint_mass=tuple(d["joint_mass"]),
                         payload_mass=bool(d["payload_mass"]), payload_inertia=bool(d["payload_inertia"]),
                         damped=tuple(d["damped"]))


def chain_input_hash(chain: ChainParams, family: str, fingerprint: str) -> str:
    body = {"kind": KIND, "params": chain.as_dict(), "family": family, "generator": fingerprint}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def chain_constants(chain: ChainParams) -> tuple[dict[str, float], list]:
    """Values of the chain's constants and, per link, its mode shapes [{beta, coeffs}]."""
    feats = chain_features(chain)
    values: dict[str, float] = {}
    shapes = []
    with mpmath.workdps(50):
        for i, link in enumerate(chain.links, 1):
            L = mpmath.mpf(link.length)
            rho_a = mpmath.mpf(link.density) * mpmath.mpf(link.width) * mpmath.mpf(link.height)
            values[f"L{i}"] = link.length
            values[f"MASS{i}"] = float(rho_a * L)
            values[f"SR{i}"] = float(rho_a * L**2 / 2)
            values[f"JB{i}"] = float(rho_a * L**3 / 3)
            values[f"JH{i}"] = link.hub_inertia
            if link.joint_mass is not None:
                values[f"MH{i}"] = link.joint_mass
            m = int(link.modes or 0)
            if m == 0:
                shapes.append([])
                continue
            md = modal_data(link.beam(), "clamped-free", m)
            shapes.append([{"beta": sh.beta, "coeffs": list(sh.coeffs)} for sh in md.shapes])
            for k in range(1, m + 1):
                values[f"S0_{i}_{k}"] = md.s0[k - 1]
                values[f"S_{i}_{k}"] = md.s[k - 1]
                values[f"TIP_{i}_{k}"] = md.tip[k - 1]
                values[f"SLOPE_{i}_{k}"] = md.slope[k - 1]
                for j in range(k, m + 1):
                    values[f"M_{i}_{k}_{j}"] = md.m[k - 1][j - 1]
                    values[f"K_{i}_{k}_{j}"] = md.k[k - 1][j - 1]
                if link.damping_ratios is not None:
                    values[f"D_{i}_{k}_{k}"] = 2.0 * link.damping_ratios[k - 1] * math.sqrt(
                        md.k[k - 1][k - 1] * md.m[k - 1][k - 1])
    if chain.payload_mass is not None:
        values["MP"] = chain.payload_mass
    if chain.payload_inertia is not None:
        values["JP"] = chain.payload_inertia
    if set(values) != set(constant_names(feats)):
        raise DerivationError("chain constants and names disagree")  # pragma: no cover (programming error)
    return {k: float(values[k]) for k in sorted(values)}, shapes


def rest_frequencies_hz(M_rest: sp.Matrix, n_links: int, modes: tuple, values: dict) -> list[float]:
    """Flexible natural frequencies (Hz) linearised at rest (theta = 0, joints free), 50-digit.

    The joint coordinates are condensed out (no stiffness): M_eff = M_dd - M_dt M_tt^-1 M_td, and
    the frequencies solve det(K_dd - w^2 M_eff) = 0.
    """
    nm = sum(modes)
    if nm == 0:
        return []
    with mpmath.workdps(50):
        sub = {sp.Symbol(k, real=True): sp.Float(mpmath.mpf(v), 50) for k, v in values.items()}
        Mn = mpmath.matrix([[mpmath.mpf(str(sp.N(M_rest[i, j].xreplace(sub), 50))) for j in range(M_rest.shape[1])]
                            for i in range(M_rest.shape[0])])
        nl = n_links
        Mtt = Mn[0:nl, 0:nl]
        Mtd = Mn[0:nl, nl:nl + nm]
        Mdd = Mn[nl:nl + nm, nl:nl + nm]
        Meff = Mdd - Mtd.T * mpmath.inverse(Mtt) * Mtd
        Kd = mpmath.matrix(nm, nm)
        k0 = 0
        for i, m in enumerate(modes, 1):
            for a in range(m):
                for b in range(m):
                    Kd[k0 + a, k0 + b] = mpmath.mpf(values[f"K_{i}_{min(a, b) + 1}_{max(a, b) + 1}"])
            k0 += m
        Lc = mpmath.cholesky((Meff + Meff.T) / 2)
        Li = mpmath.inverse(Lc)
        S = Li * Kd * Li.T
        S = (S + S.T) / 2
        eig = mpmath.eigsy(S, eigvals_only=True)
        return [float(mpmath.sqrt(max(eig[i], 0)) / (2 * mpmath.pi)) for i in sorted(range(nm), key=lambda i: eig[i])]


def _str(e: sp.Expr) -> str:
    """str(e) with the terms in sympy's own (canonical, compare-based, hash-independent) argument order:
    2.5x faster than the sorted default on these long sums, and as deterministic."""
    return sp.sstr(e, order="none")


def _strings(m: sp.Matrix) -> list[list[str]]:
    return [[_str(m[i, j]) for j in range(m.shape[1])] for i in range(m.shape[0])]


def build_chain_description(chain: ChainParams, family: str, name: str, fingerprint: str,
                            progress: Callable[[str], None] | None = None) -> dict:
    """Derive a chain and return its description (JSON-ready; see the module docstring)."""
    from flmgen.derive.description.single import with_content_hash

    say = progress or (lambda msg: None)
    feats = chain_features(chain)
    say("per-link mode shapes and modal integrals (50-digit)")
    values, shapes = chain_constants(chain)
    say("exact chain kinetic energy, Euler-Lagrange equations, Christoffel C, SDC proofs")
    eqs = derive_chain(feats)
    nl, modes = chain.n_links, chain.modes
    names = state_names(modes)
    units = {nm: ("rad", "rad/s")[k % 2] if k < 2 * nl else ("m", "m/s")[k % 2] for k, nm in enumerate(names)}
    expressions = {
        "mass_matrix": _strings(eqs.M),
        "coriolis_vector": [_str(e) for e in eqs.h],
        "coriolis_matrix": _strings(eqs.C),
        "stiffness": _strings(eqs.K),
        "damping": _strings(eqs.D),
        "sdc_numerator": {k: _strings(v) for k, v in eqs.numerators.items()},
        "output": [_str(e) for e in eqs.outputs],
        "tip_deflection": [_str(e) for e in eqs.tips],
        "tip_position": [_str(e) for e in eqs.tip_position],
        "energy": _str(eqs.energy),
        "jacobian_rhs": _strings(eqs.jacobian_rhs),
        "mass_derivative_qdd": _strings(eqs.mass_derivative_qdd),
    }
    return with_content_hash({
        "format": FORMAT_VERSION,
        "kind": KIND,
        "name": name,
        "generator": {"name": "flmgen", "version": flmgen.__version__, "fingerprint": fingerprint},
        "input_hash": chain_input_hash(chain, family, fingerprint),
        "params": chain.as_dict(),
        "params_units": chain.units(),
        "features": _features_dict(feats),
        "params_hash": chain.digest(),
        "mode_family": family,
        "n_links": nl,
        "modes_per_link": list(modes),
        "n_modes": sum(modes),
        "n_coords": nl + sum(modes),
        "n_states": 2 * (nl + sum(modes)),
        "n_inputs": nl,
        "state_names": list(names),
        "state_units": units,
        "coord_names": list(names[::2]),
        "input_names": [f"tau{i}" for i in range(1, nl + 1)],
        "input": {"names": [f"tau{i}" for i in range(1, nl + 1)], "unit": "N m",
                  "acts_on": [f"theta{i}" for i in range(1, nl + 1)]},
        "link_modes": shapes,
        "constants": values,
        "natural_frequencies_hz": rest_frequencies_hz(eqs.M_rest, nl, modes, values),
        "sdc_parameterisations": {"alpha=1": "christoffel", "alpha=0": "paper"},
        "expressions": expressions,
    })


#: key -> JSON type of a chain description
SCHEMA: dict = {
    "format": int, "kind": str, "name": str, "generator": dict, "input_hash": str, "params": dict,
    "params_units": dict, "features": dict, "params_hash": str, "mode_family": str, "n_links": int,
    "modes_per_link": list, "n_modes": int, "n_coords": int, "n_states": int, "n_inputs": int,
    "state_names": list, "state_units": dict, "coord_names": list, "input_names": list, "input": dict,
    "link_modes": list, "constants": dict, "natural_frequencies_hz": list, "sdc_parameterisations": dict,
    "expressions": dict, "content_hash": str,
}


def _shape_ok(rows: object, shape: tuple) -> bool:
    if not shape:
        return isinstance(rows, str) and rows != ""
    return isinstance(rows, list) and len(rows) == shape[0] and all(_shape_ok(r, shape[1:]) for r in rows)


def validate_chain_description(desc: dict) -> str | None:
    """Why a chain description may not be reused, or None (schema, dimensions, params, content hash)."""
    from flmgen.derive.description.single import _is_number, content_hash

    for key, kind in SCHEMA.items():
        if key not in desc:
            return f"missing key {key!r}"
        if not isinstance(desc[key], kind) or isinstance(desc[key], bool):
            return f"key {key!r} is not a {kind.__name__}"
    extra = sorted(set(desc) - set(SCHEMA))
    if extra:
        return f"unknown key {extra[0]!r}"
    if desc["format"] != FORMAT_VERSION:
        return f"format {desc['format']} (this flmgen writes {FORMAT_VERSION})"
    try:
        chain = chain_from_dict(desc["params"], "model.json")
        feats = features_from_dict(desc["features"])
    except (TypeError, ValueError, KeyError) as exc:
        return f"params: {exc}"
    if chain_features(chain) != feats or chain.digest() != desc["params_hash"]:
        return "features / params_hash do not match params"
    nl, modes = chain.n_links, chain.modes
    nq = nl + sum(modes)
    ns = 2 * nq
    if (desc["n_links"], desc["modes_per_link"], desc["n_modes"], desc["n_coords"], desc["n_states"],
            desc["n_inputs"]) != (nl, list(modes), sum(modes), nq, ns, nl):
        return "dimensions disagree with params"
    if desc["state_names"] != list(state_names(modes)) or sorted(desc["state_units"]) != sorted(desc["state_names"]):
        return "state_names / state_units do not match"
    if set(desc["constants"]) != set(constant_names(feats)) or not all(
            _is_number(v) for v in desc["constants"].values()):
        return "constants do not match the chain"
    if not _numbers_list(desc["natural_frequencies_hz"], sum(modes)):
        return "natural_frequencies_hz does not have n_modes finite numbers"
    ex = desc["expressions"]
    shapes = {"mass_matrix": (nq, nq), "coriolis_vector": (nq,), "coriolis_matrix": (nq, nq),
              "stiffness": (nq, nq), "damping": (nq, nq), "output": (nl,), "tip_deflection": (nl,),
              "tip_position": (2,), "energy": (), "jacobian_rhs": (nq, ns), "mass_derivative_qdd": (nq, nq)}
    for key, shape in shapes.items():
        if not _shape_ok(ex.get(key), shape):
            return f"expression {key!r} is missing or has the wrong shape"
    nums = ex.get("sdc_numerator")
    if not isinstance(nums, dict) or sorted(nums) != ["christoffel", "paper"] or not all(
            _shape_ok(v, (nq, ns)) for v in nums.values()):
        return "expression 'sdc_numerator' is missing or has the wrong shape"
    if set(ex) != set(shapes) | {"sdc_numerator"}:
        return "unknown or missing expressions"
    if content_hash(desc) != desc["content_hash"]:
        return "content hash does not match: the file was edited or damaged"
    return None


def _numbers_list(values: object, count: int) -> bool:
    from flmgen.derive.description.single import _is_number

    return isinstance(values, list) and len(values) == count and all(_is_number(v) for v in values)


def parse_chain_expressions(desc: dict) -> dict:
    """Rebuild the sympy expressions of a chain description (inverse of the str() above)."""
    from flmgen.derive.description.single import _INT, _SAFE

    feats = features_from_dict(desc["features"])
    syms = make_symbols(feats)
    table = {str(s): s for s in syms.x + syms.qdd}
    table.update(syms.constants)
    namespace = {**table, "sin": sp.sin, "cos": sp.cos, "Integer": sp.Integer, "__builtins__": {}}

    def term(text: str) -> sp.Expr:
        if _SAFE.fullmatch(text):
            return sp.sympify(eval(_INT.sub(r"Integer(\1)", text), namespace))  # noqa: S307
        return sp.parse_expr(text, local_dict=table)

    def parse(text: str) -> sp.Expr:
        # the long expanded sums: one Add of the parsed top-level terms (repeated binary + is quadratic)
        return sp.Add(*[term(t) for t in _top_level_terms(text)])

    def matrix(rows) -> sp.Matrix:
        return sp.Matrix([[parse(e) for e in row] for row in rows])

    def vector(items) -> sp.Matrix:
        return sp.Matrix([parse(e) for e in items])

    ex = desc["expressions"]
    return {
        "syms": syms,
        "features": feats,
        "mass_matrix": matrix(ex["mass_matrix"]),
        "coriolis_vector": vector(ex["coriolis_vector"]),
        "coriolis_matrix": matrix(ex["coriolis_matrix"]),
        "stiffness": matrix(ex["stiffness"]),
        "damping": matrix(ex["damping"]),
        "sdc_numerator": {k: matrix(v) for k, v in ex["sdc_numerator"].items()},
        "output": vector(ex["output"]),
        "tip_deflection": vector(ex["tip_deflection"]),
        "tip_position": vector(ex["tip_position"]),
        "energy": parse(ex["energy"]),
        "jacobian_rhs": matrix(ex["jacobian_rhs"]),
        "mass_derivative_qdd": matrix(ex["mass_derivative_qdd"]),
    }


def _top_level_terms(text: str) -> list[str]:
    """Split sympy's str() of a sum at its top-level ' + ' / ' - ' (signs kept with the terms)."""
    out, depth, start, i = [], 0, 0, 0
    sign = ""
    n = len(text)
    while i < n:
        ch = text[i]
        if ch == "(":
            depth += 1
        elif ch == ")":
            depth -= 1
        elif depth == 0 and ch == " " and i + 2 < n and text[i + 1] in "+-" and text[i + 2] == " ":
            out.append(sign + text[start:i])
            sign = "-" if text[i + 1] == "-" else ""
            i += 3
            start = i
            continue
        i += 1
    out.append(sign + text[start:])
    return out
