"""State-dependent-coefficient (SDC) factorisations x' = A(x) x + B(x) u, proven exact.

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

import sympy as sp

from flmgen.derive.dynamics.factorisation import sinc
from flmgen.derive.dynamics.lagrange import Equations
from flmgen.errors import DerivationError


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
