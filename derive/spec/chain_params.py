"""Parameters of a planar serial chain of flexible links: the ``[[link]]`` TOML format.

A chain file lists its links in order (link 1 is fixed to the ground at joint 1)::

    [[link]]
    length = 0.9              # m
    width = 0.0032            # m, the section's dimension in the plane of motion
    height = 0.019            # m
    youngs_modulus = 71e9     # Pa
    density = 2710.0          # kg/m^3
    second_moment = 5.253e-11 # m^4, optional; default height*width**3/12
    hub_inertia = 5.8598e-4   # kg m^2, the motor hub at joint i (turns with alpha_i)
    modes = 2                 # optional, 0..12 (0: rigid link); default from --modes
    joint_mass = 0.5          # kg, links >= 2 only: point mass of joint i at the tip of link i-1
    modal_ratios = [0.01, 0.01]   # optional, one damping ratio per mode of this link

    [payload]                 # optional, at the tip of the last link
    mass = 0.1
    inertia = 1e-4

Every link obeys the limits of :mod:`flmgen.derive.spec.params` (hard limits and unit-mistake
warnings, named ``link[i].key``). ``[beam]``/``[hub]`` and ``[[link]]`` exclude each other;
``[gravity]``, ``[options]`` and ``[damping]`` are not supported for chains.
"""

from __future__ import annotations

import hashlib
import json
import numbers
import warnings
from dataclasses import dataclass, replace

from flmgen.derive.spec.params import BeamParams, ParameterWarning, _number, _optional_value, unit_warnings
from flmgen.errors import ParameterError

#: most links of a chain
MAX_LINKS = 6
#: most modes of one link
MAX_LINK_MODES = 12

#: [[link]] key -> (field, required, unit)
LINK_KEYS: dict[str, tuple[str, bool, str]] = {
    "length": ("length", True, "m"),
    "width": ("width", True, "m"),
    "height": ("height", True, "m"),
    "youngs_modulus": ("youngs_modulus", True, "Pa"),
    "density": ("density", True, "kg/m^3"),
    "second_moment": ("second_moment", False, "m^4"),
    "hub_inertia": ("hub_inertia", True, "kg m^2"),
    "modes": ("modes", False, ""),
    "joint_mass": ("joint_mass", False, "kg"),
    "modal_ratios": ("damping_ratios", False, "1"),
}
PAYLOAD_KEYS = {"mass": ("payload_mass", "kg"), "inertia": ("payload_inertia", "kg m^2")}
#: tables that may accompany [[link]]
CHAIN_TABLES = ("link", "payload")
#: single-link tables refused in a chain file, with the reason
REFUSED = {"beam": "[beam] and [[link]] exclude each other: give a single link as one [[link]]",
           "hub": "[hub] and [[link]] exclude each other: give each link's 'hub_inertia'",
           "gravity": "[gravity] is not supported for chains (planar horizontal motion only)",
           "options": "[options] (foreshortening) is not supported for chains",
           "damping": "[damping] is not supported for chains: give 'modal_ratios' in each [[link]]"}


