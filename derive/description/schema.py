"""The model description (``model.json``, format 2): one schema for every arm, its integrity and its text.

A description is the one serialised intermediate between the derivation and the code: templates
render only from it (:mod:`flmgen.derive.emit`). Its keys (:data:`SCHEMA`):

``format``, ``name``, ``generator`` {name, version, fingerprint}, ``input_hash`` (what the model was
derived from: arm, mode family, parametric flag, generator), ``content_hash`` (SHA-256 of the
canonical JSON of everything else), ``arm`` (:meth:`ArmSpec.as_dict`, modes resolved),
``params_units``, ``params_hash``, ``features`` (:class:`ArmFeatures` as JSON), ``mode_family``
(the derivation's ``--shapes``), ``link_shapes`` (each link's family, :meth:`ArmSpec.link_shapes`),
``n_links``, ``modes_per_link``, ``n_modes``, ``n_coords``, ``n_states``, ``n_inputs``,
``state_names``, ``state_units``, ``coord_names``, ``input_names``, ``output_names``,
``joint_states``, ``link_mode_states``, ``link_modes`` (per link [{beta, coeffs}]), ``constants``
(name -> value), ``natural_frequencies_hz``, ``exact_frequencies_hz`` ([] when unknown: arms of
several links), ``sdc_parameterisations``, ``expressions`` (:data:`EXPRESSIONS`, sympy text) and,
for a parametric model, ``parametric``; with elastic joints, ``rotor_states`` (the index in x of each
rotor angle).

:func:`validate_description` says why a stored description may not be reused (a hand-edited or
damaged model.json never is).
"""

from __future__ import annotations

import hashlib
import json
import warnings

import sympy as sp
from sympy.printing.str import StrPrinter

from flmgen.derive.dynamics.features import constant_names, coord_names, input_names, joint_coordinates, output_names, state_names
from flmgen.derive.modes.shapes import FAMILIES
from flmgen.derive.spec.arm import ArmFeatures
from flmgen.derive.spec.limits import ParameterWarning
from flmgen.derive.spec.parse import arm_from_dict
from flmgen.errors import ParameterError

FORMAT_VERSION = 2

#: key -> JSON type of every description
SCHEMA: dict[str, type] = {
    "format": int, "name": str, "generator": dict, "input_hash": str, "content_hash": str, "arm": dict,
    "params_units": dict, "params_hash": str, "features": dict, "mode_family": str, "link_shapes": list,
    "n_links": int,
    "modes_per_link": list, "n_modes": int, "n_coords": int, "n_states": int, "n_inputs": int,
    "state_names": list, "state_units": dict, "coord_names": list, "input_names": list, "output_names": list,
    "joint_states": list, "link_mode_states": list, "link_modes": list, "constants": dict,
    "natural_frequencies_hz": list, "exact_frequencies_hz": list, "sdc_parameterisations": dict,
    "expressions": dict,
}
#: the optional keys: a parametric model's section (:mod:`flmgen.derive.parametric`)
OPTIONAL = {"parametric": dict, "rotor_states": list}

#: expression -> its shape, in the dimensions "l" (NL links), "j" (NJ free joints), "q" (NQ coordinates), "s" (NS states),
#: "m" (NM modal coordinates), "r" (NR = NE + NM unknowns of the static equilibrium: the elastic joints'
#: rotor angles and the modal coordinates), "2" (two); "" a scalar. ``sdc_numerator`` holds one (q, s) matrix
#: per parameterisation.
EXPRESSIONS: dict[str, str] = {
    "mass_matrix": "qq", "coriolis_vector": "q", "coriolis_matrix": "qq", "stiffness": "qq", "damping": "qq",
    "gravity_force": "q", "gravity_gamma": "qq", "sdc_numerator": "qs", "output": "l", "tip_deflection": "l",
    "tip_position": "2", "energy": "", "jacobian_rhs": "qs", "mass_derivative_qdd": "qq",
    "equilibrium_residual": "r", "equilibrium_stiffness": "rr", "equilibrium_torque": "j",
    "friction_force": "q", "input_matrix": "qj",
}
#: the SDC parameterisations of every model: alpha -> numerator
SDC_PARAMETERISATIONS = {"alpha=1": "christoffel", "alpha=0": "paper"}
#: units of a joint angle and its rate, of a modal displacement and its rate
JOINT_UNITS = ("rad", "rad/s")
MODE_UNITS = ("m", "m/s")


def state_units(modes: tuple[int, ...], locked: tuple[int, ...] = (), elastic: tuple[int, ...] = ()) -> dict[str, str]:
    """Unit of every state: rad, rad/s for the free joints' and the rotors' angles, m, m/s for the modal
    coordinates."""
    nr = len(modes) - len(locked) + len(elastic)
    return {nm: (JOINT_UNITS if k < 2 * nr else MODE_UNITS)[k % 2]
            for k, nm in enumerate(state_names(modes, locked, elastic))}


