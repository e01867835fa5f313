"""The limits of an arm's parameters: hard limits (errors) and unit-mistake warnings, in one place.

Every check names the key as the file writes it: the functions take *name*, a function from a
field of :data:`flmgen.derive.spec.schema.SCHEMA` to its key (``beam.length``, ``link[2].length``,
... see :func:`flmgen.derive.spec.schema.key_name`).

Hard limits
-----------
A violation is a :class:`~flmgen.errors.ParameterError` naming the key and the reason; the arm
dataclasses enforce them on construction, so they also hold for Python callers.

* each value is of the kind its schema entry gives (:data:`flmgen.derive.spec.schema.LIMITS`):
  a finite number, > 0 or >= 0; a list of ratios; an integer mode count 0..:data:`MAX_LINK_MODES`;
  a flag; a mode family of :data:`SHAPE_FAMILIES`;
* every value other than 0, and per link the derived rho*A (kg/m), rho*A*L^3 (kg m^2), E*I (N m^2),
  E*I/L^3 (N/m) and the frequency scale sqrt(E*I/(rho*A))/L^2 (1/s), lies within [1e-60, 1e60]
  (:data:`MAGNITUDE_LIMIT`). The generated double-precision code multiplies a few of these
  together; within this box no product over- or underflows, outside it the model would be
  meaningless;
* eta = J_h / (rho*A*L^3) <= 1e12 per link (:data:`ETA_MAX`). Beyond it the hub acts as a clamp
  and the hub-beam frequency equation
  ``sin u cosh u - cos u sinh u + eta u^3 (1 + cos u cosh u) = 0`` has no root the 50-digit
  solver can resolve (it fails near eta = 1e30; 1e12 works for all 12 modes). At eta = 1e12 the
  model is already a clamped beam to 12 digits;
* a link has modal ratios or a Kelvin-Voigt time, not both; one ratio per mode; no Kelvin-Voigt
  time on a rigid link (``modes = 0``);
* a motor has a torque constant, a back-emf constant and a resistance, all three (the gear ratio
  needs them); a Coulomb smoothing needs a Coulomb friction; an elastic joint (a stiffness) needs a
  rotor inertia, and a joint damping or rotor inertia needs a stiffness;
* an arm has 1..:data:`MAX_LINKS` links; link 1 has no joint mass (joint 1 is fixed to the ground); a
  locked joint has its angle, an unlocked one none (any joint may be locked: joint 1 clamps the arm at
  its base, and with every joint locked the model has no input);
* a payload offset is two numbers and needs a payload mass.

Soft limits
-----------
Values that look like a unit mistake (:func:`unit_warnings`; the parser issues each as a
:class:`ParameterWarning`, the command line prints them as ``warning: ...`` and still derives):

* length above 50 m, or a section dimension above 1 m (millimetres?);
* a section dimension above a tenth of the length (not a slender beam: Euler-Bernoulli theory
  does not apply; not for a rigid link, which does not bend);
* E below 1e8 Pa (MPa or GPa?) or above 1.5e12 Pa (stiffer than diamond);
* density below 50 kg/m^3 (g/cm^3?) or above 3e4 kg/m^3 (denser than osmium);
* width above height, or a second moment above height*width^3/4, the most any section inside the
  width x height box can have about the bending axis (width and height swapped? width is the
  dimension in the plane of motion; exchanging them moves the frequencies by the factor width/height).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping

from flmgen.derive.spec.schema import ARM_FIELDS, BY_FIELD, LINK_FIELDS
from flmgen.errors import ParameterError

#: every parameter and the derived magnitudes must lie within [1/LIMIT, LIMIT] (SI)
MAGNITUDE_LIMIT = 1e60
#: largest accepted eta = J_h / (rho A L^3)
ETA_MAX = 1e12
#: most links of an arm
MAX_LINKS = 6
#: most modes of one link
MAX_LINK_MODES = 12
#: the assumed-mode families (flmgen.derive.modes.shapes): a link's ``shapes`` key and ``--shapes``
SHAPE_FAMILIES = ("clamped-free", "hub-exact", "clamped-loaded")

#: a field of the schema -> its key as written in the file (and in messages)
Name = Callable[[str], str]


class ParameterWarning(UserWarning):
    """A parameter value that looks like a unit mistake (the derivation still runs)."""


def _box(key: str, value: float, unit: str) -> None:
    if value != 0.0 and abs(math.log(value)) > math.log(MAGNITUDE_LIMIT):
        unit = f" {unit}" if unit else ""
        raise ParameterError(
            f"parameter '{key}' = {value:g}{unit} is outside [{1 / MAGNITUDE_LIMIT:g}, {MAGNITUDE_LIMIT:g}]: "
            "no physical arm has it, and the derived model would over- or underflow double precision")


def _number(key: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(f"parameter '{key}' must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"parameter '{key}' must be finite, got {value!r}")
    return value


def check_value(key: str, value: object, limit: str, unit: str = ""):
    """One value checked against its kind of limit.

    Parameters
    ----------
    key : str
        The key as written (named in the message).
    value : object
        The value as read.
    limit : {"positive", "nonneg", "ratios", "modes", "bool", "shapes", "offset", "real"}
        The kind (:data:`flmgen.derive.spec.schema.LIMITS`).
    unit : str
        Its unit, for the message.

    Returns
    -------
    float, tuple of float, int, bool or str
        The value in canonical form (a float, a tuple of floats, an int, a bool, a family name).

    Raises
    ------
    ParameterError
        Naming *key* and what is wrong.
    """
    if limit == "bool":
        if not isinstance(value, bool):
            raise ParameterError(f"parameter '{key}' must be true or false, got {value!r}")
        return value
    if limit == "shapes":
        if not isinstance(value, str) or value not in SHAPE_FAMILIES:
            raise ParameterError(f"parameter '{key}' must be one of {', '.join(SHAPE_FAMILIES)}, got {value!r}")
        return value
    if limit == "modes":
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise ParameterError(f"parameter '{key}' must be an integer, got {value!r}")
        if not 0 <= int(value) <= MAX_LINK_MODES:
            raise ParameterError(f"parameter '{key}' must be between 0 and {MAX_LINK_MODES}, got {value}")
        return int(value)
    if limit == "offset":
        if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__iter__"):
            raise ParameterError(f"parameter '{key}' must be a list of two numbers [a, b], got {value!r}")
        items = list(value)
        if len(items) != 2:
            raise ParameterError(f"parameter '{key}' must have two entries [a, b], got {len(items)}")
        out = tuple(_number(key, v) for v in items)
        for v in out:
            _box(key, abs(v), unit)
        return out
    if limit == "real":
        number = _number(key, value)
        _box(key, abs(number), unit)
        return number
    if limit == "ratios":
        if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__iter__"):
            raise ParameterError(f"parameter '{key}' must be a list of numbers, got {value!r}")
        items = list(value)
        if not items:
            raise ParameterError(f"parameter '{key}' must not be empty")
        return tuple(check_value(key, v, "nonneg", unit) for v in items)
    number = _number(key, value)
    if limit == "positive" and number <= 0.0:
        raise ParameterError(f"parameter '{key}' must be positive, got {value!r}")
    if number < 0.0:
        raise ParameterError(f"parameter '{key}' must not be negative, got {value!r}")
    _box(key, number, unit)
    return number


def check_ratio_count(key: str, ratios: tuple | None, modes: int | None) -> None:
    """One modal damping ratio per mode of the link (nothing to check while *modes* is unknown).

    Raises
    ------
    ParameterError
        Naming *key*, its number of entries and the mode count.
    """
    if ratios is not None and modes is not None and len(ratios) != modes:
        raise ParameterError(f"parameter '{key}' has {len(ratios)} entries, the link has {modes} mode(s): "
                             "give exactly one ratio per mode")


def check_link(values: Mapping[str, object], name: Name) -> dict:
    """The values of one link, checked against every hard limit and returned in canonical form.

    Parameters
    ----------
    values : mapping
        Field of :data:`flmgen.derive.spec.schema.LINK_FIELDS` -> value; an optional field may be
        absent or None (absent: none, or the derivation's default mode count).
    name : callable
        Field -> the key as written, for the messages.

    Returns
    -------
    dict
        Every link field, floats as float, ``modal_ratios`` a tuple, ``modes`` an int (or None).

    Raises
    ------
    ParameterError
        The first violated limit, naming the key.
    """
    out: dict = {}
    for field in LINK_FIELDS:
        key, value = BY_FIELD[field], values.get(field)
        if value is None and key.default is not None and field != "second_moment":
            out[field] = None
        else:
            out[field] = check_value(name(field), value, key.limit, key.unit)
    if out["modal_ratios"] is not None and out["kelvin_voigt"] is not None:
        raise ParameterError(f"parameters '{name('modal_ratios')}' and '{name('kelvin_voigt')}' exclude each "
                             "other: give at most one kind of damping")
    check_ratio_count(name("modal_ratios"), out["modal_ratios"], out["modes"])
    if out["locked"] and out["angle"] is None:
        raise ParameterError(f"parameter '{name('locked')}' needs '{name('angle')}': the angle (rad) the joint is "
                             "held at")
    if out["angle"] is not None and not out["locked"]:
        raise ParameterError(f"parameter '{name('angle')}' is given for a joint that is not locked: add "
                             f"'{name('locked')} = true', or remove it")
    if out["kelvin_voigt"] is not None and out["modes"] == 0:
        raise ParameterError(f"parameter '{name('kelvin_voigt')}' is given for a rigid link (modes = 0), which "
                             "does not bend: remove it, or give the link modes")
    _check_drive(out, name)
    _check_derived(out, name)
    return out


#: the motor's keys that must be given together, and the one with a default
MOTOR_FIELDS = ("torque_constant", "back_emf", "resistance")


def _check_drive(link: Mapping[str, object], name: Name) -> None:
    """The drive's keys that belong together: the motor's three constants (the gear ratio needs
    them), the Coulomb smoothing only with a Coulomb friction."""
    given = [f for f in MOTOR_FIELDS if link[f] is not None]
    if given and len(given) < len(MOTOR_FIELDS) or (link["gear_ratio"] is not None and not given):
        missing = [f for f in MOTOR_FIELDS if link[f] is None]
        raise ParameterError(f"parameter '{name(missing[0])}' is missing: a motor needs "
                             f"{', '.join(name(f) for f in MOTOR_FIELDS)} (and optionally '{name('gear_ratio')}')")
    for field in ("joint_damping", "rotor_inertia"):
        if link[field] is not None and link["joint_stiffness"] is None:
            raise ParameterError(f"parameter '{name(field)}' is given without '{name('joint_stiffness')}': an "
                                 "elastic joint needs its stiffness (a rigid joint's rotor is part of hub_inertia)")
    if link["joint_stiffness"] is not None and link["rotor_inertia"] is None:
        raise ParameterError(f"parameter '{name('rotor_inertia')}' is missing: an elastic joint "
                             f"('{name('joint_stiffness')}') needs the rotor's inertia (kg m^2, > 0)")
    if link["coulomb_smoothing"] is not None and link["coulomb_friction"] is None:
        raise ParameterError(f"parameter '{name('coulomb_smoothing')}' is given without "
                             f"'{name('coulomb_friction')}': remove it, or give the Coulomb friction")


def _check_derived(link: Mapping[str, float], name: Name) -> None:
    """The derived magnitudes and eta of the module docstring (in logarithms: nothing here overflows)."""
    lim = math.log(MAGNITUDE_LIMIT)
    log = {f: math.log(link[f]) for f in ("length", "width", "height", "youngs_modulus", "density",
                                          "second_moment", "hub_inertia")}
    log_l, log_ra = log["length"], log["density"] + log["width"] + log["height"]
    log_ei = log["youngs_modulus"] + log["second_moment"]
    derived = [
        ("rho*A", "kg/m", log_ra, ("density", "width", "height")),
        ("rho*A*L^3", "kg m^2", log_ra + 3 * log_l, ("length", "density", "width", "height")),
        ("E*I", "N m^2", log_ei, ("youngs_modulus", "second_moment")),
        ("E*I/L^3", "N/m", log_ei - 3 * log_l, ("length", "youngs_modulus", "second_moment")),
        ("the frequency scale sqrt(E*I/(rho*A))/L^2", "1/s", 0.5 * (log_ei - log_ra) - 2 * log_l,
         ("length", "density", "width", "height", "youngs_modulus", "second_moment")),
    ]
    for what, unit, log_value, fields in derived:
        if abs(log_value) > lim:
            raise ParameterError(
                f"parameters give {what} = {_fmt_log(log_value)} {unit}, outside [{1 / MAGNITUDE_LIMIT:g}, "
                f"{MAGNITUDE_LIMIT:g}]: the double-precision model would over- or underflow "
                f"(check the units of {', '.join(name(f) for f in fields)})")
    log_eta = log["hub_inertia"] - (log_ra + 3 * log_l)
    if log_eta > math.log(ETA_MAX):
        raise ParameterError(
            f"parameter '{name('hub_inertia')}' = {link['hub_inertia']:g} kg m^2 is {_fmt_log(log_eta)} times the "
            f"link's rho*A*L^3 (at most {ETA_MAX:g}): the hub acts as a clamp and the hub-beam frequency equation "
            "cannot be solved; use a smaller hub inertia (at 1e12 the model is already a clamped beam)")


def _fmt_log(log_value: float) -> str:
    exponent = log_value / math.log(10.0)
    e = math.floor(exponent)
    return f"{10 ** (exponent - e):.3g}e{e:+d}"


def check_arm(values: Mapping[str, object], joint_masses: tuple, name: Name) -> dict:
    """The arm-scope values (payload, gravity, foreshortening) and the limits on the links as a whole.

    Parameters
    ----------
    values : mapping
        Field of :data:`flmgen.derive.spec.schema.ARM_FIELDS` -> value (None or absent: none;
        ``foreshortening`` a bool).
    joint_masses : tuple
        Each link's joint mass (kg, or None), in order: gives the number of links.
    name : callable
        Field -> the key as written (link-scope keys name link 1).

    Returns
    -------
    dict
        The arm-scope fields in canonical form.

    Raises
    ------
    ParameterError
        No link, more than :data:`MAX_LINKS`, a joint mass on link 1, or an invalid value.
    """
    if not joint_masses:
        raise ParameterError("an arm needs at least one link ([[link]] table)")
    if len(joint_masses) > MAX_LINKS:
        raise ParameterError(f"an arm has at most {MAX_LINKS} links, got {len(joint_masses)}")
    if joint_masses[0] is not None:
        raise ParameterError(f"parameter '{name('joint_mass')}' is not allowed: joint 1 is fixed to the ground "
                             "(a joint mass belongs to links 2..n, carried at the previous tip)")
    out: dict = {}
    for field in ARM_FIELDS:
        key, value = BY_FIELD[field], values.get(field)
        out[field] = None if value is None and key.limit != "bool" else check_value(
            name(field), value, key.limit, key.unit)
    if out.get("payload_offset") is not None and out.get("payload_mass") is None:
        raise ParameterError(f"parameter '{name('payload_offset')}' needs '{name('payload_mass')}': it places the "
                             "payload's centre of mass")
    return out


def unit_warnings(link: Mapping[str, float], name: Name, bending: bool = True) -> list[str]:
    """Messages for values of one link that look like unit mistakes (soft limits of the module docstring).

    Parameters
    ----------
    link : mapping
        The link's validated values (:func:`check_link`).
    name : callable
        Field -> the key as written.
    bending : bool
        Whether the link bends (False for a rigid link, ``modes = 0``: without bending the
        Euler-Bernoulli slenderness warning does not apply; the unit-mistake warnings still do).

    Returns
    -------
    list of str
        One message per suspicious value.
    """
    length, width, height = link["length"], link["width"], link["height"]
    e, rho, second = link["youngs_modulus"], link["density"], link["second_moment"]
    out = []
    if length > 50.0:
        out.append(f"'{name('length')}' = {length:g} m is longer than 50 m: is it in mm? (flmgen uses metres)")
    for field, value in (("width", width), ("height", height)):
        if value > 1.0:
            out.append(f"'{name(field)}' = {value:g} m is above 1 m: is it in mm? (flmgen uses metres)")
        elif bending and value > length / 10:
            out.append(f"'{name(field)}' = {value:g} m is more than a tenth of the length {length:g} m: "
                       "not a slender beam, Euler-Bernoulli theory does not apply")
    if e < 1e8:
        out.append(f"'{name('youngs_modulus')}' = {e:g} Pa is below 1e8 Pa: is it in MPa or GPa? "
                   "(flmgen uses Pa; aluminium is 71e9)")
    elif e > 1.5e12:
        out.append(f"'{name('youngs_modulus')}' = {e:g} Pa is stiffer than diamond (1.2e12 Pa)")
    if rho < 50.0:
        out.append(f"'{name('density')}' = {rho:g} kg/m^3 is below 50: is it in g/cm^3? "
                   "(flmgen uses kg/m^3; aluminium is 2710)")
    elif rho > 3e4:
        out.append(f"'{name('density')}' = {rho:g} kg/m^3 is denser than any element (osmium 2.26e4)")
    if second > height * width**3 / 4:
        out.append(f"'{name('second_moment')}' = {second:g} m^4 exceeds height*width^3/4 = "
                   f"{height * width**3 / 4:g} m^4, the most any section inside width x height can have: "
                   "are width and height swapped? (width is the dimension in the plane of motion)")
    elif width > height:
        out.append(f"'{name('width')}' = {width:g} m exceeds '{name('height')}' = {height:g} m: the beam is stiffer "
                   "in the plane of motion than out of it; are width and height swapped? (width is the "
                   "dimension in the plane of motion)")
    return out
