"""Printing expressions as code: the NumPy and C printers and the CSE blocks of the generated functions.

One ``sympy.cse`` runs over all outputs of each generated function (:class:`CseBlocks`); the same
reduced expressions are printed as Python and as C, so both modules compute exactly the same
arithmetic. Terms are printed in sympy's own argument order (canonical and deterministic, and
several times faster to print than the sorted default on the long sums of big models).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import sympy as sp
from sympy.printing.c import C99CodePrinter
from sympy.printing.pycode import PythonCodePrinter

#: printer settings: terms in sympy's own argument order
_ORDER = {"order": "none"}


@dataclass
class Block:
    """Straight-line code of one generated function: CSE temporaries, then outputs.

    Attributes
    ----------
    temps : list of (str, str)
        (name, expression code).
    outputs : list of (str, str)
        (target code, expression code); with *skip_zero* the zero entries are omitted (the target
        is preallocated with zeros).
    """

    temps: list = field(default_factory=list)
    outputs: list = field(default_factory=list)

    def names(self) -> set[str]:
        """Every identifier the block's code uses."""
        return {w for pair in (*self.temps, *self.outputs) for code in pair
                for w in re.findall(r"[A-Za-z_][A-Za-z0-9_]*", code)}


class _Memo:
    """Each composite subexpression printed once per printer: the same text, memoised on the
    expression (CSE temporaries and outputs share their factors). A print that records something
    on the printer (an unsupported function, a number symbol, a module import) is not memoised."""

    def _memo_state(self) -> tuple[int, int, int]:
        imports = getattr(self, "module_imports", {})
        return (len(getattr(self, "_not_supported", ())), len(getattr(self, "_number_symbols", ())),
                sum(len(v) for v in imports.values()))

    def _print(self, expr, **kwargs) -> str:
        if kwargs or not isinstance(expr, sp.Basic) or not expr.args:
            return super()._print(expr, **kwargs)
        memo = self.__dict__.setdefault("_memo", {})
        out = memo.get(expr)
        if out is None:
            before = self._memo_state()
            out = super()._print(expr)
            if self._memo_state() == before:
                memo[expr] = out
        return out


class PyPrinter(_Memo, PythonCodePrinter):
    """Plain Python arithmetic: NumPy sin, cos, tanh and sqrt, the module's ``_sinc`` and ``_tanhc``, small powers as products."""

    def __init__(self):
        super().__init__(dict(_ORDER))

    def _print_sin(self, expr):
        return f"np.sin({self._print(expr.args[0])})"

    def _print_cos(self, expr):
        return f"np.cos({self._print(expr.args[0])})"

    def _print_tanh(self, expr):
        return f"np.tanh({self._print(expr.args[0])})"

    def _print_Function(self, expr):
        if expr.func.__name__ == "sinc":
            return f"_sinc({self._print(expr.args[0])})"
        if expr.func.__name__ == "tanhc":
            return f"_tanhc({self._print(expr.args[0])})"
        return super()._print_Function(expr)

    def _print_Pow(self, expr, rational=False):
        base, exp = expr.as_base_exp()
        if exp.is_Integer and 2 <= int(exp) <= 4:
            b = self.parenthesize(base, 100)
            return "(" + "*".join([b] * int(exp)) + ")"  # parenthesised: it may stand in a denominator
        if exp == sp.S.Half:
            return f"np.sqrt({self._print(base)})"
        return super()._print_Pow(expr, rational=rational)


class CPrinter(_Memo, C99CodePrinter):
    """C99 with symbols mapped to their slots (``x[i]``, ``q[i]``, ``c->K``, file-scope constants)
    and small powers as products."""

    def __init__(self, slots: dict[str, str]):
        super().__init__(dict(_ORDER))
        self._slots = slots

    def _print_Symbol(self, expr):
        return self._slots.get(expr.name, expr.name)

    def _print_Function(self, expr):
        if expr.func.__name__ == "sinc":
            return f"sinc_({self._print(expr.args[0])})"
        if expr.func.__name__ == "tanhc":
            return f"tanhc_({self._print(expr.args[0])})"
        return super()._print_Function(expr)

    def _print_Pow(self, expr):
        base, exp = expr.as_base_exp()
        if exp.is_Integer and 2 <= int(exp) <= 4:
            b = self.parenthesize(base, 100)
            return "(" + "*".join([b] * int(exp)) + ")"
        return super()._print_Pow(expr)


class CseBlocks:
    """:class:`Block` factory with one ``sympy.cse`` per generated function, shared by the NumPy and
    the C rendering (same expressions in the same order: the CSE runs once, the result is printed
    twice)."""

    def __init__(self):
        self._cse: dict = {}

    def __call__(self, targets: list[tuple[str, sp.Expr]], printer, prefix: str = "t",
                 skip_zero: bool = True) -> Block:
        exprs = tuple(e for _, e in targets)
        key = (exprs, prefix)
        if key not in self._cse:
            self._cse[key] = sp.cse(list(exprs), symbols=sp.numbered_symbols(prefix), order="canonical")
        temps, reduced = self._cse[key]
        blk = Block()
        blk.temps = [(str(s), printer.doprint(e)) for s, e in temps]
        for (target, _), e in zip(targets, reduced):
            if skip_zero and e == 0:
                continue
            blk.outputs.append((target, printer.doprint(e)))
        return blk


def entries(name: str, m: sp.Matrix, flat: bool, symmetric: bool = False) -> list[tuple[str, sp.Expr]]:
    """(target, expression) of every entry of *m* (the upper triangle if *symmetric*): ``name[i, j]``
    (NumPy) or, with *flat*, ``name[i * cols + j]`` (C, row-major)."""
    cols = m.shape[1]
    return [(f"{name}[{i * cols + j}]" if flat else f"{name}[{i}, {j}]", m[i, j])
            for i in range(m.shape[0]) for j in range(cols) if not (symmetric and j < i)]


def items(name: str, v: sp.Matrix) -> list[tuple[str, sp.Expr]]:
    """(``name[i]``, expression) of every entry of the column *v*."""
    return [(f"{name}[{i}]", e) for i, e in enumerate(v)]
