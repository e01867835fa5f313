"""Parametric models: the physical parameters as run-time arguments (``flmgen derive --parametric``).

For ``clamped-free`` shapes the assumed modes are the cantilever eigenfunctions
``phi_k(s) = phihat_k(s / L)`` with ``int_0^L phi_k^2 ds = L``: the wave numbers ``beta_k L`` and the
shape coefficients are pure numbers, so every constant of a link is a product of powers of ``L``,
``rho A``, ``EI`` (and the payload, gravity and damping parameters) with a dimensionless number
computed once, in 50-digit arithmetic, by :func:`flmgen.derive.modes.shapes.modal_data` on the unit
link (L = rho A = EI = 1), named ``nd_<key>`` in the formulas:

===================  ======================================  =====================================
constant             closed form                             dimensionless number
===================  ======================================  =====================================
``L1``               length
``MASS1``            rho A L
``SR1``              rho A L^2 / 2
``JB1``              rho A L^3 / 3
``JH1``              hub_inertia
``S0_1_k``           rho A L nd_s0_k                         int_0^1 phihat_k
``S_1_k``            rho A L^2 nd_s_k                        int_0^1 xi phihat_k
``TIP_1_k``          nd_t_k                                  phihat_k(1)
``SLOPE_1_k``        nd_tp_k / L                             phihat_k'(1)
``M_1_j_k``          rho A L nd_m_j_k                        int phihat_j phihat_k
``K_1_j_k``          EI / L^3 nd_k_j_k                       int phihat_j'' phihat_k''
``FS_1_j_k``         nd_f_j_k / L                            int phihat_j' phihat_k'
``G_1_j_k``          rho A L nd_g_j_k                        int (1 - xi^2)/2 phihat_j' phihat_k'
``TG_1_j_k``         rho A nd_tg_j_k                         int (1 - xi) phihat_j' phihat_k'
``FV_1_j_k_l``       rho A nd_fv_j_k_l                       int Phat_jk phihat_l
``FF_1_j_k_l_m``     rho A / L nd_ff_j_k_l_m                 int Phat_jk Phat_lm
``MP, JP, GRAV``     payload_mass, payload_inertia, gravity
``D_1_j_k`` (KV)     kelvin_voigt K_1_j_k
``D_1_k_k`` (modal)  2 zeta_k sqrt(K_1_k_k M_1_k_k)
===================  ======================================  =====================================

with ``rho A = density width height``, ``EI = youngs_modulus second_moment`` and
``Phat_jk(xi) = int_0^xi phihat_j' phihat_k'`` (foreshortening; P_jk(s) = Phat_jk(s / L) / L). Damping is a
run-time parameter too: the modal ratios act on the assumed-mode coordinates and Kelvin-Voigt is
``c K``; no Rayleigh coefficients fitted to frequencies are involved. A parametric model has one
link (:func:`flmgen.derive.spec.support.supported`); ``hub-exact`` shapes cannot be parametric (their
wave numbers depend on eta = J_h / (rho A L^3) and the payload ratios, refused there too).

This module gives the description's ``parametric`` section (:func:`parametric_section`): the
run-time parameters, the dimensionless table and every constant as a sympy expression (text) in
the parameters and the table's numbers; :mod:`flmgen.derive.emit` prints them into the templates.
"""

from __future__ import annotations

import sympy as sp

from flmgen.derive.description.schema import text
from flmgen.derive.dynamics.features import constant_names, link_damping
from flmgen.derive.modes.shapes import modal_data
from flmgen.derive.spec.arm import ArmSpec, LinkSpec
from flmgen.derive.spec.limits import ETA_MAX, MAGNITUDE_LIMIT

#: always-present run-time parameters (field of the link, unit)
BASE_PARAMS: tuple[tuple[str, str], ...] = (
    ("length", "m"), ("width", "m"), ("height", "m"), ("youngs_modulus", "Pa"), ("density", "kg/m^3"),
    ("second_moment", "m^4"), ("hub_inertia", "kg m^2"))
