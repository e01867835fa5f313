"""Equations of motion of a planar serial chain of n flexible links (issue 11), exact kinetic energy.

Kinematics (CHAIN_SPEC.md): relative joint angles theta_i; absolute frame angles alpha_1 = theta_1,
alpha_{i+1} = alpha_i + phi_i with phi_i = v_i'(L_i) + theta_{i+1} (the tip slope used directly as an
angle). P_1 = 0, P_{i+1} = P_i + Rot(alpha_i) [L_i, v_i(L_i)], a point of link i at arclength s is
P_i + Rot(alpha_i) [s, v_i(s)], v_i(s, t) = sum_k phi_ik(s) delta_ik(t).

Kinetic energy, exact (no truncation in delta), built recursively in link frames: with
w_i = Rot(alpha_i)^T P_i', a point of link i has the body-frame velocity

    w_i + alpha_i' [-v_i(s), s] + [0, v_i'(s)]        (' = d/dt),

and w_{i+1} = Rot(phi_i)^T u_i with u_i = w_i + b_i, b_i = alpha_i' [-v_i(L_i), L_i] + [0, v_i'(L_i)]
(the velocity of P_{i+1} in frame i). Integrating |.|^2 over s needs only the per-link constants
MASS_i = rho A L, SR_i = rho A L^2/2, JB_i = rho A L^3/3, S0_i_k = rho A int phi_k, S_i_k = rho A
int s phi_k, M_i_j_k = rho A int phi_j phi_k, K_i_j_k = EI int phi_j'' phi_k'', TIP_i_k = phi_k(L),
SLOPE_i_k = phi_k'(L); they stay symbols (their values are the description's constants).

Trigonometry is kept polynomial while deriving: w_i = sum_{j<i} Rot(alpha_i - alpha_j)^T b_j, and
every dot product of two such sums is sum_{j,k} b_j^T Rot(alpha_k - alpha_j) b_k, so T is a polynomial
in the placeholders c_a_b = cos(alpha_b - alpha_a), s_a_b = sin(alpha_b - alpha_a) (a < b; each
monomial carries at most one of them) and in q, q'. Derivatives use the chain rule through the
relative angles alpha_b - alpha_a = sum_{l=a}^{b-1} phi_l, which are linear in q. Identities proven on
the placeholder polynomials (T = q'^T M q'/2, C q' = h, M' - 2C skew, the SDC numerators) are
identities of the functions, since they hold for independent c, s. The placeholders become
cos/sin of the relative angles at the end (:func:`to_trig`).

Which joint angles enter: theta_1 never (only angle differences do); theta_2..theta_n only through
c, s, i.e. through M(q) and C(q, q'). K and D have zero theta rows and columns, so the theta columns
of the SDC matrix A vanish and A(x) x = A(x) (x - x_ref) for any joint-angle reference: tracking on
the error is exact (SYMMETRY "rotation"). :func:`derive_chain` checks all of this.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import lru_cache

import sympy as sp
from sympy import QQ
from sympy.polys.rings import ring

from flmgen.errors import DerivationError


@dataclass(frozen=True)
class ChainFeatures:
    """Optional physics of a chain: which joints carry a mass, payload, damped links."""

    modes: tuple
    joint_mass: tuple = ()        # link indices (1-based, >= 2) with a joint mass
    payload_mass: bool = False
    payload_inertia: bool = False
    damped: tuple = ()            # link indices with modal damping


@dataclass(frozen=True)
class ChainSymbols:
    """All symbols of a chain model."""

    n_links: int
    modes: tuple
    q: tuple
    qd: tuple
    qdd: tuple
    x: tuple
    tau: tuple
    constants: dict
    link_deltas: tuple   # per link, the indices into q of its deltas

    @property
    def n_modes(self) -> int:
        return sum(self.modes)


def state_names(modes: tuple) -> tuple[str, ...]:
    """theta1, theta1_dot, ..., thetan, thetan_dot, delta1_1, delta1_1_dot, ..."""
    out = []
    for i in range(1, len(modes) + 1):
        out += [f"theta{i}", f"theta{i}_dot"]
    for i, m in enumerate(modes, 1):
        for k in range(1, m + 1):
            out += [f"delta{i}_{k}", f"delta{i}_{k}_dot"]
    return tuple(out)


def coord_names(modes: tuple) -> tuple[str, ...]:
    return state_names(modes)[::2]


def constant_names(feats: ChainFeatures) -> list[str]:
    """Names of the chain's constants (values bound in the description)."""
    out = []
    for i, m in enumerate(feats.modes, 1):
        out += [f"L{i}", f"MASS{i}", f"SR{i}", f"JB{i}", f"JH{i}"]
        if i in feats.joint_mass:
            out.append(f"MH{i}")
        for k in range(1, m + 1):
            out += [f"S0_{i}_{k}", f"S_{i}_{k}", f"TIP_{i}_{k}", f"SLOPE_{i}_{k}"]
            for j in range(k, m + 1):
                out += [f"M_{i}_{k}_{j}", f"K_{i}_{k}_{j}"]
            if i in feats.damped:
                out.append(f"D_{i}_{k}_{k}")
    if feats.payload_mass:
        out.append("MP")
    if feats.payload_inertia:
        out.append("JP")
    return out


