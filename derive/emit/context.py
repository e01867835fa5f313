"""The one context builder: everything the model templates print, from a description.

:func:`model_context` serves ``python/model.py.j2``, ``c/model.h.j2`` and ``c/model.c.j2`` for every
arm (one link or several, fixed or parametric): the CSE blocks of each generated function (one
``sympy.cse`` per function, printed as NumPy and as C), dimensions, names, index maps, the
constants, the header's tables and the parametric model's parameters and formulas.
The embedded step's context is :func:`flmgen.derive.emit.step.step_context`. Templates only print.
"""

from __future__ import annotations

import math

import sympy as sp

from flmgen.derive.description.parse import parse_expressions, parser
from flmgen.derive.dynamics.equilibrium import unknowns
from flmgen.derive.emit.printers import CPrinter, CseBlocks, PyPrinter, entries, items
from flmgen.derive.parametric import PARAM_STATUS, ident, parameter_symbols, table_symbol
from flmgen.derive.regen import regenerate_command
from flmgen.derive.spec.limits import ETA_MAX, MAGNITUDE_LIMIT
from flmgen.model.contract import MASS_PIVOT_RTOL, MODEL_STATUS

#: the Python functions of a model module whose code uses constants (a parametric module binds them)
PY_FUNCTIONS = ("dynamics", "mass", "stiffness", "damping", "coriolis_vector", "coriolis_matrix", "sdc", "jacobian",
                "output_matrix", "output", "tip", "tip_position", "energy", "equilibrium", "sdc_about")


#: Newton's method on the static residual in every generated equilibrium: at most this many steps,
#: converged when max |step| <= EQUILIBRIUM_TOL (1 + max |delta|) (m)
EQUILIBRIUM_ITERATIONS = 50
EQUILIBRIUM_TOL = 1e-12


def const_c_name(prefix: str, name: str) -> str:
    """The C name of the model constant *name*: ``NAME_k_<name>`` (file scope in NAME.c)."""
    return f"{prefix}_k_{name}"


def _subs(value, zeros: dict):
    if isinstance(value, dict):
        return {k: _subs(v, zeros) for k, v in value.items()}
    if isinstance(value, sp.MatrixBase):
        return value.applyfunc(lambda e: e.xreplace(zeros)) if zeros else value
    if isinstance(value, sp.Expr):
        return value.xreplace(zeros) if zeros else value
    return value


def expressions(desc: dict) -> dict:
    """The description's expressions with the constants that are exactly zero substituted (so the code
    carries no dead terms): every zero constant of a fixed model, the structural zeros of a parametric one."""
    ex = parse_expressions(desc)
    par = desc.get("parametric")
    zero_names = par["structural_zeros"] if par else [k for k, v in desc["constants"].items() if v == 0.0]
    zeros = {ex["syms"].constants[k]: 0 for k in zero_names}
    return {k: _subs(v, zeros) for k, v in ex.items()}


def _numerator_rhs(ex: dict) -> sp.Matrix:
    """r = -h - K q - D q' - F(q) - Ff(q'): the numerator of the accelerations (expanded)."""
    syms = ex["syms"]
    return (-ex["coriolis_vector"] - ex["stiffness"] * sp.Matrix(syms.q) - ex["damping"] * sp.Matrix(syms.qd)
            - ex["gravity_force"] - ex["friction_force"]).applyfunc(sp.expand)


def _about_numerator(ex: dict, which: str) -> sp.Matrix:
    """The sdc_about numerator: velocity columns as in sdc, position columns -K - Gamma(q, q_eq)."""
    N = ex["sdc_numerator"][which].copy()
    nq = N.shape[0]
    for r in range(nq):
        for k in range(nq):
            N[r, 2 * k] = -ex["stiffness"][r, k] - ex["gravity_gamma"][r, k]
    return N


def _output_matrix(ex: dict) -> sp.Matrix:
    """d(outputs)/dx, (NO, NS): the joint angles, y_i, v_i(L_i) and the tip position (rows OUTPUT_NAMES)."""
    syms = ex["syms"]
    rows = [syms.q[j] for j in syms.joints if j is not None] + list(ex["output"]) + list(ex["tip_deflection"]) + list(ex["tip_position"])
    return sp.Matrix(rows).jacobian(sp.Matrix(syms.x)).applyfunc(sp.expand)