#: optional run-time parameters: (name, where it comes from ("link" / "arm" field), unit, kind)
OPTIONAL_PARAMS: tuple[tuple[str, str, str, str, str], ...] = (
    ("payload_mass", "arm", "payload_mass", "kg", "nonneg"),
    ("payload_inertia", "arm", "payload_inertia", "kg m^2", "nonneg"),
    ("damping_ratios", "link", "modal_ratios", "1", "ratios"),
    ("kelvin_voigt", "link", "kelvin_voigt", "s", "nonneg"),
    ("gravity", "arm", "gravity", "m/s^2", "positive"),
)
#: C status codes of NAME_params_check (code, name, meaning)
PARAM_STATUS: tuple[tuple[int, str, str], ...] = (
    (0, "OK", "the parameters are valid"),
    (1, "NULL", "a NULL pointer"),
    (2, "NONFINITE", "a parameter is NaN or infinite"),
    (3, "NOT_POSITIVE", "a parameter that must be positive is <= 0 (or a non-negative one < 0)"),
    (4, "MAGNITUDE", f"a parameter is outside [{1 / MAGNITUDE_LIMIT:g}, {MAGNITUDE_LIMIT:g}] (SI)"),
    (5, "DERIVED_MAGNITUDE", "rho A, rho A L^3, EI, EI/L^3 or sqrt(EI/rho A)/L^2 is outside the same range"),
    (6, "ETA", f"eta = I_H/(rho A L^3) exceeds {ETA_MAX:g}"),
)


def runtime_params(arm: ArmSpec) -> list[dict]:
    """The run-time parameters of the parametric model of *arm* (one link): ``{name, default, unit, kind}``.

    *kind* is ``"positive"`` (> 0), ``"nonneg"`` (>= 0) or ``"ratios"`` (one value >= 0 per mode).
    Which optional physics is present stays fixed at derivation.
    """
    link = arm.links[0]
    out = [{"name": k, "default": getattr(link, k), "unit": u, "kind": "positive"} for k, u in BASE_PARAMS]
    for name, scope, field, unit, kind in OPTIONAL_PARAMS:
        value = getattr(link if scope == "link" else arm, field)
        if value is not None:
            out.append({"name": name, "default": list(value) if isinstance(value, tuple) else value, "unit": unit,
                        "kind": kind})
    return out


def dimensionless_table(n_modes: int, foreshortening: bool = False) -> dict[str, float]:
    """The dimensionless modal numbers of the clamped-free shapes (module docstring).

    Computed by :func:`flmgen.derive.modes.shapes.modal_data` on the unit link (50 digits, rounded
    once). Keys ``s_k, s0_k, t_k, tp_k, beta_k`` (beta_k L) and ``m_j_k, k_j_k, f_j_k, g_j_k, tg_j_k``
    (j <= k), with *foreshortening* also ``fv_j_k_l`` (j <= k) and ``ff_j_k_l_m`` (j <= k, l <= m,
    (j, k) <= (l, m)); entries that are exactly zero by orthogonality are 0.0.
    """
    unit = LinkSpec(length=1.0, width=1.0, height=1.0, youngs_modulus=1.0, density=1.0, second_moment=1.0,
                    hub_inertia=1.0, modes=n_modes)
    md = modal_data(unit, "clamped-free", foreshortening=foreshortening)
    out: dict[str, float] = {}
    for i in range(n_modes):
        out |= {f"s_{i + 1}": md.s[i], f"s0_{i + 1}": md.s0[i], f"t_{i + 1}": md.tip[i], f"tp_{i + 1}": md.slope[i],
                f"beta_{i + 1}": md.beta[i]}
        for j in range(i, n_modes):
            for key, mat in (("m", md.m), ("k", md.k), ("f", md.fs), ("g", md.g_cent), ("tg", md.tg)):
                out[f"{key}_{i + 1}_{j + 1}"] = mat[i][j]
    out |= {f"fv_{j + 1}_{k + 1}_{m + 1}": v for (j, k, m), v in md.fv.items()}
    out |= {f"ff_{j + 1}_{k + 1}_{p + 1}_{m + 1}": v for (j, k, p, m), v in md.ff.items()}
    return out


