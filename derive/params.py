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

Table 1 of the reference paper ships as the default (``flmgen/data/table1.toml``).
Every problem (unknown or missing key, a non-number, NaN/inf, a non-positive
value, a malformed file) raises :class:`flmgen.errors.ParameterError` naming it.
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from dataclasses import asdict, dataclass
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

UNITS: dict[str, str] = {field: unit for field, _, unit in _SCHEMA.values()}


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
    """

    length: float
    width: float
    height: float
    youngs_modulus: float
    density: float
    second_moment: float
    hub_inertia: float

    @property
    def rho_a(self) -> float:
        """Mass per unit length rho*A (kg/m)."""
        return self.density * self.width * self.height

    @property
    def ei(self) -> float:
        """Flexural rigidity E*I (N m^2)."""
        return self.youngs_modulus * self.second_moment

    def as_dict(self) -> dict[str, float]:
        """The parameters as a plain dict (SI)."""
        return asdict(self)

    def digest(self) -> str:
        """SHA-256 of the canonical JSON of the parameters (exact float reprs)."""
        text = json.dumps(self.as_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()


def _number(key: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"parameter '{key}' must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"parameter '{key}' must be finite, got {value!r}")
    if value <= 0.0:
        raise ParameterError(f"parameter '{key}' must be positive, got {value!r}")
    return value


def params_from_mapping(data: dict, source: str = "parameters") -> BeamParams:
    """Validate a parsed parameter mapping (the TOML structure) into :class:`BeamParams`.

    Parameters
    ----------
    data : dict
        ``{"beam": {...}, "hub": {...}}`` as read from TOML.
    source : str
        Name used in error messages (usually the file name).

    Raises
    ------
    ParameterError
        On any unknown, missing, non-numeric, non-finite or non-positive entry.
    """
    if not isinstance(data, dict):
        raise ParameterError(f"{source}: expected tables [beam] and [hub]")
    tables = {t for t, _ in _SCHEMA}
    for table in data:
        if table not in tables:
            raise ParameterError(
                f"{source}: unknown table [{table}] (expected {', '.join(sorted(tables))})"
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
                values[field] = _number(f"{table}.{key}", section[key])
            elif required:
                raise ParameterError(f"{source}: missing parameter '{table}.{key}'")
    if "second_moment" not in values:
        values["second_moment"] = values["height"] * values["width"] ** 3 / 12.0
    return BeamParams(**values)


def default_params_text() -> str:
    """The TOML text of the default beam (the paper's Table 1)."""
    return resources.files("flmgen.data").joinpath("table1.toml").read_text()


def load_params(path: str | Path | None = None) -> BeamParams:
    """Read and validate a parameter file; ``None`` gives the paper's Table 1.

    Raises
    ------
    ParameterError
        If the file is missing, not valid TOML, or fails validation.
    """
    if path is None:
        text, source = default_params_text(), "Table 1 defaults"
    else:
        p = Path(path)
        try:
            text = p.read_text()
        except FileNotFoundError:
            raise ParameterError(f"parameter file not found: {p}") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ParameterError(f"cannot read parameter file {p}: {exc}") from None
        source = str(p)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{source}: malformed TOML: {exc}") from None
    return params_from_mapping(data, source)
