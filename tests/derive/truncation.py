"""The second-order part of a single-link model's expressions in the elastic coordinates.

Counting delta_k, delta_k' and delta_k'' as first order and theta, theta' as of order zero, the
truncated foreshortening model keeps the kinetic energy to second order: T_2. Its equations follow
from T_2 by Lagrange's equations, which lower the order by one per elastic index: an entry of M at
(a, b) keeps the terms of degree <= 2 - w_a - w_b in the elastic symbols (w = 1 on a modal
coordinate, 0 on theta), a row r of h or of -h - K q - D q' the terms of degree <= 2 - w_r, an SDC
numerator or Jacobian entry at (r, state k) those of degree <= 2 - w_r - w_k. The exact model's
expressions cut this way are the truncated model's (tests/derive/dynamics/test_exact_foreshortening.py,
tests/derive/dynamics/test_arm_single.py).
"""

from __future__ import annotations

import sympy as sp


def cut(expr: sp.Expr, elastic: set, order: int) -> sp.Expr:
    """The terms of *expr* of total degree <= *order* in the *elastic* symbols (*expr* polynomial in them)."""
    if order < 0:
        return sp.Integer(0)
    keep = []
    for t in sp.Add.make_args(sp.expand(expr)):
        deg = sum(int(e) for b, e in t.as_powers_dict().items() if b in elastic)
        if deg <= order:
            keep.append(t)
    return sp.Add(*keep)


def elastic_symbols(syms) -> set:
    """delta_k, delta_k', delta_k'' of a single-link ArmSymbols (or the route's Symbols with qdd)."""
    return set(syms.q[1:]) | set(syms.qd[1:]) | set(syms.qdd[1:])


def weights(n_coords: int, states: bool = False) -> list[int]:
    """w per coordinate (theta 0, the modes 1), or per state (each coordinate twice) with *states*."""
    w = [0] + [1] * (n_coords - 1)
    return [v for v in w for _ in range(2)] if states else w


def second_order(m: sp.Matrix, elastic: set, rows: list[int], cols: list[int]) -> sp.Matrix:
    """Every entry (r, k) of *m* cut at 2 - rows[r] - cols[k]."""
    return sp.Matrix(m.rows, m.cols, lambda r, k: cut(m[r, k], elastic, 2 - rows[r] - cols[k]))
