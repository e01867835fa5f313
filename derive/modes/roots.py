"""Roots of the frequency equations, in 50-digit arithmetic (shared by the mode families)."""

from __future__ import annotations

import mpmath


def first_roots(func, n: int, step: float = 0.01) -> list:
    """First *n* positive roots of *func* (an mpmath function of u = beta L): bracketing on a grid of
    *step* in u (finer than the roots' spacing), then the Illinois method to 1e-45."""
    roots = []
    u0, g0 = mpmath.mpf(step), func(mpmath.mpf(step))
    while len(roots) < n:
        u1 = u0 + step
        g1 = func(u1)
        if g0 == 0:
            roots.append(u0)
        elif g0 * g1 < 0:
            roots.append(mpmath.findroot(func, (u0, u1), solver="illinois", tol=mpmath.mpf(10) ** (-45)))
        u0, g0 = u1, g1
    return roots
