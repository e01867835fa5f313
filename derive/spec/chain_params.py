"""A planar serial chain as the chain pipeline takes it: :class:`ChainParams` of :class:`LinkParams`.

A :class:`ChainParams` is an :class:`~flmgen.derive.spec.arm.ArmSpec` (:meth:`ChainParams.arm`,
:meth:`ChainParams.from_arm`) in the fields the chain pipeline reads. The ``[[link]]`` file form,
its keys, limits and parser are those of the arm description (:mod:`flmgen.derive.spec.schema`,
:mod:`~flmgen.derive.spec.limits`, :mod:`~flmgen.derive.spec.parse`); messages name the keys
``link[i].key``. Of what an arm may have, the chain pipeline lacks gravity, foreshortening and
Kelvin-Voigt damping: :meth:`ChainParams.from_arm` refuses them.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from dataclasses import dataclass

from flmgen.derive.spec.arm import ArmSpec
from flmgen.derive.spec.limits import MAX_LINK_MODES, MAX_LINKS, ParameterWarning
from flmgen.derive.spec.params import BeamParams
from flmgen.derive.spec.parse import arm_from_dict, arm_from_mapping, arm_from_values, file_form
from flmgen.derive.spec.schema import LINK_FIELDS
from flmgen.derive.spec.schema import units as schema_units
from flmgen.derive.spec.support import supported
from flmgen.errors import ParameterError

__all__ = ["MAX_LINKS", "MAX_LINK_MODES", "ChainParams", "LinkParams", "chain_from_dict", "chain_from_mapping",
           "is_chain_mapping"]

#: LinkParams field -> LinkSpec field
_LINK = {f: f for f in LINK_FIELDS if f not in ("modal_ratios", "kelvin_voigt")} | {"damping_ratios": "modal_ratios"}
_PAYLOAD = ("payload_mass", "payload_inertia")


@dataclass(frozen=True)
class LinkParams:
    """One link of a chain (SI units): a :class:`~flmgen.derive.spec.arm.LinkSpec` without Kelvin-Voigt damping.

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
    """A planar serial chain of flexible links, with an optional payload at the last tip.

    Validated on construction as the :class:`~flmgen.derive.spec.arm.ArmSpec` it is (keys named
    ``link[i].key``, ``payload.mass``).
    """

    links: tuple[LinkParams, ...]
    payload_mass: float | None = None
    payload_inertia: float | None = None

    def __post_init__(self) -> None:
        arm = arm_from_values([{spec: getattr(link, field) for field, spec in _LINK.items()} for link in self.links],
                              {f: getattr(self, f) for f in _PAYLOAD}, form="link")
        object.__setattr__(self, "links", tuple(LinkParams(**{field: getattr(spec, name) for field, name in _LINK.items()})
                                                for spec in arm.links))
        for f in _PAYLOAD:
            object.__setattr__(self, f, getattr(arm, f))

    @classmethod
    def from_arm(cls, arm: ArmSpec, source: str | None = None) -> ChainParams:
        """*arm* as ChainParams; what an arm may have but the chain pipeline lacks is refused.

        Parameters
        ----------
        arm : ArmSpec
        source : str, optional
            Prefix of the messages (the file's name).

        Raises
        ------
        ParameterError
            What :func:`flmgen.derive.spec.support.supported` refuses, and gravity,
            foreshortening or Kelvin-Voigt damping for any number of links.
        """
        try:
            supported(arm, "clamped-free", False)
            if arm.gravity is not None:
                raise ParameterError("[gravity] is not supported for chains (planar horizontal motion only)")
            if arm.foreshortening:
                raise ParameterError("[options] (foreshortening) is not supported for chains")
            for i, link in enumerate(arm.links, 1):
                if link.kelvin_voigt is not None:
                    raise ParameterError(f"parameter 'link[{i}].kelvin_voigt' is not supported for chains: give "
                                         "'modal_ratios' instead")
        except ParameterError as exc:
            raise ParameterError(f"{source}: {exc}" if source else str(exc)) from None
        links = tuple(LinkParams(**{field: getattr(link, spec) for field, spec in _LINK.items()}) for link in arm.links)
        return cls(links, **{f: getattr(arm, f) for f in _PAYLOAD})

    def arm(self) -> ArmSpec:
        """The same chain as an :class:`ArmSpec`."""
        return arm_from_values([{spec: getattr(link, field) for field, spec in _LINK.items()} for link in self.links],
                               {f: getattr(self, f) for f in _PAYLOAD}, form="link")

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
        return ChainParams.from_arm(self.arm().with_modes(default))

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
        table = schema_units()
        return {field: table[spec] for field, spec in _LINK.items()} | {f: table[f] for f in _PAYLOAD}

    def digest(self) -> str:
        """SHA-256 of the canonical JSON of :meth:`as_dict`."""
        return hashlib.sha256(json.dumps(self.as_dict(), sort_keys=True).encode()).hexdigest()


def is_chain_mapping(data: object) -> bool:
    """Whether a parsed parameter mapping describes a chain (it has ``[[link]]``)."""
    return file_form(data) == "link"


def chain_from_mapping(data: dict, source: str = "parameters", n_modes: int | None = None) -> ChainParams:
    """Validate a parsed ``[[link]]`` mapping into :class:`ChainParams`
    (:func:`flmgen.derive.spec.parse.arm_from_mapping`, then :meth:`ChainParams.from_arm`).

    Raises
    ------
    ParameterError
        ``SOURCE: ...`` naming the key.

    Warns
    -----
    ParameterWarning
        Per link, the unit-mistake warnings (without the slenderness one for a rigid link).
    """
    return ChainParams.from_arm(arm_from_mapping(data, source, n_modes), source)


def chain_from_dict(raw: dict, source: str = "parameters") -> ChainParams:
    """Inverse of :meth:`ChainParams.as_dict` (validated like a file): used by ``--from``."""
    if isinstance(raw, dict) and isinstance(raw.get("links"), list):
        raw = {**raw, "links": [{("modal_ratios" if k == "damping_ratios" else k): v for k, v in link.items()}
                                if isinstance(link, dict) else link for link in raw["links"]]}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParameterWarning)
        return ChainParams.from_arm(arm_from_dict(raw, source), source)
