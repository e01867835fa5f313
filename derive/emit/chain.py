"""Rendering contexts of a serial chain's NumPy and C modules (issue 11); used by :mod:`flmgen.derive.emit.render`.

Everything the chain templates print -- CSE blocks, index maps, signature strings, the
header's link table -- is computed here; one ``sympy.cse`` per generated function, as for
single links.
"""

from __future__ import annotations

import sympy as sp

from flmgen.derive.description.chain import parse_chain_expressions
from flmgen.derive.emit.render import MODEL_STATUS, const_c_name
from flmgen.derive.regen import regenerate_command
from flmgen.model.contract import MASS_PIVOT_RTOL


class _Blocks:
    """emit._block with the CSE shared between the NumPy and the C rendering (same expressions, same
    order: one sympy.cse per generated function, printed twice)."""

    def __init__(self):
        self._cse: dict = {}

    def __call__(self, targets, printer, prefix: str = "t", skip_zero: bool = True):
        from flmgen.derive.emit.render import assemble_block

        exprs = tuple(e for _, e in targets)
        key = (exprs, prefix)
        if key not in self._cse:
            self._cse[key] = sp.cse(list(exprs), symbols=sp.numbered_symbols(prefix), order="canonical")
        temps, reduced = self._cse[key]
        return assemble_block(targets, temps, reduced, printer, skip_zero)


#: printer settings of the chain modules: terms in sympy's own argument order (canonical, compare-based,
#: so deterministic) instead of sorted; printing the long sums is then ~3x faster
_ORDER = {"order": "none"}


def _chain_c_printer(slots: dict):
    from sympy.printing.c import C99CodePrinter

    from flmgen.derive.emit.render import _CPrinter

    pr = _CPrinter(slots)
    C99CodePrinter.__init__(pr, dict(_ORDER))
    pr._slots = slots
    return pr


def _expressions(desc: dict) -> dict:
    from flmgen.derive.emit.render import _subs

    ex = parse_chain_expressions(desc)
    syms = ex["syms"]
    zeros = {syms.constants[k]: 0 for k, v in desc["constants"].items() if v == 0.0}
    return {k: _subs(v, zeros) for k, v in ex.items()}


def output_names(n_links: int) -> list[str]:
    """Rows of linearize()'s C: theta_i, y_i, tip_deflection_i, then the tip position x, y."""
    return ([f"theta{i}" for i in range(1, n_links + 1)] + [f"y{i}" for i in range(1, n_links + 1)]
            + [f"tip_deflection{i}" for i in range(1, n_links + 1)] + ["tip_x", "tip_y"])


def _output_matrix(ex: dict, nl: int) -> sp.Matrix:
    """d(outputs)/dx (NO, NS): joint angles, y_i, v_i(L_i), tip position."""
    x = sp.Matrix(ex["syms"].x)
    rows = [ex["syms"].q[i] for i in range(nl)] + list(ex["output"]) + list(ex["tip_deflection"]) + list(
        ex["tip_position"])
    return sp.Matrix(rows).jacobian(x).applyfunc(sp.expand)


def _link_table(desc: dict) -> list[str]:
    out = []
    for i, link in enumerate(desc["params"]["links"], 1):
        extra = f", joint mass {link['joint_mass']!r} kg" if "joint_mass" in link else ""
        if "damping_ratios" in link:
            extra += ", modal damping ratios " + ", ".join(repr(float(z)) for z in link["damping_ratios"])
        out.append(f"link {i}: L = {link['length']!r} m, width = {link['width']!r} m, height = {link['height']!r} m, "
                   f"E = {link['youngs_modulus']!r} Pa, rho = {link['density']!r} kg/m^3, "
                   f"I = {link['second_moment']!r} m^4, J_h = {link['hub_inertia']!r} kg m^2, "
                   f"{link['modes']} mode(s){extra}")
    p = desc["params"]
    if "payload_mass" in p or "payload_inertia" in p:
        out.append(f"payload at the last tip: mass {p.get('payload_mass', 0.0)!r} kg, "
                   f"inertia {p.get('payload_inertia', 0.0)!r} kg m^2")
    return out


