"""Parametric models: the physical parameters as run-time arguments (``flmgen derive --parametric``).

For ``clamped-free`` shapes the assumed modes are the cantilever eigenfunctions
``phi_k(s) = phihat_k(s / L)`` with ``int_0^L phi_k^2 ds = L``: the wave numbers
``beta_k L`` and the shape coefficients are pure numbers, so every modal constant is a
product of powers of ``L``, ``rho A``, ``EI`` (and the payload, gravity and damping
parameters) with a dimensionless number computed once, in 50-digit arithmetic, by
:func:`flmgen.derive.modes.shapes.modal_data` on the unit beam (L = rho A = EI = 1):

=================  =========================================  =====================================
constant           closed form                                dimensionless number
=================  =========================================  =====================================
``I_H``            hub_inertia
``J_B``            rho A L^3 / 3
``L``              length
``S_i``            rho A L^2 s_i                              s_i = int_0^1 xi phihat_i
``M_i_j``          rho A L m_ij                               m_ij = int phihat_i phihat_j
``K_i_j``          EI / L^3 k_ij                              k_ij = int phihat_i'' phihat_j''
``TIP_i``          t_i                                        t_i = phihat_i(1)
``SLOPE_i``        t'_i / L                                   t'_i = phihat_i'(1)
``S0_i``           rho A L s0_i                               s0_i = int phihat_i
``FS_i_j``         f_ij / L                                   f_ij = int phihat_i' phihat_j'
``G_i_j``          rho A L g_ij                               g_ij = int (1 - xi^2)/2 phihat' phihat'
``TG_i_j``         rho A tg_ij                                tg_ij = int (1 - xi) phihat' phihat'
``SR``             rho A L^2 / 2
``MP, JP, GRAV``   payload_mass, payload_inertia, gravity
``D_i_j`` (KV)     kelvin_voigt K_i_j
``D_i_i`` (modal)  2 zeta_i sqrt(K_i_i M_i_i)
=================  =========================================  =====================================

with ``rho A = density width height`` and ``EI = youngs_modulus second_moment``. Damping
is a run-time parameter too: the modal ratios act on the assumed-mode coordinates
(``D_ii = 2 zeta_i sqrt(K_ii M_ii)``, closed form in the parameters) and Kelvin-Voigt is
``c K``; no Rayleigh coefficients fitted to frequencies are involved.

``hub-exact`` shapes cannot be parametric: their wave numbers are the roots of
``sin u cosh u - cos u sinh u + eta u^3 (1 + cos u cosh u) = 0`` (with a payload, of the
hub-beam-payload determinant), which depend on ``eta = I_H / (rho A L^3)`` and the payload
ratios, so the shapes themselves and every modal integral change non-linearly with the
parameters; no closed form exists (:func:`check_family` refuses them).

This module holds the table (:func:`dimensionless_table`), the run-time parameters of a
model (:func:`runtime_params`), the description section (:func:`parametric_section`)
and the code fragments :mod:`flmgen.derive.emit.render` inserts into the NumPy and C modules
(the validation, with the hard limits of :mod:`flmgen.derive.spec.params`, and the constants).
"""

from __future__ import annotations

import math
import re

from flmgen.derive.dynamics.lagrange import Features, feature_constant_names
from flmgen.derive.modes.shapes import modal_data
from flmgen.derive.spec.params import ETA_MAX, MAGNITUDE_LIMIT, BeamParams
from flmgen.errors import ParameterError

#: shape families whose modal constants scale in closed form
PARAMETRIC_FAMILIES = ("clamped-free",)

#: always-present run-time parameters (field, unit)
BASE_PARAMS: tuple[tuple[str, str], ...] = (
    ("length", "m"), ("width", "m"), ("height", "m"), ("youngs_modulus", "Pa"), ("density", "kg/m^3"),
    ("second_moment", "m^4"), ("hub_inertia", "kg m^2"))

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


