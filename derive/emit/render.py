"""Code emission: model description -> files, through jinja2 templates.

All expressions, index maps and dimensions are computed here; the templates only
print. One ``sympy.cse`` runs over all outputs of each generated function.
Files are written into a temporary folder beside the destination and moved into
place only when all of them rendered, so a failure never leaves a half-written
model.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import jinja2
import sympy as sp
from sympy.printing.c import C99CodePrinter
from sympy.printing.pycode import PythonCodePrinter

from flmgen.atomic import MARKER, atomic_folder, marker_text
from flmgen.derive.description.single import dumps, parse_expressions
from flmgen.derive.regen import regenerate_command
from flmgen.errors import ParameterError
from flmgen.model.contract import MASS_PIVOT_RTOL
from flmgen.templates import environment

#: (template, output file pattern) pairs rendered for every model.
TARGETS: list[tuple[str, str]] = [
    ("python/model.py.j2", "{name}.py"),
    ("c/model.h.j2", "{name}.h"),
    ("c/model.c.j2", "{name}.c"),
    ("c/sdre.h.j2", "{name}_sdre.h"),
    ("c/sdre.c.j2", "{name}_sdre.c"),
]
#: Solver sources of flmgen/csrc from which every model gets its own private,
#: prefixed copy (``NAME_care.h``, ``NAME_care.c``, see :func:`private_solver`).
SOLVER_SOURCES: tuple[str, ...] = ("care.h", "care.c")

_CARE_LOWER = re.compile(r"\bcare_")
_CARE_UPPER = re.compile(r"\bCARE_")


@dataclass
class Block:
    """Straight-line code for one generated function: CSE temporaries, then outputs.

    Attributes
    ----------
    temps : list of (str, str)
        (name, expression code).
    outputs : list of (str, str)
        (target code, expression code), zero entries omitted where the target is
        preallocated with zeros.
    """

    temps: list = field(default_factory=list)
    outputs: list = field(default_factory=list)


class _PyPrinter(PythonCodePrinter):
    """Plain Python arithmetic (polynomials in named symbols; NumPy sin/cos and the module's _sinc)."""

    def _print_sin(self, expr):
        return f"np.sin({self._print(expr.args[0])})"

    def _print_cos(self, expr):
        return f"np.cos({self._print(expr.args[0])})"

    def _print_Function(self, expr):
        if expr.func.__name__ == "sinc":
            return f"_sinc({self._print(expr.args[0])})"
        return super()._print_Function(expr)

    def _print_Pow(self, expr, rational=False):
        base, exp = expr.as_base_exp()
        if exp.is_Integer and 2 <= int(exp) <= 4:
            b = self.parenthesize(base, 100)
            return "*".join([b] * int(exp))
        return super()._print_Pow(expr, rational=rational)


class _CPrinter(C99CodePrinter):
    """C99 with symbols mapped to array slots (x[i], q[i]) and small powers as products."""

    def __init__(self, slots: dict):
        super().__init__()
        self._slots = slots

    def _print_Symbol(self, expr):
        return self._slots.get(expr.name, expr.name)

    def _print_Function(self, expr):
        if expr.func.__name__ == "sinc":
            return f"sinc_({self._print(expr.args[0])})"
        return super()._print_Function(expr)

    def _print_Pow(self, expr):
        base, exp = expr.as_base_exp()
        if exp.is_Integer and 2 <= int(exp) <= 4:
            b = self.parenthesize(base, 100)
            return "(" + "*".join([b] * int(exp)) + ")"
        return super()._print_Pow(expr)


def _block(targets: list[tuple[str, sp.Expr]], printer, prefix: str = "t", skip_zero: bool = True) -> Block:
    exprs = [e for _, e in targets]
    temps, reduced = sp.cse(exprs, symbols=sp.numbered_symbols(prefix), order="canonical")
    return assemble_block(targets, temps, reduced, printer, skip_zero)


def assemble_block(targets: list[tuple[str, sp.Expr]], temps, reduced, printer, skip_zero: bool = True) -> Block:
    """The printed :class:`Block` of *targets* from their ``sympy.cse`` result ``(temps, reduced)``."""
    blk = Block()
    blk.temps = [(str(s), printer.doprint(e)) for s, e in temps]
    for (target, _), e in zip(targets, reduced):
        if skip_zero and e == 0:
            continue
        blk.outputs.append((target, printer.doprint(e)))
    return blk


def _entries(name: str, m: sp.Matrix, symmetric: bool = False) -> list[tuple[str, sp.Expr]]:
    out = []
    for i in range(m.shape[0]):
        for j in range(m.shape[1]):
            if symmetric and j < i:
                continue
            out.append((f"{name}[{i}, {j}]", m[i, j]))
    return out


def _subs(value, zeros: dict):
    if isinstance(value, dict):
        return {k: _subs(v, zeros) for k, v in value.items()}
    if isinstance(value, sp.MatrixBase):
        return value.applyfunc(lambda e: e.xreplace(zeros)) if zeros else value
    if isinstance(value, sp.Expr):
        return value.xreplace(zeros) if zeros else value
    return value


def _expressions(desc: dict) -> dict:
    ex = parse_expressions(desc)
    syms = ex["syms"]
    # Constants that are exactly zero (orthogonal modes) are substituted, so the
    # generated code carries no dead terms.
    # A parametric model drops only the constants that are zero for every parameter set.
    par = desc.get("parametric")
    zero_names = par["structural_zeros"] if par else [k for k, v in desc["constants"].items() if v == 0.0]
    zeros = {syms.constants[k]: 0 for k in zero_names}
    return {k: _subs(v, zeros) for k, v in ex.items()}


def numpy_context(desc: dict, ex: dict | None = None) -> dict:
    """Everything the NumPy template prints (*ex*: the expressions, if already parsed)."""
    ex = ex or _expressions(desc)
    syms = ex["syms"]
    pr = _PyPrinter()
    M, K = ex["mass_matrix"], ex["stiffness"]
    nq = M.shape[0]
    nrhs = _rhs(ex)
    sym_pairs = [(i, j) for i in range(nq) for j in range(i + 1, nq)]

    dyn = _block(_entries("M", M, True) + [(f"r[{i}]", nrhs[i]) for i in range(nq)], pr)
    sdc = _block(_entries("M", M, True)
                 + _entries("N1", ex["sdc_numerator"]["christoffel"])
                 + _entries("N2", ex["sdc_numerator"]["paper"]), pr)
    blocks = {
        "dynamics": dyn,
        "sdc": sdc,
        "mass": _block(_entries("M", M, True), pr),
        "coriolis_vector": _block([(f"h[{i}]", ex["coriolis_vector"][i]) for i in range(nq)], pr),
        "coriolis_matrix": _block(_entries("C", ex["coriolis_matrix"]), pr),
        "stiffness": _block(_entries("K", K), pr),
        "output": _block([("y", ex["output"])], pr, skip_zero=False),
        "tip": _block([("v", ex["tip_deflection"])], pr, skip_zero=False),
        "energy": _block([("e", ex["energy"])], pr, skip_zero=False),
        # linearize()'s C: d[theta, y, v(L)]/dx, constant (the outputs are linear in x)
        "output_matrix": _block(_entries("Cm", sp.Matrix([syms.q[0], ex["output"], ex["tip_deflection"]]).jacobian(
            sp.Matrix(syms.x))), pr),
        **_feature_blocks(ex, pr, lambda name, m, cols=None, symmetric=False: _entries(name, m, symmetric),
                          lambda i: f"[{i}]"),
    }
    consts = desc["constants"]
    n = desc["n_modes"]
    const_lines = [(k, repr(float(consts[k]))) for k in sorted(consts)]
    params = desc["params"]
    units = desc["params_units"]
    par = desc.get("parametric")
    if par:
        params = {p["name"]: p["default"] for p in par["params"]}
        units = {p["name"]: p["unit"] for p in par["params"]}
    return {
        **_numpy_parametric(desc, blocks, sorted(consts)),
        "d": desc,
        "n": n,
        "nq": nq,
        "ns": desc["n_states"],
        "state_names": desc["state_names"],
        "state_units": [desc["state_units"][s] for s in desc["state_names"]],
        "coord_names": desc["coord_names"],
        "const_lines": const_lines,
        "params": [(k, _param_repr(params[k]), units[k]) for k in sorted(params)],
        "freqs": [repr(float(f)) for f in desc["natural_frequencies_hz"]],
        "exact_freqs": [repr(float(f)) for f in desc["exact_frequencies_hz"]],
        "modes": [(repr(float(m["beta"])), [repr(float(c)) for c in m["coeffs"]]) for m in desc["modes"]],
        "sym_pairs": sym_pairs,
        "blocks": blocks,
        "velocity_rows": [(2 * k, 2 * k + 1) for k in range(nq)],
        "regen": regenerate_command(desc),
        "eq_names": [f"{nm}_eq" for nm in desc["state_names"]],
        "qdd_names": [str(v) for v in syms.qdd],
        "has_gravity": bool(ex["features"].gravity),
        "symmetry": "none" if ex["features"].gravity else "rotation",
        "features_repr": repr(dict(sorted(desc.get("features", {}).items()))),
        "eq_delta_names": [f"{nm}_eq" for nm in desc["state_names"][2::2]],
        "link_mode_states": "(" + "".join(f"{2 + 2 * i}, " for i in range(n)) + ")",
        "pivot_rtol": repr(MASS_PIVOT_RTOL),
    }


#: Status codes of the embedded steps (``NAME_STEP_*`` in NAME_sdre.h): (code, name, meaning).
STEP_STATUS: tuple[tuple[int, str, str], ...] = (
    (0, "OK", "gain solved at this state (possibly by the retry hook or a regularised Q; counted)"),
    (1, "HELD", "the CARE failed; the last accepted gain was used"),
    (2, "INITIAL", "the CARE failed at the first step; the origin linearisation's gain was used (then held)"),
    (3, "NO_GAIN", "the CARE failed, no gain exists (origin CARE failed too): u = 0 / xhat_dot = 0"),
    (4, "FAILED", "the CARE failed and cfg->fallback is NONE: u = 0 / xhat_dot = 0"),
    (5, "NAN_INPUT", "a non-finite x, x_ref, xhat, u or y[0..p-1]: safe values written"),
    (6, "BAD_CONFIG", "a config field out of range (see the structs): safe values written"),
    (7, "BAD_ARGUMENT", "dt not finite and > 0: safe values written"),
    (8, "NULL_ARGUMENT", "a NULL pointer: outputs written only where not NULL"),
    (9, "UNINITIALISED", "workspace not initialised by _sdre_init / _kf_init: safe values written"),
    (10, "NONFINITE_RESULT", "the computed output overflowed: safe value written"),
    (11, "MASS_NOT_PD", "a model call of the step (NAME_sdc / NAME_sdc_about at x or xhat, NAME_f in the filter's "
         "RK4 stages, NAME_linearize at the equilibrium) reported M(q) not positive definite (MODEL_MASS_NOT_PD "
         "of NAME.h): the state left the model's validity region; safe values written"),
)
#: Status codes of the C model functions that solve with M(q) (``NAME_MODEL_*`` in NAME.h): (code, name, meaning).
MODEL_STATUS: tuple[tuple[int, str, str], ...] = (
    (0, "OK", "the outputs are written"),
    (1, "MASS_NOT_PD", "M(q) is not positive definite at this state (the pivot test below fails): the state left "
        "the model's validity region"),
    (2, "NAN_INPUT", "a non-finite input (x, u, alpha or x_eq)"),
    (3, "NONFINITE_RESULT", "an output overflowed"),
)
#: Regularisation steps of the "regularize" fallback (Q + eps*max|Q|*I), as flmgen.control.sdre.
REGULARIZE_EPS: tuple[float, ...] = (1e-8, 1e-6, 1e-4)


def _step_layout(desc: dict) -> tuple[int, list[int], list[list[int]]]:
    """``(n_inputs, joint_states, link_mode_states)`` of a description: its ``n_inputs``,
    ``joint_states`` and ``link_mode_states`` if given, else read off the state names
    (``theta*`` joint angles; ``delta*`` modal displacements, grouped per link by the
    ``delta<link>_<k>`` names of a chain; one link for a single-link model)."""
    names = list(desc["state_names"])
    nu = int(desc.get("n_inputs", desc.get("n_links", 1)))
    joints = desc.get("joint_states")
    if joints is None:
        joints = [i for i, nm in enumerate(names) if nm.startswith("theta") and not nm.endswith("_dot")]
    links = desc.get("link_mode_states")
    if links is None:
        modes = [i for i, nm in enumerate(names) if nm.startswith("delta") and not nm.endswith("_dot")]
        if nu == 1:
            links = [modes]
        else:
            links = [[i for i in modes if names[i].startswith(f"delta{k + 1}_")] for k in range(nu)]
    return nu, [int(i) for i in joints], [[int(i) for i in link] for link in links]
def _numpy_parametric(desc: dict, blocks: dict, const_names: list[str]) -> dict:
    """Signature suffixes, per-function constants prologues and the parameter code (parametric models).

    For a fixed model every string is empty, so its module renders exactly as before.
    ``ps``: the extra parameter of every function; ``pa``: passing it on; ``pro``: the line(s)
    binding the constants a function body uses (locals shadowing the module's default constants).
    """
    par = desc.get("parametric")
    names = ("dynamics", "mass", "stiffness", "coriolis_vector", "coriolis_matrix", "sdc", "jacobian", "damping",
             "equilibrium", "sdc_about", "tip_position", "output", "tip", "energy", "mode_shapes", "output_matrix")
    if not par:
        return {"ps": "", "pa": "", "pak": "", "pro": dict.fromkeys(names, ""), "param_block": ""}
    from flmgen.derive.parametric import numpy_source

    known = set(const_names)

    def used(*blks) -> list[str]:
        text = " ".join(code for b in blks for pair in (b.temps + b.outputs) for code in pair)
        return sorted(known & set(re.findall(r"[A-Za-z_][A-Za-z0-9_]*", text)))

    def prologue(*blks) -> str:
        u = used(*blks)
        if not u:
            return ""
        return ("    _k = _consts(params)\n    " + ", ".join(u) + ", = " + ", ".join(f'_k["{k}"]' for k in u)
                + "\n")

    pro = {k: prologue(blocks[k]) for k in names if k in blocks and k != "equilibrium"}
    pro["equilibrium"] = prologue(blocks["equilibrium"], blocks["equilibrium_torque"])
    pro.setdefault("sdc_about", "")
    pro["mode_shapes"] = "    L, MODE_SHAPES = _shapes_at(params)\n"
    return {"ps": ", params=None", "pa": ", params", "pak": ", params=params", "pro": pro,
            "param_block": numpy_source(par, desc["n_modes"])}


def _paper_settings(desc: dict) -> dict:
    """Section 6's weights and filter design for the C initialisers (mirrors
    flmgen.control.sdre.paper_weights and flmgen.control.kalman.paper_design, joint by joint and link by
    link for several inputs; a test checks it)."""
    ns = desc["n_states"]
    _, joints, links = _step_layout(desc)
    modes = [i for link in links for i in link]
    q2 = [100.0 if i in modes else 10.0 for i in range(ns)]
    idx = joints + modes
    v = [0.1] * len(joints) + [0.3 if k == 0 else 1.5 for link in links for k in range(len(link))]
    return {"r": repr(2.0), "q0": [repr(1.0)] * ns, "q2": [repr(q) for q in q2],
            "eps": [repr(e) for e in REGULARIZE_EPS], "kf_full_idx": idx, "kf_full_v": [repr(x) for x in v],
            "kf_hub_p": len(joints), "w": repr(0.5)}


def _param_repr(value) -> str:
    """A parameter as Python source: floats as repr(float), lists of floats, booleans."""
    if isinstance(value, bool):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "(" + "".join(f"{float(v)!r}, " for v in value) + ")"
    return repr(float(value))


def _rhs(ex: dict) -> sp.Matrix:
    """r = -h - K q [- D q'] [- F(q)]: the numerator of the accelerations (terms only when present)."""
    syms = ex["syms"]
    r = -ex["coriolis_vector"] - ex["stiffness"] * sp.Matrix(syms.q)
    D = ex["damping"]
    if any(e != 0 for e in D):
        r = r - D * sp.Matrix(syms.qd)
    if any(e != 0 for e in ex["gravity_force"]):
        r = r - ex["gravity_force"]
    return r.applyfunc(sp.expand)


def _about_numerator(ex: dict, which: str) -> sp.Matrix:
    """The sdc_about numerator: velocity columns as in sdc, position columns -K - Gamma(q, q_eq)."""
    N = ex["sdc_numerator"][which].copy()
    nq = N.shape[0]
    for r in range(nq):
        for k in range(nq):
            N[r, 2 * k] = -ex["stiffness"][r, k] - ex["gravity_gamma"][r, k]
    return N


def _feature_blocks(ex: dict, pr, entries, idx) -> dict:
    """Blocks of the functions added with the optional physics (jacobian, equilibrium, ...).

    *entries(name, matrix, cols, symmetric)* names the matrix entries (NumPy [i, j] or C flat),
    *idx(i)* a vector entry.
    """
    syms = ex["syms"]
    nq = len(syms.q)
    ns = len(syms.x)
    n = nq - 1
    blocks = {
        "damping": _block(entries("D", ex["damping"], nq), pr, prefix="w"),
        "jacobian": _block(entries("J", ex["jacobian_rhs"], ns)
                           + entries("Dm", ex["mass_derivative_qdd"], nq), pr, prefix="w"),
        "tip_position": _block([(f"p{idx(0)}", ex["tip_position"][0]), (f"p{idx(1)}", ex["tip_position"][1])],
                               pr, prefix="w", skip_zero=False),
        "equilibrium": _block(entries("Ae", ex["equilibrium_matrix"], n)
                              + [(f"be{idx(i)}", ex["equilibrium_vector"][i]) for i in range(n)], pr, prefix="w"),
        "equilibrium_torque": _block([("ue", ex["equilibrium_torque"])], pr, prefix="w", skip_zero=False),
    }
    if ex["features"].gravity:
        blocks["sdc_about"] = _block(entries("M", ex["mass_matrix"], nq, True)
                                     + entries("N1", _about_numerator(ex, "christoffel"), ns)
                                     + entries("N2", _about_numerator(ex, "paper"), ns), pr, prefix="w")
    return blocks


def c_context(desc: dict) -> dict:
    """Everything the C templates print (row-major matrices, symbols mapped to array slots)."""
    ex = _expressions(desc)
    syms = ex["syms"]
    ns, nq = desc["n_states"], desc["n_coords"]
    par = desc.get("parametric")
    # parametric: the constants are fields of the caller's NAME_consts *c; fixed: file-scope constants
    # NAME_k_<constant> (a prefixed name shadows no parameter or local)
    c_slots = {k: f"c->{k}" if par else const_c_name(desc["name"], k) for k in desc["constants"]}
    x_slots = {**c_slots, **{s.name: f"x[{i}]" for i, s in enumerate(syms.x)}}
    q_slots = {**c_slots, **{s.name: f"q[{i}]" for i, s in enumerate(syms.q)}}
    px, pq = _CPrinter(x_slots), _CPrinter(q_slots)
    # the added functions: x[], x_eq[] (xe), the accelerations qdd[] and theta_ref
    all_slots = {**x_slots, **{f"{s.name}_eq": f"xe[{i}]" for i, s in enumerate(syms.x)},
                 **{s.name: f"qdd[{i}]" for i, s in enumerate(syms.qdd)}}
    M = ex["mass_matrix"]
    nrhs = _rhs(ex)

    def flat(name, m, cols, symmetric=False):
        return [(f"{name}[{i * cols + j}]", m[i, j]) for i in range(m.shape[0]) for j in range(m.shape[1])
                if not (symmetric and j < i)]

    base = numpy_context(desc, ex)
    return {
        **base,
        **step_context(desc),
        # exactly-zero constants were substituted away; C would flag them unused
        "c_const_lines": [] if par else [(const_c_name(desc["name"], k), v) for k, v in base["const_lines"]
                                         if float(v) != 0.0],
        "model_status": MODEL_STATUS,
        **_c_parametric(desc),
        "sym_pairs_flat": [(i * nq + j, j * nq + i) for i, j in base["sym_pairs"]],
        "cblocks": {
            "mass": _block(flat("M", M, nq, True), pq),
            "dynamics": _block(flat("M", M, nq, True) + [(f"r[{i}]", nrhs[i]) for i in range(nq)], px),
            "sdc": _block(flat("M", M, nq, True)
                          + flat("N1", ex["sdc_numerator"]["christoffel"], ns)
                          + flat("N2", ex["sdc_numerator"]["paper"], ns), px),
            "output": _block([("y", ex["output"])], px, skip_zero=False),
            "tip": _block([("v", ex["tip_deflection"])], px, skip_zero=False),
            "energy": _block([("e", ex["energy"])], px, skip_zero=False),
            **_feature_blocks(ex, _CPrinter(all_slots),
                              lambda name, m, cols, symmetric=False: flat(name, m, cols, symmetric),
                              lambda i: f"[{i}]"),
        },
        "c_velocity_rows": [(2 * k, 2 * k + 1, k) for k in range(nq)],
    }


def const_c_name(prefix: str, name: str) -> str:
    """The C name of the model constant *name*: ``NAME_k_<name>`` (file scope in NAME.c)."""
    return f"{prefix}_k_{name}"


def _c_parametric(desc: dict) -> dict:
    """C insertions of a parametric model (all empty for a fixed model, which renders as before).

    ``cps``: the first parameter of every model function (``const NAME_consts *c, ``); ``cpa``:
    passing it on; ``cpro``: the prologue that marks it used; ``c_param_decls`` / ``c_param_defs``:
    the parameter types and functions (:mod:`flmgen.derive.parametric`).
    """
    par = desc.get("parametric")
    if not par:
        return {"cps": "", "cpa": "", "cpro": "", "c_param_decls": "", "c_param_defs": ""}
    from flmgen.derive.parametric import c_definitions, c_types

    name, n = desc["name"], desc["n_modes"]
    return {"cps": f"const {name}_consts *c, ", "cpa": "c, ", "cpro": "    (void)c;\n",
            "c_param_decls": c_types(par, name, n), "c_param_defs": c_definitions(par, name, n)}


def step_context(desc: dict) -> dict:
    """What the embedded-step templates (``c_sdre.*.j2``) and ``c/chol.c.j2`` print.

    Needs only ``name``, ``n_states``, ``n_modes``, ``state_names``,
    ``state_units`` (a dict by name), ``input_hash`` and ``generator.version`` of
    a description, so a hand-written C model (the paper preset,
    :mod:`flmgen.paper.compiled`) gets the same step as a generated one; with
    several inputs also ``n_inputs`` (and optionally ``joint_states``,
    ``link_mode_states``, else read off the state names). For ``n_inputs`` = NU > 1
    the step calls the chain signatures ``NAME_f(x, u[NU], xdot)`` and
    ``NAME_sdc(x, alpha, A, B[NS*NU])``; one input renders exactly the single-link step.
    """
    nu, joints, _ = _step_layout(desc)
    has_gravity = bool((desc.get("features") or {}).get("gravity"))
    if nu < 1 or len(joints) != nu:
        raise ParameterError(f"model {desc['name']!r}: {nu} inputs but joint states {joints}")
    if nu > 1 and has_gravity:
        raise ParameterError(f"model {desc['name']!r}: the embedded step supports gravity for one input only")
    return {
        "nu": nu,
        "u_param": "double u" if nu == 1 else f"const double u[{nu}]",
        "u_arg": "double u" if nu == 1 else "const double *u",
        "d": desc,
        "prefix": desc["name"],
        "uprefix": desc["name"].upper(),
        "guard": desc["name"].upper() + "_H",
        "ns": desc["n_states"],
        "state_names": desc["state_names"],
        "state_units": [desc["state_units"][s] for s in desc["state_names"]],
        "step_status": STEP_STATUS,
        "paper": _paper_settings(desc),
        "has_gravity": has_gravity,
        "step_par": _step_parametric(desc),
    }


def _step_parametric(desc: dict) -> dict:
    """Insertions of the embedded step for a parametric model (all empty for a fixed model).

    Each config struct gets ``NAME_params params`` (validated by ``NAME_params_check`` on every
    call, a failure is BAD_CONFIG); each workspace keeps the constants built from the last
    parameters (rebuilt only when they change) and passes them to the model functions.
    """
    keys = ("include", "cfg_field", "ws_field", "helpers", "paper", "sdre_check", "kf_check", "mc")
    if not desc.get("parametric"):
        return dict.fromkeys(keys, "")
    name, up = desc["name"], desc["name"].upper()
    gravity = bool((desc.get("features") or {}).get("gravity"))
    call = "sd_params(&cfg->params, &ws->params_used, &ws->consts, &ws->have_consts)"
    return {
        "include": f'#include "{name}.h"\n',
        "cfg_field": f"    {name}_params params;      /* the model's parameters ({name}.h), validated on every call */\n",
        "ws_field": (f"    {name}_params params_used;  /* the parameters ws->consts were built from */\n"
                     f"    {name}_consts consts;\n    int have_consts;\n"),
        "helpers": (f"\n/* Validate the config's parameters (every call); rebuild the workspace's constants when they\n"
                    f" * changed. Returns -1 (invalid), 0 (unchanged) or 1 (rebuilt). */\n"
                    f"static int sd_params(const {name}_params *p, {name}_params *used, {name}_consts *c, int *have)\n"
                    f"{{\n    if ({name}_params_check(p) != {up}_PARAMS_OK) return -1;\n"
                    f"    if (*have && memcmp(p, used, sizeof *p) == 0) return 0;\n"
                    f"    (void){name}_consts_init(p, c);\n    *used = *p;\n    *have = 1;\n    return 1;\n}}\n"),
        "paper": f"    c.params = {name}_params_default();\n",
        "sdre_check": (f"    {{\n        const int changed = {call};\n"
                       f"        if (changed < 0) return {up}_STEP_BAD_CONFIG;\n"
                       + ("        if (changed > 0) ws->have_eq = 0; /* the equilibrium depends on them */\n"
                          if gravity else "")
                       + "    }\n"),
        "kf_check": f"    if ({call} < 0) return {up}_STEP_BAD_CONFIG;\n",
        "mc": "&ws->consts, ",
    }


def render_embedded_step(desc: dict) -> dict[str, str]:
    """``{NAME_sdre.h, NAME_sdre.c, NAME_care.h, NAME_care.c, NAME_chol.inc}`` for a C model
    that provides ``NAME_f`` and ``NAME_sdc`` (see :func:`step_context`). ``NAME_chol.inc``
    holds the Cholesky kernels ``NAME_sdre.c`` needs, for the model's C file to include."""
    env = _environment()
    ctx = step_context(desc)
    name = desc["name"]
    files = {f"{name}_sdre.h": env.get_template("c/sdre.h.j2").render(**ctx),
             f"{name}_sdre.c": env.get_template("c/sdre.c.j2").render(**ctx),
             f"{name}_chol.inc": env.get_template("c/chol.c.j2").render(**ctx)}
    files.update(private_solver(name, desc["n_states"]))
    return files


def private_solver(name: str, ns: int) -> dict[str, str]:
    """The model's own copy of the certified CARE solver: ``{NAME_care.h: text, NAME_care.c: text}``.

    Every external identifier and type of ``flmgen/csrc/care.[ch]`` (``care_*``,
    ``CARE_*``, the include guard) is prefixed with the model name, the state
    dimension is fixed (``NAME_CARE_NMAX = NS``) and the extras are dropped
    (``NAME_CARE_MINIMAL``), so two models' headers can be included in one
    translation unit and two models linked into one program. ``NAME_sdre.c``
    includes ``NAME_care.c``; it is not compiled on its own.
    """
    upper = name.upper()
    csrc = resources.files("flmgen.csrc")
    out = {}
    for src in SOLVER_SOURCES:
        text = csrc.joinpath(src).read_text()
        text = text.replace("FLMGEN_CARE_H", f"{upper}_CARE_H")
        text = text.replace('#include "care.h"', f'#include "{name}_care.h"')
        text = _CARE_LOWER.sub(f"{name}_care_", text)
        text = _CARE_UPPER.sub(f"{upper}_CARE_", text)
        stem = src.split(".")[0]
        banner = (f"/* {name}_{src} -- private copy of flmgen's {src} for the model {name}: every\n"
                  f" * identifier prefixed ({name}_care_*, {upper}_CARE_*), {upper}_CARE_NMAX = {ns}.\n"
                  f" * GENERATED by flmgen from flmgen/csrc/{src} -- DO NOT EDIT. */\n")
        if src.endswith(".h"):
            # fixed here, not overridable: the workspace layout must match the compiled copy
            banner += f"#define {upper}_CARE_NMAX {ns}\n#define {upper}_CARE_MINIMAL\n"
        out[f"{name}_{stem}.{src.split('.')[1]}"] = banner + text
    return out


def _environment() -> jinja2.Environment:
    return environment()


#: (template, output file pattern) pairs of a serial chain (issue 11). The embedded SDRE step
#: (NAME_sdre.[ch], NAME_care.[ch]) is rendered for chains of two or more links (N_INPUTS > 1: the
#: step's array signatures); a one-link chain takes u as an array (1,), which the one-input step
#: does not call, so it has none: describe one link with [beam] / [hub] for the embedded step.
CHAIN_TARGETS: list[tuple[str, str]] = [
    ("python/chain.py.j2", "{name}.py"),
    ("c/chain.h.j2", "{name}.h"),
    ("c/chain.c.j2", "{name}.c"),
]


def render(desc: dict) -> dict[str, str]:
    """Render every target of :data:`TARGETS` (:data:`CHAIN_TARGETS` for a chain); returns {file name: text}."""
    env = _environment()
    if desc.get("kind") == "chain":
        from flmgen.derive.emit.chain import chain_c_context

        ctx = chain_c_context(desc)
        files = {"model.json": dumps(desc)}
        for template, pattern in CHAIN_TARGETS:
            files[pattern.format(name=desc["name"])] = env.get_template(template).render(**ctx)
        if int(desc["n_inputs"]) > 1:
            step = step_context(desc)
            for template in ("c/sdre.h.j2", "c/sdre.c.j2"):
                files[f"{desc['name']}_{template[2:-3]}"] = env.get_template(template).render(**step)
            files.update(private_solver(desc["name"], desc["n_states"]))
        files[MARKER] = marker_text("flmgen derive")
        return files
    ctx = c_context(desc)
    files = {"model.json": dumps(desc)}
    for template, pattern in TARGETS:
        files[pattern.format(name=desc["name"])] = env.get_template(template).render(**ctx)
    files.update(private_solver(desc["name"], desc["n_states"]))
    files[MARKER] = marker_text("flmgen derive")  # ownership marker (flmgen.atomic), deterministic
    return files


def write_atomically(files: dict[str, str], dest: Path) -> list[Path]:
    """Write *files* into folder *dest*, replacing it whole, never half-written."""
    dest = Path(dest)
    with atomic_folder(dest, "flmgen derive") as tmp:
        for name, text in sorted(files.items()):
            with open(tmp / name, "w", newline="\n") as fh:
                fh.write(text)
    return [dest / name for name in sorted(files)]