def _derived_matrices(ex: dict, gravity: bool) -> dict[str, sp.Matrix]:
    """The matrices the generated functions print beyond the description's: ``r``
    (:func:`_numerator_rhs`), ``Cm`` (:func:`_output_matrix`) and, with gravity, ``N1_about``,
    ``N2_about`` (:func:`_about_numerator`)."""
    out = {"r": _numerator_rhs(ex), "Cm": _output_matrix(ex)}
    if gravity:
        out |= {"N1_about": _about_numerator(ex, "christoffel"), "N2_about": _about_numerator(ex, "paper")}
    return out


def _function_targets(ex: dict, derived: dict, gravity: bool, flat: bool) -> dict[str, tuple[list, str, bool]]:
    """name -> (targets, CSE prefix, skip_zero) of every generated function, NumPy (``M[i, j]``) or C
    (*flat*: ``M[k]``) targets; the same expressions in the same order either way (*derived*:
    :func:`_derived_matrices`)."""
    M = ex["mass_matrix"]
    num = ex["sdc_numerator"]

    def e(name, m, symmetric=False):
        return entries(name, m, flat, symmetric)

    out = {
        "mass": (e("M", M, True), "t", True),
        "dynamics": (e("M", M, True) + items("r", derived["r"]), "t", True),
        "sdc": (e("M", M, True) + e("N1", num["christoffel"]) + e("N2", num["paper"]), "t", True),
        "coriolis_vector": (items("h", ex["coriolis_vector"]), "t", True),
        "coriolis_matrix": (e("C", ex["coriolis_matrix"]), "t", True),
        "stiffness": (e("K", ex["stiffness"]), "t", True),
        "damping": (e("D", ex["damping"]), "w", True),
        "output": (items("y", ex["output"]), "t", False),
        "tip": (items("v", ex["tip_deflection"]), "t", False),
        "tip_position": (items("p", ex["tip_position"]), "w", False),
        "energy": ([("e", ex["energy"])], "t", False),
        "jacobian": (e("J", ex["jacobian_rhs"]) + e("Dm", ex["mass_derivative_qdd"]), "w", True),
        "output_matrix": (e("Cm", derived["Cm"]), "w", True),
    }
    if gravity:
        out["equilibrium"] = (e("Ke", ex["equilibrium_stiffness"]) + items("Re", ex["equilibrium_residual"]), "w", True)
        out["equilibrium_torque"] = (items("ue", ex["equilibrium_torque"]), "w", False)
        out["sdc_about"] = (e("M", M, True) + e("N1", derived["N1_about"]) + e("N2", derived["N2_about"]),
                            "w", True)
    return out


def _blocks(targets: dict, cse: CseBlocks, printer_of) -> dict:
    return {name: cse(t, printer_of(name), prefix, skip) for name, (t, prefix, skip) in targets.items()}


def _value_repr(value) -> str:
    """A parameter value as Python source: floats as repr(float), tuples of floats, ints, booleans and strings as repr."""
    if isinstance(value, str):    # a mode family: an identifier with hyphens, nothing to escape
        return f'"{value}"'
    if isinstance(value, (bool, int)):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "(" + "".join(f"{float(v)!r}, " for v in value) + ")"
    return repr(float(value))


def _arm_items(desc: dict) -> tuple[list[list[tuple[str, str]]], list[tuple[str, str]]]:
    """PARAMS as printed: per link [(key, value source)], then the arm's [(key, value source)]."""
    arm = desc["arm"]
    links = [[(k, _value_repr(v)) for k, v in sorted(link.items())] for link in arm["links"]]
    return links, [(k, _value_repr(v)) for k, v in sorted(arm.items()) if k != "links"]