def check_family(family: str) -> None:
    """Raise :class:`ParameterError` unless *family* can be parametric (see the module docstring)."""
    if family not in PARAMETRIC_FAMILIES:
        raise ParameterError(
            f"--parametric needs clamped-free shapes, got {family!r}: hub-exact shapes are the roots of the "
            "hub-beam(-payload) frequency equation, which depend on eta = I_H/(rho A L^3) and the payload ratios, "
            "so the shapes and their modal integrals do not scale in closed form with the parameters "
            "(derive one hub-exact model per parameter set instead)")


def runtime_params(params: BeamParams, n_modes: int) -> list[tuple[str, object, str, str]]:
    """The run-time parameters of a parametric model: ``(name, default, unit, kind)``.

    *kind* is ``"positive"`` (> 0), ``"nonneg"`` (>= 0) or ``"ratios"`` (N values >= 0).
    The features (which optional physics is present) stay fixed at derivation.
    """
    out: list[tuple[str, object, str, str]] = [(k, getattr(params, k), u, "positive") for k, u in BASE_PARAMS]
    if params.payload_mass is not None:
        out.append(("payload_mass", params.payload_mass, "kg", "nonneg"))
    if params.payload_inertia is not None:
        out.append(("payload_inertia", params.payload_inertia, "kg m^2", "nonneg"))
    if params.damping_ratios is not None:
        if len(params.damping_ratios) != n_modes:
            raise ParameterError(f"parameter 'damping.modal_ratios' has {len(params.damping_ratios)} entries, "
                                 f"the model has {n_modes} mode(s): give exactly one ratio per mode")
        out.append(("damping_ratios", tuple(params.damping_ratios), "1", "ratios"))
    if params.kelvin_voigt is not None:
        out.append(("kelvin_voigt", params.kelvin_voigt, "s", "nonneg"))
    if params.gravity is not None:
        out.append(("gravity", params.gravity, "m/s^2", "positive"))
    return out


def dimensionless_table(n_modes: int) -> dict[str, float]:
    """The dimensionless modal numbers of the clamped-free shapes (see the module docstring).

    Computed by :func:`flmgen.derive.modes.shapes.modal_data` on the unit beam (50 digits, rounded
    once). Keys ``s_i, s0_i, t_i, tp_i, beta_i`` (beta_i L) and ``m_i_j, k_i_j, f_i_j, g_i_j, tg_i_j``
    (i <= j); entries that are exactly zero by orthogonality are 0.0.
    """
    unit = BeamParams(length=1.0, width=1.0, height=1.0, youngs_modulus=1.0, density=1.0, second_moment=1.0,
                      hub_inertia=1.0)
    md = modal_data(unit, "clamped-free", n_modes)
    out: dict[str, float] = {}
    for i in range(n_modes):
        out[f"s_{i + 1}"] = md.s[i]
        out[f"s0_{i + 1}"] = md.s0[i]
        out[f"t_{i + 1}"] = md.tip[i]
        out[f"tp_{i + 1}"] = md.slope[i]
        out[f"beta_{i + 1}"] = md.beta[i]
        for j in range(i, n_modes):
            for key, mat in (("m", md.m), ("k", md.k), ("f", md.fs), ("g", md.g_cent), ("tg", md.tg)):
                out[f"{key}_{i + 1}_{j + 1}"] = mat[i][j]
    return out