def _params_repr(desc: dict) -> list[tuple[str, str]]:
    """PARAMS entries as (key, Python source)."""
    p = desc["params"]
    links = []
    for link in p["links"]:
        items = []
        for k in sorted(link):
            v = link[k]
            if isinstance(v, list):
                v = "(" + "".join(f"{float(z)!r}, " for z in v) + ")"
            elif isinstance(v, bool) or isinstance(v, int):
                v = repr(v)
            else:
                v = repr(float(v))
            items.append(f'"{k}": {v}')
        links.append("{" + ", ".join(items) + "}")
    out = [("links", "(" + "".join(f"{s}, " for s in links) + ")")]
    for k in ("payload_mass", "payload_inertia"):
        if k in p:
            out.append((k, repr(float(p[k]))))
    return out


def chain_numpy_context(desc: dict, ex: dict | None = None, blocks: _Blocks | None = None) -> dict:
    """Everything the chain NumPy template prints."""
    from flmgen.derive.emit.render import _entries, _PyPrinter

    ex = ex or _expressions(desc)
    _block = blocks or _Blocks()
    syms = ex["syms"]
    pr = _PyPrinter(dict(_ORDER))
    M, K = ex["mass_matrix"], ex["stiffness"]
    nq, ns, nl = desc["n_coords"], desc["n_states"], desc["n_links"]
    r = (-ex["coriolis_vector"] - K * sp.Matrix(syms.q) - ex["damping"] * sp.Matrix(syms.qd)).applyfunc(sp.expand)
    Cout = _output_matrix(ex, nl)
    blocks = {
        "dynamics": _block(_entries("M", M, True) + [(f"r[{i}]", r[i]) for i in range(nq)], pr),
        "sdc": _block(_entries("M", M, True) + _entries("N1", ex["sdc_numerator"]["christoffel"])
                      + _entries("N2", ex["sdc_numerator"]["paper"]), pr),
        "mass": _block(_entries("M", M, True), pr),
        "coriolis_vector": _block([(f"h[{i}]", ex["coriolis_vector"][i]) for i in range(nq)], pr),
        "coriolis_matrix": _block(_entries("C", ex["coriolis_matrix"]), pr),
        "stiffness": _block(_entries("K", K), pr),
        "damping": _block(_entries("D", ex["damping"]), pr),
        "output": _block([(f"y[{i}]", e) for i, e in enumerate(ex["output"])], pr, skip_zero=False),
        "tip": _block([(f"v[{i}]", e) for i, e in enumerate(ex["tip_deflection"])], pr, skip_zero=False),
        "tip_position": _block([(f"p[{i}]", e) for i, e in enumerate(ex["tip_position"])], pr, skip_zero=False),
        "energy": _block([("e", ex["energy"])], pr, skip_zero=False),
        "jacobian": _block(_entries("J", ex["jacobian_rhs"]) + _entries("Dm", ex["mass_derivative_qdd"]), pr,
                           prefix="w"),
        "output_matrix": _block(_entries("Cm", Cout), pr, prefix="w"),
    }
    names = desc["state_names"]
    link_states, k0 = [], 2 * nl
    for m in desc["modes_per_link"]:
        link_states.append(tuple(range(k0, k0 + 2 * m, 2)))
        k0 += 2 * m
    return {
        "d": desc,
        "nl": nl,
        "nq": nq,
        "ns": ns,
        "nm": desc["n_modes"],
        "state_names": names,
        "state_units": [desc["state_units"][s] for s in names],
        "coord_names": desc["coord_names"],
        "input_names": desc["input_names"],
        "output_names": output_names(nl),
        "joint_states": [2 * i for i in range(nl)],
        "link_mode_states": ["(" + "".join(f"{k}, " for k in t) + ")" for t in link_states],
        "modes_per_link": desc["modes_per_link"],
        "const_lines": [(k, repr(float(v))) for k, v in sorted(desc["constants"].items())],
        "params": _params_repr(desc),
        "link_table": _link_table(desc),
        "freqs": [repr(float(f)) for f in desc["natural_frequencies_hz"]],
        "link_modes": [[(repr(float(m["beta"])), [repr(float(c)) for c in m["coeffs"]]) for m in link]
                       for link in desc["link_modes"]],
        "sym_pairs": [(i, j) for i in range(nq) for j in range(i + 1, nq)],
        "blocks": blocks,
        "velocity_rows": [(2 * k, 2 * k + 1) for k in range(nq)],
        "regen": regenerate_command(desc),
        "qdd_names": [str(v) for v in syms.qdd],
        "features_repr": repr({k: (tuple(v) if isinstance(v, list) else v)
                               for k, v in sorted(desc["features"].items())}),
        "pivot_rtol": repr(MASS_PIVOT_RTOL),
    }


