"""The one parser of parameter files: both file forms into an :class:`~flmgen.derive.spec.arm.ArmSpec`.

A file with ``[[link]]`` tables is an arm of those links; any other file is the ``[beam]`` form,
an arm of one link (the keys of both forms: :mod:`flmgen.derive.spec.schema`). The same arm in
either form gives the same :class:`~flmgen.derive.spec.arm.ArmSpec`. Table 1 of the reference
paper ships as the default (``flmgen/data/table1.toml``).

Every problem (a missing or unreadable file, malformed TOML, an unknown or missing table or key,
a value outside the limits of :mod:`flmgen.derive.spec.limits`) is one
:class:`~flmgen.errors.ParameterError` ``FILE: parameter 'KEY' ...`` (the command line prints it
as one ``error:`` line, exit status 2). Values that look like unit mistakes are issued as
:class:`~flmgen.derive.spec.limits.ParameterWarning`.
"""

from __future__ import annotations

import tomllib
import warnings
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path

from flmgen.derive.spec.arm import ArmSpec, LinkSpec
from flmgen.derive.spec.limits import ParameterWarning, check_link, check_value, unit_warnings
from flmgen.derive.spec.schema import ARM_FIELDS, BY_FIELD, LINK_FIELDS, Key, arm_tables, beam_tables, key_name, link_keys
from flmgen.errors import ParameterError

#: source name of the default parameters in messages
DEFAULT_SOURCE = "Table 1 defaults"


def default_text() -> str:
    """The TOML text of the default arm (the paper's Table 1, ``[beam]`` form)."""
    return resources.files("flmgen.data").joinpath("table1.toml").read_text()


def source_name(path: str | Path | None) -> str:
    """The name every message about the parameter file *path* starts with (None: the default)."""
    return DEFAULT_SOURCE if path is None else str(Path(path))


def read_parameter_file(path: str | Path | None = None) -> tuple[dict, str]:
    """Read and parse a TOML parameter file (not yet validated).

    Parameters
    ----------
    path : str, Path or None
        The file; None: the default (Table 1).

    Returns
    -------
    data : dict
        The parsed TOML.
    source : str
        The name every message about the file starts with (the path as given).

    Raises
    ------
    ParameterError
        The file is missing, unreadable, not UTF-8 or not valid TOML.
    """
    if path is None:
        text, source = default_text(), DEFAULT_SOURCE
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
        return tomllib.loads(text), source
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{source}: malformed TOML: {exc}") from None


def file_form(data: object) -> str:
    """``"link"`` for a mapping with ``[[link]]`` tables, else ``"beam"``."""
    return "link" if isinstance(data, dict) and "link" in data else "beam"


def load_arm(path: str | Path | None = None, n_modes: int | None = None) -> ArmSpec:
    """Read and validate a parameter file of either form; None gives the paper's Table 1.

    Parameters
    ----------
    path : str, Path or None
        The TOML file.
    n_modes : int, optional
        The derivation's mode count (0..12): the links without ``modes`` get it, and the keys
        whose size depends on it are checked here, with the file's name.

    Returns
    -------
    ArmSpec

    Raises
    ------
    ParameterError
        ``FILE: ...`` for every problem (module docstring).

    Warns
    -----
    ParameterWarning
        ``FILE: ...`` per value that looks like a unit mistake.
    """
    data, source = read_parameter_file(path)
    return arm_from_mapping(data, source, n_modes)


def arm_from_mapping(data: dict, source: str = "parameters", n_modes: int | None = None) -> ArmSpec:
    """Validate a parsed parameter mapping (the TOML structure, either form) into an ArmSpec.

    Parameters
    ----------
    data : dict
        The parsed TOML: ``[beam]``, ``[hub]`` and optional tables, or ``[[link]]`` tables
        (``{"link": [{...}, ...]}``), with optional ``[payload]``, ``[gravity]``, ``[options]``.
    source : str
        Name every message starts with (usually the file name).
    n_modes : int, optional
        The derivation's mode count (0..12): the links without ``modes`` get it (with the
        ``modal_ratios`` count checked); None leaves their modes unset.

    Returns
    -------
    ArmSpec

    Raises
    ------
    ParameterError
        ``SOURCE: ...`` naming the table or key: unknown or missing tables and keys, ``[beam]``,
        ``[hub]`` or ``[damping]`` mixed with ``[[link]]``, non-numbers, NaN/inf, values outside
        the hard limits of :mod:`flmgen.derive.spec.limits`.

    Warns
    -----
    ParameterWarning
        ``SOURCE: ...`` per value that looks like a unit mistake (the slenderness one not for a
        rigid link).
    """
    if n_modes is not None:
        n_modes = check_value("--modes", n_modes, "modes")
    form = file_form(data)
    try:
        links, values = _link_form(data) if form == "link" else _beam_form(data)
        arm = arm_from_values(_with_second_moment(links, form), values, form, n_modes)
    except ParameterError as exc:
        raise ParameterError(f"{source}: {exc}") from None
    for i, link in enumerate(arm.links, 1):  # modes None: the derivation's default (--modes >= 1), it bends
        fields = {f: getattr(link, f) for f in LINK_FIELDS}
        for message in unit_warnings(fields, _namer(form, i), bending=link.modes != 0):
            warnings.warn(f"{source}: {message}", ParameterWarning, stacklevel=2)
    return arm