def layout(modes: tuple[int, ...], locked: tuple[int, ...] = (), elastic: tuple[int, ...] = ()
           ) -> tuple[list[int], list[list[int]]]:
    """(joint_states, link_mode_states): the index of each free joint's angle in x, and per link the
    indices of its modal displacements in x (:func:`~flmgen.derive.dynamics.features.joint_coordinates`)."""
    joints, _, rotors = joint_coordinates(len(modes), locked, elastic)
    links, k0 = [], 2 * (len(modes) - len(locked) + len(rotors))
    for m in modes:
        links.append(list(range(k0, k0 + 2 * m, 2)))
        k0 += 2 * m
    return [2 * j for j in joints if j is not None], links


def rotor_states(modes: tuple[int, ...], locked: tuple[int, ...] = (), elastic: tuple[int, ...] = ()) -> list[int]:
    """The index in x of each elastic joint's rotor angle."""
    return [2 * r for r in joint_coordinates(len(modes), locked, elastic)[2]]


def features_from_dict(d: dict) -> ArmFeatures:
    """The inverse of :meth:`ArmFeatures.as_dict` (lists back to tuples)."""
    return ArmFeatures(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


def shape_of(kind: str, dims: dict[str, int]) -> tuple[int, ...]:
    """The shape of an expression of *kind* (:data:`EXPRESSIONS`) for the dimensions *dims*."""
    return tuple(2 if c == "2" else dims[c] for c in kind)


class TextPrinter(StrPrinter):
    """``sympy.sstr(e, order="none")`` with every composite subexpression printed once: the same
    text, memoised on the expression (the collected sums of a derivation share their coefficient
    polynomials and their cos/sin factors across thousands of terms)."""

    def __init__(self):
        super().__init__({"order": "none"})
        self._memo: dict = {}

    def _print(self, expr, **kwargs) -> str:
        if kwargs or not isinstance(expr, sp.Basic) or not expr.args:
            return super()._print(expr, **kwargs)
        out = self._memo.get(expr)
        if out is None:
            out = self._memo[expr] = super()._print(expr)
        return out


def text(e: sp.Expr, printer: TextPrinter | None = None) -> str:
    """str(e) with the terms in sympy's own (canonical, compare-based, hash-independent) argument order:
    faster than the sorted default on long sums, and as deterministic. *printer* (a
    :class:`TextPrinter`) shares its memo across calls."""
    return (printer or TextPrinter()).doprint(e)


def _as_text(value, kind: str, printer: TextPrinter):
    if kind == "":
        return text(value, printer)
    if len(kind) == 1:
        return [text(e, printer) for e in (list(value) if not isinstance(value, list) else value)]
    return [[text(value[i, j], printer) for j in range(value.shape[1])] for i in range(value.shape[0])]


def expression_text(exprs: dict) -> dict:
    """The ``expressions`` entry of a description: every expression of :data:`EXPRESSIONS` as text."""
    out = {}
    printer = TextPrinter()
    for key, kind in EXPRESSIONS.items():
        value = exprs[key]
        out[key] = ({k: _as_text(v, kind, printer) for k, v in value.items()} if key == "sdc_numerator"
                    else _as_text(value, kind, printer))
    return out


def dumps(desc: dict) -> str:
    """Canonical JSON text of a description (sorted keys, 1-space indent, final newline)."""
    return json.dumps(desc, sort_keys=True, indent=1) + "\n"


def content_hash(desc: dict) -> str:
    """SHA-256 of the canonical JSON (sorted keys, no spaces) of *desc* without ``content_hash``."""
    body = {k: v for k, v in desc.items() if k != "content_hash"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True).encode()
                          ).hexdigest()


def with_content_hash(desc: dict) -> dict:
    """*desc* with its ``content_hash`` set (:func:`content_hash`)."""
    return {**desc, "content_hash": content_hash(desc)}


def _is_number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and v == v and abs(v) != float("inf")


def _numbers(values: object, count: int) -> bool:
    return isinstance(values, list) and len(values) == count and all(_is_number(v) for v in values)


def _strings(rows: object, shape: tuple[int, ...]) -> bool:
    if len(shape) == 0:
        return isinstance(rows, str) and rows != ""
    return isinstance(rows, list) and len(rows) == shape[0] and all(_strings(r, shape[1:]) for r in rows)


def _shapes_ok(shapes: object, count: int) -> bool:
    return isinstance(shapes, list) and len(shapes) == count and all(
        isinstance(m, dict) and set(m) == {"beta", "coeffs"} and _is_number(m["beta"])
        and (_numbers(m["coeffs"], 5) or _numbers(m["coeffs"], 6)) for m in shapes)