def _link_table(desc: dict) -> list[str]:
    """One header line per link (its shapes where they are not the model's family), then the payload,
    gravity and options."""
    out = []
    for i, link in enumerate(desc["arm"]["links"], 1):
        extra = f", joint mass {link['joint_mass']!r} kg" if "joint_mass" in link else ""
        if desc["link_shapes"][i - 1] != desc["mode_family"]:
            extra += f", {desc['link_shapes'][i - 1]} shapes"
        if "modal_ratios" in link:
            extra += ", modal damping ratios " + ", ".join(repr(float(z)) for z in link["modal_ratios"])
        if "kelvin_voigt" in link:
            extra += f", Kelvin-Voigt time {link['kelvin_voigt']!r} s"
        if link.get("hub_radius"):
            extra += f", hub radius {link['hub_radius']!r} m"
        if link.get("locked"):
            extra += f", joint locked at {link['angle']!r} rad"
        out.append(f"link {i}: L = {link['length']!r} m, width = {link['width']!r} m, height = {link['height']!r} m, "
                   f"E = {link['youngs_modulus']!r} Pa, rho = {link['density']!r} kg/m^3, "
                   f"I = {link['second_moment']!r} m^4, J_h = {link['hub_inertia']!r} kg m^2, "
                   f"{link['modes']} mode(s){extra}")
    arm = desc["arm"]
    if "payload_mass" in arm or "payload_inertia" in arm:
        where = (f"its centre of mass at {arm['payload_offset']!r} m in the tip frame"
                 if any(arm.get("payload_offset") or ()) else "at the last tip")
        out.append(f"payload {where}: mass {arm.get('payload_mass', 0.0)!r} kg, "
                   f"inertia {arm.get('payload_inertia', 0.0)!r} kg m^2")
    if "gravity" in arm:
        out.append(f"gravity: g = {arm['gravity']!r} m/s^2 in the plane of motion, theta_1 from the downward vertical")
    if arm.get("foreshortening"):
        out.append("foreshortening: second-order axial shortening of the link")
    return out


def _used(blocks: dict, names: set[str]) -> dict[str, list[str]]:
    """Per Python function, the constants its code uses (sorted)."""
    used = {name: sorted(names & blk.names()) for name, blk in blocks.items()}
    if "equilibrium" in used:
        used["equilibrium"] = sorted(set(used["equilibrium"]) | set(used.pop("equilibrium_torque")))
    return used


def _parametric_context(desc: dict) -> dict:
    """What a parametric model's templates print: parameters, defaults, checks and formulas (NumPy and C)."""
    par = desc["parametric"]
    params = par["params"]
    symbols = parameter_symbols(params)
    table = {str(table_symbol(k)): v for k, v in par["table"].items()}
    parse = parser({**symbols, **{k: sp.Symbol(k, real=True) for k in table}})
    formulas = {k: parse(v) for k, v in par["formulas"].items()}
    used = set().union(*(e.free_symbols for e in formulas.values()))
    used_names = {s.name for s in used}
    bindings = []  # (symbol name, parameter, index or None, C field) of every parameter value a formula uses
    fields = []  # (C field, kind) of every scalar of the parameter struct
    defaults = []  # (C field, default)
    for p in params:
        base = ident(p["name"])
        if p["kind"] == "ratios":
            for k, v in enumerate(p["default"]):
                bindings.append((f"{base}_{k + 1}", p["name"], k, f"{base}[{k}]"))
                fields.append((f"{base}[{k}]", "nonneg"))
                defaults.append((f"{base}[{k}]", repr(float(v))))
        else:
            bindings.append((base, p["name"], None, base))
            fields.append((base, p["kind"]))
            defaults.append((base, repr(float(p["default"]))))
    pyp, cp = PyPrinter(), CPrinter({})
    return {
        "params": [{**p, "ident": ident(p["name"])} for p in params],
        "param_kinds": [(p["name"], p["kind"]) for p in params],
        "param_defaults": [(p["name"], _value_repr(p["default"])) for p in params],
        "param_fields": [(p["name"], p["link"], p["field"]) for p in params],
        "param_aliases": sorted(par.get("aliases", {}).items()),
        "links": list(range(1, desc["n_links"] + 1)),
        "param_index": [(p["name"], p["index"]) for p in params if "index" in p],
        "c_fields": fields,
        "c_signed_fields": [(f, kind) for f, kind in fields if kind != "real"],
        "c_defaults": defaults,
        "bindings": [b for b in bindings if b[0] in used_names],
        "table_lines": [(k, repr(float(v))) for k, v in sorted(table.items()) if k in used_names],
        "py_formulas": [(k, pyp.doprint(e)) for k, e in formulas.items()],
        "c_formulas": [(k, cp.doprint(e)) for k, e in formulas.items()],
        "log_limit": repr(math.log(MAGNITUDE_LIMIT)),
        "log_eta_max": repr(math.log(ETA_MAX)),
        "magnitude": f"{1 / MAGNITUDE_LIMIT:g}, {MAGNITUDE_LIMIT:g}",
        "eta_max": f"{ETA_MAX:g}",
        "param_status": PARAM_STATUS,
        "beta_l": [repr(float(par["table"][f"beta_{k}"])) for k in range(1, max(desc["modes_per_link"]) + 1)],
    }


