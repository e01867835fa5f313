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


def top_level_factors(text: str) -> list[tuple[str, str]] | None:
    """Split a term's text at its top-level ``*`` and ``/`` (not ``**``): [(operator, factor)], the
    first operator ``""``; None if the text has no top-level product (a single factor)."""
    out, depth, start, op = [], 0, 0, ""
    n = len(text)
    i = 0
    while i < n:
        ch = text[i]
        if ch == "(":
            depth += 1
        elif ch == ")":
            depth -= 1
        elif depth == 0 and ch == "*" and i + 1 < n and text[i + 1] == "*":
            i += 2
            continue
        elif depth == 0 and ch in "*/":
            out.append((op, text[start:i]))
            op, start = ch, i + 1
        i += 1
    if not out:
        return None
    out.append((op, text[start:]))
    return out


def parser(table: dict[str, sp.Basic]):
    """A function text -> sympy expression over *table* (module docstring).

    A sum is parsed term by term, a term of the restricted grammar factor by factor, left to right
    (as Python evaluates it, so the tree is the one ``eval`` of the whole text builds), each distinct
    factor once: the long collected sums of a derivation repeat their coefficient polynomials and
    cos/sin factors thousands of times.
    """
    namespace = {**table, "sin": sp.sin, "cos": sp.cos, "sqrt": sp.sqrt, "tanh": sp.tanh, "Integer": sp.Integer, "__builtins__": {}}
    factors: dict[str, sp.Expr] = {}
    terms: dict[str, sp.Expr] = {}

    def evaluate(text: str) -> sp.Expr:
        return sp.sympify(eval(_INT.sub(r"Integer(\1)", text), namespace))  # noqa: S307

    def factor(text: str) -> sp.Expr:
        out = factors.get(text)
        if out is None:
            out = factors[text] = evaluate(text)
        return out

    def term(text: str) -> sp.Expr:
        out = terms.get(text)
        if out is not None:
            return out
        if not _SAFE.fullmatch(text):
            out = sp.parse_expr(text, local_dict=table)
        else:
            parts = top_level_factors(text)
            if parts is None:
                out = factor(text)
            else:
                args = [factor(f) if op != "/" else sp.Pow(factor(f), -1) for op, f in parts]
                if args[0].is_Rational and args[1].is_Add:
                    # a number times a sum distributes (binary sympy.Mul): left to right, as eval does
                    out = args[0]
                    for a in args[1:]:
                        out = out * a
                else:   # one flatten: the canonical product the left-to-right products build
                    out = sp.Mul(*args)
        terms[text] = out
        return out

    def parse(text: str) -> sp.Expr:
        # the long expanded sums: one Add of the parsed top-level terms (repeated binary + is quadratic)
        return sp.Add(*[term(t) for t in top_level_terms(text)])

    return parse


#: content hash -> the expressions of a description derived in this process (:func:`remember`)
_DERIVED: dict[str, dict] = {}
_DERIVED_MAX = 8


def _shaped(desc: dict, convert) -> dict:
    """``syms``, ``features`` and every expression of *desc* in its shape, each entry by *convert*
    (text or value -> sympy expression)."""
    features = features_from_dict(desc["features"])
    syms = make_symbols(features)

    def shaped(value, kind: str):
        if kind == "":
            return convert(value)
        if len(kind) == 1:
            return sp.Matrix(len(value), 1, [convert(e) for e in value])
        return sp.Matrix(len(value), len(value[0]) if value else 0, [convert(e) for row in value for e in row])

    out = {"syms": syms, "features": features}
    for key, kind in EXPRESSIONS.items():
        value = desc["expressions"][key]
        out[key] = {k: shaped(v, kind) for k, v in value.items()} if key == "sdc_numerator" else shaped(value, kind)
    return out


def _round_trips(e: sp.Basic, seen: set) -> bool:
    """Whether parsing ``str(e)`` builds *e* again: False where a product holds a number (not 1) and
    a sum (``-(a + b)*c`` parses as ``(-a - b)*c``, a number times a sum distributing)."""
    if not e.args or e in seen:
        return True
    if e.is_Mul and e.args[0].is_Number and e.args[0] != 1 and any(a.is_Add for a in e.args):
        return False
    if all(_round_trips(a, seen) for a in e.args):
        seen.add(e)
        return True
    return False


def remember(desc: dict, values: dict) -> None:
    """Keep the expressions a derivation printed into *desc* (its ``content_hash`` set), *values* by
    the keys of :data:`EXPRESSIONS`, so that :func:`parse_expressions` of *desc* in this process
    returns them without reading the text back: each entry whose text parses back to it
    (:func:`_round_trips`) as it is, any other parsed from its text, so that the result is the
    tree :func:`parse_expressions` builds from the text in any process."""
    parse = parser(symbol_table(make_symbols(features_from_dict(desc["features"]))))
    seen: set = set()

    def entry(e, text: str):
        return e if _round_trips(e, seen) else parse(text)

    def rows(value, texts, kind: str):
        if kind == "":
            return entry(value, texts)
        if len(kind) == 1:
            return [entry(e, t) for e, t in zip(value, texts)]
        return [[entry(value[i, j], t) for j, t in enumerate(row)] for i, row in enumerate(texts)]

    ex = desc["expressions"]
    kept = {key: ({k: rows(v, ex[key][k], kind) for k, v in values[key].items()} if key == "sdc_numerator"
                  else rows(values[key], ex[key], kind)) for key, kind in EXPRESSIONS.items()}
    while len(_DERIVED) >= _DERIVED_MAX:
        _DERIVED.pop(next(iter(_DERIVED)))
    _DERIVED[desc["content_hash"]] = _shaped({**desc, "expressions": kept}, lambda e: e)


def parse_expressions(desc: dict) -> dict:
    """The sympy expressions of a description.

    Returns
    -------
    dict
        ``syms`` (:class:`ArmSymbols`), ``features`` (:class:`ArmFeatures`) and every key of
        :data:`flmgen.derive.description.schema.EXPRESSIONS`: a scalar, a column (N, 1) or a
        matrix; ``sdc_numerator`` a dict of matrices. A description derived in this process
        (:func:`remember`) is not parsed again.
    """
    known = _DERIVED.get(desc.get("content_hash"))
    if known is not None:
        return {k: dict(v) if isinstance(v, dict) else v for k, v in known.items()}
    features = features_from_dict(desc["features"])
    return _shaped(desc, parser(symbol_table(make_symbols(features))))
