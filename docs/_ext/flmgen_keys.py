"""The arm's key reference from the schema in code, as table rows (no Sphinx, no docutils: the test suite
checks these rows; ``docs/_ext/flmgen_directives.py`` prints them into the pages at build time).

``.. flmgen-keys::`` is the table of every key of :data:`flmgen.derive.spec.schema.SCHEMA` (both file
forms, unit, accepted values from :data:`~flmgen.derive.spec.schema.LIMITS`, default, meaning and the
run-time name of a parametric model from :mod:`flmgen.derive.parametric`); ``.. flmgen-limits::`` the
numeric limits of :mod:`flmgen.derive.spec.limits`; ``.. flmgen-status:: model|step`` the status codes of
:mod:`flmgen.model.contract` (:func:`status_rows`). Nothing here is typed by hand, so the pages cannot
drift from the parser.
"""

from __future__ import annotations

from flmgen.derive import parametric
from flmgen.derive.spec import limits, schema
from flmgen.model import contract

HEADER = ("``[[link]]`` form", "``[beam]`` form", "unit", "accepted values", "default", "meaning",
          "run-time name (``--parametric``)")


def runtime_names() -> dict[str, str]:
    """The run-time parameter names (a table cell, literals in double backquotes) of each schema field a
    parametric model takes (``link<i>.`` per link; the payload offset is two scalars)."""
    names = {field: f"``link<i>.{field}``" for field, _unit in parametric.BASE_PARAMS}
    names.update({field: f"``link<i>.{name}``" for name, field, _unit, _kind in parametric.LINK_OPTIONAL})
    names.update({field: f"``link<i>.{field}``" for field, _unit, _kind, _when in parametric.LINK_DRIVE})
    names.update({field: f"``{name}``" for name, field, _unit, _kind in parametric.ARM_OPTIONAL})
    names["payload_offset"] = ", ".join(f"``{name}``" for name, _index in parametric.OFFSET_PARAMS)
    return names


def _unit(text: str) -> str:
    return text.replace("^2", "²").replace("^3", "³").replace("^4", "⁴").replace("ohm", "Ω") if text else "–"


def key_rows() -> list[tuple[str, ...]]:
    """One row of cells per key of the schema, in the schema's order (cells as in :data:`HEADER`)."""
    runtime = runtime_names()
    rows = []
    for key in schema.SCHEMA:
        rows.append((
            f"``{key.link_key}``",
            f"``{key.beam_key}``" if key.beam_key else "–",
            _unit(key.unit),
            schema.LIMITS[key.limit],
            "required" if key.default is None else key.default,
            key.meaning,
            runtime.get(key.field, "– (fixed when derived)"),
        ))
    return rows


def limit_rows() -> list[tuple[str, str]]:
    """The numeric limits of the parser: (name, value and meaning)."""
    return [
        ("links per arm", f"1 to {limits.MAX_LINKS}"),
        ("modes per link", f"0 (a rigid link) to {limits.MAX_LINK_MODES}"),
        ("magnitude of every value and of rho A, rho A L³, EI, EI/L³, sqrt(EI/rho A)/L²",
         f"0 or within [{1 / limits.MAGNITUDE_LIMIT:g}, {limits.MAGNITUDE_LIMIT:g}] (SI)"),
        ("eta = J_h / (rho A L³) per link", f"at most {limits.ETA_MAX:g} (beyond it the hub is a clamp)"),
        ("mode families", ", ".join(limits.SHAPE_FAMILIES)),
    ]


def status_rows(which: str) -> list[tuple[str, str, str]]:
    """The status codes of the C model (``model``) or of the embedded step (``step``): (code, name, meaning)."""
    table = {"model": contract.MODEL_STATUS, "step": contract.STEP_STATUS}[which]
    prefix = "MODEL" if which == "model" else "STEP"
    return [(str(c), f"``NAME_{prefix}_{n}``", m) for c, n, m in table]
