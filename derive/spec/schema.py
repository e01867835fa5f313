"""The parameter schema: every key of both file forms, with its unit, limit, default and meaning.

An arm is written in one of two forms (SI units throughout):

* the ``[beam]`` form, an arm of one link::

    [beam]
    length = 0.9              # m
    width = 0.0032            # m, section dimension in the plane of motion
    height = 0.019            # m
    youngs_modulus = 71e9     # Pa
    density = 2710.0          # kg/m^3
    second_moment = 5.253e-11 # m^4, optional
    [hub]
    inertia = 5.8598e-4       # kg m^2
    radius = 0.0              # m, optional
    [damping]                 # optional: modal_ratios or kelvin_voigt
    [joint]                   # optional: stiffness, damping, rotor_inertia, viscous_friction,
                              # coulomb_friction, coulomb_smoothing
    [motor]                   # optional: torque_constant, back_emf, resistance, gear_ratio
    [payload]                 # optional: mass, inertia, offset
    [gravity]                 # optional: g
    [options]                 # optional: foreshortening, shapes

* the ``[[link]]`` form, one ``[[link]]`` table per link (the beam keys, ``hub_inertia``, ``hub_radius``,
  ``modes``, ``shapes``, ``joint_mass``, ``modal_ratios``, ``kelvin_voigt``, ``locked`` and ``angle``,
  ``joint_stiffness``, ``joint_damping``, ``rotor_inertia``, ``viscous_friction``, ``coulomb_friction``,
  ``coulomb_smoothing``, ``motor_torque_constant``, ``motor_back_emf``, ``motor_resistance``,
  ``motor_gear_ratio``), with the same ``[payload]``, ``[gravity]`` and ``[options]`` tables.

:data:`SCHEMA` is the one table of keys; the parser (:mod:`flmgen.derive.spec.parse`), the
validation (:mod:`flmgen.derive.spec.limits`) and the messages name keys through it
(:func:`key_name`). Its ``limit`` entries are the kinds of :data:`LIMITS`.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Key:
    """One parameter of an arm.

    Attributes
    ----------
    field : str
        The attribute of :class:`~flmgen.derive.spec.arm.LinkSpec` (scope ``"link"``) or of
        :class:`~flmgen.derive.spec.arm.ArmSpec` (scope ``"arm"``) that holds it.
    scope : {"link", "arm"}
        Per link, or once for the arm.
    link_key : str
        Its name in the ``[[link]]`` form: the key inside each ``[[link]]`` table (scope
        ``"link"``), or ``"table.key"`` (scope ``"arm"``).
    beam_key : str or None
        Its name in the ``[beam]`` form (``"table.key"``); None: not available in that form.
    unit : str
        SI unit ("" for a count or a flag, "1" for a ratio).
    limit : str
        The kind of value accepted, a key of :data:`LIMITS`.
    default : str or None
        What an absent key means; None: the key is required in its table (an optional table
        such as ``[gravity]`` may still be absent as a whole).
    meaning : str
        One sentence for the key reference.
    """

    field: str
    scope: str
    link_key: str
    beam_key: str | None
    unit: str
    limit: str
    default: str | None
    meaning: str


#: the accepted values of each kind of :attr:`Key.limit` (the checks are in flmgen.derive.spec.limits)
LIMITS: dict[str, str] = {
    "positive": "a number > 0 within [1e-60, 1e60]",
    "nonneg": "a number >= 0, within [1e-60, 1e60] unless 0",
    "ratios": "a non-empty list of numbers >= 0, one per mode of the link",
    "modes": "an integer from 0 (a rigid link) to 12",
    "bool": "true or false",
    "shapes": "one of clamped-free, hub-exact, clamped-loaded",
    "offset": "a list of two numbers [a, b], each 0 or within [1e-60, 1e60] in magnitude",
    "real": "a number, 0 or within [1e-60, 1e60] in magnitude",
}

#: every key of both forms, in the order of the file and of the messages
SCHEMA: tuple[Key, ...] = (
    Key("length", "link", "length", "beam.length", "m", "positive", None,
        "Length L of the link, joint to tip."),
    Key("width", "link", "width", "beam.width", "m", "positive", None,
        "Section dimension in the plane of motion (the bending direction)."),
    Key("height", "link", "height", "beam.height", "m", "positive", None,
        "Section dimension out of the plane of motion."),
    Key("youngs_modulus", "link", "youngs_modulus", "beam.youngs_modulus", "Pa", "positive", None,
        "Young's modulus E."),
    Key("density", "link", "density", "beam.density", "kg/m^3", "positive", None,
        "Volume mass density rho."),
    Key("second_moment", "link", "second_moment", "beam.second_moment", "m^4", "positive",
        "height * width**3 / 12",
        "Area moment I of the section about the bending axis."),
    Key("hub_inertia", "link", "hub_inertia", "hub.inertia", "kg m^2", "positive", None,
        "Inertia J_h of the motor hub at the link's joint (it turns with the joint angle)."),
    Key("modes", "link", "modes", None, "", "modes", "the derivation's mode count (--modes)",
        "Number of assumed modes of the link; 0: a rigid link."),
    Key("joint_mass", "link", "joint_mass", None, "kg", "nonneg", "none",
        "Point mass of the link's joint, carried at the tip of the previous link (links 2..n only)."),
    Key("modal_ratios", "link", "modal_ratios", "damping.modal_ratios", "1", "ratios", "no damping",
        "Modal damping ratios zeta_i, one per mode: D_ii = 2 zeta_i sqrt(K_ii M_ii); excludes kelvin_voigt."),
    Key("kelvin_voigt", "link", "kelvin_voigt", "damping.kelvin_voigt", "s", "nonneg", "no damping",
        "Kelvin-Voigt retardation time c: D = c K of the link's modes; excludes modal_ratios."),
    Key("shapes", "link", "shapes", "options.shapes", "", "shapes", "the derivation's family (--shapes)",
        "Assumed-mode family of the link: clamped-free, hub-exact (hub-beam modes about its free joint) or clamped-loaded "
        "(clamped at its joint, carrying everything outboard at its tip)."),
    Key("hub_radius", "link", "hub_radius", "hub.radius", "m", "nonneg", "0",
        "Hub radius r0: the beam is clamped at r0 from the joint axis, a beam point at (r0 + s - u_f(s), v(s)) "
        "in the link frame; the next joint sits at the tip, r0 + L from the joint."),
    Key("locked", "link", "locked", None, "", "bool", "false",
        "Joint held fixed at its angle: its coordinate and its input are removed (joint 1: the arm clamped at its "
        "base; every joint locked: no input, free vibration only)."),
    Key("angle", "link", "angle", None, "rad", "real", "none",
        "The fixed angle theta_i of a locked joint (required with locked = true, only then)."),
    Key("joint_stiffness", "link", "joint_stiffness", "joint.stiffness", "N m/rad", "positive", "a rigid joint",
        "Stiffness k of an elastic joint between the motor rotor and the link hub: the rotor angle theta_m joins "
        "the state, the input and the drive act on it, k (theta_m - theta) between rotor and hub (needs rotor_inertia)."),
    Key("joint_damping", "link", "joint_damping", "joint.damping", "N m s/rad", "nonneg", "none",
        "Damping c of the elastic joint: c (theta_m' - theta') between rotor and hub (only with joint_stiffness)."),
    Key("rotor_inertia", "link", "rotor_inertia", "joint.rotor_inertia", "kg m^2", "positive", "none",
        "Inertia J_r of the motor rotor referred to the link side (n^2 J_motor), turning with theta_m "
        "(only with joint_stiffness)."),
    Key("viscous_friction", "link", "viscous_friction", "joint.viscous_friction", "N m s/rad", "nonneg", "none",
        "Viscous friction b of the joint: the generalised force -b w on the driven coordinate (the rotor angle of "
        "an elastic joint, else the joint angle), w its rate."),
    Key("coulomb_friction", "link", "coulomb_friction", "joint.coulomb_friction", "N m", "nonneg", "none",
        "Coulomb friction tau_c of the joint, smoothed: the generalised force -tau_c tanh(w/eps) on the driven "
        "coordinate."),
    Key("coulomb_smoothing", "link", "coulomb_smoothing", "joint.coulomb_smoothing", "rad/s", "positive", "1e-3",
        "The joint rate eps of the Coulomb smoothing tanh(theta'/eps) (only with coulomb_friction)."),
    Key("torque_constant", "link", "motor_torque_constant", "motor.torque_constant", "N m/A", "positive", "none",
        "Torque constant K_t of the joint's DC motor; with the motor the input is its armature voltage V and "
        "the joint torque n K_t (V - K_b n theta')/R (needs back_emf and resistance)."),
    Key("back_emf", "link", "motor_back_emf", "motor.back_emf", "V s/rad", "nonneg", "none",
        "Back-emf constant K_b of the motor (motor side)."),
    Key("resistance", "link", "motor_resistance", "motor.resistance", "ohm", "positive", "none",
        "Armature resistance R of the motor."),
    Key("gear_ratio", "link", "motor_gear_ratio", "motor.gear_ratio", "1", "positive", "1",
        "Gear ratio n between the motor and the joint (motor turns per joint turn)."),
    Key("payload_mass", "arm", "payload.mass", "payload.mass", "kg", "nonneg", "none",
        "Point mass m_p at the tip of the last link."),
    Key("payload_inertia", "arm", "payload.inertia", "payload.inertia", "kg m^2", "nonneg", "none",
        "Inertia J_p of the payload about its centre of mass (the last tip unless offset), turning with the tip "
        "slope."),
    Key("gravity", "arm", "gravity.g", "gravity.g", "m/s^2", "positive", None,
        "Gravitational acceleration g in the plane of motion, theta_1 from the downward vertical "
        "(required in [gravity]; without [gravity] the plane is horizontal)."),
    Key("foreshortening", "arm", "options.foreshortening", "options.foreshortening", "", "bool", "false",
        "Second-order axial shortening of the links (centrifugal and gravitational stiffening)."),
    Key("payload_offset", "arm", "payload.offset", "payload.offset", "m", "offset", "[0, 0]",
        "Centre of mass [a, b] of the payload in the tip frame: a along the deformed tip tangent, b along its "
        "normal (needs payload.mass)."),
)

#: field -> its key
BY_FIELD: dict[str, Key] = {k.field: k for k in SCHEMA}
#: the LinkSpec fields, in order
LINK_FIELDS: tuple[str, ...] = tuple(k.field for k in SCHEMA if k.scope == "link")
#: the ArmSpec fields other than ``links``, in order
ARM_FIELDS: tuple[str, ...] = tuple(k.field for k in SCHEMA if k.scope == "arm")
#: the two file forms
FORMS = ("beam", "link")


def key_name(field: str, form: str = "link", link: int = 1) -> str:
    """The name of *field* in messages, as written in a file of *form*.

    Parameters
    ----------
    field : str
        A field of :data:`SCHEMA`.
    form : {"beam", "link"}
        The file form; ``"link"`` is also the form :class:`~flmgen.derive.spec.arm.ArmSpec` uses.
    link : int
        1-based index of the link (``[[link]]`` form, link-scope keys).

    Returns
    -------
    str
        ``beam.length``, ``hub.inertia``, ``link[2].length``, ``payload.mass``, ...; a field
        without a name in the ``[beam]`` form is named as in the ``[[link]]`` form.
    """
    key = BY_FIELD[field]
    if key.scope == "arm":
        return key.link_key
    if form == "beam" and key.beam_key is not None:
        return key.beam_key
    return f"link[{link}].{key.link_key}"


def beam_tables() -> dict[str, dict[str, Key]]:
    """The ``[beam]`` form: table -> {key in that table: Key}."""
    out: dict[str, dict[str, Key]] = {}
    for k in SCHEMA:
        if k.beam_key is not None:
            table, name = k.beam_key.split(".")
            out.setdefault(table, {})[name] = k
    return out


def arm_tables() -> dict[str, dict[str, Key]]:
    """The arm-scope tables of both forms (``payload``, ``gravity``, ``options``): table -> {key: Key}."""
    out: dict[str, dict[str, Key]] = {}
    for k in SCHEMA:
        if k.scope == "arm":
            table, name = k.link_key.split(".")
            out.setdefault(table, {})[name] = k
    return out


def link_keys() -> dict[str, Key]:
    """The keys of one ``[[link]]`` table: key -> Key."""
    return {k.link_key: k for k in SCHEMA if k.scope == "link"}


def units() -> dict[str, str]:
    """field -> SI unit, for every field of :data:`SCHEMA`."""
    return {k.field: k.unit for k in SCHEMA}
