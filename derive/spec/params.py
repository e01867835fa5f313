"""One link's parameters as the single-link pipeline takes them: :class:`BeamParams`.

A :class:`BeamParams` is an :class:`~flmgen.derive.spec.arm.ArmSpec` of one link in the fields of
the ``[beam]`` form (:meth:`BeamParams.arm`, :meth:`BeamParams.from_arm`). The file forms, the
schema of keys, the limits and the parser are those of the arm description
(:mod:`flmgen.derive.spec.schema`, :mod:`~flmgen.derive.spec.limits`,
:mod:`~flmgen.derive.spec.parse`); a :class:`BeamParams` is validated by them on construction,
its messages naming the ``[beam]`` keys (``beam.length``, ``hub.inertia``, ``damping.modal_ratios``).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

from flmgen.derive.spec.arm import ArmSpec, LinkSpec
from flmgen.derive.spec.limits import ETA_MAX, MAGNITUDE_LIMIT, ParameterWarning
from flmgen.derive.spec.parse import arm_from_mapping, arm_from_values, file_form, read_parameter_file
from flmgen.derive.spec.parse import default_text as default_params_text
from flmgen.derive.spec.schema import ARM_FIELDS, LINK_FIELDS
from flmgen.derive.spec.schema import units as schema_units
from flmgen.errors import ParameterError

__all__ = ["ETA_MAX", "MAGNITUDE_LIMIT", "BeamParams", "ParameterWarning", "default_params_text", "load_params",
           "params_from_mapping"]

#: BeamParams field -> LinkSpec field (the link part; the rest are ArmSpec fields of the same name)
_LINK = {f: f for f in LINK_FIELDS if f not in ("modes", "joint_mass", "modal_ratios")} | {
    "damping_ratios": "modal_ratios"}


@dataclass(frozen=True)
class BeamParams:
    """Physical parameters of the hub-beam system (SI units): an arm of one link.

    Attributes
    ----------
    length, width, height, youngs_modulus, density, second_moment, hub_inertia : float
        As :class:`~flmgen.derive.spec.arm.LinkSpec` (m, m, m, Pa, kg/m^3, m^4, kg m^2).
    payload_mass, payload_inertia : float or None
        Tip payload mass m_p (kg) and its inertia J_p about the tip (kg m^2); None when absent.
    damping_ratios : tuple of float or None
        Modal damping ratios zeta_i (one per assumed mode): the link's ``modal_ratios``.
    kelvin_voigt : float or None
        Kelvin-Voigt retardation time c (s): D = c K_dd; None when absent.
    gravity : float or None
        Gravitational acceleration g (m/s^2) in the plane of motion; None: horizontal plane.
    foreshortening : bool
        Second-order axial shortening in the kinematics (default False).

    Raises
    ------
    ParameterError
        On construction, for any value outside the limits of :mod:`flmgen.derive.spec.limits`.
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
        link = {spec: getattr(self, field) for field, spec in _LINK.items()}
        arm = arm_from_values([link], {f: getattr(self, f) for f in ARM_FIELDS}, form="beam")
        for field, spec in _LINK.items():
            object.__setattr__(self, field, getattr(arm.links[0], spec))
        for field in ARM_FIELDS:
            object.__setattr__(self, field, getattr(arm, field))

    @classmethod
    def from_arm(cls, arm: ArmSpec) -> BeamParams:
        """The one-link *arm* as BeamParams (its link's ``modes`` is not kept).

        Raises
        ------
        ParameterError
            If the arm has more than one link.
        """
        if arm.n_links != 1:
            raise ParameterError(f"an arm of {arm.n_links} links is not a single beam")
        link = arm.links[0]
        return cls(**{field: getattr(link, spec) for field, spec in _LINK.items()},
                   **{f: getattr(arm, f) for f in ARM_FIELDS})

    def arm(self, modes: int | None = None) -> ArmSpec:
        """The same arm as an :class:`ArmSpec` of one link (with *modes*, if given)."""
        link = LinkSpec(**{spec: getattr(self, field) for field, spec in _LINK.items()}, modes=modes)
        return ArmSpec((link,), **{f: getattr(self, f) for f in ARM_FIELDS})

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
        log_rho_a_l3 = (math.log(self.density) + math.log(self.width) + math.log(self.height)
                        + 3 * math.log(self.length))
        return math.exp(math.log(self.hub_inertia) - log_rho_a_l3)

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
        required = set(_LINK) - {"damping_ratios", "kelvin_voigt"}
        out = {}
        for k, v in asdict(self).items():
            if k not in required and (v is None or v is False):
                continue
            out[k] = list(v) if isinstance(v, tuple) else v
        return out

    def units(self) -> dict[str, str]:
        """Unit of every entry of :meth:`as_dict`."""
        table = schema_units() | {"damping_ratios": schema_units()["modal_ratios"]}
        return {k: table[k] for k in self.as_dict()}

    def digest(self) -> str:
        """SHA-256 of the canonical JSON of the parameters (exact float reprs)."""
        text = json.dumps(self.as_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()


def params_from_mapping(data: dict, source: str = "parameters", n_modes: int | None = None) -> BeamParams:
    """Validate a parsed ``[beam]``-form mapping into :class:`BeamParams`
    (:func:`flmgen.derive.spec.parse.arm_from_mapping`, then :meth:`BeamParams.from_arm`).

    Raises
    ------
    ParameterError
        ``SOURCE: ...`` for every problem; also for an arm of more than one link.

    Warns
    -----
    ParameterWarning
        For each value that looks like a unit mistake.
    """
    arm = arm_from_mapping(data, source, n_modes)
    try:
        return BeamParams.from_arm(arm)
    except ParameterError as exc:
        raise ParameterError(f"{source}: {exc}") from None


def load_params(path: str | Path | None = None, n_modes: int | None = None):
    """Read and validate a parameter file; ``None`` gives the paper's Table 1.

    Parameters
    ----------
    path : str, Path or None
        The TOML file.
    n_modes : int, optional
        The derivation's mode count (the default of the links without ``modes``): the keys whose
        size depends on it are checked here, with the file's name.

    Returns
    -------
    BeamParams or ChainParams
        A :class:`flmgen.derive.spec.chain_params.ChainParams` when the file lists ``[[link]]`` tables.

    Raises
    ------
    ParameterError
        ``FILE: ...`` if the file is missing, unreadable, not valid TOML, or fails validation.
    """
    from flmgen.derive.spec.chain_params import ChainParams

    data, source = read_parameter_file(path)
    arm = arm_from_mapping(data, source, n_modes)
    if file_form(data) == "link":
        return ChainParams.from_arm(arm, source)
    return BeamParams.from_arm(arm)