def make_symbols(feats: ChainFeatures) -> ChainSymbols:
    names = state_names(feats.modes)
    sym = {nm: sp.Symbol(nm, real=True) for nm in names}
    q = tuple(sym[nm] for nm in names[::2])
    qd = tuple(sym[nm] for nm in names[1::2])
    qdd = tuple(sp.Symbol(f"{nm}_ddot", real=True) for nm in names[::2])
    n = len(feats.modes)
    consts = {nm: sp.Symbol(nm, real=True) for nm in constant_names(feats)}
    link_deltas, k0 = [], n
    for m in feats.modes:
        link_deltas.append(tuple(range(k0, k0 + m)))
        k0 += m
    taus = tuple(sp.Symbol(f"tau{i}", real=True) for i in range(1, n + 1))
    return ChainSymbols(n, tuple(feats.modes), q, qd, qdd, tuple(sym[nm] for nm in names), taus, consts,
                        tuple(link_deltas))


class _Algebra:
    """Sparse polynomials (sympy's ``ring`` over QQ) in the constants, q, q', q'' and the placeholders
    c_a_b, s_a_b = cos/sin(alpha_b - alpha_a), a < b (1-based), with the chain rule through the angles.

    (Polynomial arithmetic here is two orders of magnitude faster than sympy's general expressions.)
    """

    def __init__(self, syms: ChainSymbols):
        self.syms = syms
        n = syms.n_links
        self.pairs = list(itertools.combinations(range(1, n + 1), 2))
        self.cos_sym = {ab: sp.Symbol(f"c_{ab[0]}_{ab[1]}", real=True) for ab in self.pairs}
        self.sin_sym = {ab: sp.Symbol(f"s_{ab[0]}_{ab[1]}", real=True) for ab in self.pairs}
        gens = (list(syms.constants.values()) + list(syms.q) + list(syms.qd) + list(syms.qdd)
                + [self.cos_sym[ab] for ab in self.pairs] + [self.sin_sym[ab] for ab in self.pairs])
        self.R = ring(gens, QQ)[0]
        self.index = {s: i for i, s in enumerate(gens)}
        self.g = dict(zip(gens, self.R.gens))
        c = {k: self.g[v] for k, v in syms.constants.items()}
        self.c = c
        self.q = [self.g[v] for v in syms.q]
        self.qd = [self.g[v] for v in syms.qd]
        self.qdd = [self.g[v] for v in syms.qdd]
        self.cos = {ab: self.g[v] for ab, v in self.cos_sym.items()}
        self.sin = {ab: self.g[v] for ab, v in self.sin_sym.items()}
        # phi_l = theta_{l+1} + sum_k SLOPE_l_k delta_l_k (l = 1..n-1), as polynomials and as sympy
        phi, phi_expr = {}, {}
        for ln in range(1, n):
            idx = syms.link_deltas[ln - 1]
            phi[ln] = self.q[ln] + sum((c[f"SLOPE_{ln}_{k + 1}"] * self.q[j] for k, j in enumerate(idx)), self.R.zero)
            phi_expr[ln] = syms.q[ln] + sum((syms.constants[f"SLOPE_{ln}_{k + 1}"] * syms.q[j]
                                           for k, j in enumerate(idx)), sp.Integer(0))
        self.angle = {ab: sum((phi[ln] for ln in range(ab[0], ab[1])), self.R.zero) for ab in self.pairs}
        self.angle_expr = {ab: sp.Add(*[phi_expr[ln] for ln in range(ab[0], ab[1])]) for ab in self.pairs}
        self._dangle = {(ab, k): self.angle[ab].diff(self.q[k]) for ab in self.pairs for k in range(len(self.q))}

    def zero(self):
        return self.R.zero

    def rot(self, a: int, b: int) -> list:
        """Rot(alpha_b - alpha_a) as [[.,.],[.,.]] (a, b any order; identity for a == b)."""
        one, zero = self.R.one, self.R.zero
        if a == b:
            return [[one, zero], [zero, one]]
        if a < b:
            c, s = self.cos[(a, b)], self.sin[(a, b)]
        else:
            c, s = self.cos[(b, a)], -self.sin[(b, a)]
        return [[c, -s], [s, c]]

    def dq(self, p, k: int):
        """d p / d q_k through the placeholders (chain rule)."""
        out = p.diff(self.q[k])
        for ab in self.pairs:
            da = self._dangle[(ab, k)]
            if not da:
                continue
            c, s = self.cos[ab], self.sin[ab]
            out += (-s * p.diff(c) + c * p.diff(s)) * da
        return out

    def ddt(self, p):
        """Total time derivative (q' and q'' as symbols)."""
        out = self.R.zero
        for k in range(len(self.q)):
            out += self.dq(p, k) * self.qd[k] + p.diff(self.qd[k]) * self.qdd[k]
        return out

    def has(self, p, sym: sp.Symbol) -> bool:
        j = self.index[sym]
        return any(m[j] for m in p.itermonoms())

    def expr(self, p) -> sp.Expr:
        """The sympy expression of *p*, collected on the monomials of the variables (q, q', q'', the
        placeholders, each with its polynomial coefficient in the constants), with the placeholders
        replaced by cos/sin of the angles. (Collected, the generated code is shorter and its CSE
        much faster than on the fully expanded sums.)"""
        nconst = len(self.syms.constants)
        groups: dict = {}
        for monom, coeff in p.terms():
            groups.setdefault(monom[nconst:], {})[monom[:nconst] + (0,) * (len(monom) - nconst)] = coeff
        sub = self.substitutions()
        gens = self.R.symbols[nconst:]
        terms = []
        for var, parts in sorted(groups.items()):
            coeff = self.R.from_dict(parts).as_expr()
            factor = sp.Mul(*[g**e for g, e in zip(gens, var) if e])
            terms.append(coeff * factor.xreplace(sub))
        return sp.Add(*terms)

    def substitutions(self) -> dict:
        out = {}
        for ab in self.pairs:
            out[self.cos_sym[ab]] = sp.cos(self.angle_expr[ab])
            out[self.sin_sym[ab]] = sp.sin(self.angle_expr[ab])
        return out


