"""Euler-Lagrange assumed-modes derivation (paper eq. 1-8), symbolic in sympy.

The derivation is independent of the numbers: it is done once per mode count
in terms of named modal constants, which :mod:`flmgen.derive.description` later binds
to the values of :mod:`flmgen.derive.modes`:

==========  ===========================================  ========
symbol      meaning                                      unit
==========  ===========================================  ========
``I_H``     hub inertia                                  kg m^2
``J_B``     rho A integral s^2 ds = rho A L^3 / 3        kg m^2
``S_i``     rho A integral s phi_i ds                    kg m
``M_i_j``   rho A integral phi_i phi_j ds (i <= j)       kg
``K_i_j``   EI integral phi_i'' phi_j'' ds (i <= j)      N/m
``TIP_i``   phi_i(L)                                     1
``L``       beam length                                  m
==========  ===========================================  ========

Kinematics (eq. 3): a beam point at s has position r = Rot(theta) [s, v(s, t)]
in the inertial frame, v = sum_i phi_i(s) delta_i. Its speed squared |r'|^2 is
expanded symbolically and integrated monomial by monomial in (s, phi_i), which
is exact because phi_i enter polynomially. Lagrange's equations (eq. 7) are
then formed by differentiation, with the hub torque tau as the generalised
force on theta.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import lru_cache

import sympy as sp

from flmgen.errors import DerivationError


@dataclass(frozen=True)
class Symbols:
    """All symbols of an N-mode model."""

    n: int
    q: tuple            # theta, delta_1..delta_N
    qd: tuple           # theta_dot, delta_1_dot..
    qdd: tuple          # accelerations
    x: tuple            # state in the paper's order [theta, theta_dot, delta1, delta1_dot, ...]
    tau: sp.Symbol
    constants: dict     # name -> Symbol

    def m(self, i: int, j: int) -> sp.Symbol:
        """Symmetric modal mass symbol M_i_j (1-based)."""
        return self.constants[f"M_{min(i, j)}_{max(i, j)}"]

    def k(self, i: int, j: int) -> sp.Symbol:
        """Symmetric modal stiffness symbol K_i_j (1-based)."""
        return self.constants[f"K_{min(i, j)}_{max(i, j)}"]


def state_names(n: int) -> tuple[str, ...]:
    """State names in the paper's ordering, e.g. theta, theta_dot, delta1, delta1_dot."""
    names = ["theta", "theta_dot"]
    for i in range(1, n + 1):
        names += [f"delta{i}", f"delta{i}_dot"]
    return tuple(names)


def make_symbols(n: int) -> Symbols:
    """Create the symbols of an N-mode model (all real)."""
    names = state_names(n)
    sym = {name: sp.Symbol(name, real=True) for name in names}
    q = (sym["theta"],) + tuple(sym[f"delta{i}"] for i in range(1, n + 1))
    qd = (sym["theta_dot"],) + tuple(sym[f"delta{i}_dot"] for i in range(1, n + 1))
    qdd = (sp.Symbol("theta_ddot", real=True),) + tuple(
        sp.Symbol(f"delta{i}_ddot", real=True) for i in range(1, n + 1))
    consts = {"I_H": sp.Symbol("I_H", positive=True), "J_B": sp.Symbol("J_B", positive=True),
              "L": sp.Symbol("L", positive=True)}
    for i in range(1, n + 1):
        consts[f"S_{i}"] = sp.Symbol(f"S_{i}", real=True)
        consts[f"TIP_{i}"] = sp.Symbol(f"TIP_{i}", real=True)
        for j in range(i, n + 1):
            consts[f"M_{i}_{j}"] = sp.Symbol(f"M_{i}_{j}", real=True)
            consts[f"K_{i}_{j}"] = sp.Symbol(f"K_{i}_{j}", real=True)
    return Symbols(n, q, qd, qdd, tuple(sym[name] for name in names), sp.Symbol("tau", real=True), consts)


@dataclass(frozen=True)
class Equations:
    """Equations of motion M(q) q'' + h(q, q') + K q = [tau, 0, ..., 0] (paper eq. 8).

    Attributes
    ----------
    syms : Symbols
    T, V : sympy.Expr
        Kinetic (eq. 2) and potential (eq. 4) energy.
    M : sympy.Matrix, (NQ, NQ)
        Mass matrix, symmetric, a function of the deltas only.
    h : sympy.Matrix, (NQ, 1)
        Coriolis and centrifugal terms.
    K : sympy.Matrix, (NQ, NQ)
        Stiffness (zero theta row and column).
    C : sympy.Matrix, (NQ, NQ)
        Christoffel matrix with C q' = h and M' - 2 C skew.
    output, tip, energy : sympy.Expr
        Normalised output theta + v(L)/L (eq. 9), v(L), T + V.
    """

    syms: Symbols
    T: sp.Expr
    V: sp.Expr
    M: sp.Matrix
    h: sp.Matrix
    K: sp.Matrix
    C: sp.Matrix
    output: sp.Expr
    tip: sp.Expr
    energy: sp.Expr


