"""Parametric models: the physical parameters as run-time arguments (``flmgen derive --parametric``).

Every arm can be parametric, one link or several. The run-time parameters are named by link, one rule
for every arm (:func:`runtime_params`): ``link<i>.<field>`` for link i's (``link1.length``,
``link2.youngs_modulus``, ``link1.hub_inertia``, ``link2.joint_mass``, ``link1.damping_ratios``,
``link1.kelvin_voigt``; the geometry ``link1.hub_radius``, a locked joint's ``link2.angle``; the joint's
drive ``link1.joint_stiffness``, ``link1.joint_damping``, ``link1.rotor_inertia``,
``link1.viscous_friction``, ``link1.coulomb_friction``, ``link1.coulomb_smoothing``,
``link1.torque_constant``, ``link1.back_emf``, ``link1.resistance``, ``link1.gear_ratio``),
``payload.mass``, ``payload.inertia``, ``payload.offset_a``, ``payload.offset_b`` (the payload offset
[a, b] as two scalars, so that a sweep or an FMU sets each) and ``gravity`` for the arm's. Which of them
a model has is fixed at derivation (a hub radius, a payload offset, a locked joint, each drive key: the
arm's own); their values are run-time. The generated module also reads the spellings of
:func:`param_aliases` (``payload_mass``; on one link ``length``, ``youngs_modulus``,
``joint_stiffness``, ``torque_constant``, ... without ``link1.``).

For ``clamped-free`` shapes the assumed modes of link i are the cantilever eigenfunctions
``phi_k(s) = phihat_k(s / L)`` with ``int_0^L phi_k^2 ds = L``: the wave numbers ``beta_k L`` and the
shape coefficients are pure numbers, so every constant of a link is a product of powers of ``L``,
``rho A``, ``EI`` (and the payload, gravity and damping parameters) with a dimensionless number
computed once, in 50-digit arithmetic, by :func:`flmgen.derive.modes.shapes.modal_data` on the unit
link (L = rho A = EI = 1), named ``nd_<key>`` in the formulas (shown for link 1; link i's are the same
with its own parameters):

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
``MH{i}`` (i >= 2)   link<i>.joint_mass
``MP, JP, GRAV``     payload.mass, payload.inertia, gravity
``PA, PB``           payload.offset_a, payload.offset_b
``R0{i}``            link<i>.hub_radius
``ANGLE{i}``         link<i>.angle (a locked joint)
``KJ{i}``            link<i>.joint_stiffness
``CJ{i}``            link<i>.joint_damping
``JR{i}``            link<i>.rotor_inertia
``BV{i}``            link<i>.viscous_friction
``TC{i}``            link<i>.coulomb_friction
``EPS{i}``           link<i>.coulomb_smoothing
``KM{i}``            n K_t / R (gear_ratio torque_constant
                     / resistance)
``KE{i}``            n K_b (gear_ratio back_emf)
``D_1_j_k`` (KV)     kelvin_voigt K_1_j_k
``D_1_k_k`` (modal)  2 zeta_k sqrt(K_1_k_k M_1_k_k)
===================  ======================================  =====================================

with ``rho A = density width height``, ``EI = youngs_modulus second_moment`` and
``Phat_jk(xi) = int_0^xi phihat_j' phihat_k'`` (foreshortening; P_jk(s) = Phat_jk(s / L) / L). Damping is a
run-time parameter too: the modal ratios act on the assumed-mode coordinates and Kelvin-Voigt is
``c K``; no Rayleigh coefficients fitted to frequencies are involved. The clamped-free shapes do not
depend on the hub radius, the payload offset, a locked joint's angle or the drive, so those constants
are the parameters themselves (KM, KE the motor's products). ``hub-exact`` shapes cannot be
parametric (their wave numbers depend on eta = J_h / (rho A L^3) and the payload ratios; refused by
:func:`flmgen.derive.spec.support.supported`).

This module gives the description's ``parametric`` section (:func:`parametric_section`): the
run-time parameters, the dimensionless table and every constant as a sympy expression (text) in
the parameters and the table's numbers; :mod:`flmgen.derive.emit` prints them into the templates.
"""

from __future__ import annotations

import sympy as sp

from flmgen.derive.description.schema import text
from flmgen.derive.dynamics.features import constant_names, link_damping
from flmgen.derive.modes.shapes import modal_data
from flmgen.derive.spec.arm import COULOMB_SMOOTHING, ArmSpec, LinkSpec
from flmgen.derive.spec.limits import ETA_MAX, MAGNITUDE_LIMIT