def arm_from_dict(raw: object, source: str = "arm") -> ArmSpec:
    """The inverse of :meth:`ArmSpec.as_dict`, validated like a file (keys named as in ``[[link]]``).

    Parameters
    ----------
    raw : dict
        ``{"links": [{field: value}, ...], "payload_mass"?, ...}``.
    source : str
        Name every message starts with.

    Raises
    ------
    ParameterError
        ``SOURCE: ...`` for a malformed dict or any invalid value.
    """
    if not isinstance(raw, dict) or not isinstance(raw.get("links"), list):
        raise ParameterError(f"{source}: 'links' must be a list of links")
    unknown = sorted(set(raw) - {"links", *ARM_FIELDS})
    if unknown:
        raise ParameterError(f"{source}: unknown parameter {unknown[0]!r} (known: "
                             f"{', '.join(sorted({'links', *ARM_FIELDS}))})")
    by_field = {k.field: name for name, k in link_keys().items()}
    mapping: dict = {"link": [{by_field.get(f, f): v for f, v in link.items()} if isinstance(link, dict) else link
                              for link in raw["links"]]}
    for field in ARM_FIELDS:
        if field in raw:
            table, key = BY_FIELD[field].link_key.split(".")
            mapping.setdefault(table, {})[key] = raw[field]
    return arm_from_mapping(mapping, source)


def arm_from_values(links: Sequence[Mapping[str, object]], values: Mapping[str, object] | None = None,
                    form: str = "link", n_modes: int | None = None) -> ArmSpec:
    """Check raw field values under the key names of a file form, then construct the arm.

    Parameters
    ----------
    links : sequence of mapping
        Per link, field of :data:`~flmgen.derive.spec.schema.LINK_FIELDS` -> value (``second_moment``
        required: the parser fills in its default).
    values : mapping, optional
        Field of :data:`~flmgen.derive.spec.schema.ARM_FIELDS` -> value.
    form : {"beam", "link"}
        How the messages name the keys (:func:`~flmgen.derive.spec.schema.key_name`).
    n_modes : int, optional
        The mode count of the links without ``modes``.

    Raises
    ------
    ParameterError
        The first violated limit, naming its key (no file prefix).
    """
    specs = []
    for i, raw in enumerate(links, 1):
        raw = dict(raw)
        if raw.get("modes") is None and n_modes is not None:
            raw["modes"] = n_modes
        specs.append(LinkSpec(**check_link(raw, _namer(form, i))))
    return ArmSpec(tuple(specs), **(values or {}))


def _namer(form: str, i: int):
    return lambda field: key_name(field, form, i)


def _with_second_moment(links: list[dict], form: str) -> list[dict]:
    """The links with ``second_moment`` filled in where absent: height * width**3 / 12."""
    out = []
    for i, raw in enumerate(links, 1):
        raw = dict(raw)
        if raw.get("second_moment") is None:
            name = _namer(form, i)
            width, height = (check_value(name(f), raw.get(f), "positive", BY_FIELD[f].unit) for f in ("width", "height"))
            raw["second_moment"] = height * width**3 / 12.0
        out.append(raw)
    return out


def _read_table(section: object, table: str, keys: dict[str, Key], prefix: str) -> dict:
    """{field: value} of one table, refusing a non-table, unknown keys and missing required keys."""
    if not isinstance(section, dict):
        raise ParameterError(f"[{table}] must be a table")
    for key in section:
        if key not in keys:
            raise ParameterError(f"unknown parameter '{prefix}{key}' (known: {', '.join(sorted(keys))})")
    for key, spec in keys.items():
        if spec.default is None and key not in section:
            raise ParameterError(f"missing parameter '{prefix}{key}'")
    return {keys[key].field: value for key, value in section.items()}


def _arm_values(data: dict) -> dict:
    """The arm-scope tables of either form ([payload], [gravity], [options])."""
    values: dict = {}
    for table, keys in arm_tables().items():
        if table in data:
            values.update(_read_table(data[table], table, keys, f"{table}."))
    values.setdefault("foreshortening", False)
    return values


def _beam_form(data: object) -> tuple[list[dict], dict]:
    """The ``[beam]`` form: one link's raw values and the arm-scope values."""
    tables = beam_tables()
    if not isinstance(data, dict):
        raise ParameterError("expected tables [beam] and [hub] (one link), or [[link]] tables")
    for table in data:
        if table not in tables:
            raise ParameterError(f"unknown table [{table}] (expected {', '.join(sorted(tables))})")
    link: dict = {}
    values: dict = {}
    for table, keys in tables.items():
        if table not in data:
            if all(k.scope == "link" for k in keys.values()) and any(k.default is None for k in keys.values()):
                raise ParameterError(f"missing table [{table}]")
            continue
        # a table may hold keys of both scopes ([options]: foreshortening and the link's shapes)
        for field, value in _read_table(data[table], table, keys, f"{table}.").items():
            (link if BY_FIELD[field].scope == "link" else values)[field] = value
    values.setdefault("foreshortening", False)
    return [link], values


def _link_form(data: dict) -> tuple[list[dict], dict]:
    """The ``[[link]]`` form: each link's raw values and the arm-scope values."""
    single = {table: keys for table, keys in beam_tables().items() if all(k.scope == "link" for k in keys.values())}
    allowed = {"link", *arm_tables()}
    for table in data:
        if table in single:
            given = ", ".join(k.link_key for k in single[table].values())
            raise ParameterError(f"[{table}] and [[link]] exclude each other: give {given} in each [[link]]")
        if table not in allowed:
            raise ParameterError(f"unknown table [{table}] (expected {', '.join(sorted(allowed))})")
    raw = data["link"]
    if not isinstance(raw, list) or not all(isinstance(t, dict) for t in raw):
        raise ParameterError("'link' must be an array of tables ([[link]])")
    keys = link_keys()
    return [_read_table(section, "link", keys, f"link[{i}].") for i, section in enumerate(raw, 1)], _arm_values(data)