def constant_formulas(n_modes: int, features: Features, table: dict[str, float]) -> dict[str, str]:
    """Each model constant as an expression in ``L, ra, ei, ih, mp, jp, grav, kv, zeta_<i>``.

    The text is valid C and Python (``sqrt`` is the caller's square root); constants that
    are exactly zero in the table are ``0.0``. D_i_j use the names K_i_j, M_i_j of
    constants computed before them (the order of the returned dict).
    """
    def num(x: float) -> str:
        return repr(float(x))

    out = {"I_H": "ih", "J_B": "ra * L * L * L / 3.0", "L": "length"}
    rng = range(1, n_modes + 1)
    for i in rng:
        out[f"S_{i}"] = f"{num(table[f's_{i}'])} * ra * L * L"
        out[f"TIP_{i}"] = num(table[f"t_{i}"])
        for j in range(i, n_modes + 1):
            m, k = table[f"m_{i}_{j}"], table[f"k_{i}_{j}"]
            out[f"M_{i}_{j}"] = "0.0" if m == 0.0 else f"{num(m)} * ra * L"
            out[f"K_{i}_{j}"] = "0.0" if k == 0.0 else f"{num(k)} * ei / (L * L * L)"
    extra = {"MP": "mp", "JP": "jp", "GRAV": "grav", "SR": "ra * L * L / 2.0"}
    for i in rng:
        extra[f"SLOPE_{i}"] = f"{num(table[f'tp_{i}'])} / L"
        extra[f"S0_{i}"] = f"{num(table[f's0_{i}'])} * ra * L"
        for j in range(i, n_modes + 1):
            for name, key, scale in (("FS", "f", "/ L"), ("G", "g", "* ra * L"), ("TG", "tg", "* ra")):
                v = table[f"{key}_{i}_{j}"]
                extra[f"{name}_{i}_{j}"] = "0.0" if v == 0.0 else f"{num(v)} {scale}"
            if features.damping == "kelvin_voigt":
                extra[f"D_{i}_{j}"] = "0.0" if out[f"K_{i}_{j}"] == "0.0" else f"kv * K_{i}_{j}"
        if features.damping == "modal":
            extra[f"D_{i}_{i}"] = f"2.0 * zeta_{i} * sqrt(K_{i}_{i} * M_{i}_{i})"
    for name in sorted(feature_constant_names(n_modes, features)):
        out[name] = extra[name]
    # the beam length is "length" in the formulas (L is the name of a constant)
    return {k: re.sub(r"\bL\b", "length", v) for k, v in out.items()}


def parametric_section(params: BeamParams, family: str, n_modes: int) -> dict:
    """The ``parametric`` entry of a model description (JSON-ready)."""
    check_family(family)
    feats = Features(**params.features)
    table = dimensionless_table(n_modes)
    formulas = constant_formulas(n_modes, feats, table)
    rp = runtime_params(params, n_modes)
    return {
        "params": [{"name": k, "default": list(v) if isinstance(v, tuple) else v, "unit": u, "kind": kind}
                   for k, v, u, kind in rp],
        "table": table,
        "formulas": formulas,
        # exactly zero for every parameter set (orthogonality): the only constants emission may drop
        "structural_zeros": sorted(k for k, v in formulas.items() if v == "0.0"),
    }


# --- code fragments --------------------------------------------------------------------------------
def _scope_lines(section: dict, lang: str) -> list[str]:
    """Statements binding L, ra, ei, ih, mp, jp, grav, kv, zeta_i from the parameters ``p``."""
    names = {p["name"] for p in section["params"]}
    get = (lambda k: f"p[{k!r}]") if lang == "py" else (lambda k: f"p->{k}")
    decl = "" if lang == "py" else "const double "
    end = "" if lang == "py" else ";"
    lines = [f"{decl}length = {get('length')}{end}",
             f"{decl}ra = {get('density')} * {get('width')} * {get('height')}{end}",
             f"{decl}ei = {get('youngs_modulus')} * {get('second_moment')}{end}",
             f"{decl}ih = {get('hub_inertia')}{end}"]
    for name, var in (("payload_mass", "mp"), ("payload_inertia", "jp"), ("gravity", "grav"),
                      ("kelvin_voigt", "kv")):
        if name in names:
            lines.append(f"{decl}{var} = {get(name)}{end}")
    if "damping_ratios" in names:
        n = len(next(p for p in section["params"] if p["name"] == "damping_ratios")["default"])
        for i in range(n):
            z = f"p['damping_ratios'][{i}]" if lang == "py" else f"p->damping_ratios[{i}]"
            lines.append(f"{decl}zeta_{i + 1} = {z}{end}")
    return lines