def parameter_symbols(params: list[dict]) -> dict[str, sp.Symbol]:
    """The symbol of every run-time parameter value: its name, ``damping_ratios_<k>`` for the k-th ratio."""
    out = {}
    for p in params:
        names = [f"{p['name']}_{k}" for k in range(1, len(p["default"]) + 1)] if p["kind"] == "ratios" else [p["name"]]
        out |= {nm: sp.Symbol(nm, real=True) for nm in names}
    return out


def table_symbol(key: str) -> sp.Symbol:
    """The symbol of a number of the dimensionless table in the formulas: ``nd_<key>``."""
    return sp.Symbol(f"nd_{key}", real=True)


def constant_formulas(arm: ArmSpec, params: list[dict], table: dict[str, float]) -> dict[str, sp.Expr]:
    """Every constant of the arm's derivation as an expression in the parameters and the table (module
    docstring); a constant whose table number is exactly zero is 0."""
    p = parameter_symbols(params)
    features = arm.features()
    n = features.modes[0]
    length, ra = p["length"], p["density"] * p["width"] * p["height"]
    ei = p["youngs_modulus"] * p["second_moment"]

    def scaled(key: str, scale: sp.Expr) -> sp.Expr:
        return sp.Integer(0) if table[key] == 0.0 else table_symbol(key) * scale

    f: dict[str, sp.Expr] = {"L1": length, "MASS1": ra * length, "SR1": ra * length**2 / 2,
                             "JB1": ra * length**3 / 3, "JH1": p["hub_inertia"]}
    kind = link_damping(features, 1)
    for k in range(1, n + 1):
        f |= {f"S0_1_{k}": scaled(f"s0_{k}", ra * length), f"S_1_{k}": scaled(f"s_{k}", ra * length**2),
              f"TIP_1_{k}": scaled(f"t_{k}", sp.Integer(1)), f"SLOPE_1_{k}": scaled(f"tp_{k}", 1 / length)}
        for j in range(k, n + 1):
            f |= {f"M_1_{k}_{j}": scaled(f"m_{k}_{j}", ra * length), f"K_1_{k}_{j}": scaled(f"k_{k}_{j}", ei / length**3),
                  f"FS_1_{k}_{j}": scaled(f"f_{k}_{j}", 1 / length), f"G_1_{k}_{j}": scaled(f"g_{k}_{j}", ra * length),
                  f"TG_1_{k}_{j}": scaled(f"tg_{k}_{j}", ra)}
            if kind == "kelvin_voigt":
                f[f"D_1_{k}_{j}"] = p["kelvin_voigt"] * f[f"K_1_{k}_{j}"]
        if kind == "modal":
            f[f"D_1_{k}_{k}"] = 2 * p[f"damping_ratios_{k}"] * sp.sqrt(f[f"K_1_{k}_{k}"] * f[f"M_1_{k}_{k}"])
    for key in table:
        if key.startswith("fv_"):
            f[f"FV_1_{key[3:]}"] = scaled(key, ra)
        elif key.startswith("ff_"):
            f[f"FF_1_{key[3:]}"] = scaled(key, ra / length)
    if features.payload_mass:
        f["MP"] = p["payload_mass"]
    if features.payload_inertia:
        f["JP"] = p["payload_inertia"]
    if features.gravity:
        f["GRAV"] = p["gravity"]
    return {name: f[name] for name in sorted(constant_names(features))}


def parametric_section(arm: ArmSpec) -> dict:
    """The ``parametric`` entry of a model description (JSON-ready): ``params`` (the run-time
    parameters, :func:`runtime_params`), ``table`` (:func:`dimensionless_table`), ``formulas``
    (constant -> expression text) and ``structural_zeros`` (the constants that are zero for every
    parameter set, the only ones emission may drop)."""
    params = runtime_params(arm)
    table = dimensionless_table(arm.features().modes[0], arm.foreshortening)
    formulas = constant_formulas(arm, params, table)
    return {"params": params, "table": table, "formulas": {k: text(v) for k, v in formulas.items()},
            "structural_zeros": sorted(k for k, v in formulas.items() if v == 0)}
