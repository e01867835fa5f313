"""Beam and hub parameters: the TOML file format and its validation, in one place.

The file (SI units) has two tables::

    [beam]
    length = 0.9              # m
    width = 0.0032            # m, section dimension in the plane of motion
    height = 0.019            # m
    youngs_modulus = 71e9     # Pa
    density = 2710.0          # kg/m^3
    second_moment = 5.253e-11 # m^4, optional; default height*width**3/12
    [hub]
    inertia = 5.8598e-4       # kg m^2

Optional tables (all absent: exactly the model of the plain file)::

    [payload]                 # rigid body fixed to the beam tip
    mass = 0.1                # kg (>= 0), a point mass at s = L
    inertia = 1e-4            # kg m^2 (>= 0) about the tip, turning with theta + v'(L)
    [damping]                 # on the modal rates only (never on theta_dot); at most one of:
    modal_ratios = [0.01, 0.01]   # zeta_i >= 0, exactly N entries: D_ii = 2 zeta_i sqrt(K_ii M_ii)
    kelvin_voigt = 1.5e-3     # s (>= 0): D = c K_dd
    [gravity]                 # hub axis horizontal, link in the vertical plane
    g = 9.81                  # m/s^2 (> 0); theta from the downward vertical (0 hangs)
    [options]
    foreshortening = true     # second-order axial shortening (stiffening); default false

Table 1 of the reference paper ships as the default (``flmgen/data/table1.toml``).
Every problem (unknown or missing key, a non-number, NaN/inf, a non-positive
value, a malformed file) raises :class:`flmgen.errors.ParameterError` naming it.

Limits
------
Hard limits (:class:`BeamParams` itself enforces them, so they also hold for
Python callers; a violation is a :class:`~flmgen.errors.ParameterError` naming
the key and the reason):

* every parameter, and the derived rho*A (kg/m), rho*A*L^3 (kg m^2), E*I
  (N m^2), E*I/L^3 (N/m) and the frequency scale sqrt(E*I/(rho*A))/L^2 (1/s),
  lies within [1e-60, 1e60] (:data:`MAGNITUDE_LIMIT`). The generated
  double-precision code multiplies a few of these together; within this box
  no product over- or underflows, outside it the model would be meaningless;
* eta = I_H / (rho*A*L^3) <= 1e12 (:data:`ETA_MAX`). Beyond it the hub acts
  as a clamp and the hub-beam frequency equation
  ``sin u cosh u - cos u sinh u + eta u^3 (1 + cos u cosh u) = 0`` has no root
  the 50-digit solver can resolve (it fails near eta = 1e30; 1e12 works for
  all 12 modes). Use a smaller hub inertia: at eta = 1e12 the model is
  already a clamped beam to 12 digits.

Soft limits, values that look like a unit mistake (:func:`unit_warnings`;
:func:`params_from_mapping` issues each as a :class:`ParameterWarning`, the
command line prints them as ``warning: ...`` and still derives):

* length above 50 m, or a section dimension above 1 m (millimetres?);
* a section dimension above a tenth of the length (not a slender beam:
  Euler-Bernoulli theory does not apply; not for a rigid chain link, which does not bend);
* E below 1e8 Pa (MPa or GPa?) or above 1.5e12 Pa (stiffer than diamond);
* density below 50 kg/m^3 (g/cm^3?) or above 3e4 kg/m^3 (denser than osmium);
* width above height, or a second moment above height*width^3/4, the most
  any section inside the width x height box can have about the bending axis
  (width and height swapped? width is the dimension in the plane of motion;
  exchanging them moves the frequencies by the factor width/height).
"""

from __future__ import annotations

import hashlib
import json
import math
import numbers
import tomllib
import warnings
from dataclasses import asdict, dataclass, fields
from importlib import resources
from pathlib import Path

from flmgen.errors import ParameterError

#: (table, key) -> (field name, required, unit)
_SCHEMA: dict[tuple[str, str], tuple[str, bool, str]] = {
    ("beam", "length"): ("length", True, "m"),
    ("beam", "width"): ("width", True, "m"),
    ("beam", "height"): ("height", True, "m"),
    ("beam", "youngs_modulus"): ("youngs_modulus", True, "Pa"),
    ("beam", "density"): ("density", True, "kg/m^3"),
    ("beam", "second_moment"): ("second_moment", False, "m^4"),
    ("hub", "inertia"): ("hub_inertia", True, "kg m^2"),
}

