"""The arm description: one validated, frozen dataclass for every arm.

An arm is a planar serial chain of 1..6 links (:class:`LinkSpec`), link 1 on a hub fixed to the
ground, with an optional payload at the last tip, gravity and foreshortening (:class:`ArmSpec`).
A ``[beam]``/``[hub]`` parameter file is read as an arm of one link
(:mod:`flmgen.derive.spec.parse`). Both classes check every hard limit of
:mod:`flmgen.derive.spec.limits` on construction, naming the keys as the ``[[link]]`` form writes
them (``link[2].length``, ``payload.mass``; a :class:`LinkSpec` on its own names its fields); the
parser checks the same limits first under the names of the file it reads.

:class:`ArmFeatures` says which terms the derivation needs (it is hashable: the derivation is
cached on it).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, fields, replace

from flmgen.derive.spec.limits import check_arm, check_link, check_value
from flmgen.derive.spec.schema import ARM_FIELDS, LINK_FIELDS, key_name
from flmgen.derive.spec.schema import units as schema_units
from flmgen.errors import ParameterError

#: the default rate eps (rad/s) of the Coulomb smoothing tanh(rate/eps)
COULOMB_SMOOTHING = 1e-3


@dataclass(frozen=True)
class LinkSpec:
    """One link of an arm (SI units), validated on construction.

    Attributes
    ----------
    length : float
        Length L (m), joint to tip.
    width : float
        Section dimension in the plane of motion (m).
    height : float
        Section dimension out of the plane (m).
    youngs_modulus : float
        Young's modulus E (Pa).
    density : float
        Volume mass density rho (kg/m^3).
    second_moment : float
        Area moment I about the bending axis (m^4); the parser fills in height * width**3 / 12
        when the file has none.
    hub_inertia : float
        Inertia J_h of the motor hub at this link's joint (kg m^2); it turns with the joint angle.
    modes : int or None
        Assumed modes of the link, 0..12 (0: rigid); None: the derivation's default (``--modes``,
        :meth:`ArmSpec.with_modes`).
    joint_mass : float or None
        Point mass of this link's joint at the tip of the previous link (kg, links >= 2 only).
    modal_ratios : tuple of float or None
        Modal damping ratios zeta_i (dimensionless), one per mode: D_ii = 2 zeta_i sqrt(K_ii M_ii).
    kelvin_voigt : float or None
        Kelvin-Voigt retardation time c (s): D = c K of this link's modes; excludes *modal_ratios*.
    shapes : str or None
        The link's assumed-mode family (one of
        :data:`~flmgen.derive.spec.limits.SHAPE_FAMILIES`); None: the derivation's family
        (:meth:`ArmSpec.link_shapes`).

    Raises
    ------
    ParameterError
        On construction, for any value outside the hard limits of :mod:`flmgen.derive.spec.limits`.
    """

    length: float
    width: float
    height: float
    youngs_modulus: float
    density: float
    second_moment: float
    hub_inertia: float
    modes: int | None = None
    joint_mass: float | None = None
    modal_ratios: tuple[float, ...] | None = None
    kelvin_voigt: float | None = None
    shapes: str | None = None
    hub_radius: float | None = None
    locked: bool | None = None
    angle: float | None = None
    joint_stiffness: float | None = None
    joint_damping: float | None = None
    rotor_inertia: float | None = None
    viscous_friction: float | None = None
    coulomb_friction: float | None = None
    coulomb_smoothing: float | None = None
    torque_constant: float | None = None
    back_emf: float | None = None
    resistance: float | None = None
    gear_ratio: float | None = None

    def __post_init__(self) -> None:
        checked = check_link({f: getattr(self, f) for f in LINK_FIELDS}, str)
        for field, value in checked.items():
            object.__setattr__(self, field, value)

    @property
    def rho_a(self) -> float:
        """Mass per unit length rho*A (kg/m)."""
        return self.density * self.width * self.height

    @property
    def ei(self) -> float:
        """Flexural rigidity E*I (N m^2)."""
        return self.youngs_modulus * self.second_moment

    @property
    def eta(self) -> float:
        """Hub-to-link inertia ratio eta = J_h / (rho A L^3) (dimensionless)."""
        log_rho_a_l3 = (math.log(self.density) + math.log(self.width) + math.log(self.height)
                        + 3 * math.log(self.length))
        return math.exp(math.log(self.hub_inertia) - log_rho_a_l3)

    @property
    def damping(self) -> str | None:
        """``"modal"``, ``"kelvin_voigt"`` or None."""
        if self.modal_ratios is not None:
            return "modal"
        return "kelvin_voigt" if self.kelvin_voigt is not None else None

    @property
    def motor_gain(self) -> float | None:
        """n K_t / R (N m/V): the joint torque per armature volt (None without a motor)."""
        if self.torque_constant is None:
            return None
        return (self.gear_ratio or 1.0) * self.torque_constant / self.resistance

    @property
    def motor_emf(self) -> float | None:
        """n K_b (V s/rad): the back-emf per joint rate (None without a motor)."""
        if self.torque_constant is None:
            return None
        return (self.gear_ratio or 1.0) * self.back_emf

    @property
    def smoothing(self) -> float:
        """eps of the Coulomb smoothing (rad/s)."""
        return COULOMB_SMOOTHING if self.coulomb_smoothing is None else self.coulomb_smoothing

    def as_dict(self) -> dict:
        """The link as plain JSON: sorted keys, only the optional entries present (ratios a list)."""
        out = {}
        for field in sorted(LINK_FIELDS):
            value = getattr(self, field)
            if value is not None:
                out[field] = list(value) if isinstance(value, tuple) else value
        return out


@dataclass(frozen=True)
class ArmFeatures:
    """Which terms an arm's derivation needs (hashable).

    Attributes
    ----------
    modes : tuple of int
        Assumed modes per link.
    joint_mass : tuple of int
        1-based indices (>= 2) of the links with a joint mass.
    damping : tuple of (str or None)
        Per link: None, ``"modal"`` or ``"kelvin_voigt"``; empty when no link is damped.
    payload_mass, payload_inertia, gravity, foreshortening : bool
        Whether the arm has a payload mass, a payload inertia, gravity, foreshortening.
    hub_radius : tuple of int
        1-based indices of the links with a nonzero hub radius.
    payload_offset : bool
        Whether the payload's centre of mass is offset from the last tip.
    locked : tuple of int
        1-based indices (>= 2) of the locked joints.
    viscous_friction, coulomb_friction, motor : tuple of int
        1-based indices of the links whose joint has viscous friction, Coulomb friction, a DC motor.
    elastic, joint_damping : tuple of int
        1-based indices of the links whose joint is elastic (a rotor coordinate), and has a joint damping.
    """

    modes: tuple[int, ...]
    joint_mass: tuple[int, ...] = ()
    damping: tuple[str | None, ...] = ()
    payload_mass: bool = False
    payload_inertia: bool = False
    gravity: bool = False
    foreshortening: bool = False
    hub_radius: tuple[int, ...] = ()
    payload_offset: bool = False
    locked: tuple[int, ...] = ()
    viscous_friction: tuple[int, ...] = ()
    coulomb_friction: tuple[int, ...] = ()
    motor: tuple[int, ...] = ()
    elastic: tuple[int, ...] = ()
    joint_damping: tuple[int, ...] = ()

    def as_dict(self) -> dict:
        """Plain JSON (tuples as lists, sorted keys); the geometry's (``hub_radius``, ``payload_offset``,
        ``locked``) and the drive's entries only when set, so the features of an arm without them are what
        they were before those features existed."""
        optional = ("hub_radius", "payload_offset", "locked",
                    "viscous_friction", "coulomb_friction", "motor", "elastic", "joint_damping")
        return {f.name: list(v) if isinstance(v := getattr(self, f.name), tuple) else v
                for f in sorted(fields(self), key=lambda f: f.name) if f.name not in optional or getattr(self, f.name)}


@dataclass(frozen=True)
class ArmSpec:
    """A planar serial arm of 1..6 links, validated on construction (SI units).

    Attributes
    ----------
    links : tuple of LinkSpec
        The links in order from the ground (1..:data:`~flmgen.derive.spec.limits.MAX_LINKS`).
    payload_mass : float or None
        Point mass m_p at the last tip (kg).
    payload_inertia : float or None
        Inertia J_p of the payload about its centre of mass (kg m^2), turning with the tip slope.
    payload_offset : tuple of float or None
        The payload's centre of mass [a, b] in the tip frame (m): a along the deformed tip tangent, b
        along its normal; None: at the tip. Needs *payload_mass*.
    gravity : float or None
        Gravitational acceleration g in the plane of motion (m/s^2); theta_1 is measured from
        the downward vertical. None: a horizontal plane.
    foreshortening : bool
        Second-order axial shortening of the links.

    Raises
    ------
    ParameterError
        On construction: no link or more than six, a joint mass on link 1, a link that is not a
        :class:`LinkSpec`, or an arm-scope value outside its limits (named ``payload.mass``, ...).
    """

    links: tuple[LinkSpec, ...]
    payload_mass: float | None = None
    payload_inertia: float | None = None
    gravity: float | None = None
    foreshortening: bool = False
    payload_offset: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if isinstance(self.links, LinkSpec) or not hasattr(self.links, "__iter__"):
            raise ParameterError(f"an arm's links must be a sequence of LinkSpec, got {self.links!r}")
        links = tuple(self.links)
        for i, link in enumerate(links, 1):
            if not isinstance(link, LinkSpec):
                raise ParameterError(f"link {i} of the arm must be a LinkSpec, got {type(link).__name__}")
        object.__setattr__(self, "links", links)
        checked = check_arm({f: getattr(self, f) for f in ARM_FIELDS}, tuple(link.joint_mass for link in links),
                            lambda field: key_name(field, "link", 1))
        for field, value in checked.items():
            object.__setattr__(self, field, value)

    @property
    def n_links(self) -> int:
        """Number of links."""
        return len(self.links)

    @property
    def modes(self) -> tuple[int | None, ...]:
        """Assumed modes per link (None where the derivation's default applies: :meth:`with_modes`)."""
        return tuple(link.modes for link in self.links)

    def with_modes(self, default: int) -> ArmSpec:
        """The arm with every link's ``modes`` set: *default* (0..12) where a link has none.

        Raises
        ------
        ParameterError
            If *default* is not an integer 0..12, or a link's ``modal_ratios`` (named
            ``link[i].modal_ratios``) do not give one ratio per mode, or a Kelvin-Voigt link
            becomes rigid.
        """
        default = check_value("modes", default, "modes")
        links = []
        for i, link in enumerate(self.links, 1):
            if link.modes is None:
                values = {f: getattr(link, f) for f in LINK_FIELDS} | {"modes": default}
                link = LinkSpec(**check_link(values, lambda field, i=i: key_name(field, "link", i)))
            links.append(link)
        return replace(self, links=tuple(links))

    def link_shapes(self, family: str = "clamped-free") -> tuple[str, ...]:
        """The assumed-mode family of every link when the derivation asks for *family* (``--shapes``).

        A link's own ``shapes`` wins; every other link gets *family* (for ``hub-exact`` in a chain: each
        link's hub-beam modes about its own free joint, with its hub inertia and its tip load). A locked
        link's root does not turn: ``hub-exact`` is ``clamped-loaded`` there.

        Raises
        ------
        ParameterError
            If *family* is not one of :data:`~flmgen.derive.spec.limits.SHAPE_FAMILIES`.
        """
        family = check_value("--shapes", family, "shapes")
        chosen = (link.shapes or family for link in self.links)
        return tuple("clamped-loaded" if fam == "hub-exact" and link.locked else fam
                     for fam, link in zip(chosen, self.links))

    def features(self) -> ArmFeatures:
        """The terms the derivation needs.

        Raises
        ------
        ParameterError
            If a link's modes are not set (call :meth:`with_modes` first).
        """
        if any(m is None for m in self.modes):
            missing = [i for i, m in enumerate(self.modes, 1) if m is None]
            raise ParameterError(f"the modes of link(s) {', '.join(map(str, missing))} are not set: "
                                 "call with_modes(default) first")
        damping = tuple(link.damping for link in self.links)
        return ArmFeatures(
            modes=tuple(int(m) for m in self.modes),
            joint_mass=tuple(i for i, link in enumerate(self.links, 1) if link.joint_mass is not None),
            damping=damping if any(d is not None for d in damping) else (),
            payload_mass=self.payload_mass is not None, payload_inertia=self.payload_inertia is not None,
            gravity=self.gravity is not None, foreshortening=self.foreshortening,
            hub_radius=tuple(i for i, link in enumerate(self.links, 1) if link.hub_radius),
            payload_offset=bool(self.payload_offset and any(self.payload_offset)),
            locked=tuple(i for i, link in enumerate(self.links, 1) if link.locked),
            viscous_friction=self._joints("viscous_friction"), coulomb_friction=self._joints("coulomb_friction"),
            motor=self._joints("torque_constant"), elastic=self._joints("joint_stiffness"),
            joint_damping=self._joints("joint_damping"))

    def _joints(self, field: str) -> tuple[int, ...]:
        """1-based indices of the links that have *field*."""
        return tuple(i for i, link in enumerate(self.links, 1) if getattr(link, field) is not None)

    def as_dict(self) -> dict:
        """The canonical plain-JSON form: sorted keys, only what is present.

        ``{"links": [LinkSpec.as_dict(), ...], "payload_mass"?, "payload_inertia"?, "gravity"?,
        "foreshortening"?: true, "payload_offset"?}``; the same arm gives the same dict whichever file form it came from.
        """
        out: dict = {"links": [link.as_dict() for link in self.links]}
        for field in ARM_FIELDS:
            value = getattr(self, field)
            if value is not None and value is not False:
                out[field] = list(value) if isinstance(value, tuple) else value
        return dict(sorted(out.items()))

    def units(self) -> dict[str, str]:
        """SI unit of every field :meth:`as_dict` holds (link fields and arm fields; "" for a count or flag)."""
        table = schema_units()
        present = {k for link in self.as_dict()["links"] for k in link} | (set(self.as_dict()) - {"links"})
        return {k: table[k] for k in sorted(present)}

    def digest(self) -> str:
        """SHA-256 (hex) of the canonical JSON of :meth:`as_dict` (exact float reprs)."""
        return hashlib.sha256(json.dumps(self.as_dict(), sort_keys=True).encode()).hexdigest()