def _dot_sum(xs: list, ys: list, alg: _Algebra):
    """(sum_j Rot(alpha_i - alpha_j)^T x_j) . (sum_k Rot(alpha_i - alpha_k)^T y_k) = sum x_j^T Rot(alpha_k - alpha_j) y_k.

    *xs*, *ys*: lists of (frame j, 2-vector); the frame i cancels.
    """
    out = alg.zero()
    for (j, xv), (k, yv) in itertools.product(xs, ys):
        r = alg.rot(j, k)
        out += xv[0] * (r[0][0] * yv[0] + r[0][1] * yv[1]) + xv[1] * (r[1][0] * yv[0] + r[1][1] * yv[1])
    return out


def _components(vs: list, i: int, alg: _Algebra) -> list:
    """Components in frame i of sum_j Rot(alpha_i - alpha_j)^T v_j."""
    out = [alg.zero(), alg.zero()]
    for j, v in vs:
        r = alg.rot(j, i)   # Rot(alpha_i - alpha_j); use its transpose
        out[0] += r[0][0] * v[0] + r[1][0] * v[1]
        out[1] += r[0][1] * v[0] + r[1][1] * v[1]
    return out


@dataclass(frozen=True)
class ChainEquations:
    """M(q) q'' + h(q, q') + K q + D q' = [tau; 0] for a chain, as sympy expressions in cos/sin of the
    relative angles (see the module docstring; derived and proven in placeholder form).

    Attributes
    ----------
    syms : ChainSymbols
    M, C, K, D : sympy.Matrix (NQ, NQ)
    h : sympy.Matrix (NQ, 1)
    outputs, tips : list of sympy.Expr (n)
        y_i = alpha_i + v_i(L_i)/L_i and v_i(L_i).
    tip_position : sympy.Matrix (2, 1), in cos/sin of the absolute angles.
    numerators : dict name -> sympy.Matrix (NQ, NS), proven.
    jacobian_rhs : (NQ, NS); mass_derivative_qdd : (NQ, NQ).
    M_rest : sympy.Matrix (NQ, NQ), M at q = 0 (constants only).
    energy : sympy.Expr, T + V.
    """

    syms: ChainSymbols
    M: sp.Matrix
    h: sp.Matrix
    C: sp.Matrix
    K: sp.Matrix
    D: sp.Matrix
    outputs: list
    tips: list
    tip_position: sp.Matrix
    numerators: dict
    jacobian_rhs: sp.Matrix
    mass_derivative_qdd: sp.Matrix
    M_rest: sp.Matrix
    energy: sp.Expr


