"""The static equilibrium of an arm held at given joint angles.

At rest the equations of motion reduce to K q + F(q) = [tau; 0]. For joint angles theta_e the modal
rows are the static residual

    equilibrium_residual(theta_e, delta) = K_dd delta + F_delta(theta_e, delta) = dV/d delta,

solved for delta_e by Newton's method in the generated code, with its Jacobian, the static stiffness
equilibrium_stiffness = d residual / d delta (chain rule through the absolute angles: the angles of
the outer links depend on the inner links' deltas through the tip slopes, so for a chain the residual
is not linear in delta; for one link it is, and one step from delta = 0 is exact). The holding
torques are equilibrium_torque = F_theta(theta_e, delta_e) (K has no joint rows). Without gravity the
equilibrium is delta_e = 0 for any theta_e (K_dd delta = 0, no torque).

All three are handed out in the equilibrium's coordinates q_eq (``NAME_eq``): joint angles theta_e and
the Newton iterate delta.
"""

from __future__ import annotations

from sympy.polys.rings import PolyElement

from flmgen.derive.dynamics.algebra import Algebra

Matrix = list  # list of rows of PolyElement


def static_equilibrium(alg: Algebra, K: Matrix, F: list) -> tuple[list, Matrix, list]:
    """equilibrium_residual (NM,), equilibrium_stiffness (NM, NM), equilibrium_torque (NJ,), as
    polynomials in q (module docstring; the caller renames q to q_eq)."""
    nq = len(alg.q)
    zero = alg.R.zero
    modal = [k for link in alg.syms.link_deltas for k in link]
    residual: list[PolyElement] = [sum((K[i][k] * alg.q[k] for k in range(nq)), zero) + F[i] for i in modal]
    stiffness = [[alg.dq(e, k) for k in modal] for e in residual]
    return residual, stiffness, [F[i] for i in alg.syms.joints if i is not None]