#: always-present run-time parameters of every link (field of the link, unit)
BASE_PARAMS: tuple[tuple[str, str], ...] = (
    ("length", "m"), ("width", "m"), ("height", "m"), ("youngs_modulus", "Pa"), ("density", "kg/m^3"),
    ("second_moment", "m^4"), ("hub_inertia", "kg m^2"))
#: optional run-time parameters of a link: (name after ``link<i>.``, field of the link, unit, kind)
LINK_OPTIONAL: tuple[tuple[str, str, str, str], ...] = (
    ("joint_mass", "joint_mass", "kg", "nonneg"),
    ("damping_ratios", "modal_ratios", "1", "ratios"),
    ("kelvin_voigt", "kelvin_voigt", "s", "nonneg"),
)
#: run-time parameters of a link's geometry and joint drive: (field of the link, unit, kind, the link field
#: whose presence brings it in); a default that is None in the arm is the key's default
#: (``coulomb_smoothing`` 1e-3 rad/s, ``gear_ratio`` 1)
LINK_DRIVE: tuple[tuple[str, str, str, str], ...] = (
    ("hub_radius", "m", "nonneg", "hub_radius"),
    ("angle", "rad", "real", "locked"),
    ("joint_stiffness", "N m/rad", "positive", "joint_stiffness"),
    ("joint_damping", "N m s/rad", "nonneg", "joint_damping"),
    ("rotor_inertia", "kg m^2", "positive", "joint_stiffness"),
    ("viscous_friction", "N m s/rad", "nonneg", "viscous_friction"),
    ("coulomb_friction", "N m", "nonneg", "coulomb_friction"),
    ("coulomb_smoothing", "rad/s", "positive", "coulomb_friction"),
    ("torque_constant", "N m/A", "positive", "torque_constant"),
    ("back_emf", "V s/rad", "nonneg", "torque_constant"),
    ("resistance", "ohm", "positive", "torque_constant"),
    ("gear_ratio", "1", "positive", "torque_constant"),
)
#: optional run-time parameters of the arm: (name, field of the arm, unit, kind)
ARM_OPTIONAL: tuple[tuple[str, str, str, str], ...] = (
    ("payload.mass", "payload_mass", "kg", "nonneg"),
    ("payload.inertia", "payload_inertia", "kg m^2", "nonneg"),
    ("gravity", "gravity", "m/s^2", "positive"),
)
#: the payload offset [a, b] in the tip frame as two scalar parameters: (name, index in payload_offset)
OFFSET_PARAMS: tuple[tuple[str, int], ...] = (("payload.offset_a", 0), ("payload.offset_b", 1))
#: C status codes of NAME_params_check (code, name, meaning)
PARAM_STATUS: tuple[tuple[int, str, str], ...] = (
    (0, "OK", "the parameters are valid"),
    (1, "NULL", "a NULL pointer"),
    (2, "NONFINITE", "a parameter is NaN or infinite"),
    (3, "NOT_POSITIVE", "a parameter that must be positive is <= 0 (or a non-negative one < 0)"),
    (4, "MAGNITUDE", f"a parameter is outside [{1 / MAGNITUDE_LIMIT:g}, {MAGNITUDE_LIMIT:g}] (SI)"),
    (5, "DERIVED_MAGNITUDE", "rho A, rho A L^3, EI, EI/L^3 or sqrt(EI/rho A)/L^2 of a link is outside the same range"),
    (6, "ETA", f"eta = I_H/(rho A L^3) of a link exceeds {ETA_MAX:g}"),
)


def ident(name: str) -> str:
    """The identifier of run-time parameter *name* in the generated code (a C field, a Python local):
    ``link1.length`` -> ``link1_length``, ``payload.mass`` -> ``payload_mass``."""
    return name.replace(".", "_")