def _parametric_ok(par: object, constants: dict) -> bool:
    return (isinstance(par, dict) and isinstance(par.get("params"), list) and isinstance(par.get("table"), dict)
            and isinstance(par.get("formulas"), dict) and isinstance(par.get("structural_zeros"), list)
            and set(par["formulas"]) == set(constants) and all(isinstance(v, str) for v in par["formulas"].values())
            and all(isinstance(p, dict) and {"name", "default", "unit", "kind", "link", "field"} <= set(p)
                    for p in par["params"]))


def validate_description(desc: object) -> str | None:
    """Why *desc* may not be reused, or None when it may.

    Checks every key of :data:`SCHEMA` and its type, the format version, that the arm is valid
    and its features, digest, dimensions, names, layout, constants, shapes, frequencies and
    expression shapes agree with it, the parametric section's structure, and that
    ``content_hash`` matches the rest.
    """
    if not isinstance(desc, dict):
        return "not a JSON object"
    if "format" in desc and desc["format"] != FORMAT_VERSION:
        return f"format {desc['format']!r} (this flmgen writes {FORMAT_VERSION})"
    for key, kind in SCHEMA.items():
        if key not in desc:
            return f"missing key {key!r}"
        if not isinstance(desc[key], kind) or isinstance(desc[key], bool):
            return f"key {key!r} is not a {kind.__name__}"
    extra = sorted(set(desc) - set(SCHEMA) - set(OPTIONAL))
    if extra:
        return f"unknown key {extra[0]!r}"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ParameterWarning)
            arm = arm_from_dict(desc["arm"], "arm")
        features = arm.features()
    except ParameterError as exc:
        return str(exc)
    if features.as_dict() != desc["features"] or arm.digest() != desc["params_hash"]:
        return "features / params_hash do not match the arm"
    if desc["mode_family"] not in FAMILIES:
        return f"unknown mode family {desc['mode_family']!r}"
    if desc["link_shapes"] != list(arm.link_shapes(desc["mode_family"])):
        return "link_shapes disagree with the arm and mode_family"
    modes, locked, elastic = features.modes, features.locked, features.elastic
    nl, nm = len(modes), sum(modes)
    nj = nl - len(locked)
    nq = nj + nm + len(elastic)
    ns = 2 * nq
    expected = {"n_links": nl, "modes_per_link": list(modes), "n_modes": nm, "n_coords": nq, "n_states": ns,
                "n_inputs": nj}
    for key, value in expected.items():
        if desc[key] != value:
            return f"{key!r} = {desc[key]!r} disagrees with the arm ({value!r})"
    joints, links = layout(modes, locked, elastic)
    if (desc["state_names"], desc["state_units"], desc["coord_names"], desc["input_names"], desc["output_names"],
            desc["joint_states"], desc["link_mode_states"], desc.get("rotor_states", [])) != (
            list(state_names(modes, locked, elastic)), state_units(modes, locked, elastic),
            list(coord_names(modes, locked, elastic)), list(input_names(modes, locked, features.motor)),
            list(output_names(modes, locked)), joints, links, rotor_states(modes, locked, elastic)):
        return "state, input or output names or the layout disagree with the arm"
    if len(desc["link_modes"]) != nl or not all(_shapes_ok(s, m) for s, m in zip(desc["link_modes"], modes)):
        return "link_modes do not match the modes per link"
    if set(desc["constants"]) != set(constant_names(features)) or not all(
            _is_number(v) for v in desc["constants"].values()):
        return "constants do not match the arm"
    if not _numbers(desc["natural_frequencies_hz"], nm + len(elastic)):
        return "natural_frequencies_hz does not have n_modes (plus one per elastic joint) finite numbers"
    if not any(_numbers(desc["exact_frequencies_hz"], count) for count in (0, nm)):
        return "exact_frequencies_hz does not have n_modes (or no) finite numbers"
    if desc["sdc_parameterisations"] != SDC_PARAMETERISATIONS:
        return "unknown sdc_parameterisations"
    ex = desc["expressions"]
    if set(ex) != set(EXPRESSIONS):
        return "unknown or missing expressions"
    dims = {"l": nl, "j": nj, "q": nq, "s": ns, "m": nm, "r": nm + len(elastic)}
    for key, kind in EXPRESSIONS.items():
        shape = shape_of(kind, dims)
        value = ex[key]
        ok = (isinstance(value, dict) and sorted(value) == sorted(SDC_PARAMETERISATIONS.values())
              and all(_strings(v, shape) for v in value.values())) if key == "sdc_numerator" else _strings(value, shape)
        if not ok:
            return f"expression {key!r} is missing or has the wrong shape"
    if "parametric" in desc and not _parametric_ok(desc["parametric"], desc["constants"]):
        return "the parametric section is malformed"
    if content_hash(desc) != desc["content_hash"]:
        return "content hash does not match: the file was edited or damaged"
    return None