def _used_names(ex: dict) -> set[str]:
    names: set[str] = set()
    for value in ex.values():
        items = value.values() if isinstance(value, dict) else [value]
        for v in items:
            if isinstance(v, (sp.Basic, sp.MatrixBase)):
                names.update(s.name for s in v.free_symbols)
    return names


def chain_c_context(desc: dict) -> dict:
    """Everything the chain C templates print (row-major, symbols mapped to array slots)."""
    ex = _expressions(desc)
    _block = _Blocks()
    syms = ex["syms"]
    nq = desc["n_coords"]
    # file-scope constants NAME_k_<constant> (a prefixed name shadows no parameter or local)
    k_slots = {k: const_c_name(desc["name"], k) for k in desc["constants"]}
    x_slots = {**k_slots, **{s.name: f"x[{i}]" for i, s in enumerate(syms.x)}}
    q_slots = {**k_slots, **{s.name: f"q[{i}]" for i, s in enumerate(syms.q)}}
    all_slots = {**x_slots, **{s.name: f"qdd[{i}]" for i, s in enumerate(syms.qdd)}}
    px, pq, pa = _chain_c_printer(x_slots), _chain_c_printer(q_slots), _chain_c_printer(all_slots)
    M = ex["mass_matrix"]
    r = (-ex["coriolis_vector"] - ex["stiffness"] * sp.Matrix(syms.q)
         - ex["damping"] * sp.Matrix(syms.qd)).applyfunc(sp.expand)

    def flat(name, m, symmetric=False):
        cols = m.shape[1]
        return [(f"{name}[{i * cols + j}]", m[i, j]) for i in range(m.shape[0]) for j in range(cols)
                if not (symmetric and j < i)]

    base = chain_numpy_context(desc, ex, _block)
    used = _used_names(ex)
    return {
        **base,
        "prefix": desc["name"],
        "uprefix": desc["name"].upper(),
        "guard": desc["name"].upper() + "_H",
        # C would flag unused constants (exactly zero ones were substituted away; link 1 has no w_1 terms)
        "c_const_lines": [(const_c_name(desc["name"], k), v) for k, v in base["const_lines"]
                          if float(v) != 0.0 and k in used],
        "model_status": MODEL_STATUS,
        "sym_pairs_flat": [(i * nq + j, j * nq + i) for i, j in base["sym_pairs"]],
        "c_velocity_rows": [(2 * k, 2 * k + 1, k) for k in range(nq)],
        "cblocks": {
            "mass": _block(flat("M", M, True), pq),
            "dynamics": _block(flat("M", M, True) + [(f"r[{i}]", r[i]) for i in range(nq)], px),
            "sdc": _block(flat("M", M, True) + flat("N1", ex["sdc_numerator"]["christoffel"])
                          + flat("N2", ex["sdc_numerator"]["paper"]), px),
            "output": _block([(f"y[{i}]", e) for i, e in enumerate(ex["output"])], px, skip_zero=False),
            "tip": _block([(f"d[{i}]", e) for i, e in enumerate(ex["tip_deflection"])], px, skip_zero=False),
            "tip_position": _block([(f"p[{i}]", e) for i, e in enumerate(ex["tip_position"])], px,
                                   skip_zero=False),
            "energy": _block([("e", ex["energy"])], px, skip_zero=False),
            "jacobian": _block(flat("J", ex["jacobian_rhs"]) + flat("Dm", ex["mass_derivative_qdd"]), pa,
                               prefix="w"),
            "damping": _block(flat("D", ex["damping"]), pq, prefix="w"),
        },
    }
