"""The independent second route of the tests: the single-link Euler-Lagrange derivation and its SDC.

Today's one derivation (:func:`flmgen.derive.dynamics.arm.derive_arm`, exact chain kinetic energy in
placeholder polynomials) is checked against this route for one link with every feature
combination (tests/derive/dynamics/test_arm_single.py): it integrates the beam's |r'|^2
symbolically with its own constants (I_H, J_B, S_i, ...), bound by :func:`constant_values`.

Part 1, the derivation:
Euler-Lagrange assumed-modes derivation (paper eq. 1-8), symbolic in sympy.

The derivation is independent of the numbers: it is done once per mode count
in terms of named modal constants, which :func:`constant_values` binds
to the values of :mod:`flmgen.derive.modes.shapes`:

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

Optional physics (:class:`Features`; each adds its symbols and terms only when on,
so a model without them is derived exactly as before):

==========  ===========================================  ========
``MP``      payload mass at s = L                        kg
``JP``      payload inertia about the tip                kg m^2
``SLOPE_i`` phi_i'(L)                                    1/m
``GRAV``    gravitational acceleration                   m/s^2
``SR``      rho A L^2 / 2                                kg m
``S0_i``    rho A integral phi_i ds                      kg
``FS_i_j``  integral phi_i' phi_j' ds                    1/m
``G_i_j``   rho A integral (L^2 - s^2)/2 phi_i' phi_j'   kg m
``TG_i_j``  rho A integral (L - s) phi_i' phi_j'         kg
``D_i_j``   modal damping matrix                         N s/m
==========  ===========================================  ========

Truncation rule: the kinetic energy is kept to second order in the elastic
coordinates (delta, delta_dot). Foreshortening moves a beam point to
[s - u_f(s), v(s)] in the hub frame, u_f(s) = 1/2 integral_0^s v'^2 (second
order); of the terms it adds to |r'|^2 only -2 theta'^2 s u_f is second order
(the others are third or fourth order and dropped). Integrated by parts it is
-theta'^2 delta^T G delta / 2 (centrifugal stiffening); the payload mass adds
-theta'^2 m_p L u_f(L). Gravity (inertial x axis pointing down, theta from the
downward vertical) gives V_g = -g integral rho A x ds - g m_p x(L) with
x = (s - u_f) cos theta - v sin theta; its u_f part is the tension term
g cos(theta) [delta^T TG delta / 2 + m_p delta^T FS delta / 2]. Without
foreshortening V_g is exact to first order in delta only (no tension
stiffening): the model is consistent but does not stiffen under gravity.

Kinematics (eq. 3): a beam point at s has position r = Rot(theta) [s, v(s, t)]
in the inertial frame, v = sum_i phi_i(s) delta_i. Its speed squared |r'|^2 is
expanded symbolically and integrated monomial by monomial in (s, phi_i), which
is exact because phi_i enter polynomially. Lagrange's equations (eq. 7) are
then formed by differentiation, with the hub torque tau as the generalised
force on theta.

Part 2, the SDC factorisations:
State-dependent-coefficient (SDC) factorisations x' = A(x) x + B(x) u, proven exact.

With M(q) kept symbolic and solved numerically, the state equations (paper
eq. 11) are

    x'_{2k}   = x_{2k+1}                          (q'_k)
    x'_{2k+1} = [M^{-1} (-h - K q + e_1 u)]_k      (q''_k)

so an SDC factorisation is fixed by a *numerator* matrix N(x), (NQ, NS), with

    N(x) x = -h(q, q') - K q       identically,

and then A(x) = [selection rows; M^{-1} N(x)], B(x) = [0; M^{-1} e_1]. The
identity is proven here by symbolic expansion before anything is emitted.

Parameterisations
-----------------
``christoffel`` (A_1)
    -C(q, q') on the velocity columns, with C from Christoffel symbols.
``paper`` (A_2)
    The split of the paper's Section 5: every Coriolis term goes on the column
    of a modal rate delta_j' it contains, the centrifugal terms (theta'^2) on the
    theta' column.

The emitted ``sdc(x, alpha)`` returns alpha A_1 + (1 - alpha) A_2, which is an
exact factorisation for every alpha because the identity is linear in N.

Damping and gravity
-------------------
Damping adds -D on the modal-rate columns of both numerators. Gravity adds the
force F(q) = dV_g/dq, factored exactly by divided differences,
F(q) - F(q_e) = Gamma(q, q_e) (q - q_e), telescoping coordinate by coordinate:
the theta column uses

    sin u - sin u_e =  cos((u + u_e)/2) sinc((u - u_e)/2) (u - u_e)
    cos u - cos u_e = -sin((u + u_e)/2) sinc((u - u_e)/2) (u - u_e)

(bounded: |sinc| <= 1), the delta columns exact polynomial division. The
origin numerators carry -Gamma(q, 0) on the position columns; ``sdc_about``
uses -K - Gamma(q, q_e), so that N_e(x, x_e) (x - x_e) = -h - K (q - q_e) -
D q' - F(q) + F(q_e), which at an equilibrium (F(q_e) + K q_e = e_1 u_e)
is -h - K q - D q' - F(q) + e_1 u_e. The identity is proven by substituting
theta = theta_e + 2 w, expanding the trigonometric functions and rewriting
them as exponentials: the residual expands to exactly 0.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from functools import lru_cache

import sympy as sp

from flmgen.derive.dynamics.factorisation import sinc
from flmgen.derive.modes.shapes import ModalData
from flmgen.derive.spec.arm import ArmSpec
from flmgen.errors import DerivationError


@dataclass(frozen=True)
class Features:
    """Optional physics of a model (all off: the plain hub-beam model).

    Attributes
    ----------
    payload_mass, payload_inertia : bool
        A tip mass m_p / a tip inertia J_p.
    damping : {None, "modal", "kelvin_voigt"}
        Modal damping matrix D (diagonal for "modal", full for Kelvin-Voigt).
    gravity : bool
        The link moves in a vertical plane.
    foreshortening : bool
        Second-order axial shortening in the kinematics.
    """

    payload_mass: bool = False
    payload_inertia: bool = False
    damping: str | None = None
    gravity: bool = False
    foreshortening: bool = False

    @classmethod
    def from_dict(cls, d: dict | None) -> Features:
        return cls(**(d or {}))


NO_FEATURES = Features()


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


def make_symbols(n: int, features: Features = NO_FEATURES) -> Symbols:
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
    for name in feature_constant_names(n, features):
        consts[name] = sp.Symbol(name, real=True)
    return Symbols(n, q, qd, qdd, tuple(sym[name] for name in names), sp.Symbol("tau", real=True), consts)


def feature_constant_names(n: int, features: Features) -> list[str]:
    """Names of the constants the optional physics adds (see the module docstring)."""
    out = []
    rng = range(1, n + 1)
    pairs = [(i, j) for i in rng for j in rng if i <= j]
    if features.payload_mass:
        out.append("MP")
    if features.payload_inertia:
        out += ["JP"] + [f"SLOPE_{i}" for i in rng]
    if features.gravity:
        out += ["GRAV", "SR"] + [f"S0_{i}" for i in rng]
    if features.foreshortening:
        out += [f"FS_{i}_{j}" for i, j in pairs] + [f"G_{i}_{j}" for i, j in pairs]
        if features.gravity:
            out += [f"TG_{i}_{j}" for i, j in pairs]
    if features.damping == "modal":
        out += [f"D_{i}_{i}" for i in rng]
    elif features.damping == "kelvin_voigt":
        out += [f"D_{i}_{j}" for i, j in pairs]
    return out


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
    features : Features
    D : sympy.Matrix, (NQ, NQ)
        Damping (generalised force -D q'; zero theta row and column).
    F : sympy.Matrix, (NQ, 1)
        Gravity force dV_g/dq (zero without gravity).
    Vg : sympy.Expr
        Gravity potential (0 without gravity).
    tip_position : sympy.Matrix, (2, 1)
        Inertial position of the tip (m): x along theta = 0, y at theta = pi/2.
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
    features: Features = NO_FEATURES
    D: sp.Matrix | None = None
    F: sp.Matrix | None = None
    Vg: sp.Expr = sp.Integer(0)
    tip_position: sp.Matrix | None = None


def _integrate_beam(expr: sp.Expr, s: sp.Symbol, phis: tuple, syms: Symbols, kind: str,
                    uf: tuple = ()) -> sp.Expr:
    """Replace rho A (or EI) integral_0^L of a polynomial in (s, phi_i[, U_ij]) by modal constants.

    *uf*: the symbols U_i_j (i <= j) standing for integral_0^s phi_i' phi_j' (foreshortening).
    """
    poly = sp.Poly(sp.expand(expr), s, *phis, *uf)
    out = sp.Integer(0)
    n = syms.n
    c = syms.constants
    for monom, coeff in poly.terms():
        ps, pphi, pu = monom[0], monom[1:1 + n], monom[1 + n:]
        which = [i + 1 for i, e in enumerate(pphi) for _ in range(e)]
        uw = [k for k, e in enumerate(pu) for _ in range(e)]
        if uw:
            if kind != "mass" or which or len(uw) != 1 or ps > 1:
                raise DerivationError(f"unexpected foreshortening monomial s^{ps} phi{which} U{uw} ({kind})")
            i, j = _PAIRS[n][uw[0]]
            # rho A int s U_ij ds = G_ij (by parts), rho A int U_ij ds = TG_ij
            const = c[f"G_{i}_{j}"] if ps == 1 else c[f"TG_{i}_{j}"]
        elif kind == "mass" and ps == 1 and not which and "SR" in c:
            const = c["SR"]
        elif kind == "mass" and ps == 0 and len(which) == 1 and "S0_1" in c:
            const = c[f"S0_{which[0]}"]
        elif kind == "mass" and ps == 2 and not which:
            const = syms.constants["J_B"]
        elif kind == "mass" and ps == 1 and len(which) == 1:
            const = syms.constants[f"S_{which[0]}"]
        elif ps == 0 and len(which) == 2:
            const = syms.m(*which) if kind == "mass" else syms.k(*which)
        else:
            raise DerivationError(f"unexpected beam integrand monomial s^{ps} phi{which} ({kind}, N={n})")
        out += coeff * const
    return out


_PAIRS = {n: [(i, j) for i in range(1, n + 1) for j in range(i, n + 1)] for n in range(1, 65)}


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


def _truncate(expr: sp.Expr, elastic: tuple, order: int = 2, weights: dict | None = None) -> sp.Expr:
    """Keep the terms of *expr* of total degree <= *order* in the *elastic* symbols.

    *weights* gives other symbols an order of their own (u_f and its rate count 2).
    """
    w = {e: 1 for e in elastic}
    w.update(weights or {})
    keep = []
    for t in sp.Add.make_args(sp.expand(expr)):
        deg = 0
        for base, exp in t.as_powers_dict().items():
            if base in w:
                deg += w[base] * int(exp)
        if deg <= order:
            keep.append(t)
    return sp.Add(*keep)


def _uf_parts(syms: Symbols, weights) -> tuple[sp.Expr, sp.Expr]:
    """u_f = 1/2 sum_ij delta_i delta_j W_ij and its time derivative, W_ij = weights(i, j) (i <= j)."""
    n = syms.n
    deltas, ddots = syms.q[1:], syms.qd[1:]
    uf, ufd = sp.Integer(0), sp.Integer(0)
    for i, j in _PAIRS[n]:
        w = weights(i, j) * (sp.Rational(1, 2) if i == j else 1)
        uf += w * deltas[i - 1] * deltas[j - 1]
        ufd += w * (ddots[i - 1] * deltas[j - 1] + deltas[i - 1] * ddots[j - 1])
    return uf, ufd


@lru_cache(maxsize=32)
def derive_equations(n: int, features: Features = NO_FEATURES) -> Equations:
    """Run the Euler-Lagrange assumed-modes derivation for *n* modes (and optional *features*).

    Checks on the way (raising :class:`DerivationError`): T equals q'^T M q'/2,
    the Christoffel C reproduces h, M' - 2C is skew, K is the Hessian of the
    elastic V, h vanishes at rest.
    """
    syms = make_symbols(n, features)
    c = syms.constants
    th, thd = syms.q[0], syms.qd[0]
    s = sp.Symbol("s", real=True)
    phis = tuple(sp.Symbol(f"phi{i}", real=True) for i in range(1, n + 1))
    phi2s = tuple(sp.Symbol(f"phi{i}_ss", real=True) for i in range(1, n + 1))
    deltas, ddots = syms.q[1:], syms.qd[1:]
    elastic = tuple(deltas) + tuple(ddots)
    fore = features.foreshortening
    ufs = tuple(sp.Symbol(f"U_{i}_{j}", real=True) for i, j in _PAIRS[n]) if fore else ()
    ufsym = {pair: u for pair, u in zip(_PAIRS[n], ufs)}

    # Eq. (3): position of the beam point in the inertial frame, and its velocity.
    v = sum(p * d for p, d in zip(phis, deltas))
    rot = sp.Matrix([[sp.cos(th), -sp.sin(th)], [sp.sin(th), sp.cos(th)]])
    if fore:
        uf, ufd = _uf_parts(syms, lambda i, j: ufsym[(i, j)])
        a, b = sp.Symbol("u_f", real=True), sp.Symbol("u_f_dot", real=True)
        r = rot * sp.Matrix([s - a, v])
        rdot = (r.diff(th) * thd + sum((r.diff(d) * dd for d, dd in zip(deltas, ddots)), sp.zeros(2, 1))
                + r.diff(a) * b)
        speed2 = sp.expand(rdot.dot(rdot)).subs(sp.sin(th) ** 2, 1 - sp.cos(th) ** 2)
        speed2 = _truncate(speed2, elastic, weights={a: 2, b: 2})
        speed2 = _truncate(speed2.xreplace({a: uf, b: ufd}), elastic)
    else:
        r = rot * sp.Matrix([s, v])
        rdot = r.diff(th) * thd + sum((r.diff(d) * dd for d, dd in zip(deltas, ddots)), sp.zeros(2, 1))
        speed2 = sp.expand(rdot.dot(rdot)).subs(sp.sin(th) ** 2, 1 - sp.cos(th) ** 2)
        speed2 = sp.expand(speed2)
    if speed2.has(th):
        raise DerivationError("|r'|^2 still depends on theta after simplification")

    # Eq. (2) and (4).
    T = sp.Rational(1, 2) * syms.constants["I_H"] * thd**2 + sp.Rational(1, 2) * _integrate_beam(
        speed2, s, phis, syms, "mass", ufs)
    L = syms.constants["L"]
    tip = sum(syms.constants[f"TIP_{i}"] * d for i, d in zip(range(1, n + 1), deltas))
    ufl, ufld = _uf_parts(syms, lambda i, j: c[f"FS_{i}_{j}"]) if fore else (sp.Integer(0), sp.Integer(0))
    tip_hub = sp.Matrix([L - ufl, tip])
    if features.payload_mass:
        a, b = sp.Symbol("u_f", real=True), sp.Symbol("u_f_dot", real=True)
        rt = rot * sp.Matrix([L - a, tip])
        rtd = sum((rt.diff(qk) * qdk for qk, qdk in zip(syms.q, syms.qd)), sp.zeros(2, 1)) + rt.diff(a) * b
        sp2 = sp.expand(sp.expand(rtd.dot(rtd)).subs(sp.sin(th) ** 2, 1 - sp.cos(th) ** 2))
        if sp2.has(th):
            raise DerivationError("payload |r'|^2 still depends on theta after simplification")
        sp2 = _truncate(sp2, elastic, weights={a: 2, b: 2})
        sp2 = _truncate(sp2.xreplace({a: ufl, b: ufld}), elastic)
        T += sp.Rational(1, 2) * c["MP"] * sp2
    if features.payload_inertia:
        slope_rate = sum(c[f"SLOPE_{i}"] * dd for i, dd in zip(range(1, n + 1), ddots))
        T += sp.Rational(1, 2) * c["JP"] * (thd + slope_rate) ** 2
    curvature = sum(p * d for p, d in zip(phi2s, deltas))
    V = sp.Rational(1, 2) * _integrate_beam(curvature**2, s, phi2s, syms, "stiffness")
    T, V = sp.expand(T), sp.expand(V)
    Vg = sp.Integer(0)
    if features.gravity:
        height_beam = (s - (_uf_parts(syms, lambda i, j: ufsym[(i, j)])[0] if fore else 0)) * sp.cos(th) \
            - v * sp.sin(th)
        # V_g = -g int rho A x ds - g m_p x(L), x the inertial coordinate along the downward vertical
        Vg = -c["GRAV"] * _integrate_beam(height_beam, s, phis, syms, "mass", ufs)
        if features.payload_mass:
            xt = (rot * tip_hub)[0]
            Vg += -c["GRAV"] * c["MP"] * xt
        Vg = sp.expand(Vg)

    # Eq. (5)-(7): Lagrange's equations, generalised force tau on theta.
    # (gravity enters as the generalised force -dV_g/dq, computed apart: same equations, faster)
    lag = T - V
    eqs = [sp.expand(_time_derivative(sp.diff(lag, qdk), syms) - sp.diff(lag, qk))
           for qk, qdk in zip(syms.q, syms.qd)]
    E = sp.Matrix(eqs)
    M = E.jacobian(syms.qdd)
    rest = (E - M * sp.Matrix(syms.qdd)).applyfunc(sp.expand)
    K = sp.hessian(V, syms.q)
    h = (rest - K * sp.Matrix(syms.q)).applyfunc(sp.expand)
    F = sp.zeros(n + 1, 1)
    if features.gravity:
        F = sp.Matrix([sp.expand(sp.diff(Vg, qk)) for qk in syms.q])

    qd = sp.Matrix(syms.qd)
    if sp.expand((qd.T * M * qd)[0] / 2 - T) != 0:
        raise DerivationError("kinetic energy is not q'^T M q' / 2")
    if any(e.has(*syms.qdd) for e in h) or any(e.has(*syms.qd) for e in M):
        raise DerivationError("mass matrix / Coriolis split failed")
    if any(sp.expand(e.xreplace({v_: 0 for v_ in syms.qd})) != 0 for e in h):
        raise DerivationError("the Coriolis vector does not vanish at rest")
    C = christoffel_matrix(M, syms.q, syms.qd)
    if (C * qd - h).applyfunc(sp.expand) != sp.zeros(n + 1, 1):
        raise DerivationError("Christoffel matrix does not reproduce the Coriolis vector")
    Mdot = M.applyfunc(lambda e: _time_derivative(e, syms))
    skew = (Mdot - 2 * C)
    if (skew + skew.T).applyfunc(sp.expand) != sp.zeros(n + 1, n + 1):
        raise DerivationError("M' - 2C is not skew-symmetric")

    D = sp.zeros(n + 1, n + 1)
    if features.damping == "modal":
        for i in range(1, n + 1):
            D[i, i] = c[f"D_{i}_{i}"]
    elif features.damping == "kelvin_voigt":
        for i, j in _PAIRS[n]:
            D[i, j] = D[j, i] = c[f"D_{i}_{j}"]
    return Equations(syms=syms, T=T, V=V, M=M, h=h, K=K, C=C, output=th + tip / L, tip=tip,
                     energy=sp.expand(T + V + Vg), features=features, D=D, F=F, Vg=Vg,
                     tip_position=rot * tip_hub)


# --- the SDC factorisations ------------------------------------------------------------
def _column_of_q(k: int) -> int:
    return 2 * k


def _column_of_qd(k: int) -> int:
    return 2 * k + 1


def christoffel_numerator(eqs: Equations) -> sp.Matrix:
    """N_1 with -K on the position columns and -C on the velocity columns."""
    nq = eqs.M.shape[0]
    N = sp.zeros(nq, 2 * nq)
    for k in range(nq):
        for r in range(nq):
            N[r, _column_of_q(k)] = -eqs.K[r, k]
            N[r, _column_of_qd(k)] = -eqs.C[r, k] - _damping(eqs)[r, k]
    return _with_gravity(eqs, N)


def paper_numerator(eqs: Equations) -> sp.Matrix:
    """N_2: each monomial of -h on the first of (delta_1', ..., delta_N', theta') it contains."""
    nq = eqs.M.shape[0]
    qd = eqs.syms.qd
    order = list(range(1, nq)) + [0]
    N = sp.zeros(nq, 2 * nq)
    for r in range(nq):
        for k in range(nq):
            N[r, _column_of_q(k)] = -eqs.K[r, k]
        for term in sp.Add.make_args(sp.expand(-eqs.h[r])):
            if term == 0:
                continue
            for k in order:
                if term.has(qd[k]) and sp.degree(term, qd[k]) >= 1:
                    N[r, _column_of_qd(k)] += sp.expand(term / qd[k])
                    break
            else:
                raise DerivationError(f"Coriolis term {term} of row {r} contains no velocity")
        for k in range(nq):
            if _damping(eqs)[r, k] != 0:
                N[r, _column_of_qd(k)] -= _damping(eqs)[r, k]
    return _with_gravity(eqs, N)


def _damping(eqs: Equations) -> sp.Matrix:
    nq = eqs.M.shape[0]
    return eqs.D if eqs.D is not None else sp.zeros(nq, nq)


def _with_gravity(eqs: Equations, N: sp.Matrix) -> sp.Matrix:
    """-Gamma(q, 0) added on the position columns (nothing without gravity)."""
    if not eqs.features.gravity:
        return N
    gam = gravity_gamma(eqs, origin=True)
    nq = eqs.M.shape[0]
    for r in range(nq):
        for k in range(nq):
            N[r, _column_of_q(k)] -= gam[r, k]
    return N


def equilibrium_symbols(eqs: Equations) -> tuple:
    """Symbols of the equilibrium coordinates q_e: theta_eq, delta1_eq, ..."""
    return tuple(sp.Symbol(f"{q.name}_eq", real=True) for q in eqs.syms.q)


def _divided(poly_expr: sp.Expr, x: sp.Symbol, y: sp.Symbol) -> sp.Expr:
    """(P(x) - P(y)) / (x - y) exactly, for P a polynomial in x (other symbols as coefficients)."""
    out = []
    for t in sp.Add.make_args(sp.expand(poly_expr)):
        ck, k = t.as_coeff_exponent(x)
        if ck.has(x) or not (k.is_Integer and k >= 0):
            raise DerivationError(f"gravity term {t} is not polynomial in {x}")
        k = int(k)
        out += [ck * x**i * y**(k - 1 - i) for i in range(k)]
    return sp.Add(*out)


_GAMMA_CACHE: dict = {}


def gravity_gamma(eqs: Equations, origin: bool = False) -> sp.Matrix:
    """Gamma(q, q_e) with F(q) - F(q_e) = Gamma (q - q_e) exactly (q_e = 0 when *origin*)."""
    key = (eqs.syms.n, eqs.features, tuple(eqs.F), origin)
    if key not in _GAMMA_CACHE:
        if origin:
            qe = equilibrium_symbols(eqs)
            full = gravity_gamma(eqs, False)
            _GAMMA_CACHE[key] = full.xreplace({e: 0 for e in qe}).applyfunc(sp.expand)
        else:
            _GAMMA_CACHE[key] = _gravity_gamma(eqs)
    return _GAMMA_CACHE[key].copy()


def _gravity_gamma(eqs: Equations) -> sp.Matrix:
    q = eqs.syms.q
    nq = len(q)
    qe = equilibrium_symbols(eqs)
    th, the = q[0], qe[0]
    sn, cn = sp.Symbol("_sin"), sp.Symbol("_cos")
    G = sp.zeros(nq, nq)
    half_sum, half_diff = (th + the) / 2, (th - the) / 2
    for r in range(nq):
        Fr = sp.expand(eqs.F[r]).xreplace({sp.sin(th): sn, sp.cos(th): cn})
        poly = sp.Poly(Fr, sn, cn)
        ps, pc = sp.Integer(0), sp.Integer(0)
        for (es, ec), coeff in poly.terms():
            if (es, ec) == (1, 0):
                ps += coeff
            elif (es, ec) == (0, 1):
                pc += coeff
            else:
                raise DerivationError(f"gravity force row {r} is not linear in sin/cos(theta)")
        if ps.has(th) or pc.has(th):
            raise DerivationError(f"gravity force row {r}: theta outside sin/cos")
        G[r, 0] = sp.expand((ps * sp.cos(half_sum) - pc * sp.sin(half_sum)) * sinc(half_diff))
        # F(theta_e, delta) - F(theta_e, delta_e), telescoped over delta_1..delta_N
        P = sp.expand(ps * sp.sin(the) + pc * sp.cos(the))
        for j in range(1, nq):
            cur = P.xreplace({q[k]: qe[k] for k in range(1, j)})
            G[r, j] = sp.expand(_divided(cur, q[j], qe[j]))
    return G


def _trig_zero(expr: sp.Expr, th: sp.Symbol, the: sp.Symbol | None) -> bool:
    """Whether *expr* (sin/cos of theta, theta_e and their half sums/differences, sinc) is identically 0."""
    w = sp.Symbol("_w", real=True)
    X, Y = sp.Symbol("_X"), sp.Symbol("_Y")
    e = expr.xreplace({th: (the if the is not None else 0) + 2 * w})
    e = e.replace(sinc, lambda z: sp.sin(z) / z)
    e = sp.expand_trig(sp.expand(e))
    rep = {sp.sin(w): (Y - 1 / Y) / (2 * sp.I), sp.cos(w): (Y + 1 / Y) / 2}
    if the is not None:
        rep.update({sp.sin(the): (X - 1 / X) / (2 * sp.I), sp.cos(the): (X + 1 / X) / 2})
    e = e.xreplace(rep)
    return sp.expand(e) == 0


def prove_gravity(eqs: Equations) -> sp.Matrix:
    """Prove Gamma(q, q_e) (q - q_e) == F(q) - F(q_e), Gamma(q, 0) q == F(q) and F(0) = 0.

    Returns Gamma(q, q_e).
    """
    q = sp.Matrix(eqs.syms.q)
    gam0 = gravity_gamma(eqs, origin=True)
    for r, e in enumerate(gam0 * q - eqs.F):
        if not _trig_zero(e, eqs.syms.q[0], None):
            raise DerivationError(f"gravity factorisation about the origin is not exact in row {r}")
    qe = equilibrium_symbols(eqs)
    gam = gravity_gamma(eqs)
    lhs = gam * (q - sp.Matrix(qe))
    Fe = eqs.F.xreplace(dict(zip(eqs.syms.q, qe)))
    for r in range(len(qe)):
        if not _trig_zero(lhs[r] - eqs.F[r] + Fe[r], eqs.syms.q[0], qe[0]):
            raise DerivationError(f"gravity divided differences are not exact in row {r}")
        if sp.expand(eqs.F[r].xreplace({v: 0 for v in eqs.syms.q})) != 0:
            raise DerivationError(f"gravity force row {r} does not vanish at the origin")
    return gam


def prove_numerator(eqs: Equations, N: sp.Matrix, name: str) -> None:
    """Prove N(x) x == -h - K q - D q' - F(q) by expansion; raise DerivationError otherwise."""
    x = sp.Matrix(eqs.syms.x)
    residual = N * x + eqs.h + eqs.K * sp.Matrix(eqs.syms.q)
    if eqs.D is not None and eqs.D != sp.zeros(*eqs.D.shape):
        residual += eqs.D * sp.Matrix(eqs.syms.qd)
    if eqs.features.gravity:
        # the gravity part -Gamma(q, 0) q == -F(q) is proven in prove_gravity; here the rest
        gam = gravity_gamma(eqs, origin=True)
        nq = len(eqs.syms.q)
        for r in range(nq):
            for k in range(nq):
                residual[r] += gam[r, k] * eqs.syms.q[k]
    residual = residual.applyfunc(sp.expand)
    bad = [i for i, e in enumerate(residual) if e != 0]
    if bad:
        raise DerivationError(
            f"SDC parameterisation '{name}' is not exact: rows {bad} leave {residual[bad[0]]}")


def numerators(eqs: Equations) -> dict[str, sp.Matrix]:
    """Both SDC numerators, each proven exact."""
    out = {"christoffel": christoffel_numerator(eqs), "paper": paper_numerator(eqs)}
    for name, N in out.items():
        prove_numerator(eqs, N, name)
    if eqs.features.gravity:
        prove_gravity(eqs)
    return out


# --- the feature expressions (damping, gravity, Jacobian parts, equilibrium) --------------------
#: expressions added for the optional physics and the Jacobians: name -> shape kind
#: ("q": (NQ,), "qq": (NQ, NQ), "qx": (NQ, NS), "n": (N,), "nn": (N, N), "2": (2,), "": scalar)
FEATURE_EXPRESSIONS = {"damping": "qq", "gravity_force": "q", "gravity_gamma": "qq", "tip_position": "2",
                       "jacobian_rhs": "qx", "mass_derivative_qdd": "qq", "equilibrium_matrix": "nn",
                       "equilibrium_vector": "n", "equilibrium_torque": ""}


def feature_expressions(eqs) -> dict:
    """Damping, gravity force and its divided differences, tip position, Jacobian parts, equilibrium.

    * jacobian_rhs = d r / d x with r = -h - K q - D q' - F(q) (the acceleration numerator);
    * mass_derivative_qdd[i, k] = sum_j dM_ij/dq_k qdd_j (qdd the accelerations' symbols), so that
      d qdd / dx = M^-1 (d r/dx - [mass_derivative_qdd on the position columns]);
    * equilibrium: dV/d delta = K_dd delta + F_delta(theta_e, delta) = 0 is linear in delta:
      equilibrium_matrix(theta_eq) delta = equilibrium_vector(theta_eq); the holding torque is
      equilibrium_torque = F_theta(theta_eq, delta_eq).
    """
    syms = eqs.syms
    n = syms.n
    nq = n + 1
    q, qd = sp.Matrix(syms.q), sp.Matrix(syms.qd)
    r = -eqs.h - eqs.K * q - eqs.D * qd - eqs.F
    jac = r.jacobian(sp.Matrix(syms.x)).applyfunc(sp.expand)
    dmq = sp.zeros(nq, nq)
    for k in range(nq):
        col = (eqs.M.diff(syms.q[k]) * sp.Matrix(syms.qdd)).applyfunc(sp.expand)
        for i in range(nq):
            dmq[i, k] = col[i]
    qe = equilibrium_symbols(eqs)
    at_eq = dict(zip(syms.q, qe))
    force = (eqs.K * q + eqs.F)[1:, 0]
    force_eq = force.xreplace({syms.q[0]: qe[0]})
    deltas = sp.Matrix(syms.q[1:])
    emat = force_eq.jacobian(deltas).applyfunc(sp.expand)
    evec = (-force_eq.xreplace({d: 0 for d in syms.q[1:]})).applyfunc(sp.expand)
    if (emat * deltas - evec - force_eq).applyfunc(sp.expand) != sp.zeros(n, 1):
        raise DerivationError("the static equilibrium equations are not linear in delta")
    gam = gravity_gamma(eqs) if eqs.features.gravity else sp.zeros(nq, nq)
    return {
        "damping": eqs.D,
        "gravity_force": eqs.F,
        "gravity_gamma": gam,
        "tip_position": eqs.tip_position.applyfunc(sp.expand),
        "jacobian_rhs": jac,
        "mass_derivative_qdd": dmq,
        "equilibrium_matrix": emat,
        "equilibrium_vector": evec,
        "equilibrium_torque": sp.expand(eqs.F[0].xreplace(at_eq)),
    }

def constant_values(md: ModalData, arm: ArmSpec) -> dict[str, float]:
    """Values of this route's symbols for the one-link *arm* (its modal data *md*)."""
    link = arm.links[0]
    n = md.n_modes
    values = {"I_H": link.hub_inertia, "J_B": md.j_rigid - link.hub_inertia, "L": link.length}
    for i in range(1, n + 1):
        values[f"S_{i}"] = md.s[i - 1]
        values[f"TIP_{i}"] = md.tip[i - 1]
        for j in range(i, n + 1):
            values[f"M_{i}_{j}"] = md.m[i - 1][j - 1]
            values[f"K_{i}_{j}"] = md.k[i - 1][j - 1]
    feats = route_features(arm)
    extra = {"MP": arm.payload_mass, "JP": arm.payload_inertia, "GRAV": arm.gravity,
             "SR": md.rho_a * link.length**2 / 2}
    for i in range(1, n + 1):
        extra[f"SLOPE_{i}"] = md.slope[i - 1]
        extra[f"S0_{i}"] = md.s0[i - 1]
        for j in range(i, n + 1):
            extra[f"FS_{i}_{j}"] = md.fs[i - 1][j - 1]
            extra[f"G_{i}_{j}"] = md.g_cent[i - 1][j - 1]
            extra[f"TG_{i}_{j}"] = md.tg[i - 1][j - 1]
            if feats.damping == "kelvin_voigt":
                extra[f"D_{i}_{j}"] = link.kelvin_voigt * md.k[i - 1][j - 1]
        if feats.damping == "modal":
            extra[f"D_{i}_{i}"] = 2.0 * link.modal_ratios[i - 1] * math.sqrt(md.k[i - 1][i - 1] * md.m[i - 1][i - 1])
    for name in sorted(feature_constant_names(n, feats)):
        values[name] = float(extra[name])
    return values


def route_features(arm: ArmSpec) -> Features:
    """This route's :class:`Features` of a one-link arm."""
    return Features(payload_mass=arm.payload_mass is not None, payload_inertia=arm.payload_inertia is not None,
                    damping=arm.links[0].damping, gravity=arm.gravity is not None,
                    foreshortening=arm.foreshortening)
