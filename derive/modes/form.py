"""The stable form of a mode shape and the quadrature every modal integral uses (50-digit).

Every shape is stored as

    phi(s) = a e^{beta (s - L)} + b e^{-beta s} + c cos(beta s) + d sin(beta s) + e s/L [+ f]

(the constant f only where a shape has one: the hub-exact shape of a link clamped at a hub radius,
whose elastic part subtracts the rigid motion (r0 + s) theta; its coefficients are then six; no term
grows beyond O(1) on [0, L], unlike cosh - sigma sinh, which cancels e^{beta L}-sized terms and has
lost all double-precision digits by mode 6 or so), normalised to integral_0^L phi^2 ds = L
with phi(L) > 0. :func:`shape_mp` evaluates it in mpmath, :func:`shape_values` in double precision;
:func:`gl_nodes` are the Gauss-Legendre nodes of every integral on [0, L].
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import mpmath
import numpy as np

#: digits of every root, shape coefficient and integral (rounded once to double)
DPS = 50
#: Gauss-Legendre degree: 3 * 2**6 = 192 nodes on [0, L]
GL_DEGREE = 7


@dataclass(frozen=True)
class ModeShape:
    """One mode shape in the stable form (module docstring).

    Attributes
    ----------
    beta : float
        Wave number beta_i (1/m).
    coeffs : tuple of float, (5,) or (6,)
        (a, b, c, d, e), or (a, b, c, d, e, f) with the constant term f, dimensionless.
    """

    beta: float
    coeffs: tuple[float, ...]

    def as_dict(self) -> dict:
        """``{"beta": beta, "coeffs": [a, b, c, d, e(, f)]}`` (plain JSON)."""
        return {"beta": self.beta, "coeffs": list(self.coeffs)}


def shape_mp(coeffs, beta, length, x, deriv: int):
    """phi (deriv 0), phi' (1) or phi'' (2) of the stable form at *x*, in mpmath (mp numbers in, out);
    *coeffs* (a, b, c, d, e) or (a, b, c, d, e, f)."""
    a, b, c, d, e = coeffs[:5]
    z = beta * x
    ep, em = mpmath.exp(beta * (x - length)), mpmath.exp(-z)
    cz, sz = mpmath.cos(z), mpmath.sin(z)
    if deriv == 0:
        return a * ep + b * em + c * cz + d * sz + e * x / length + (coeffs[5] if len(coeffs) > 5 else 0)
    if deriv == 1:
        return beta * (a * ep - b * em - c * sz + d * cz) + e / length
    if deriv == 2:
        return beta**2 * (a * ep + b * em - c * cz - d * sz)
    raise ValueError(f"deriv must be 0, 1 or 2, got {deriv}")


@lru_cache(maxsize=4)
def gl_nodes(degree: int = GL_DEGREE):
    """Gauss-Legendre nodes and weights on [-1, 1] at :data:`DPS` digits (computed once per process)."""
    with mpmath.workdps(DPS):
        return mpmath.calculus.quadrature.GaussLegendre(mpmath.mp).calc_nodes(degree, mpmath.mp.prec)


def shape_values(shape: ModeShape, length: float, s: np.ndarray, deriv: int = 0) -> np.ndarray:
    """Evaluate a mode shape (or its first two derivatives) in double precision.

    Uses the stable exponential form, accurate to a few ulps for every mode.

    Parameters
    ----------
    shape : ModeShape
    length : float
        L (m).
    s : array_like
        Positions along the link, 0 <= s <= L (m).
    deriv : {0, 1, 2}

    Returns
    -------
    ndarray, same shape as *s* (units 1, 1/m, 1/m^2).
    """
    a, b, c, d, e = shape.coeffs[:5]
    f = shape.coeffs[5] if len(shape.coeffs) > 5 else 0.0
    beta = shape.beta
    s = np.asarray(s, dtype=float)
    ep, em = np.exp(beta * (s - length)), np.exp(-beta * s)
    cz, sz = np.cos(beta * s), np.sin(beta * s)
    if deriv == 0:
        return a * ep + b * em + c * cz + d * sz + e * s / length + f
    if deriv == 1:
        return beta * (a * ep - b * em - c * sz + d * cz) + e / length
    if deriv == 2:
        return beta**2 * (a * ep + b * em - c * cz - d * sz)
    raise ValueError(f"deriv must be 0, 1 or 2, got {deriv}")