def _integrate_beam(expr: sp.Expr, s: sp.Symbol, phis: tuple, syms: Symbols, kind: str) -> sp.Expr:
    """Replace rho A (or EI) integral_0^L of a polynomial in (s, phi_i) by modal constants."""
    poly = sp.Poly(sp.expand(expr), s, *phis)
    out = sp.Integer(0)
    n = syms.n
    for monom, coeff in poly.terms():
        ps, pphi = monom[0], monom[1:]
        which = [i + 1 for i, e in enumerate(pphi) for _ in range(e)]
        if kind == "mass" and ps == 2 and not which:
            const = syms.constants["J_B"]
        elif kind == "mass" and ps == 1 and len(which) == 1:
            const = syms.constants[f"S_{which[0]}"]
        elif ps == 0 and len(which) == 2:
            const = syms.m(*which) if kind == "mass" else syms.k(*which)
        else:
            raise DerivationError(f"unexpected beam integrand monomial s^{ps} phi{which} ({kind}, N={n})")
        out += coeff * const
    return out


def _time_derivative(expr: sp.Expr, syms: Symbols) -> sp.Expr:
    return sum(sp.diff(expr, a) * b for a, b in zip(syms.q + syms.qd, syms.qd + syms.qdd))


def christoffel_matrix(M: sp.Matrix, q: tuple, qd: tuple) -> sp.Matrix:
    """C_kj = sum_i Gamma_kji q'_i, Gamma_kji = (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k) / 2."""
    nq = len(q)
    dM = [M.diff(qi) for qi in q]
    C = sp.zeros(nq, nq)
    for k, j in itertools.product(range(nq), range(nq)):
        C[k, j] = sp.expand(sum(sp.Rational(1, 2) * (dM[i][k, j] + dM[j][k, i] - dM[k][i, j]) * qd[i]
                                for i in range(nq)))
    return C


@lru_cache(maxsize=16)
def derive_equations(n: int) -> Equations:
    """Run the Euler-Lagrange assumed-modes derivation for *n* modes.

    Checks on the way (raising :class:`DerivationError`): T equals q'^T M q'/2,
    the Christoffel C reproduces h, M' - 2C is skew, K is the Hessian of V.
    """
    syms = make_symbols(n)
    th, thd = syms.q[0], syms.qd[0]
    s = sp.Symbol("s", real=True)
    phis = tuple(sp.Symbol(f"phi{i}", real=True) for i in range(1, n + 1))
    phi2s = tuple(sp.Symbol(f"phi{i}_ss", real=True) for i in range(1, n + 1))
    deltas, ddots = syms.q[1:], syms.qd[1:]

    # Eq. (3): position of the beam point in the inertial frame, and its velocity.
    v = sum(p * d for p, d in zip(phis, deltas))
    rot = sp.Matrix([[sp.cos(th), -sp.sin(th)], [sp.sin(th), sp.cos(th)]])
    r = rot * sp.Matrix([s, v])
    rdot = r.diff(th) * thd + sum((r.diff(d) * dd for d, dd in zip(deltas, ddots)), sp.zeros(2, 1))
    speed2 = sp.expand(rdot.dot(rdot)).subs(sp.sin(th) ** 2, 1 - sp.cos(th) ** 2)
    speed2 = sp.expand(speed2)
    if speed2.has(th):
        raise DerivationError("|r'|^2 still depends on theta after simplification")

    # Eq. (2) and (4).
    T = sp.Rational(1, 2) * syms.constants["I_H"] * thd**2 + sp.Rational(1, 2) * _integrate_beam(
        speed2, s, phis, syms, "mass")
    curvature = sum(p * d for p, d in zip(phi2s, deltas))
    V = sp.Rational(1, 2) * _integrate_beam(curvature**2, s, phi2s, syms, "stiffness")
    T, V = sp.expand(T), sp.expand(V)

    # Eq. (5)-(7): Lagrange's equations, generalised force tau on theta.
    lag = T - V
    eqs = [sp.expand(_time_derivative(sp.diff(lag, qdk), syms) - sp.diff(lag, qk))
           for qk, qdk in zip(syms.q, syms.qd)]
    E = sp.Matrix(eqs)
    M = E.jacobian(syms.qdd)
    rest = (E - M * sp.Matrix(syms.qdd)).applyfunc(sp.expand)
    K = sp.hessian(V, syms.q)
    h = (rest - K * sp.Matrix(syms.q)).applyfunc(sp.expand)

    qd = sp.Matrix(syms.qd)
    if sp.expand((qd.T * M * qd)[0] / 2 - T) != 0:
        raise DerivationError("kinetic energy is not q'^T M q' / 2")
    if any(e.has(*syms.qdd) for e in h) or any(e.has(*syms.qd) for e in M):
        raise DerivationError("mass matrix / Coriolis split failed")
    C = christoffel_matrix(M, syms.q, syms.qd)
    if (C * qd - h).applyfunc(sp.expand) != sp.zeros(n + 1, 1):
        raise DerivationError("Christoffel matrix does not reproduce the Coriolis vector")
    Mdot = M.applyfunc(lambda e: _time_derivative(e, syms))
    skew = (Mdot - 2 * C)
    if (skew + skew.T).applyfunc(sp.expand) != sp.zeros(n + 1, n + 1):
        raise DerivationError("M' - 2C is not skew-symmetric")

    L = syms.constants["L"]
    tip = sum(syms.constants[f"TIP_{i}"] * d for i, d in zip(range(1, n + 1), deltas))
    return Equations(syms=syms, T=T, V=V, M=M, h=h, K=K, C=C, output=th + tip / L, tip=tip,
                     energy=sp.expand(T + V))