@dataclass(frozen=True)
class LinkParams:
    """One link of a chain (SI units).

    Attributes
    ----------
    length, width, height, youngs_modulus, density, second_moment, hub_inertia : float
        As for a single beam; ``hub_inertia`` J_hi is the hub at joint i (turns with alpha_i).
    modes : int or None
        Assumed modes of this link (0: rigid); None: the derivation's default.
    joint_mass : float or None
        m_hi (kg), the joint-i mass at the tip of link i-1 (links >= 2 only).
    damping_ratios : tuple of float or None
        Modal damping ratios of this link's modes.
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
    damping_ratios: tuple[float, ...] | None = None

    @property
    def rho_a(self) -> float:
        """Mass per length rho*A (kg/m)."""
        return self.density * self.width * self.height

    @property
    def ei(self) -> float:
        """Flexural rigidity E*I (N m^2)."""
        return self.youngs_modulus * self.second_moment

    def beam(self) -> BeamParams:
        """The link as a single-beam :class:`BeamParams` (for limits and modal integrals)."""
        return BeamParams(length=self.length, width=self.width, height=self.height,
                          youngs_modulus=self.youngs_modulus, density=self.density,
                          second_moment=self.second_moment, hub_inertia=self.hub_inertia)

    def as_dict(self) -> dict:
        out = {k: getattr(self, k) for k in ("length", "width", "height", "youngs_modulus", "density",
                                              "second_moment", "hub_inertia")}
        if self.modes is not None:
            out["modes"] = self.modes
        if self.joint_mass is not None:
            out["joint_mass"] = self.joint_mass
        if self.damping_ratios is not None:
            out["damping_ratios"] = list(self.damping_ratios)
        return out


@dataclass(frozen=True)
class ChainParams:
    """A planar serial chain of flexible links, with an optional payload at the last tip."""

    links: tuple[LinkParams, ...]
    payload_mass: float | None = None
    payload_inertia: float | None = None

    def __post_init__(self) -> None:
        if not self.links:
            raise ParameterError("a chain needs at least one [[link]]")
        if len(self.links) > MAX_LINKS:
            raise ParameterError(f"a chain has at most {MAX_LINKS} links, got {len(self.links)}")
        if self.links[0].joint_mass is not None:
            raise ParameterError("parameter 'link[1].joint_mass' is not allowed: joint 1 is fixed to the ground "
                                 "(a joint mass belongs to links 2..n, carried at the previous tip)")
        for i, link in enumerate(self.links, 1):
            try:
                link.beam()
            except ParameterError as exc:
                raise ParameterError(_rename(str(exc), i)) from None
            if link.modes is not None and link.damping_ratios is not None and len(link.damping_ratios) != link.modes:
                raise ParameterError(f"parameter 'link[{i}].modal_ratios' has {len(link.damping_ratios)} entries, "
                                     f"the link has {link.modes} mode(s): give exactly one ratio per mode")

    @property
    def n_links(self) -> int:
        return len(self.links)

    @property
    def features(self) -> dict:
        """What optional physics is on (payload, joint masses, damping)."""
        return {"payload_mass": self.payload_mass is not None, "payload_inertia": self.payload_inertia is not None,
                "joint_mass": any(link.joint_mass is not None for link in self.links),
                "damping": "modal" if any(link.damping_ratios is not None for link in self.links) else None}

    def with_modes(self, default: int) -> ChainParams:
        """The chain with every link's ``modes`` set (*default* where absent).

        Raises ParameterError if a link's ``modal_ratios`` do not give one ratio per mode.
        """
        out = replace(self, links=tuple(link if link.modes is not None else replace(link, modes=int(default))
                                        for link in self.links))
        for i, link in enumerate(out.links, 1):
            if link.damping_ratios is not None and len(link.damping_ratios) != link.modes:
                raise ParameterError(f"parameter 'link[{i}].modal_ratios' has {len(link.damping_ratios)} entries, "
                                     f"the link has {link.modes} mode(s): give exactly one ratio per mode")
        return out

    @property
    def modes(self) -> tuple[int, ...]:
        """Modes per link (after :meth:`with_modes`)."""
        return tuple(int(link.modes or 0) for link in self.links)

    def as_dict(self) -> dict:
        """Plain-JSON form (``links`` list and the payload entries present)."""
        out: dict = {"links": [link.as_dict() for link in self.links]}
        if self.payload_mass is not None:
            out["payload_mass"] = self.payload_mass
        if self.payload_inertia is not None:
            out["payload_inertia"] = self.payload_inertia
        return out

    def units(self) -> dict[str, str]:
        """Units of the per-link keys and of the payload entries."""
        out = {field: unit for field, _, unit in LINK_KEYS.values()}
        out.update({field: unit for field, unit in PAYLOAD_KEYS.values()})
        return out

    def digest(self) -> str:
        """SHA-256 of the canonical JSON of :meth:`as_dict`."""
        return hashlib.sha256(json.dumps(self.as_dict(), sort_keys=True).encode()).hexdigest()


def _rename(message: str, i: int) -> str:
    """A single-beam message rewritten to name the chain's keys (beam.x -> link[i].x)."""
    message = message.replace("'hub.inertia'", f"'link[{i}].hub_inertia'")
    return message.replace("'beam.", f"'link[{i}].").replace("beam.", f"link[{i}].")