def _used(formulas: dict) -> set[str]:
    text = " ".join(formulas.values())
    return set(re.findall(r"[A-Za-z_][A-Za-z0-9_]*", text))


def numpy_source(section: dict, n_modes: int) -> str:
    """Module-level code of the parametric NumPy module: ParameterError, validation, constants.

    Defines ``ParameterError``, ``resolve_params(params=None) -> dict`` (the one validation),
    ``constants(params=None) -> dict`` and the cached ``_consts(params)``.
    """
    lim = math.log(MAGNITUDE_LIMIT)
    formulas = section["formulas"]
    used = _used(formulas)
    scope = [ln for ln in _scope_lines(section, "py") if ln.split(" =")[0] in used]
    kinds = {p["name"]: p["kind"] for p in section["params"]}
    body = "\n".join(f"    {ln}" for ln in scope)
    consts = "\n".join(f"    {k} = {v.replace('sqrt(', 'np.sqrt(')}" for k, v in formulas.items())
    ret = ", ".join(f"{k!r}: {k}" for k in formulas)
    betas = tuple(section["table"][f"beta_{i}"] for i in range(1, n_modes + 1))
    return f'''
try:  # inside flmgen: its error hierarchy; standalone (numpy only): a ValueError of this module
    from flmgen.errors import ParameterError
except ImportError:  # pragma: no cover
    class ParameterError(ValueError):
        """An invalid run-time parameter (unknown key, wrong type, out of range)."""

#: kind of every run-time parameter: "positive" (> 0), "nonneg" (>= 0), "ratios" (N_MODES values >= 0)
PARAM_KINDS = {kinds!r}
_LOG_LIMIT = {lim!r}  # every parameter and derived magnitude within [1e-60, 1e60] (derive/spec/params.py)
_LOG_ETA_MAX = {math.log(ETA_MAX)!r}


def _value(key, value, kind):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError(f"parameter {{key!r}} must be a number, got {{value!r}}")
    value = float(value)
    if not np.isfinite(value):
        raise ParameterError(f"parameter {{key!r}} must be finite, got {{value!r}}")
    if kind == "positive" and value <= 0.0:
        raise ParameterError(f"parameter {{key!r}} must be positive, got {{value!r}}")
    if value < 0.0:
        raise ParameterError(f"parameter {{key!r}} must not be negative, got {{value!r}}")
    if value != 0.0 and abs(np.log(value)) > _LOG_LIMIT:
        raise ParameterError(f"parameter {{key!r}} = {{value:g}} is outside [1e-60, 1e+60]")
    return value


def resolve_params(params=None):
    """PARAMS overridden by *params* (a dict of PARAMS keys), validated: the one place that checks them.

    second_moment = None means height * width**3 / 12. Raises ParameterError naming the key.
    """
    if params is None:
        return dict(PARAMS)
    if not isinstance(params, dict):
        raise ParameterError(f"params must be a dict of parameters (keys of PARAMS), got {{type(params).__name__}}")
    for key in params:
        if key not in PARAMS:
            raise ParameterError(f"unknown parameter {{key!r}} (known: {{', '.join(sorted(PARAMS))}})")
    p = {{**PARAMS, **params}}
    if p["second_moment"] is None:
        p["second_moment"] = _value("height", p["height"], "positive") * _value("width", p["width"], "positive") ** 3 / 12.0
    for key, kind in PARAM_KINDS.items():
        if kind == "ratios":
            v = p[key]
            if isinstance(v, (str, bytes)) or not hasattr(v, "__len__") or len(v) != N_MODES:
                raise ParameterError(f"parameter {{key!r}} must be {{N_MODES}} numbers (one per mode), got {{v!r}}")
            p[key] = tuple(_value(key, z, "nonneg") for z in v)
        else:
            p[key] = _value(key, p[key], kind)
    log_l = np.log(p["length"])
    log_ra = np.log(p["density"]) + np.log(p["width"]) + np.log(p["height"])
    log_ei = np.log(p["youngs_modulus"]) + np.log(p["second_moment"])
    for what, v in (("rho*A", log_ra), ("rho*A*L^3", log_ra + 3 * log_l), ("E*I", log_ei),
                    ("E*I/L^3", log_ei - 3 * log_l), ("sqrt(E*I/(rho*A))/L^2", 0.5 * (log_ei - log_ra) - 2 * log_l)):
        if abs(v) > _LOG_LIMIT:
            raise ParameterError(f"parameters give {{what}} = {{np.exp(v):.3g}} outside [1e-60, 1e+60]")
    if np.log(p["hub_inertia"]) - (log_ra + 3 * log_l) > _LOG_ETA_MAX:
        raise ParameterError("parameter 'hub_inertia' exceeds 1e12 rho*A*L^3 (eta = I_H/(rho A L^3) too large)")
    return p


def _compute(p):
{body}
{consts}
    return {{{ret}}}


_DEFAULT_CONSTS = _compute(resolve_params())
#: (a copy of the last params dict given, its constants), replaced as one object (safe with threads)
_CACHE = [({{}}, _DEFAULT_CONSTS)]


def _consts(params):
    """Constants at *params* (None: PARAMS); the last dict's constants are cached."""
    if params is None:
        return _DEFAULT_CONSTS
    last, c = _CACHE[0]
    try:
        same = bool(last == params)
    except (TypeError, ValueError):  # e.g. arrays as values: no cache hit
        same = False
    if same:
        return c
    c = _compute(resolve_params(params))
    _CACHE[0] = (dict(params), c)
    return c


def constants(params=None):
    """The model constants (I_H, J_B, S_i, M_i_j, K_i_j, TIP_i, L, ...) at *params*, a new dict."""
    return dict(_consts(params))


#: beta_i L of the clamped-free shapes (dimensionless; the shape coefficients are too)
_BETA_L = {betas!r}


def _shapes_at(params):
    """(L, MODE_SHAPES) at *params*: beta_i = (beta_i L) / L, the same coefficients."""
    L = _consts(params)["L"]
    return L, tuple((bl / L, cs) for bl, (_, cs) in zip(_BETA_L, MODE_SHAPES))
'''


