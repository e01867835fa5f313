"""The static equilibrium of an arm held at given joint angles.

At rest the equations of motion reduce to K q + F(q) = E u. For joint angles theta_e the unknowns z
are the rotor angles theta_m of the elastic joints and the modal coordinates delta (in the order of q);
their rows carry no input (the input acts on the driven coordinate, the rotor of an elastic joint): the
elastic joints' theta rows KJ (theta - theta_m) + F_theta = 0 and the modal rows K_dd delta + F_delta = 0.
That is the static residual

    equilibrium_residual(theta_e, z) = [K q + F(q)]_rows = dV/d(theta of the elastic joints, delta),

solved for z_e by Newton's method in the generated code, with its Jacobian, the static stiffness
equilibrium_stiffness = d residual / d z (chain rule through the absolute angles: the angles of the
outer links depend on the inner links' deltas through the tip slopes, so for a chain the residual is
not linear in delta; for one link it is, the rotor angles enter linearly, and one step from z = (theta_e,
0) is exact). Its solution puts each rotor at theta_m,e = theta_e + tau_e / KJ, tau_e the torque the
spring holds. The holding torques are equilibrium_torque = [K q + F(q)] on the driven rows (F_theta
for a rigid joint, KJ (theta_m - theta) through the spring of an elastic one). Without gravity the
equilibrium is delta_e = 0, theta_m,e = theta_e for any theta_e (no torque).

All three are handed out in the equilibrium's coordinates q_eq (``NAME_eq``): joint angles theta_e and
the Newton iterate z.
"""

from __future__ import annotations

from sympy.polys.rings import PolyElement

from flmgen.derive.dynamics.algebra import Algebra
from flmgen.derive.dynamics.features import ArmSymbols

Matrix = list  # list of rows of PolyElement


def unknowns(syms: ArmSymbols) -> list[int]:
    """The indices in q of the equilibrium's unknowns z: the elastic joints' rotor angles, then the modal
    coordinates, (NR,) = (NE + NM,)."""
    return list(syms.rotors) + [k for link in syms.link_deltas for k in link]


def residual_rows(syms: ArmSymbols) -> list[int]:
    """The rows of the static residual, one per unknown: the elastic joints' theta rows, the modal rows."""
    elastic = [j for j, d in zip(syms.joints, syms.driven) if j is not None and j != d]
    return elastic + [k for link in syms.link_deltas for k in link]


def static_equilibrium(alg: Algebra, K: Matrix, F: list) -> tuple[list, Matrix, list]:
    """equilibrium_residual (NR,), equilibrium_stiffness (NR, NR), equilibrium_torque (NJ,), as
    polynomials in q (module docstring; the caller renames q to q_eq)."""
    nq = len(alg.q)
    zero = alg.R.zero
    syms = alg.syms

    def static(i: int) -> PolyElement:
        return sum((K[i][k] * alg.q[k] for k in range(nq)), zero) + F[i]

    residual = [static(i) for i in residual_rows(syms)]
    stiffness = [[alg.dq(e, k) for k in unknowns(syms)] for e in residual]
    return residual, stiffness, [static(d) for d in syms.driven if d is not None]
