"""Lagrange's equations from the kinetic energy, the Christoffel matrix, and their checks.

M(q) q'' + h(q, q') + K q + D q' + F(q) = [tau; 0]: M is the Hessian of T in q', h the rest of
d/dt dT/dq' - dT/dq (the potential forces K q and F(q) are formed apart, from V and V_g), C the
Christoffel matrix, C_kj = sum_i (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k) q'_i / 2. Everything is
computed and checked on the placeholder polynomials of :mod:`flmgen.derive.dynamics.algebra`; each
check raises :class:`DerivationError`:

* T = q'^T M q' / 2 and M free of q';
* h free of q'' and zero at rest;
* C q' = h and M' - 2 C skew-symmetric.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

from sympy import QQ
from sympy.polys.rings import PolyElement

from flmgen.derive.dynamics.algebra import Algebra
from flmgen.errors import DerivationError

Matrix = list  # list of rows of PolyElement


@dataclass(frozen=True)
class Motion:
    """The inertial part of the equations of motion, as polynomials.

    Attributes
    ----------
    M, C : list of rows, (NQ, NQ)
    h : list, (NQ,)
    dM : list, (NQ, NQ, NQ)
        dM[k][i][j] = dM_ij / dq_k.
    """

    M: Matrix
    h: list
    C: Matrix
    dM: list


def motion(alg: Algebra, T: PolyElement) -> Motion:
    """M, h and C from T, checked (module docstring)."""
    nq = len(alg.q)
    qd, qdd = alg.qd, alg.qdd
    zero = alg.R.zero
    dT = [T.diff(v) for v in qd]
    M = [[dT[i].diff(qd[j]) for j in range(nq)] for i in range(nq)]
    quad = sum((M[i][j] * qd[i] * qd[j] for i in range(nq) for j in range(nq)), zero)
    if quad * QQ(1, 2) != T:
        raise DerivationError("kinetic energy is not q'^T M q' / 2")
    if any(alg.has(M[i][j], v) for i in range(nq) for j in range(nq) for v in alg.syms.qd):
        raise DerivationError("mass matrix depends on the velocities")
    # d/dt dT/dq' - dT/dq = M q'' + h
    h = []
    for k in range(nq):
        e = alg.ddt(dT[k]) - alg.dq(T, k)
        e -= sum((M[k][j] * qdd[j] for j in range(nq)), zero)
        h.append(e)
    if any(alg.has(e, v) for e in h for v in alg.syms.qdd):
        raise DerivationError("Coriolis vector depends on the accelerations")
    if any(e.subs([(v, 0) for v in qd]) != 0 for e in h):
        raise DerivationError("Coriolis vector does not vanish at rest")
    dM = [[[alg.dq(M[i][j], k) for j in range(nq)] for i in range(nq)] for k in range(nq)]
    half = QQ(1, 2)
    C = [[sum((half * (dM[i][k][j] + dM[j][k][i] - dM[k][i][j]) * qd[i] for i in range(nq)), zero)
          for j in range(nq)] for k in range(nq)]
    for k in range(nq):
        if sum((C[k][j] * qd[j] for j in range(nq)), zero) != h[k]:
            raise DerivationError("Christoffel matrix does not reproduce the Coriolis vector")
    for i, j in itertools.product(range(nq), range(nq)):
        if j < i:
            continue
        mdot_ij = sum((dM[k][i][j] * qd[k] for k in range(nq)), zero)
        mdot_ji = sum((dM[k][j][i] * qd[k] for k in range(nq)), zero)
        if mdot_ij - 2 * C[i][j] + mdot_ji - 2 * C[j][i] != 0:
            raise DerivationError("M' - 2C is not skew-symmetric")
    return Motion(M=M, h=h, C=C, dM=dM)


def acceleration_numerator(alg: Algebra, mo: Motion, K: Matrix, D: Matrix, F: list) -> list[PolyElement]:
    """r = -h - K q - D q' - F(q), (NQ,): M q'' = r + [tau; 0]."""
    nq = len(alg.q)
    zero = alg.R.zero
    return [-mo.h[i] - sum((K[i][k] * alg.q[k] + D[i][k] * alg.qd[k] for k in range(nq)), zero) - F[i]
            for i in range(nq)]


def jacobian_parts(alg: Algebra, mo: Motion, r: list) -> tuple[Matrix, Matrix]:
    """dr/dx, (NQ, NS), and sum_j dM_ij/dq_k q''_j, (NQ, NQ).

    d q''/dx = M^-1 (dr/dx - [the second on the position columns]).
    """
    nq = len(alg.q)
    zero = alg.R.zero
    jac = [[alg.dq(r[i], k // 2) if k % 2 == 0 else r[i].diff(alg.qd[k // 2]) for k in range(2 * nq)]
           for i in range(nq)]
    dmq = [[sum((mo.dM[k][i][j] * alg.qdd[j] for j in range(nq)), zero) for k in range(nq)] for i in range(nq)]
    return jac, dmq