def c_types(section: dict, prefix: str, n_modes: int) -> str:
    """Header declarations: NAME_params, NAME_consts, statuses and the parameter functions."""
    up = prefix.upper()
    fields = []
    for p in section["params"]:
        if p["kind"] == "ratios":
            fields.append(f"    double {p['name']}[{n_modes}]; /* {p['unit']}, each >= 0 */")
        else:
            cond = "> 0" if p["kind"] == "positive" else ">= 0"
            fields.append(f"    double {p['name']}; /* {p['unit']}, {cond} */")
    consts = "\n".join(f"    double {k};" for k in section["formulas"])
    status = "\n".join(f"#define {up}_PARAMS_{name} {code} /* {text} */" for code, name, text in PARAM_STATUS)
    return f"""
/* PARAMETRIC MODEL: the physical parameters are run-time values. Build the constants once
 * with {prefix}_consts_init(&params, &consts) (it validates the parameters) and pass &consts
 * to every model function: the functions then cost what the fixed model's cost. */
typedef struct {prefix}_params {{
{chr(10).join(fields)}
}} {prefix}_params;

/* The model constants at one parameter set (see derive/parametric.py for the closed forms). */
typedef struct {prefix}_consts {{
{consts}
}} {prefix}_consts;

/* status of {prefix}_params_check / {prefix}_consts_init */
{status}

/* The derivation's parameters (the defaults). */
{prefix}_params {prefix}_params_default(void);
/* Validate (the limits of derive/spec/params.py); returns {up}_PARAMS_OK or the first failing status. */
int {prefix}_params_check(const {prefix}_params *p);
/* Validate p and write the constants into c (c untouched unless {up}_PARAMS_OK). */
int {prefix}_consts_init(const {prefix}_params *p, {prefix}_consts *c);
const char *{prefix}_params_status_name(int status);
"""