def _input_gain(ex: dict, consts: dict) -> list[str] | None:
    """The diagonal of the input matrix E at the constants (numbers as source), None without a motor
    (the identity: the templates print the torque inputs as they always did)."""
    if not ex["features"].motor:
        return None
    sub = {sp.Symbol(k, real=True): v for k, v in consts.items()}
    E = ex["input_matrix"]
    return [repr(float(E[i, i].xreplace(sub))) for i in range(E.shape[1])]


def _input_gain_code(ex: dict, c_printer: CPrinter) -> dict:
    """A parametric model's input gain, the diagonal of E in its constants: ``{"py": [Python source],
    "c": [C source], "consts": [the constants it reads]}``; empty without a motor."""
    if not ex["features"].motor:
        return {}
    E = ex["input_matrix"]
    gains = [E[i, i] for i in range(E.shape[1])]
    used = sorted({s.name for g in gains for s in g.free_symbols})
    return {"py": [PyPrinter().doprint(g) for g in gains], "c": [c_printer.doprint(g) for g in gains], "consts": used}


def model_context(desc: dict) -> dict:
    """Everything the model templates print (module docstring)."""
    ex = expressions(desc)
    syms = ex["syms"]
    name = desc["name"]
    nl, nq, ns, nm = desc["n_links"], desc["n_coords"], desc["n_states"], desc["n_modes"]
    gravity = bool(ex["features"].gravity)
    par = desc.get("parametric")
    consts = desc["constants"]
    # C: the constants are fields of the caller's NAME_consts *c (parametric) or file-scope constants
    # NAME_k_<constant> (a prefixed name shadows no parameter or local)
    k_slots = {k: f"c->{k}" if par else const_c_name(name, k) for k in consts}
    x_slots = {**k_slots, **{s.name: f"x[{i}]" for i, s in enumerate(syms.x)}}
    q_slots = {**k_slots, **{s.name: f"q[{i}]" for i, s in enumerate(syms.q)}}
    all_slots = {**x_slots, **{s.name: f"xe[{2 * i}]" for i, s in enumerate(syms.q_eq)},
                 **{s.name: f"qdd[{i}]" for i, s in enumerate(syms.qdd)}}
    px, pq, pa = CPrinter(x_slots), CPrinter(q_slots), CPrinter(all_slots)
    c_printer = {"mass": pq, "damping": pq, "jacobian": pa, "equilibrium": pa, "equilibrium_torque": pa,
                 "sdc_about": pa}
    cse = CseBlocks()
    py = PyPrinter()
    nj = desc["n_inputs"]    # the free joints' angles are q[:NJ]
    derived = _derived_matrices(ex, gravity)
    blocks = _blocks(_function_targets(ex, derived, gravity, False), cse, lambda fn: py)
    c_targets = {k: v for k, v in _function_targets(ex, derived, gravity, True).items()
                 if k not in ("stiffness", "coriolis_vector", "coriolis_matrix", "output_matrix")}
    cblocks = _blocks(c_targets, cse, lambda fn: c_printer.get(fn, px))
    c_used = set().union(*(b.names() for b in cblocks.values()))
    names = desc["state_names"]
    link_items, arm_items = _arm_items(desc)
    gain = _input_gain(ex, consts)
    pgain = _input_gain_code(ex, CPrinter(k_slots)) if par else {}
    if par and gain:    # the gain follows the run-time parameters: computed from the caller's constants
        py_gain_u = "_input_gain(params).reshape((N_INPUTS,) + (1,) * (u.ndim - 1)) * u"
        c_gain_u, c_gain_i = "input_gain(c, i) * u[i]", "input_gain(c, i)"
    elif gain:
        py_gain_u = "INPUT_GAIN.reshape((N_INPUTS,) + (1,) * (u.ndim - 1)) * u"
        c_gain_u, c_gain_i = "input_gain[i] * u[i]", "input_gain[i]"
    else:
        py_gain_u, c_gain_u, c_gain_i = "u", "u[i]", "1.0"
    return {
        "d": desc,
        "prefix": name,
        "uprefix": name.upper(),
        "guard": name.upper() + "_H",
        "nl": nl, "nq": nq, "ns": ns, "nm": nm, "nu": desc["n_inputs"],
        # the number of free joints in the NumPy module (N_LINKS when no joint is locked)
        "joints_const": "N_LINKS" if nj == nl else "N_INPUTS",
        "modes_per_link": desc["modes_per_link"],
        "state_names": names,
        "state_units": [desc["state_units"][s] for s in names],
        "coord_names": desc["coord_names"],
        "input_names": desc["input_names"],
        # what the equilibrium's u_eq holds, in the inputs' units (a motor's input is its armature voltage)
        "holding_inputs": ("no inputs (every joint locked)" if not desc["input_names"]
                           else "the holding voltages (V)" if all(n.startswith("voltage") for n in desc["input_names"])
                           else "the holding torques (N m)" if not any(n.startswith("voltage")
                                                                        for n in desc["input_names"])
                           else "the holding inputs (N m for a torque, V for a voltage)"),
        "output_names": desc["output_names"],
        "joint_states": desc["joint_states"],
        "link_mode_states": desc["link_mode_states"],
        "eq_names": [f"{s}_eq" for s in names],
        "joint_eq_names": [syms.q_eq[j].name for j in syms.joints if j is not None],
        "mode_eq_names": [syms.q_eq[k].name for link in syms.link_deltas for k in link],
        # the static equilibrium's Newton unknowns (the rotor angles, then the modal coordinates): names, states
        "nr": len(unknowns(syms)),
        "eq_unknown_names": [syms.q_eq[k].name for k in unknowns(syms)],
        "eq_states": [2 * k for k in unknowns(syms)],
        # each rotor's joint-angle state (its spring unloaded: Newton's start)
        "rotor_joint_states": [2 * j for j, d in zip(syms.joints, syms.driven) if j is not None and j != d],
        "rotor_states": desc.get("rotor_states", []),
        "qdd_names": [s.name for s in syms.qdd],
        "velocity_rows": [(2 * k, 2 * k + 1) for k in range(nq)],
        "c_velocity_rows": [(2 * k, 2 * k + 1, k) for k in range(nq)],
        "sym_pairs": [(i, j) for i in range(nq) for j in range(i + 1, nq)],
        "sym_pairs_flat": [(i * nq + j, j * nq + i) for i in range(nq) for j in range(i + 1, nq)],
        "const_lines": [(k, repr(float(v))) for k, v in sorted(consts.items())],
        # exactly-zero constants were substituted away and C flags unused ones
        "c_const_lines": [] if par else [(const_c_name(name, k), repr(float(v))) for k, v in sorted(consts.items())
                                         if const_c_name(name, k) in c_used],
        "link_items": link_items,
        "arm_items": arm_items,
        "params_units": sorted(desc["params_units"].items()),
        "link_table": _link_table(desc),
        "freqs": [repr(float(f)) for f in desc["natural_frequencies_hz"]],
        "exact_freqs": [repr(float(f)) for f in desc["exact_frequencies_hz"]],
        "link_modes": [[(repr(float(m["beta"])), [repr(float(c)) for c in m["coeffs"]]) for m in link]
                       for link in desc["link_modes"]],
        # a hub-exact shape at a hub radius has the constant term f (six coefficients)
        "shape_constant": any(len(m["coeffs"]) > 5 for link in desc["link_modes"] for m in link),
        "regen": regenerate_command(desc),
        "has_gravity": gravity,
        # gravity loads the origin (no equilibrium there): sdc is exact only up to F(0), sdc_about exactly
        "origin_loaded": gravity and bool(ex["features"].locked or ex["features"].payload_offset),
        "has_coulomb": bool(ex["features"].coulomb_friction),
        "input_gain": gain,
        "par_gain": pgain,
        "py_gain_u": py_gain_u,
        "c_gain_u": c_gain_u,
        "c_gain_i": c_gain_i,
        "eq_iterations": EQUILIBRIUM_ITERATIONS,
        "eq_tol": repr(EQUILIBRIUM_TOL),
        # theta_1 free of the dynamics needs joint 1 free (locked: the arm is clamped at its base)
        "symmetry": "none" if gravity or 1 in ex["features"].locked else "rotation",
        "features_repr": repr({k: (tuple(v) if isinstance(v, list) else v) for k, v in sorted(desc["features"].items())}),
        "pivot_rtol": repr(MASS_PIVOT_RTOL),
        "model_status": MODEL_STATUS,
        "solving": ["f", "g", "sdc", "jacobian", "linearize"] + (["sdc_about"] if gravity else []),
        "blocks": blocks,
        "cblocks": cblocks,
        "parametric": bool(par),
        "used": _used(blocks, set(consts)),
        "par": _parametric_context(desc) if par else {},
    }