def runtime_params(arm: ArmSpec) -> list[dict]:
    """The run-time parameters of the parametric model of *arm*, in a fixed order (every link's, then the arm's).

    Each is ``{name, default, unit, kind, link, field}``: *name* ``link<i>.<field>`` for a link's
    (``link1.length``, ``link2.youngs_modulus``, ``link2.joint_mass``, ``link1.damping_ratios``,
    ``link1.kelvin_voigt``, the geometry and drive keys of :data:`LINK_DRIVE`), ``payload.mass``,
    ``payload.inertia``, ``payload.offset_a``, ``payload.offset_b`` and ``gravity`` for the arm's; *kind*
    ``"positive"`` (> 0), ``"nonneg"`` (>= 0), ``"real"`` (any sign) or ``"ratios"`` (one value >= 0 per
    mode of the link); *link* the link (1-based) or 0 for the arm, *field* the key in ``PARAMS`` (with
    *index*, the entry of that pair: the payload offset's a and b). Which optional physics is
    present stays fixed at derivation.
    """
    out = []
    for i, link in enumerate(arm.links, 1):
        out += [{"name": f"link{i}.{k}", "default": getattr(link, k), "unit": u, "kind": "positive", "link": i,
                 "field": k} for k, u in BASE_PARAMS]
        for name, field, unit, kind in LINK_OPTIONAL:
            value = getattr(link, field)
            if value is not None and not (kind == "ratios" and not value):
                out.append({"name": f"link{i}.{name}", "default": list(value) if isinstance(value, tuple) else value,
                            "unit": unit, "kind": kind, "link": i, "field": field})
        for field, unit, kind, present in LINK_DRIVE:
            value = getattr(link, present)
            if value if present in ("hub_radius", "locked") else value is not None:
                value = getattr(link, field)
                default = _DRIVE_DEFAULTS[field] if value is None else value
                out.append({"name": f"link{i}.{field}", "default": float(default), "unit": unit, "kind": kind,
                            "link": i, "field": field})
    for name, field, unit, kind in ARM_OPTIONAL:
        value = getattr(arm, field)
        if value is not None:
            out.append({"name": name, "default": value, "unit": unit, "kind": kind, "link": 0, "field": field})
    if arm.features().payload_offset:
        out += [{"name": name, "default": float(arm.payload_offset[k]), "unit": "m", "kind": "real", "link": 0,
                 "field": "payload_offset", "index": k} for name, k in OFFSET_PARAMS]
    return out


#: the value of a drive parameter the arm leaves out (the key's default)
_DRIVE_DEFAULTS = {"coulomb_smoothing": COULOMB_SMOOTHING, "gear_ratio": 1.0}


def param_aliases(params: list[dict], n_links: int) -> dict[str, str]:
    """Other accepted spellings of the run-time parameters: ``payload_mass`` and ``payload_inertia`` on every
    arm; on an arm of one link also the link's field names without ``link1.`` (``length``,
    ``youngs_modulus``, ``damping_ratios``, ...). Alias -> name."""
    names = {p["name"] for p in params}
    out = {old: new for old, new in (("payload_mass", "payload.mass"), ("payload_inertia", "payload.inertia"))
           if new in names}
    if n_links == 1:
        out |= {p["name"].removeprefix("link1."): p["name"] for p in params if p["link"] == 1}
    return out


def dimensionless_table(n_modes: int, foreshortening: bool = False) -> dict[str, float]:
    """The dimensionless modal numbers of the first *n_modes* clamped-free shapes (module docstring).

    Computed by :func:`flmgen.derive.modes.shapes.modal_data` on the unit link (50 digits, rounded
    once); the k-th shape does not depend on how many are taken, so one table serves every link.
    Keys ``s_k, s0_k, t_k, tp_k, beta_k`` (beta_k L) and ``m_j_k, k_j_k, f_j_k, g_j_k, tg_j_k``
    (j <= k), with *foreshortening* also ``fv_j_k_l`` (j <= k) and ``ff_j_k_l_m`` (j <= k, l <= m,
    (j, k) <= (l, m)); entries that are exactly zero by orthogonality are 0.0. Empty for no modes.
    """
    if n_modes == 0:
        return {}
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
    """The symbol of every run-time parameter value: its :func:`ident`, ``<ident>_<k>`` for the k-th ratio."""
    out = {}
    for p in params:
        base = ident(p["name"])
        names = [f"{base}_{k}" for k in range(1, len(p["default"]) + 1)] if p["kind"] == "ratios" else [base]
        out |= {nm: sp.Symbol(nm, real=True) for nm in names}
    return out


def table_symbol(key: str) -> sp.Symbol:
    """The symbol of a number of the dimensionless table in the formulas: ``nd_<key>``."""
    return sp.Symbol(f"nd_{key}", real=True)


def _drive_formulas(i: int, p: dict[str, sp.Symbol]) -> dict[str, sp.Expr]:
    """The geometry and drive constants of link and joint *i* (R0, ANGLE, KJ, CJ, JR, BV, TC, EPS, KM, KE) from
    the parameters *p* that are present; :func:`constant_formulas` keeps those the arm has."""
    pre = f"link{i}_"
    direct = {"R0": "hub_radius", "ANGLE": "angle", "KJ": "joint_stiffness", "CJ": "joint_damping",
              "JR": "rotor_inertia", "BV": "viscous_friction", "TC": "coulomb_friction", "EPS": "coulomb_smoothing"}
    f = {f"{name}{i}": p[pre + field] for name, field in direct.items() if pre + field in p}
    if pre + "torque_constant" in p:
        n = p[pre + "gear_ratio"]
        f[f"KM{i}"] = n * p[pre + "torque_constant"] / p[pre + "resistance"]
        f[f"KE{i}"] = n * p[pre + "back_emf"]
    return f