def _kinetic(syms: ChainSymbols, feats: ChainFeatures, alg: _Algebra):
    c = alg.c
    n = syms.n_links
    q, qd = alg.q, alg.qd
    zero = alg.zero()
    half = QQ(1, 2)

    def lin(prefix: str, i: int, v: list):
        return sum((c[f"{prefix}_{i}_{k + 1}"] * v[j] for k, j in enumerate(syms.link_deltas[i - 1])), zero)

    # alpha_i' = sum_{j<=i} theta_j' + sum_{j<i} v_j'(L_j)'
    slope_rate = [lin("SLOPE", i, qd) for i in range(1, n + 1)]
    alpha_dot, acc = [], zero
    for i in range(1, n + 1):
        acc = acc + qd[i - 1]
        alpha_dot.append(acc)
        acc = acc + slope_rate[i - 1]
    T = zero
    w: list = []            # w_i as [(frame j, b_j)]
    for i in range(1, n + 1):
        d_idx = syms.link_deltas[i - 1]
        ad = alpha_dot[i - 1]
        tip, tipd = lin("TIP", i, q), lin("TIP", i, qd)
        mq, mqd = zero, zero
        for (a, ia), (b, ib) in itertools.product(enumerate(d_idx, 1), enumerate(d_idx, 1)):
            mab = c[f"M_{i}_{min(a, b)}_{max(a, b)}"]
            mq += mab * q[ia] * q[ib]
            mqd += mab * qd[ia] * qd[ib]
        # rho A int |w + alpha' [-v, s] + [0, v']|^2 ds
        link = c[f"MASS{i}"] * _dot_sum(w, w, alg) + ad**2 * (mq + c[f"JB{i}"]) + mqd + 2 * ad * lin("S", i, qd)
        if w:
            wc = _components(w, i, alg)
            link += -2 * wc[0] * ad * lin("S0", i, q) + 2 * wc[1] * (ad * c[f"SR{i}"] + lin("S0", i, qd))
        T += half * link + half * c[f"JH{i}"] * ad**2
        if i in feats.joint_mass:
            T += half * c[f"MH{i}"] * _dot_sum(w, w, alg)
        b = [-ad * tip, ad * c[f"L{i}"] + tipd]
        w = w + [(i, b)]    # u_i = w_i + b_i, the velocity of P_{i+1} (frame i); w_{i+1} = Rot(phi_i)^T u_i
        if i == n:
            if feats.payload_mass:
                T += half * c["MP"] * _dot_sum(w, w, alg)
            if feats.payload_inertia:
                T += half * c["JP"] * (ad + slope_rate[i - 1]) ** 2
    return T


