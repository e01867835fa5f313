"""The placeholder ring the derivation computes in: sparse polynomials and the chain rule through the angles.

Kinematics: relative joint angles theta_i (the coordinates ``syms.joints``); absolute frame angles alpha_1 = theta_1,
alpha_{i+1} = alpha_i + phi_i with phi_i = v_i'(L_i) + theta_{i+1} (the tip slope used directly as an
angle), v_i'(L_i) = sum_k SLOPE_i_k delta_i_k. Every angle is linear in q (a locked joint's theta_i is
the constant ANGLE{i}).

Trigonometry stays polynomial while deriving: cos and sin of an angle are ring generators
(*placeholders*), here

* c_a_b, s_a_b = cos, sin(alpha_b - alpha_a) (a < b, 1-based), for the kinetic energy;
* cos_alpha_i, sin_alpha_i = cos, sin(alpha_i) (with *absolute*), for the gravity potential (the tip frame
  n + 1 of an offset payload is one more absolute angle);
* any further placeholders a caller names with the expression each stands for (outside the chain rule:
  never differentiate a polynomial containing them).

Derivatives use the chain rule through the angles (:meth:`Algebra.dq`). An identity proven on the
placeholder polynomials (independent c, s) is an identity of the functions. The ring is sympy's
``ring`` over QQ, generators: the constants (first, so that :meth:`Algebra.expr` collects on the
rest), q, q', q'', further variables, the placeholders. (Polynomial arithmetic here is two orders of
magnitude faster than sympy's general expressions.)
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence

import sympy as sp
from sympy import QQ
from sympy.polys.rings import PolyElement, ring

from flmgen.derive.dynamics.features import ArmSymbols


def absolute_angles(syms: ArmSymbols, v: Sequence[sp.Expr] | None = None, tip_frame: bool = False) -> list[sp.Expr]:
    """The absolute angles alpha_1..alpha_n at the coordinates *v* (default q), (NL,), and with *tip_frame*
    alpha_{n+1} of the last tip's frame, (NL + 1,): alpha_1 = v_1 (ANGLE1 locked), alpha_{i+1} = alpha_i + theta_{i+1} + sum_k
    SLOPE_i_k v[j_k] (the modal coordinates j_k of link i; theta_{n+1} = 0, a locked theta_i the constant ANGLE{i})."""
    v = syms.q if v is None else v
    jt = syms.joints
    out = [syms.constants["ANGLE1"] if jt[0] is None else v[jt[0]]]   # a locked joint 1: the base's angle
    for i in range(1, syms.n_links + (1 if tip_frame else 0)):
        slope = sp.Add(*[syms.constants[f"SLOPE_{i}_{k}"] * v[j] for k, j in enumerate(syms.link_deltas[i - 1], 1)])
        if i == syms.n_links:
            theta = sp.Integer(0)
        else:
            theta = syms.constants[f"ANGLE{i + 1}"] if jt[i] is None else v[jt[i]]   # a locked joint's angle
        out.append(out[-1] + theta + slope)
    return out


class Algebra:
    """The ring of one arm's derivation.

    Parameters
    ----------
    syms : ArmSymbols
    absolute : bool
        Add the absolute-angle placeholders cos_alpha_i, sin_alpha_i (i = 1..n, and n + 1 with *tip_frame*).
    variables : sequence of Symbol
        Further plain variables (e.g. an equilibrium's coordinates).
    placeholders : mapping of Symbol -> sympy.Expr
        Further placeholders and the expressions they stand for in :meth:`expr`.
    tip_frame : bool
        Add the frame n + 1 of the last tip, alpha_{n+1} = alpha_n + v_n'(L_n) (a payload offset): the
        placeholders c_a_{n+1}, s_a_{n+1} (a <= n) and :meth:`rot` to it.

    Attributes
    ----------
    R : sympy PolyRing
    c : dict of str -> PolyElement
        The constants.
    q, qd, qdd : list of PolyElement, (NQ,)
    cos, sin : dict of (a, b) -> PolyElement
        The relative-angle placeholders.
    cos_abs, sin_abs : dict of int -> PolyElement
        The absolute-angle placeholders (empty unless *absolute*).
    g : dict of Symbol -> PolyElement
        Every generator by its symbol.
    angle, angle_expr : dict of (a, b) -> PolyElement, sympy.Expr
        The relative angles alpha_b - alpha_a (linear in q).
    absolute, absolute_expr : dict of int -> PolyElement, sympy.Expr
        The absolute angles alpha_i (linear in q; i = 1..n, and n + 1 with *tip_frame*).
    """

    def __init__(self, syms: ArmSymbols, absolute: bool = False, variables: Sequence[sp.Symbol] = (),
                 placeholders: Mapping[sp.Symbol, sp.Expr] | None = None, tip_frame: bool = False):
        self.syms = syms
        n = syms.n_links
        frames = n + 1 if tip_frame else n
        self.pairs = list(itertools.combinations(range(1, frames + 1), 2))
        self.cos_sym = {ab: sp.Symbol(f"c_{ab[0]}_{ab[1]}", real=True) for ab in self.pairs}
        self.sin_sym = {ab: sp.Symbol(f"s_{ab[0]}_{ab[1]}", real=True) for ab in self.pairs}
        links = range(1, frames + 1) if absolute else ()
        self.cos_abs_sym = {i: sp.Symbol(f"cos_alpha{i}", real=True) for i in links}
        self.sin_abs_sym = {i: sp.Symbol(f"sin_alpha{i}", real=True) for i in links}
        self.extra = dict(placeholders or {})
        gens = (list(syms.constants.values()) + list(syms.q) + list(syms.qd) + list(syms.qdd) + list(variables)
                + list(self.cos_sym.values()) + list(self.sin_sym.values())
                + list(self.cos_abs_sym.values()) + list(self.sin_abs_sym.values()) + list(self.extra))
        self.R = ring(gens, QQ)[0]
        self.index = {s: i for i, s in enumerate(gens)}
        self.g = dict(zip(gens, self.R.gens))
        self.c = {k: self.g[v] for k, v in syms.constants.items()}
        self.q = [self.g[v] for v in syms.q]
        self.qd = [self.g[v] for v in syms.qd]
        self.qdd = [self.g[v] for v in syms.qdd]
        self.cos = {ab: self.g[v] for ab, v in self.cos_sym.items()}
        self.sin = {ab: self.g[v] for ab, v in self.sin_sym.items()}
        self.cos_abs = {i: self.g[v] for i, v in self.cos_abs_sym.items()}
        self.sin_abs = {i: self.g[v] for i, v in self.sin_abs_sym.items()}
        # phi_l = theta_{l+1} + v_l'(L_l) (l = 1..n-1; phi_n = v_n'(L_n) to the tip frame) and the absolute
        # angles, as polynomials and as sympy
        zero = self.R.zero
        phi = {ln: self.joint_angle(ln + 1) + self.linear("SLOPE", ln, self.q) for ln in range(1, n)}
        phi_expr = {ln: self.joint_angle_expr(ln + 1) + self.linear_expr("SLOPE", ln) for ln in range(1, n)}
        if tip_frame:
            phi[n], phi_expr[n] = self.linear("SLOPE", n, self.q), self.linear_expr("SLOPE", n)
        self.angle = {ab: sum((phi[ln] for ln in range(ab[0], ab[1])), zero) for ab in self.pairs}
        self.angle_expr = {ab: sp.Add(*[phi_expr[ln] for ln in range(ab[0], ab[1])]) for ab in self.pairs}
        every = range(1, frames + 1)
        self.absolute = {i: self.joint_angle(1) + sum((phi[ln] for ln in range(1, i)), zero) for i in every}
        self.absolute_expr = {i: self.joint_angle_expr(1) + sp.Add(*[phi_expr[ln] for ln in range(1, i)]) for i in every}
        # per q_k: (cos, sin, d angle / d q_k) of every angle that depends on q_k
        self._dangle: list[list[tuple]] = []
        for k in range(len(self.q)):
            row = [(self.cos[ab], self.sin[ab], self.angle[ab].diff(self.q[k])) for ab in self.pairs]
            row += [(self.cos_abs[i], self.sin_abs[i], self.absolute[i].diff(self.q[k])) for i in links]
            self._dangle.append([t for t in row if t[2]])
        self._sub = self._substitutions()
        self._coeffs: dict = {}     # memo of expr(): coefficient polynomials in the constants,
        self._factors: dict = {}    # and monomials of the variables, as sympy

    def joint_angle(self, joint: int, v: Sequence[PolyElement] | None = None) -> PolyElement:
        """theta_joint (1-based): the coordinate in *v* (default q), or the constant ANGLE{joint} of a locked
        joint (zero in rates: pass ``v = qd`` for theta_joint')."""
        k = self.syms.joints[joint - 1]
        if k is None:
            return self.c[f"ANGLE{joint}"] if v is None else self.R.zero
        return (self.q if v is None else v)[k]

    def joint_angle_expr(self, joint: int) -> sp.Expr:
        """:meth:`joint_angle` as a sympy expression."""
        k = self.syms.joints[joint - 1]
        return self.syms.constants[f"ANGLE{joint}"] if k is None else self.syms.q[k]

    def linear(self, prefix: str, link: int, v: Sequence[PolyElement]) -> PolyElement:
        """sum_k PREFIX_link_k v[j_k] over the modal coordinates j_k of *link* (1-based)."""
        idx = self.syms.link_deltas[link - 1]
        return sum((self.c[f"{prefix}_{link}_{k}"] * v[j] for k, j in enumerate(idx, 1)), self.R.zero)

    def linear_expr(self, prefix: str, link: int, v: Sequence[sp.Expr] | None = None) -> sp.Expr:
        """:meth:`linear` as a sympy expression (default *v*: q)."""
        syms = self.syms
        v = syms.q if v is None else v
        return sp.Add(*[syms.constants[f"{prefix}_{link}_{k}"] * v[j]
                        for k, j in enumerate(syms.link_deltas[link - 1], 1)])

    def quadratic(self, prefix: str, link: int, u: Sequence[PolyElement], v: Sequence[PolyElement]) -> PolyElement:
        """sum_{a,b} PREFIX_link_min(a,b)_max(a,b) u[j_a] v[j_b] (a symmetric modal matrix of *link*)."""
        idx = self.syms.link_deltas[link - 1]
        out = self.R.zero
        for (a, ia), (b, ib) in itertools.product(enumerate(idx, 1), enumerate(idx, 1)):
            out += self.c[f"{prefix}_{link}_{min(a, b)}_{max(a, b)}"] * u[ia] * v[ib]
        return out

    def rot(self, a: int, b: int) -> list[list[PolyElement]]:
        """Rot(alpha_b - alpha_a) as [[.,.],[.,.]] (a, b any order; identity for a == b)."""
        one, zero = self.R.one, self.R.zero
        if a == b:
            return [[one, zero], [zero, one]]
        if a < b:
            c, s = self.cos[(a, b)], self.sin[(a, b)]
        else:
            c, s = self.cos[(b, a)], -self.sin[(b, a)]
        return [[c, -s], [s, c]]

    def dq(self, p: PolyElement, k: int) -> PolyElement:
        """d p / d q_k through the angle placeholders (chain rule)."""
        out = p.diff(self.q[k])
        for c, s, da in self._dangle[k]:
            out += (-s * p.diff(c) + c * p.diff(s)) * da
        return out

    def ddt(self, p: PolyElement) -> PolyElement:
        """Total time derivative (q' and q'' as symbols)."""
        out = self.R.zero
        for k in range(len(self.q)):
            out += self.dq(p, k) * self.qd[k] + p.diff(self.qd[k]) * self.qdd[k]
        return out

    def has(self, p: PolyElement, sym: sp.Symbol) -> bool:
        """Whether the generator *sym* occurs in *p*."""
        j = self.index[sym]
        return any(m[j] for m in p.itermonoms())

    def at_rest(self, p: PolyElement) -> PolyElement:
        """*p* at q = 0 (cos placeholders 1, sin placeholders 0)."""
        rest = ([(x, 0) for x in self.q] + [(x, 1) for x in self.cos.values()] + [(x, 0) for x in self.sin.values()]
                + [(x, 1) for x in self.cos_abs.values()] + [(x, 0) for x in self.sin_abs.values()])
        return p.subs(rest)

    def substitutions(self) -> dict[sp.Symbol, sp.Expr]:
        """Placeholder -> the expression it stands for."""
        return dict(self._sub)

    def _substitutions(self) -> dict[sp.Symbol, sp.Expr]:
        out = {}
        for ab in self.pairs:
            out[self.cos_sym[ab]] = sp.cos(self.angle_expr[ab])
            out[self.sin_sym[ab]] = sp.sin(self.angle_expr[ab])
        for i in self.cos_abs_sym:
            out[self.cos_abs_sym[i]] = sp.cos(self.absolute_expr[i])
            out[self.sin_abs_sym[i]] = sp.sin(self.absolute_expr[i])
        out.update(self.extra)
        return out

    def expr(self, p: PolyElement) -> sp.Expr:
        """The sympy expression of *p*, collected on the monomials of the variables (everything but the
        constants, each with its polynomial coefficient in the constants), the placeholders replaced by
        what they stand for. (Collected, the generated code is shorter and its CSE much faster than on
        the fully expanded sums.)"""
        nconst = len(self.syms.constants)
        groups: dict = {}
        for monom, coeff in p.terms():
            groups.setdefault(monom[nconst:], {})[monom[:nconst] + (0,) * (len(monom) - nconst)] = coeff
        terms = []
        for var, parts in sorted(groups.items()):
            key = frozenset(parts.items())
            coeff = self._coeffs.get(key)
            if coeff is None:
                coeff = self._coeffs[key] = self.R.from_dict(parts).as_expr()
            terms.append(coeff * self._factor(var))
        return sp.Add(*terms)

    def _factor(self, var: tuple) -> sp.Expr:
        """The monomial of the variables with exponents *var*, placeholders replaced (memoised)."""
        out = self._factors.get(var)
        if out is None:
            gens = self.R.symbols[len(self.syms.constants):]
            out = self._factors[var] = sp.Mul(*[g**e for g, e in zip(gens, var) if e]).xreplace(self._sub)
        return out

    def matrix(self, rows: Sequence[Sequence[PolyElement]]) -> sp.Matrix:
        """:meth:`expr` of every entry."""
        return sp.Matrix([[self.expr(e) for e in row] for row in rows])
