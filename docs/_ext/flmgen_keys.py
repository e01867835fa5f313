"""Sphinx directives that print the arm's key reference from the schema in code, at build time.

``.. flmgen-keys::`` is the table of every key of :data:`flmgen.derive.spec.schema.SCHEMA` (both file
forms, unit, accepted values from :data:`~flmgen.derive.spec.schema.LIMITS`, default, meaning and the
run-time name of a parametric model from :mod:`flmgen.derive.parametric`); ``.. flmgen-limits::`` the
numeric limits of :mod:`flmgen.derive.spec.limits`; ``.. flmgen-status:: model|step`` the status codes of
:mod:`flmgen.model.contract`. Nothing here is typed by hand, so the pages cannot
drift from the parser. :func:`key_rows` is what the tests check.
"""

from __future__ import annotations

import re

from docutils import nodes
from docutils.parsers.rst import Directive

from flmgen.derive import parametric
from flmgen.derive.spec import limits, schema
from flmgen.model import contract

HEADER = ("``[[link]]`` form", "``[beam]`` form", "unit", "accepted values", "default", "meaning",
          "run-time name (``--parametric``)")


def runtime_names() -> dict[str, str]:
    """The run-time parameter name of each schema field a parametric model takes (``link<i>.`` per link)."""
    names = {field: f"link<i>.{field}" for field, _unit in parametric.BASE_PARAMS}
    names.update({field: f"link<i>.{name}" for name, field, _unit, _kind in parametric.LINK_OPTIONAL})
    names.update({field: name for name, field, _unit, _kind in parametric.ARM_OPTIONAL})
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
            f"``{runtime[key.field]}``" if key.field in runtime else "– (fixed when derived)",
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


def _table(header: tuple[str, ...], rows: list[tuple[str, ...]], widths: list[int]) -> tuple:
    """The table as (header, rows, widths): cells are text with ``literal`` spans."""
    return header, rows, widths


def _cell(text: str) -> nodes.entry:
    """A table cell of *text*, double-backquoted spans and ``--options`` as literals (the same under every parser)."""
    para = nodes.paragraph()
    for k, part in enumerate(re.split(r"``(.+?)``|(?<![\w-])(--[a-z][a-z-]*)", text)):
        if part is None or not part:
            continue
        if k % 3:   # a ``literal`` or a command-line option (kept from the smart quotes' en dash)
            para += nodes.literal(part, part)
        else:
            para += nodes.Text(part)
    entry = nodes.entry()
    entry += para
    return entry


def _table_node(header: tuple[str, ...], rows: list[tuple[str, ...]], widths: list[int]) -> nodes.table:
    table = nodes.table(classes=["flmgen-generated"])
    group = nodes.tgroup(cols=len(header))
    table += group
    for w in widths:
        group += nodes.colspec(colwidth=w)
    head, body = nodes.thead(), nodes.tbody()
    for parent, cells_list in ((head, [header]), (body, rows)):
        for cells in cells_list:
            row = nodes.row()
            for cell in cells:
                row += _cell(cell)
            parent += row
    group += head
    group += body
    return table


class _Generated(Directive):
    has_content = False

    def lines(self) -> tuple:  # pragma: no cover - overridden
        raise NotImplementedError

    def run(self):
        return [_table_node(*self.lines())]


class KeysDirective(_Generated):
    """The key table of :data:`flmgen.derive.spec.schema.SCHEMA`."""

    def lines(self) -> tuple:
        return _table(HEADER, key_rows(), [12, 12, 6, 14, 10, 34, 12])


class LimitsDirective(_Generated):
    """The numeric limits of :mod:`flmgen.derive.spec.limits`; ``.. flmgen-status:: model|step`` the status codes of
:mod:`flmgen.model.contract`."""

    def lines(self) -> tuple:
        return _table(("limit", "value"), limit_rows(), [40, 60])


class StatusDirective(_Generated):
    """The status codes of the C model (``model``) or of the embedded step (``step``), from the contract."""

    required_arguments = 1

    def lines(self) -> tuple:
        table = {"model": contract.MODEL_STATUS, "step": contract.STEP_STATUS}[self.arguments[0]]
        prefix = "MODEL" if self.arguments[0] == "model" else "STEP"
        return _table(("code", "name", "meaning"), [(str(c), f"``NAME_{prefix}_{n}``", m) for c, n, m in table],
                      [6, 24, 70])


def setup(app):
    app.add_directive("flmgen-status", StatusDirective)
    app.add_directive("flmgen-keys", KeysDirective)
    app.add_directive("flmgen-limits", LimitsDirective)
    return {"version": "1", "parallel_read_safe": True}
