"""State-dependent-coefficient (SDC) factorisations x' = A(x) x + B(x) u of an arm, proven exact.

With M(q) kept symbolic and solved numerically, the state equations are x'_{2k} = q'_k and
x'_{2k+1} = [M^-1 (r + [tau; 0])]_k, r = -h - K q - D q' - F(q), so an SDC factorisation is fixed by
a *numerator* N(x), (NQ, NS), with N(x) x = r identically; then A = [selection rows; M^-1 N],
B = [0; M^-1 [I; 0]]. The blend alpha N_1 + (1 - alpha) N_2 is exact for every alpha.

``christoffel`` (N_1)
    -K - Gamma(q, 0) on the position columns, -C - D on the velocity columns.
``paper`` (N_2)
    Every monomial of -h on the column of the first velocity it contains, modal rates first, then the
    joint rates (for one link: the centrifugal theta'^2 terms on the theta' column); -K - Gamma(q, 0),
    -D as for N_1.

Gravity (one link) is factored by divided differences, F(q) - F(q_e) = Gamma(q, q_e) (q - q_e),
telescoping coordinate by coordinate: F is linear in sin/cos(theta), F_r = p_r sin(theta) + c_r
cos(theta) with p_r, c_r polynomials in delta, and the theta column is

    (p_r cos(m) - c_r sin(m)) sinc(d),    m = (theta + theta_e)/2, d = (theta - theta_e)/2

(bounded: |sinc| <= 1), the delta columns exact polynomial divided differences of
p_r(delta) sin(theta_e) + c_r(delta) cos(theta_e). The numerators use Gamma(q, 0); ``sdc_about`` uses
-K - Gamma(q, q_e), so that N_e (x - x_e) = -h - K (q - q_e) - D q' - F(q) + F(q_e).

Proofs (raising :class:`DerivationError`), on the placeholder polynomials: N x = -h - K q - D q' for
both numerators; without gravity the joint-angle columns of N vanish; Gamma(q, q_e) (q - q_e) =
F(q) - F(q_e) with sinc(d) (theta - theta_e) = 2 sin(d), theta = m + d, theta_e = m - d and cos, sin
of m and d independent placeholders (so a polynomial identity); F(0) = 0, whence Gamma(q, 0) q = F(q).
"""

from __future__ import annotations

import sympy as sp
from sympy.polys.rings import PolyElement

from flmgen.derive.dynamics.algebra import Algebra
from flmgen.derive.dynamics.equilibrium import COS_EQ, SIN_EQ
from flmgen.derive.dynamics.features import ArmSymbols
from flmgen.errors import DerivationError

#: the sinc function sin(z)/z (sinc(0) = 1) as an opaque sympy function (emitted with its series near 0)
sinc = sp.Function("sinc", real=True)

PARAMETERISATIONS = ("christoffel", "paper")

Matrix = list  # list of rows of PolyElement

_COS_MEAN, _SIN_MEAN = sp.Symbol("cos_mean", real=True), sp.Symbol("sin_mean", real=True)
_COS_HALF, _SIN_HALF = sp.Symbol("cos_half", real=True), sp.Symbol("sin_half", real=True)
_SINC_HALF = sp.Symbol("sinc_half", real=True)


def placeholders(syms: ArmSymbols) -> dict[sp.Symbol, sp.Expr]:
    """The half-angle placeholders of the gravity divided differences (one link): cos, sin of
    m = (theta + theta_eq)/2 and of d = (theta - theta_eq)/2, sinc(d)."""
    th, the = syms.q[0], syms.q_eq[0]
    m, d = (th + the) / 2, (th - the) / 2
    return {_COS_MEAN: sp.cos(m), _SIN_MEAN: sp.sin(m), _COS_HALF: sp.cos(d), _SIN_HALF: sp.sin(d),
            _SINC_HALF: sinc(d)}


def christoffel_numerator(alg: Algebra, C: Matrix, K: Matrix, D: Matrix) -> Matrix:
    """N_1 without gravity: -K on the position columns, -C - D on the velocity columns, (NQ, NS)."""
    nq = len(alg.q)
    N = [[alg.R.zero] * (2 * nq) for _ in range(nq)]
    for r in range(nq):
        for k in range(nq):
            N[r][2 * k] = -K[r][k]
            N[r][2 * k + 1] = -C[r][k] - D[r][k]
    return N


def paper_numerator(alg: Algebra, h: list, K: Matrix, D: Matrix) -> Matrix:
    """N_2 without gravity: each monomial of -h on the column of the first velocity it contains (modal
    rates, then joint rates), -K and -D as N_1, (NQ, NS)."""
    syms = alg.syms
    nq, nl = len(syms.q), syms.n_links
    order = [alg.index[syms.qd[k]] for k in list(range(nl, nq)) + list(range(nl))]
    col = {alg.index[syms.qd[k]]: 2 * k + 1 for k in range(nq)}
    N = [[alg.R.zero for _ in range(2 * nq)] for _ in range(nq)]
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


def prove_numerator(alg: Algebra, N: Matrix, h: list, K: Matrix, D: Matrix, name: str, gravity: bool) -> None:
    """Prove N x = -h - K q - D q' (and, without gravity, that the joint-angle columns vanish)."""
    syms = alg.syms
    nq = len(syms.q)
    zero = alg.R.zero
    xs = [alg.g[v] for v in syms.x]
    for r in range(nq):
        lhs = sum((N[r][j] * xs[j] for j in range(2 * nq)), zero)
        rhs = -h[r] - sum((K[r][k] * alg.q[k] + D[r][k] * alg.qd[k] for k in range(nq)), zero)
        if lhs != rhs:
            raise DerivationError(f"SDC parameterisation '{name}' is not exact in row {r}")
    if not gravity and any(N[r][2 * k] for r in range(nq) for k in range(syms.n_links)):
        raise DerivationError(f"SDC '{name}': a joint-angle column of A does not vanish")