def _modes(key: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ParameterError(f"parameter '{key}' must be an integer, got {value!r}")
    if not 0 <= int(value) <= MAX_LINK_MODES:
        raise ParameterError(f"parameter '{key}' must be between 0 and {MAX_LINK_MODES}, got {value}")
    return int(value)


def is_chain_mapping(data: object) -> bool:
    """Whether a parsed parameter mapping describes a chain (it has ``[[link]]``)."""
    return isinstance(data, dict) and "link" in data


def chain_from_mapping(data: dict, source: str = "parameters", n_modes: int | None = None) -> ChainParams:
    """Validate a parsed chain mapping (``link`` list, optional ``payload``) into :class:`ChainParams`.

    Parameters
    ----------
    data : dict
        The parsed TOML (``link`` list of tables, optional ``payload`` table).
    source : str
        Name used in error messages (usually the file name); every message starts with it.
    n_modes : int, optional
        The derivation's default mode count: when given, the links without ``modes`` get it
        (:meth:`ChainParams.with_modes`) and every link's ``modal_ratios`` count is checked.

    Raises
    ------
    ParameterError
        Naming the key: unknown or missing keys, a joint_mass on link 1, [beam] mixed with
        [[link]], non-numbers, NaN/inf, non-positive values, modes outside 0..12, ...

    Warns
    -----
    ParameterWarning
        Per link, the unit-mistake warnings of :func:`flmgen.derive.spec.params.unit_warnings`
        (without the slenderness one for a rigid link, ``modes = 0``).
    """
    for table in data:
        if table in REFUSED:
            raise ParameterError(f"{source}: {REFUSED[table]}")
        if table not in CHAIN_TABLES:
            raise ParameterError(f"{source}: unknown table [{table}] (a chain has [[link]] and [payload])")
    raw = data["link"]
    if not isinstance(raw, list) or not all(isinstance(t, dict) for t in raw):
        raise ParameterError(f"{source}: 'link' must be an array of tables ([[link]])")
    links = []
    for i, section in enumerate(raw, 1):
        for key in section:
            if key not in LINK_KEYS:
                raise ParameterError(f"{source}: unknown parameter 'link[{i}].{key}' "
                                     f"(known: {', '.join(sorted(LINK_KEYS))})")
        if i == 1 and "joint_mass" in section:
            raise ParameterError(f"{source}: parameter 'link[1].joint_mass' is not allowed: joint 1 is fixed to "
                                 "the ground (joint masses belong to links 2..n)")
        values: dict = {}
        for key, (field, required, _) in LINK_KEYS.items():
            name = f"link[{i}].{key}"
            if key not in section:
                if required:
                    raise ParameterError(f"{source}: missing parameter '{name}'")
                continue
            value = section[key]
            try:
                if key == "modes":
                    values[field] = _modes(name, value)
                elif key == "joint_mass":
                    values[field] = _optional_value(name, value, "nonneg")
                elif key == "modal_ratios":
                    values[field] = _optional_value(name, value, "ratios")
                else:
                    values[field] = _number(name, value)
            except ParameterError as exc:
                raise ParameterError(f"{source}: {exc}") from None
        if "second_moment" not in values:
            values["second_moment"] = values["height"] * values["width"] ** 3 / 12.0
        links.append(LinkParams(**values))
    payload: dict = {}
    if "payload" in data:
        section = data["payload"]
        if not isinstance(section, dict):
            raise ParameterError(f"{source}: [payload] must be a table")
        for key, value in section.items():
            if key not in PAYLOAD_KEYS:
                raise ParameterError(f"{source}: unknown parameter 'payload.{key}' (known: inertia, mass)")
            try:
                payload[PAYLOAD_KEYS[key][0]] = _optional_value(f"payload.{key}", value, "nonneg")
            except ParameterError as exc:
                raise ParameterError(f"{source}: {exc}") from None
    try:
        chain = ChainParams(tuple(links), **payload)
        if n_modes is not None:
            chain = chain.with_modes(n_modes)
    except ParameterError as exc:
        raise ParameterError(f"{source}: {exc}") from None
    for i, link in enumerate(chain.links, 1):  # a link without modes gets the default, at least 1: it bends
        for message in unit_warnings(link.beam(), bending=link.modes != 0):
            warnings.warn(f"{source}: {_rename(message, i)}", ParameterWarning, stacklevel=2)
    return chain


def chain_from_dict(raw: dict, source: str = "parameters") -> ChainParams:
    """Inverse of :meth:`ChainParams.as_dict` (validated like a file): used by ``--from``."""
    if not isinstance(raw, dict) or not isinstance(raw.get("links"), list):
        raise ParameterError(f"{source}: 'params.links' must be a list of links")
    names = {field: key for key, (field, _, _) in LINK_KEYS.items()}
    mapping: dict = {"link": [{names.get(k, k): v for k, v in link.items()} if isinstance(link, dict) else link
                              for link in raw["links"]]}
    payload = {key: raw[field] for key, (field, _) in PAYLOAD_KEYS.items() if field in raw}
    if payload:
        mapping["payload"] = payload
    unknown = sorted(set(raw) - {"links", "payload_mass", "payload_inertia"})
    if unknown:
        raise ParameterError(f"{source}: unknown parameter {unknown[0]!r}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParameterWarning)
        return chain_from_mapping(mapping, source)