def _link_formulas(i: int, n: int, kind: str | None, p: dict[str, sp.Symbol], table: dict[str, float]) -> dict:
    """The constants of link *i* with *n* modes and damping *kind* (module docstring), every kind of them;
    :func:`constant_formulas` keeps those the arm has."""
    pre = f"link{i}_"
    length, ra = p[pre + "length"], p[pre + "density"] * p[pre + "width"] * p[pre + "height"]
    ei = p[pre + "youngs_modulus"] * p[pre + "second_moment"]

    def scaled(key: str, scale: sp.Expr) -> sp.Expr:
        return sp.Integer(0) if table[key] == 0.0 else table_symbol(key) * scale

    f: dict[str, sp.Expr] = {f"L{i}": length, f"MASS{i}": ra * length, f"SR{i}": ra * length**2 / 2,
                             f"JB{i}": ra * length**3 / 3, f"JH{i}": p[pre + "hub_inertia"]}
    if pre + "joint_mass" in p:
        f[f"MH{i}"] = p[pre + "joint_mass"]
    f |= _drive_formulas(i, p)
    for k in range(1, n + 1):
        f |= {f"S0_{i}_{k}": scaled(f"s0_{k}", ra * length), f"S_{i}_{k}": scaled(f"s_{k}", ra * length**2),
              f"TIP_{i}_{k}": scaled(f"t_{k}", sp.Integer(1)), f"SLOPE_{i}_{k}": scaled(f"tp_{k}", 1 / length)}
        for j in range(k, n + 1):
            f |= {f"M_{i}_{k}_{j}": scaled(f"m_{k}_{j}", ra * length),
                  f"K_{i}_{k}_{j}": scaled(f"k_{k}_{j}", ei / length**3)}
            f |= {f"FS_{i}_{k}_{j}": scaled(f"f_{k}_{j}", 1 / length),
                  f"G_{i}_{k}_{j}": scaled(f"g_{k}_{j}", ra * length), f"TG_{i}_{k}_{j}": scaled(f"tg_{k}_{j}", ra)}
            if kind == "kelvin_voigt":
                f[f"D_{i}_{k}_{j}"] = p[pre + "kelvin_voigt"] * f[f"K_{i}_{k}_{j}"]
        if kind == "modal":
            f[f"D_{i}_{k}_{k}"] = 2 * p[f"{pre}damping_ratios_{k}"] * sp.sqrt(f[f"K_{i}_{k}_{k}"] * f[f"M_{i}_{k}_{k}"])
    for key in table:
        if key.startswith("fv_"):
            f[f"FV_{i}_{key[3:]}"] = scaled(key, ra)
        elif key.startswith("ff_"):
            f[f"FF_{i}_{key[3:]}"] = scaled(key, ra / length)
    return f


def constant_formulas(arm: ArmSpec, params: list[dict], table: dict[str, float]) -> dict[str, sp.Expr]:
    """Every constant of the arm's derivation as an expression in the parameters and the table (module
    docstring); a constant whose table number is exactly zero is 0."""
    p = parameter_symbols(params)
    features = arm.features()
    f: dict[str, sp.Expr] = {}
    for i, n in enumerate(features.modes, 1):
        f |= _link_formulas(i, n, link_damping(features, i), p, table)
    if features.payload_mass:
        f["MP"] = p["payload_mass"]
    if features.payload_inertia:
        f["JP"] = p["payload_inertia"]
    if features.gravity:
        f["GRAV"] = p["gravity"]
    if features.payload_offset:
        f["PA"], f["PB"] = p["payload_offset_a"], p["payload_offset_b"]
    return {name: f[name] for name in sorted(constant_names(features))}


def parametric_section(arm: ArmSpec) -> dict:
    """The ``parametric`` entry of a model description (JSON-ready): ``params`` (the run-time
    parameters, :func:`runtime_params`), ``aliases`` (:func:`param_aliases`), ``table`` (:func:`dimensionless_table`), ``formulas``
    (constant -> expression text) and ``structural_zeros`` (the constants that are zero for every
    parameter set, the only ones emission may drop)."""
    params = runtime_params(arm)
    table = dimensionless_table(max(arm.features().modes), arm.foreshortening)
    formulas = constant_formulas(arm, params, table)
    return {"params": params, "aliases": param_aliases(params, arm.n_links), "table": table,
            "formulas": {k: text(v) for k, v in formulas.items()},
            "structural_zeros": sorted(k for k, v in formulas.items() if v == 0)}
