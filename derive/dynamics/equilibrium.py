"""The static equilibrium of an arm held at given joint angles.

At rest the equations of motion reduce to K q + F(q) = [tau; 0]. The modal rows, dV/d delta =
K_dd delta + F_delta(theta_e, delta) = 0, are linear in delta (F is linear in delta, its quadratic
foreshortening terms in V_g give a linear force), so for joint angles theta_e

    equilibrium_matrix(theta_e) delta_e = equilibrium_vector(theta_e),

and the holding torques are equilibrium_torque = F_theta(theta_e, delta_e) (K has no joint rows).
Without gravity the equilibrium is delta_e = 0 for any theta_e (K_dd delta = 0, no torque).

With gravity (one link) the polynomials carry the equilibrium's coordinates q_eq and the
placeholders cos/sin(theta_eq) (:func:`placeholders`).
"""

from __future__ import annotations

import sympy as sp
from sympy.polys.rings import PolyElement

from flmgen.derive.dynamics.algebra import Algebra
from flmgen.derive.dynamics.features import ArmSymbols
from flmgen.errors import DerivationError

Matrix = list  # list of rows of PolyElement


#: the placeholders of cos, sin(theta_eq) (one link: alpha_1 = theta)
COS_EQ, SIN_EQ = sp.Symbol("cos_alpha1_eq", real=True), sp.Symbol("sin_alpha1_eq", real=True)


def placeholders(syms: ArmSymbols) -> dict[sp.Symbol, sp.Expr]:
    """:data:`COS_EQ`, :data:`SIN_EQ` -> cos, sin(theta_eq)."""
    theta_eq = syms.q_eq[0]
    return {COS_EQ: sp.cos(theta_eq), SIN_EQ: sp.sin(theta_eq)}


def at_equilibrium(alg: Algebra, p: PolyElement, deltas: bool) -> PolyElement:
    """*p* with theta -> theta_eq (through cos/sin(alpha_1)) and, if *deltas*, delta -> delta_eq."""
    syms = alg.syms
    sub = [(alg.cos_abs[1], alg.g[COS_EQ]), (alg.sin_abs[1], alg.g[SIN_EQ]), (alg.q[0], alg.g[syms.q_eq[0]])]
    if deltas:
        sub += [(alg.q[k], alg.g[syms.q_eq[k]]) for k in range(syms.n_links, len(syms.q))]
    return p.compose(sub)


def static_equilibrium(alg: Algebra, K: Matrix, F: list, gravity: bool) -> tuple[Matrix, list, list]:
    """equilibrium_matrix (NM, NM), equilibrium_vector (NM,), equilibrium_torque (NL,) (module docstring).

    The linearity in delta is checked (:class:`DerivationError`).
    """
    nl, nq = alg.syms.n_links, len(alg.q)
    zero = alg.R.zero
    rows = range(nl, nq)
    force = [sum((K[i][k] * alg.q[k] for k in range(nq)), zero) + F[i] for i in rows]
    if gravity:
        force = [at_equilibrium(alg, e, deltas=False) for e in force]
    deltas = [alg.q[k] for k in rows]
    emat = [[e.diff(d) for d in deltas] for e in force]
    evec = [-e.subs([(d, 0) for d in deltas]) for e in force]
    for e, row, b in zip(force, emat, evec):
        if sum((a * d for a, d in zip(row, deltas)), zero) - b != e:
            raise DerivationError("the static equilibrium equations are not linear in delta")
    torque = [at_equilibrium(alg, F[i], deltas=True) if gravity else zero for i in range(nl)]
    return emat, evec, torque