def numerators(alg: Algebra, h: list, C: Matrix, K: Matrix, D: Matrix, gravity: bool) -> dict[str, Matrix]:
    """Both numerators without the gravity part (add -Gamma(q, 0), :func:`gravity_gamma`), each proven."""
    out = {"christoffel": christoffel_numerator(alg, C, K, D), "paper": paper_numerator(alg, h, K, D)}
    for name, N in out.items():
        prove_numerator(alg, N, h, K, D, name, gravity)
    return out


def divided_difference(alg: Algebra, p: PolyElement, x: sp.Symbol, y: sp.Symbol) -> PolyElement:
    """(p(x) - p(y)) / (x - y), exactly, for generators x, y of *alg* (p polynomial in x)."""
    jx, jy = alg.index[x], alg.index[y]
    out: dict = {}
    for monom, coeff in p.terms():
        k = monom[jx]
        for i in range(k):
            m = list(monom)
            m[jx] = i
            m[jy] += k - 1 - i
            out[tuple(m)] = out.get(tuple(m), 0) + coeff
    return alg.R.from_dict({m: c for m, c in out.items() if c})


def _sin_cos_parts(alg: Algebra, f: PolyElement, r: int) -> tuple[PolyElement, PolyElement]:
    """(p, c) with f = p sin(theta) + c cos(theta), p and c free of theta (checked)."""
    s, c = alg.sin_abs[1], alg.cos_abs[1]
    ps, pc = f.diff(s), f.diff(c)
    free = (alg.syms.q[0], alg.sin_abs_sym[1], alg.cos_abs_sym[1])
    if ps * s + pc * c != f or any(alg.has(e, v) for e in (ps, pc) for v in free):
        raise DerivationError(f"gravity force row {r} is not linear in sin/cos(theta)")
    return ps, pc


def gravity_gamma(alg: Algebra, F: list) -> Matrix:
    """Gamma(q, q_e), (NQ, NQ), with F(q) - F(q_e) = Gamma (q - q_e) (module docstring; one link)."""
    syms = alg.syms
    nq = len(syms.q)
    g = alg.g
    out = []
    for r in range(nq):
        ps, pc = _sin_cos_parts(alg, F[r], r)
        row = [(ps * g[_COS_MEAN] - pc * g[_SIN_MEAN]) * g[_SINC_HALF]]
        # F(theta_e, delta) - F(theta_e, delta_e), telescoped over delta_1..delta_N
        P = ps * g[SIN_EQ] + pc * g[COS_EQ]
        for j in range(1, nq):
            cur = P.compose([(alg.q[k], g[syms.q_eq[k]]) for k in range(1, j)]) if j > 1 else P
            row.append(divided_difference(alg, cur, syms.q[j], syms.q_eq[j]))
        out.append(row)
    return out


def prove_gravity(alg: Algebra, F: list, gamma: Matrix) -> None:
    """Prove Gamma(q, q_e) (q - q_e) = F(q) - F(q_e) and F(0) = 0 (module docstring)."""
    syms = alg.syms
    g = alg.g
    nq = len(syms.q)
    cm, sm, ch, sh = g[_COS_MEAN], g[_SIN_MEAN], g[_COS_HALF], g[_SIN_HALF]
    # theta = m + d, theta_e = m - d
    at_q = [(alg.cos_abs[1], cm * ch - sm * sh), (alg.sin_abs[1], sm * ch + cm * sh)]
    at_qe = [(alg.cos_abs[1], cm * ch + sm * sh), (alg.sin_abs[1], sm * ch - cm * sh)]
    eq_trig = [(g[COS_EQ], cm * ch + sm * sh), (g[SIN_EQ], sm * ch - cm * sh)]
    to_eq = [(alg.q[k], g[syms.q_eq[k]]) for k in range(1, nq)]
    rest = [(alg.cos_abs[1], 1), (alg.sin_abs[1], 0)] + [(v, 0) for v in alg.q]
    for r in range(nq):
        theta_col = gamma[r][0]
        if theta_col.diff(g[_SINC_HALF]) * g[_SINC_HALF] != theta_col:
            raise DerivationError(f"gravity divided difference of row {r}: the theta column is not sinc-linear")
        lhs = theta_col.diff(g[_SINC_HALF]) * 2 * sh      # sinc(d) (theta - theta_e) = 2 sin(d)
        for j in range(1, nq):
            lhs += gamma[r][j] * (alg.q[j] - g[syms.q_eq[j]])
        lhs = lhs.compose(eq_trig)
        rhs = F[r].compose(at_q) - F[r].compose(to_eq + at_qe)
        if lhs != rhs:
            raise DerivationError(f"gravity divided differences are not exact in row {r}")
        if F[r].subs(rest) != 0:
            raise DerivationError(f"gravity force row {r} does not vanish at the origin")


def at_origin(gamma: sp.Matrix, syms: ArmSymbols) -> sp.Matrix:
    """Gamma(q, 0) from Gamma(q, q_e) (sympy, q_e -> 0)."""
    return gamma.xreplace({v: sp.Integer(0) for v in syms.q_eq})