def _paper_numerator(h: list, K: list, D: list, alg: _Algebra) -> list:
    """Each monomial of -h on the column of the first velocity it contains (modal rates, then joint rates)."""
    syms = alg.syms
    nq, nl = len(syms.q), syms.n_links
    order = [alg.index[syms.qd[k]] for k in list(range(nl, nq)) + list(range(nl))]
    col = {alg.index[syms.qd[k]]: 2 * k + 1 for k in range(nq)}
    N = [[alg.zero() for _ in range(2 * nq)] for _ in range(nq)]
    for r in range(nq):
        for k in range(nq):
            N[r][2 * k] = -K[r][k]
            N[r][2 * k + 1] = -D[r][k]
        parts: dict = {}
        for monom, coeff in (-h[r]).terms():
            for j in order:
                if monom[j]:
                    m = list(monom)
                    m[j] -= 1
                    parts.setdefault(col[j], {})[tuple(m)] = coeff
                    break
            else:
                raise DerivationError(f"Coriolis term of row {r} contains no velocity")
        for cidx, terms in parts.items():
            N[r][cidx] += alg.R.from_dict(terms)
    return N


@lru_cache(maxsize=16)
def derive_chain(feats: ChainFeatures) -> ChainEquations:
    """Derive and check the chain's equations.

    Checks (raising :class:`DerivationError`), on the placeholder polynomials: T = q'^T M q'/2
    with M the Hessian of T in q', Lagrange's equations give M q'' + h with h free of q'' and
    vanishing at rest, the Christoffel C reproduces h, M' - 2C is skew, both SDC numerators are
    exact (N x = -h - K q - D q'), theta_1 enters nothing and the joint-angle columns of the
    numerators (hence of A) vanish.
    """
    syms = make_symbols(feats)
    alg = _Algebra(syms)
    c = alg.c
    nq, nl = len(syms.q), syms.n_links
    zero = alg.zero()
    T = _kinetic(syms, feats, alg)
    dT = [T.diff(v) for v in alg.qd]
    M = [[dT[i].diff(alg.qd[j]) for j in range(nq)] for i in range(nq)]
    quad = sum((M[i][j] * alg.qd[i] * alg.qd[j] for i in range(nq) for j in range(nq)), zero)
    if quad * QQ(1, 2) != T:
        raise DerivationError("chain kinetic energy is not q'^T M q' / 2")
    if any(alg.has(M[i][j], v) for i in range(nq) for j in range(nq) for v in syms.qd):
        raise DerivationError("chain mass matrix depends on the velocities")
    K = [[zero] * nq for _ in range(nq)]
    D = [[zero] * nq for _ in range(nq)]
    V = zero
    for i, idx in enumerate(syms.link_deltas, 1):
        for (a, ia), (b, ib) in itertools.product(enumerate(idx, 1), enumerate(idx, 1)):
            K[ia][ib] = c[f"K_{i}_{min(a, b)}_{max(a, b)}"]
            V += QQ(1, 2) * K[ia][ib] * alg.q[ia] * alg.q[ib]
            if i in feats.damped and a == b:
                D[ia][ia] = c[f"D_{i}_{a}_{a}"]
    # Lagrange: d/dt dT/dq' - dT/dq + dV/dq = [tau; 0] - D q'
    h = []
    for k in range(nq):
        e = alg.ddt(dT[k]) - alg.dq(T, k)
        e -= sum((M[k][j] * alg.qdd[j] for j in range(nq)), zero)
        h.append(e)
    if any(alg.has(e, v) for e in h for v in syms.qdd):
        raise DerivationError("chain Coriolis vector depends on the accelerations")
    at_rest = {alg.qd[k]: 0 for k in range(nq)}
    if any(e.subs(list(at_rest.items())) != 0 for e in h):
        raise DerivationError("chain Coriolis vector does not vanish at rest")
    dM = [[[alg.dq(M[i][j], k) for j in range(nq)] for i in range(nq)] for k in range(nq)]
    C = [[sum((QQ(1, 2) * (dM[i][k][j] + dM[j][k][i] - dM[k][i][j]) * alg.qd[i] for i in range(nq)), zero)
          for j in range(nq)] for k in range(nq)]
    for k in range(nq):
        if sum((C[k][j] * alg.qd[j] for j in range(nq)), zero) != h[k]:
            raise DerivationError("chain Christoffel matrix does not reproduce the Coriolis vector")
    for i, j in itertools.product(range(nq), range(nq)):
        mdot_ij = sum((dM[k][i][j] * alg.qd[k] for k in range(nq)), zero)
        mdot_ji = sum((dM[k][j][i] * alg.qd[k] for k in range(nq)), zero)
        if mdot_ij - 2 * C[i][j] + mdot_ji - 2 * C[j][i] != 0:
            raise DerivationError("chain M' - 2C is not skew-symmetric")
    # SDC numerators: N x = -h - K q - D q'
    N1 = [[zero] * (2 * nq) for _ in range(nq)]
    for r, k in itertools.product(range(nq), range(nq)):
        N1[r][2 * k] = -K[r][k]
        N1[r][2 * k + 1] = -C[r][k] - D[r][k]
    N2 = _paper_numerator(h, K, D, alg)
    xs = [alg.g[v] for v in syms.x]
    for name, N in (("christoffel", N1), ("paper", N2)):
        for r in range(nq):
            lhs = sum((N[r][j] * xs[j] for j in range(2 * nq)), zero)
            rhs = -h[r] - sum((K[r][k] * alg.q[k] + D[r][k] * alg.qd[k] for k in range(nq)), zero)
            if lhs != rhs:
                raise DerivationError(f"chain SDC parameterisation '{name}' is not exact in row {r}")
        if any(N[r][2 * k] for r in range(nq) for k in range(nl)):
            raise DerivationError(f"chain SDC '{name}': a joint-angle column of A does not vanish")
    th1 = syms.q[0]
    if any(alg.has(e, th1) for e in itertools.chain(itertools.chain(*M), h, itertools.chain(*N2))):
        raise DerivationError("theta_1 enters the chain dynamics (it must not: rotational invariance)")
    # Jacobian parts: r = -h - K q - D q', dr/dx, and sum_j dM_ij/dq_k qdd_j
    rr = [-h[i] - sum((K[i][k] * alg.q[k] + D[i][k] * alg.qd[k] for k in range(nq)), zero) for i in range(nq)]
    jac = [[alg.dq(rr[i], k // 2) if k % 2 == 0 else rr[i].diff(alg.qd[k // 2]) for k in range(2 * nq)]
           for i in range(nq)]
    dmq = [[sum((dM[k][i][j] * alg.qdd[j] for j in range(nq)), zero) for k in range(nq)] for i in range(nq)]
    # outputs and tip kinematics (absolute angles, plain sympy)
    cs = syms.constants
    outputs, tips = [], []
    alpha = sp.Integer(0)
    pos = sp.zeros(2, 1)
    for i, idx in enumerate(syms.link_deltas, 1):
        alpha = alpha + syms.q[i - 1]
        tip = sum((cs[f"TIP_{i}_{k + 1}"] * syms.q[j] for k, j in enumerate(idx)), sp.Integer(0))
        outputs.append(sp.expand(alpha + tip / cs[f"L{i}"]))
        tips.append(sp.expand(tip))
        rot = sp.Matrix([[sp.cos(alpha), -sp.sin(alpha)], [sp.sin(alpha), sp.cos(alpha)]])
        pos += rot * sp.Matrix([cs[f"L{i}"], tip])
        alpha = alpha + sum((cs[f"SLOPE_{i}_{k + 1}"] * syms.q[j] for k, j in enumerate(idx)), sp.Integer(0))

    def mat(rows):
        return sp.Matrix([[alg.expr(e) for e in row] for row in rows])

    rest = [(alg.q[k], 0) for k in range(nq)] + [(alg.cos[ab], 1) for ab in alg.pairs] + [
        (alg.sin[ab], 0) for ab in alg.pairs]
    M_rest = sp.Matrix([[M[i][j].subs(rest).as_expr() for j in range(nq)] for i in range(nq)])
    return ChainEquations(syms=syms, M=mat(M), h=sp.Matrix([alg.expr(e) for e in h]),
                          C=mat(C), K=mat(K), D=mat(D), outputs=outputs, tips=tips,
                          tip_position=pos.applyfunc(sp.expand),
                          numerators={"christoffel": mat(N1), "paper": mat(N2)}, jacobian_rhs=mat(jac),
                          mass_derivative_qdd=mat(dmq), M_rest=M_rest, energy=alg.expr(T + V))
