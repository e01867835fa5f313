"""Sphinx directives that print the tables of :mod:`flmgen_keys` into the pages at build time.

``.. flmgen-keys::`` the key table, ``.. flmgen-limits::`` the parser's numeric limits,
``.. flmgen-status:: model|step`` the status codes of the C model or of the embedded step.
"""

from __future__ import annotations

import re

from docutils import nodes
from docutils.parsers.rst import Directive
from flmgen_keys import HEADER, key_rows, limit_rows, status_rows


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
        return HEADER, key_rows(), [12, 12, 6, 14, 10, 34, 12]


class LimitsDirective(_Generated):
    """The numeric limits of :mod:`flmgen.derive.spec.limits`."""

    def lines(self) -> tuple:
        return ("limit", "value"), limit_rows(), [40, 60]


class StatusDirective(_Generated):
    """The status codes of the C model (``model``) or of the embedded step (``step``), from the contract."""

    required_arguments = 1

    def lines(self) -> tuple:
        return ("code", "name", "meaning"), status_rows(self.arguments[0]), [6, 24, 70]


def setup(app):
    app.add_directive("flmgen-status", StatusDirective)
    app.add_directive("flmgen-keys", KeysDirective)
    app.add_directive("flmgen-limits", LimitsDirective)
    return {"version": "1", "parallel_read_safe": True}
