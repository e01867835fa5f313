"""Reading a description's expressions back into sympy: :func:`parse_expressions`.

The inverse of :func:`flmgen.derive.description.schema.expression_text`. The grammar is restricted
(the arm's symbols, integer literals, ``+ - * / **`` and calls of ``sin``, ``cos``, ``sinc``, ``sqrt``, ``tanh``, ``tanhc``): such a
text is evaluated directly on the symbol table (much faster than :func:`sympy.parse_expr` on the long
sums of big models), anything else goes to :func:`sympy.parse_expr` with the same table.
"""

from __future__ import annotations

import re

import sympy as sp

from flmgen.derive.description.schema import EXPRESSIONS, features_from_dict
from flmgen.derive.dynamics.drive import tanhc
from flmgen.derive.dynamics.factorisation import sinc
from flmgen.derive.dynamics.features import ArmSymbols, make_symbols

_SAFE = re.compile(r"[A-Za-z0-9_ +\-*/().]*")
_INT = re.compile(r"(?<![A-Za-z0-9_.])(\d+)(?![A-Za-z0-9_.])")


def symbol_table(syms: ArmSymbols) -> dict[str, sp.Basic]:
    """Name -> symbol of every name an arm's expressions use (states, accelerations, an equilibrium's
    coordinates ``NAME_eq``, constants, ``sinc``, ``tanhc``)."""
    table = {str(s): s for s in syms.x + syms.qdd + syms.q_eq}
    table.update(syms.constants)
    table["sinc"] = sinc
    table["tanhc"] = tanhc
    return table


def top_level_terms(text: str) -> list[str]:
    """Split sympy's str() of a sum at its top-level ' + ' / ' - ' (signs kept with the terms)."""
    out, depth, start, i = [], 0, 0, 0
    sign = ""
    n = len(text)
    while i < n:
        ch = text[i]
        if ch == "(":
            depth += 1
        elif ch == ")":
            depth -= 1
        elif depth == 0 and ch == " " and i + 2 < n and text[i + 1] in "+-" and text[i + 2] == " ":
            out.append(sign + text[start:i])
            sign = "-" if text[i + 1] == "-" else ""
            i += 3
            start = i
            continue
        i += 1
    out.append(sign + text[start:])
    return out


def parser(table: dict[str, sp.Basic]):
    """A function text -> sympy expression over *table* (module docstring)."""
    namespace = {**table, "sin": sp.sin, "cos": sp.cos, "sqrt": sp.sqrt, "tanh": sp.tanh, "Integer": sp.Integer, "__builtins__": {}}

    def term(text: str) -> sp.Expr:
        if _SAFE.fullmatch(text):
            return sp.sympify(eval(_INT.sub(r"Integer(\1)", text), namespace))  # noqa: S307
        return sp.parse_expr(text, local_dict=table)

    def parse(text: str) -> sp.Expr:
        # the long expanded sums: one Add of the parsed top-level terms (repeated binary + is quadratic)
        return sp.Add(*[term(t) for t in top_level_terms(text)])

    return parse


def parse_expressions(desc: dict) -> dict:
    """The sympy expressions of a description.

    Returns
    -------
    dict
        ``syms`` (:class:`ArmSymbols`), ``features`` (:class:`ArmFeatures`) and every key of
        :data:`flmgen.derive.description.schema.EXPRESSIONS`: a scalar, a column (N, 1) or a
        matrix; ``sdc_numerator`` a dict of matrices.
    """
    features = features_from_dict(desc["features"])
    syms = make_symbols(features)
    parse = parser(symbol_table(syms))

    def convert(value, kind: str):
        if kind == "":
            return parse(value)
        if len(kind) == 1:
            return sp.Matrix(len(value), 1, [parse(e) for e in value])
        return sp.Matrix(len(value), len(value[0]) if value else 0, [parse(e) for row in value for e in row])

    ex = desc["expressions"]
    out = {"syms": syms, "features": features}
    for key, kind in EXPRESSIONS.items():
        value = ex[key]
        out[key] = {k: convert(v, kind) for k, v in value.items()} if key == "sdc_numerator" else convert(value, kind)
    return out