#: optional tables: (table, key) -> (field name, unit, kind); kind "nonneg", "positive", "ratios", "bool"
_OPTIONAL: dict[tuple[str, str], tuple[str, str, str]] = {
    ("payload", "mass"): ("payload_mass", "kg", "nonneg"),
    ("payload", "inertia"): ("payload_inertia", "kg m^2", "nonneg"),
    ("damping", "modal_ratios"): ("damping_ratios", "1", "ratios"),
    ("damping", "kelvin_voigt"): ("kelvin_voigt", "s", "nonneg"),
    ("gravity", "g"): ("gravity", "m/s^2", "positive"),
    ("options", "foreshortening"): ("foreshortening", "", "bool"),
}

UNITS: dict[str, str] = {field: unit for field, _, unit in _SCHEMA.values()}
#: units of the optional fields (reported only when present)
OPTIONAL_UNITS: dict[str, str] = {field: unit for field, unit, _ in _OPTIONAL.values()}
#: field name -> the key that names it in the TOML file (and in messages)
KEYS: dict[str, str] = {field: f"{table}.{key}" for (table, key), (field, _, _) in _SCHEMA.items()}
KEYS.update({field: f"{table}.{key}" for (table, key), (field, _, _) in _OPTIONAL.items()})
_OPTIONAL_KIND: dict[str, str] = {field: kind for field, _, kind in _OPTIONAL.values()}

#: every parameter and the derived magnitudes must lie within [1/LIMIT, LIMIT] (SI)
MAGNITUDE_LIMIT = 1e60
#: largest accepted eta = I_H / (rho A L^3)
ETA_MAX = 1e12


class ParameterWarning(UserWarning):
    """A parameter value that looks like a unit mistake (the derivation still runs)."""