def c_definitions(section: dict, prefix: str, n_modes: int) -> str:
    """Source definitions of the parameter functions declared by :func:`c_types`."""
    up = prefix.upper()
    lim = math.log(MAGNITUDE_LIMIT)
    defaults = []
    checks_fin, checks_sign, checks_mag = [], [], []
    for p in section["params"]:
        name = p["name"]
        vals = [(f"{name}[{i}]", v) for i, v in enumerate(p["default"])] if p["kind"] == "ratios" \
            else [(name, p["default"])]
        for field, v in vals:
            defaults.append(f"    p.{field} = {float(v)!r};")
            checks_fin.append(f"!isfinite(p->{field})")
            bad = f"p->{field} <= 0.0" if p["kind"] == "positive" else f"p->{field} < 0.0"
            checks_sign.append(bad)
            checks_mag.append(f"sp_mag(p->{field})")
    formulas = section["formulas"]
    used = _used(formulas)
    scope = [ln for ln in _scope_lines(section, "c") if ln.split(" =")[0].split()[-1] in used]
    assigns = []
    for k, v in formulas.items():
        assigns.append(f"    const double {k} = {v};")
    stores = "\n".join(f"    c->{k} = {k};" for k in formulas)
    names = "\n".join(f"    case {code}: return \"{name}\";" for code, name, _ in PARAM_STATUS)

    def ors(items):
        return " ||\n        ".join(items)

    return f"""
/* ---- parameters (parametric model) ---------------------------------------- */
{prefix}_params {prefix}_params_default(void)
{{
    {prefix}_params p;
{chr(10).join(defaults)}
    return p;
}}

/* 1 if a nonzero |log v| exceeds log(1e60) */
static int sp_mag(double v)
{{
    return v != 0.0 && fabs(log(v)) > {lim!r};
}}

int {prefix}_params_check(const {prefix}_params *p)
{{
    double log_l, log_ra, log_ei;
    if (!p) return {up}_PARAMS_NULL;
    if ({ors(checks_fin)})
        return {up}_PARAMS_NONFINITE;
    if ({ors(checks_sign)})
        return {up}_PARAMS_NOT_POSITIVE;
    if ({ors(checks_mag)})
        return {up}_PARAMS_MAGNITUDE;
    log_l = log(p->length);
    log_ra = log(p->density) + log(p->width) + log(p->height);
    log_ei = log(p->youngs_modulus) + log(p->second_moment);
    if (fabs(log_ra) > {lim!r} || fabs(log_ra + 3.0 * log_l) > {lim!r} || fabs(log_ei) > {lim!r} ||
        fabs(log_ei - 3.0 * log_l) > {lim!r} || fabs(0.5 * (log_ei - log_ra) - 2.0 * log_l) > {lim!r})
        return {up}_PARAMS_DERIVED_MAGNITUDE;
    if (log(p->hub_inertia) - (log_ra + 3.0 * log_l) > {math.log(ETA_MAX)!r}) return {up}_PARAMS_ETA;
    return {up}_PARAMS_OK;
}}

int {prefix}_consts_init(const {prefix}_params *p, {prefix}_consts *c)
{{
    const int status = {prefix}_params_check(p);
    if (status != {up}_PARAMS_OK) return status;
    if (!c) return {up}_PARAMS_NULL;
    {{
{chr(10).join("    " + ln for ln in scope)}
{chr(10).join("    " + a for a in assigns)}
{chr(10).join("    " + s for s in stores.splitlines())}
    }}
    return {up}_PARAMS_OK;
}}

const char *{prefix}_params_status_name(int status)
{{
    switch (status) {{
{names}
    default: return "UNKNOWN";
    }}
}}
"""