@dataclass(frozen=True)
class BeamParams:
    """Physical parameters of the hub-beam system (SI units, all positive).

    Attributes
    ----------
    length : float
        Beam length L (m).
    width : float
        Section dimension in the plane of motion (m).
    height : float
        Section dimension out of the plane (m).
    youngs_modulus : float
        E (Pa).
    density : float
        Volume mass density rho (kg/m^3).
    second_moment : float
        Area moment I about the bending axis (m^4).
    hub_inertia : float
        Hub inertia I_H (kg m^2).
    payload_mass, payload_inertia : float or None
        Tip payload mass m_p (kg) and its inertia J_p about the tip (kg m^2); None when absent.
    damping_ratios : tuple of float or None
        Modal damping ratios zeta_i (one per assumed mode), or None.
    kelvin_voigt : float or None
        Kelvin-Voigt retardation time c (s): D = c K_dd; None when absent.
    gravity : float or None
        Gravitational acceleration g (m/s^2) in the plane of motion; None: horizontal plane.
    foreshortening : bool
        Second-order axial shortening in the kinematics (default False).
    """

    length: float
    width: float
    height: float
    youngs_modulus: float
    density: float
    second_moment: float
    hub_inertia: float
    payload_mass: float | None = None
    payload_inertia: float | None = None
    damping_ratios: tuple[float, ...] | None = None
    kelvin_voigt: float | None = None
    gravity: float | None = None
    foreshortening: bool = False

    def __post_init__(self) -> None:
        for f in fields(self):
            kind = _OPTIONAL_KIND.get(f.name)
            value = getattr(self, f.name)
            if kind is None:
                object.__setattr__(self, f.name, _number(KEYS[f.name], value))
            elif kind == "bool":
                if not isinstance(value, bool):
                    raise ParameterError(f"parameter '{KEYS[f.name]}' must be true or false, got {value!r}")
            elif value is not None:
                object.__setattr__(self, f.name, _optional_value(KEYS[f.name], value, kind))
        if self.damping_ratios is not None and self.kelvin_voigt is not None:
            raise ParameterError("parameters 'damping.modal_ratios' and 'damping.kelvin_voigt' exclude each "
                                 "other: give at most one kind of damping")
        _check_limits(self)

    @property
    def features(self) -> dict:
        """Which optional physics is on: payload_mass, payload_inertia, damping, gravity, foreshortening."""
        damping = "modal" if self.damping_ratios is not None else (
            "kelvin_voigt" if self.kelvin_voigt is not None else None)
        return {"payload_mass": self.payload_mass is not None,
                "payload_inertia": self.payload_inertia is not None,
                "damping": damping, "gravity": self.gravity is not None,
                "foreshortening": bool(self.foreshortening)}

    @property
    def eta(self) -> float:
        """Hub-to-beam inertia ratio eta = I_H / (rho A L^3) (dimensionless)."""
        return math.exp(_log(self.hub_inertia) - _log_rho_a_l3(self))

    @property
    def rho_a(self) -> float:
        """Mass per unit length rho*A (kg/m)."""
        return self.density * self.width * self.height

    @property
    def ei(self) -> float:
        """Flexural rigidity E*I (N m^2)."""
        return self.youngs_modulus * self.second_moment

    def as_dict(self) -> dict[str, float]:
        """The parameters as a plain dict (SI); optional ones only when present (a list for the ratios)."""
        out = {}
        for k, v in asdict(self).items():
            if k in _OPTIONAL_KIND and (v is None or v is False):
                continue
            out[k] = list(v) if isinstance(v, tuple) else v
        return out

    def units(self) -> dict[str, str]:
        """Unit of every entry of :meth:`as_dict`."""
        return {k: UNITS.get(k, OPTIONAL_UNITS.get(k, "")) for k in self.as_dict()}

    def digest(self) -> str:
        """SHA-256 of the canonical JSON of the parameters (exact float reprs)."""
        text = json.dumps(self.as_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()


def _number(key: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(f"parameter '{key}' must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"parameter '{key}' must be finite, got {value!r}")
    if value <= 0.0:
        raise ParameterError(f"parameter '{key}' must be positive, got {value!r}")
    return value


def _optional_value(key: str, value: object, kind: str):
    if kind == "ratios":
        if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
            raise ParameterError(f"parameter '{key}' must be a list of numbers, got {value!r}")
        items = list(value)
        if not items:
            raise ParameterError(f"parameter '{key}' must not be empty")
        return tuple(_optional_value(key, v, "nonneg") for v in items)
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(f"parameter '{key}' must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"parameter '{key}' must be finite, got {value!r}")
    if kind == "positive" and value <= 0.0:
        raise ParameterError(f"parameter '{key}' must be positive, got {value!r}")
    if value < 0.0:
        raise ParameterError(f"parameter '{key}' must not be negative, got {value!r}")
    if value != 0.0 and abs(_log(value)) > math.log(MAGNITUDE_LIMIT):
        raise ParameterError(f"parameter '{key}' = {value:g} is outside [{1 / MAGNITUDE_LIMIT:g}, "
                             f"{MAGNITUDE_LIMIT:g}]")
    return value


def _log(value: float) -> float:
    return math.log(value)


def _log_rho_a_l3(p: BeamParams) -> float:
    return _log(p.density) + _log(p.width) + _log(p.height) + 3 * _log(p.length)


def _check_limits(p: BeamParams) -> None:
    """The hard limits of the module docstring (in logarithms: nothing here overflows)."""
    lim = math.log(MAGNITUDE_LIMIT)
    for f in fields(p):
        if f.name in _OPTIONAL_KIND:
            continue
        value = getattr(p, f.name)
        if abs(_log(value)) > lim:
            raise ParameterError(
                f"parameter '{KEYS[f.name]}' = {value:g} {UNITS[f.name]} is outside [{1 / MAGNITUDE_LIMIT:g}, "
                f"{MAGNITUDE_LIMIT:g}]: no physical beam has it, and the derived model would over- or underflow "
                "double precision")
    log_l, log_ra = _log(p.length), _log(p.density) + _log(p.width) + _log(p.height)
    log_ei = _log(p.youngs_modulus) + _log(p.second_moment)
    derived = [
        ("rho*A", "kg/m", log_ra),
        ("rho*A*L^3", "kg m^2", log_ra + 3 * log_l),
        ("E*I", "N m^2", log_ei),
        ("E*I/L^3", "N/m", log_ei - 3 * log_l),
        ("the frequency scale sqrt(E*I/(rho*A))/L^2", "1/s", 0.5 * (log_ei - log_ra) - 2 * log_l),
    ]
    for what, unit, log_value in derived:
        if abs(log_value) > lim:
            raise ParameterError(
                f"parameters give {what} = {_fmt_log(log_value)} {unit}, outside [{1 / MAGNITUDE_LIMIT:g}, "
                f"{MAGNITUDE_LIMIT:g}]: the double-precision model would over- or underflow "
                f"(check the units of {_keys_of(what)})")
    log_eta = _log(p.hub_inertia) - (log_ra + 3 * log_l)
    if log_eta > math.log(ETA_MAX):
        raise ParameterError(
            f"parameter 'hub.inertia' = {p.hub_inertia:g} kg m^2 is {_fmt_log(log_eta)} times the beam's "
            f"rho*A*L^3 (at most {ETA_MAX:g}): the hub acts as a clamp and the hub-beam frequency equation "
            "cannot be solved; use a smaller hub inertia (at 1e12 the model is already a clamped beam)")


def _fmt_log(log_value: float) -> str:
    exponent = log_value / math.log(10.0)
    e = math.floor(exponent)
    return f"{10 ** (exponent - e):.3g}e{e:+d}"


def _keys_of(what: str) -> str:
    keys = ["beam.length"]
    if "rho" in what:
        keys += ["beam.density", "beam.width", "beam.height"]
    if "E*I" in what:
        keys += ["beam.youngs_modulus", "beam.second_moment"]
    return ", ".join(dict.fromkeys(keys))


def unit_warnings(p: BeamParams, bending: bool = True) -> list[str]:
    """Messages for values that look like unit mistakes (soft limits of the module docstring).

    Parameters
    ----------
    p : BeamParams
    bending : bool
        Whether the beam bends (False for a rigid link, ``modes = 0``: without bending the
        Euler-Bernoulli slenderness warning does not apply; the unit-mistake warnings still do).

    Returns
    -------
    list of str
        One message per suspicious value.
    """
    out = []
    if p.length > 50.0:
        out.append(f"'beam.length' = {p.length:g} m is longer than 50 m: is it in mm? (flmgen uses metres)")
    for key, value in (("beam.width", p.width), ("beam.height", p.height)):
        if value > 1.0:
            out.append(f"'{key}' = {value:g} m is above 1 m: is it in mm? (flmgen uses metres)")
        elif bending and value > p.length / 10:
            out.append(f"'{key}' = {value:g} m is more than a tenth of the length {p.length:g} m: "
                       "not a slender beam, Euler-Bernoulli theory does not apply")
    if p.youngs_modulus < 1e8:
        out.append(f"'beam.youngs_modulus' = {p.youngs_modulus:g} Pa is below 1e8 Pa: is it in MPa or GPa? "
                   "(flmgen uses Pa; aluminium is 71e9)")
    elif p.youngs_modulus > 1.5e12:
        out.append(f"'beam.youngs_modulus' = {p.youngs_modulus:g} Pa is stiffer than diamond (1.2e12 Pa)")
    if p.density < 50.0:
        out.append(f"'beam.density' = {p.density:g} kg/m^3 is below 50: is it in g/cm^3? "
                   "(flmgen uses kg/m^3; aluminium is 2710)")
    elif p.density > 3e4:
        out.append(f"'beam.density' = {p.density:g} kg/m^3 is denser than any element (osmium 2.26e4)")
    if p.second_moment > p.height * p.width**3 / 4:
        out.append(f"'beam.second_moment' = {p.second_moment:g} m^4 exceeds height*width^3/4 = "
                   f"{p.height * p.width**3 / 4:g} m^4, the most any section inside width x height can have: "
                   "are width and height swapped? (width is the dimension in the plane of motion)")
    elif p.width > p.height:
        out.append(f"'beam.width' = {p.width:g} m exceeds 'beam.height' = {p.height:g} m: the beam is stiffer "
                   "in the plane of motion than out of it; are width and height swapped? (width is the "
                   "dimension in the plane of motion)")
    return out


def params_from_mapping(data: dict, source: str = "parameters", n_modes: int | None = None) -> BeamParams:
    """Validate a parsed parameter mapping (the TOML structure) into :class:`BeamParams`.

    Parameters
    ----------
    data : dict
        ``{"beam": {...}, "hub": {...}}`` as read from TOML.
    source : str
        Name used in error messages (usually the file name); every message starts with it.
    n_modes : int, optional
        The model's mode count, when known: the keys that depend on it are checked too
        (:func:`check_mode_count`).

    Raises
    ------
    ParameterError
        On any unknown, missing, non-numeric, non-finite or non-positive entry,
        or values outside the hard limits of the module docstring.

    Warns
    -----
    ParameterWarning
        For each value that looks like a unit mistake (:func:`unit_warnings`).
    """
    if not isinstance(data, dict):
        raise ParameterError(f"{source}: expected tables [beam] and [hub]")
    tables = {t for t, _ in _SCHEMA}
    optional_tables = {t for t, _ in _OPTIONAL}
    for table in data:
        if table not in tables | optional_tables:
            raise ParameterError(
                f"{source}: unknown table [{table}] (expected {', '.join(sorted(tables | optional_tables))})"
            )
    values: dict[str, float] = {}
    for table in sorted(tables):
        section = data.get(table)
        if section is None:
            raise ParameterError(f"{source}: missing table [{table}]")
        if not isinstance(section, dict):
            raise ParameterError(f"{source}: [{table}] must be a table")
        known = {k for t, k in _SCHEMA if t == table}
        for key in section:
            if key not in known:
                raise ParameterError(
                    f"{source}: unknown parameter '{table}.{key}' "
                    f"(known: {', '.join(sorted(known))})"
                )
        for key in sorted(known):
            field, required, _ = _SCHEMA[(table, key)]
            if key in section:
                try:
                    values[field] = _number(f"{table}.{key}", section[key])
                except ParameterError as exc:
                    raise ParameterError(f"{source}: {exc}") from None
            elif required:
                raise ParameterError(f"{source}: missing parameter '{table}.{key}'")
    if "second_moment" not in values:
        values["second_moment"] = values["height"] * values["width"] ** 3 / 12.0
    for table in sorted(optional_tables):
        if table not in data:
            continue
        section = data[table]
        if not isinstance(section, dict):
            raise ParameterError(f"{source}: [{table}] must be a table")
        known = {k for t, k in _OPTIONAL if t == table}
        for key in section:
            if key not in known:
                raise ParameterError(
                    f"{source}: unknown parameter '{table}.{key}' (known: {', '.join(sorted(known))})")
        if table == "gravity" and "g" not in section:
            raise ParameterError(f"{source}: missing parameter 'gravity.g'")
        for key, value in section.items():
            field, _, kind = _OPTIONAL[(table, key)]
            try:
                values[field] = (value if kind == "bool" else _optional_value(f"{table}.{key}", value, kind))
            except ParameterError as exc:
                raise ParameterError(f"{source}: {exc}") from None
            if kind == "bool" and not isinstance(value, bool):
                raise ParameterError(f"{source}: parameter '{table}.{key}' must be true or false, got {value!r}")
    try:
        params = BeamParams(**values)
        if n_modes is not None:
            check_mode_count(params, n_modes)
    except ParameterError as exc:
        raise ParameterError(f"{source}: {exc}") from None
    for message in unit_warnings(params):
        warnings.warn(f"{source}: {message}", ParameterWarning, stacklevel=2)
    return params


def check_mode_count(params: BeamParams, n_modes: int) -> None:
    """Check the keys whose size depends on the mode count: ``damping.modal_ratios`` has one ratio per mode.

    Raises
    ------
    ParameterError
        Naming the key, its number of entries and the mode count.
    """
    if params.damping_ratios is not None and len(params.damping_ratios) != n_modes:
        raise ParameterError(f"parameter 'damping.modal_ratios' has {len(params.damping_ratios)} entries, "
                             f"the model has {n_modes} mode(s): give exactly one ratio per mode")


def default_params_text() -> str:
    """The TOML text of the default beam (the paper's Table 1)."""
    return resources.files("flmgen.data").joinpath("table1.toml").read_text()


def load_params(path: str | Path | None = None, n_modes: int | None = None):
    """Read and validate a parameter file; ``None`` gives the paper's Table 1.

    Parameters
    ----------
    path : str, Path or None
        The TOML file.
    n_modes : int, optional
        The derivation's mode count (for a chain, the default of the links without ``modes``):
        when given, the keys whose size depends on it are checked here, with the file's name
        (``damping.modal_ratios``, ``link[i].modal_ratios``), and a chain's links get their modes.

    Returns
    -------
    BeamParams or ChainParams
        A :class:`flmgen.derive.spec.chain_params.ChainParams` when the file lists ``[[link]]`` tables.

    Raises
    ------
    ParameterError
        If the file is missing, unreadable, not valid TOML, or fails validation; the message
        starts with the file's name.
    """
    if path is None:
        text, source = default_params_text(), "Table 1 defaults"
    else:
        p = Path(path)
        try:
            text = p.read_text()
        except FileNotFoundError:
            raise ParameterError(f"{p}: parameter file not found") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ParameterError(f"{p}: cannot read the parameter file ({exc})") from None
        source = str(p)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{source}: malformed TOML: {exc}") from None
    from flmgen.derive.spec.chain_params import chain_from_mapping, is_chain_mapping

    if is_chain_mapping(data):  # [[link]]: a serial chain (flmgen.derive.spec.chain_params)
        return chain_from_mapping(data, source, n_modes)
    return params_from_mapping(data, source, n_modes)
