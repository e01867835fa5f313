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

Gravity is factored by divided differences, F(q) - F(q_e) = Gamma(q, q_e) (q - q_e). F is linear
in sin/cos of the absolute angles alpha_i (each linear in q plus the locked joints' constant angles; the
links' frames and, for an offset payload, the last tip's frame n + 1), F_r = sum_i p_ri sin(alpha_i) +
c_ri cos(alpha_i) with p_ri, c_ri polynomials in delta, and by the product rule

    p(delta) sin(a) - p(delta_e) sin(a_e) = p(delta) (sin(a) - sin(a_e)) + sin(a_e) (p(delta) - p(delta_e)),

with sin(a) - sin(a_e) = cos(m) sinc(d) (a - a_e), cos(a) - cos(a_e) = -sin(m) sinc(d) (a - a_e),
m = (a + a_e)/2, d = (a - a_e)/2 per link, and a - a_e = sum_k (d alpha_i/d q_k) (q_k - q_e,k). So
link i adds (p_ri cos(m_i) - c_ri sin(m_i)) sinc(d_i) d alpha_i/d q_k to column k (bounded: |sinc| <=
1), and the delta columns are the exact polynomial divided differences, telescoped coordinate by
coordinate, of sum_i p_ri(delta) sin(alpha_i,e) + c_ri(delta) cos(alpha_i,e) (an elastic joint's rotor
angle enters no absolute angle: its columns carry only the spring). The numerators use
Gamma(q, 0), exact when the origin is unloaded (F(0) = 0, proven for an arm without locked joints and
payload offset; a joint locked at an angle or a payload off the tip's axis loads the origin, N x is then
r + F(0) and the exact factorisation is ``sdc_about``'s about an equilibrium); ``sdc_about`` uses
-K - Gamma(q, q_e), so that N_e (x - x_e) = -h - K (q - q_e) - D q' - F(q) + F(q_e).

Proofs (raising :class:`DerivationError`), on the placeholder polynomials: N x = -h - K q - D q' for
both numerators; without gravity the joint-angle columns of N vanish; Gamma(q, q_e) (q - q_e) =
F(q) - F(q_e): the left side is linear in the sinc placeholders, the coefficient of sinc(d_i) is
exactly divisible by alpha_i - alpha_i,e, and with sinc(d_i) (alpha_i - alpha_i,e) = 2 sin(d_i),
alpha_i = m_i + d_i, alpha_i,e = m_i - d_i and cos, sin of m_i and d_i independent placeholders it is a
polynomial identity; for an arm unloaded at the origin F(0) = 0, whence Gamma(q, 0) q = F(q).
"""

from __future__ import annotations

import sympy as sp
from sympy.polys.rings import PolyElement

from flmgen.derive.dynamics.algebra import Algebra, absolute_angles
from flmgen.derive.dynamics.features import ArmSymbols
from flmgen.errors import DerivationError

#: the sinc function sin(z)/z (sinc(0) = 1) as an opaque sympy function (emitted with its series near 0)
sinc = sp.Function("sinc", real=True)

PARAMETERISATIONS = ("christoffel", "paper")

Matrix = list  # list of rows of PolyElement



def _link_symbols(i: int) -> dict[str, sp.Symbol]:
    """The placeholders of link *i*'s divided difference: cos, sin of the mean angle m_i and of the
    half difference d_i, sinc(d_i), and cos, sin(alpha_i,e)."""
    names = {"cos_mean": f"cos_mean{i}", "sin_mean": f"sin_mean{i}", "cos_half": f"cos_half{i}",
             "sin_half": f"sin_half{i}", "sinc_half": f"sinc_half{i}", "cos_eq": f"cos_alpha{i}_eq",
             "sin_eq": f"sin_alpha{i}_eq"}
    return {k: sp.Symbol(v, real=True) for k, v in names.items()}


def placeholders(syms: ArmSymbols, tip_frame: bool = False) -> dict[sp.Symbol, sp.Expr]:
    """The placeholders of the gravity divided differences, per absolute angle i (the links', and with
    *tip_frame* the last tip's frame n + 1): cos, sin of m_i = (alpha_i + alpha_i,e)/2 and of d_i = (alpha_i -
    alpha_i,e)/2, sinc(d_i), cos, sin(alpha_i,e) (alpha_i,e the absolute angle at q_eq)."""
    out = {}
    pairs = zip(absolute_angles(syms, tip_frame=tip_frame), absolute_angles(syms, syms.q_eq, tip_frame))
    for i, (a, ae) in enumerate(pairs, 1):
        p = _link_symbols(i)
        m, d = (a + ae) / 2, (a - ae) / 2
        out |= {p["cos_mean"]: sp.cos(m), p["sin_mean"]: sp.sin(m), p["cos_half"]: sp.cos(d),
                p["sin_half"]: sp.sin(d), p["sinc_half"]: sinc(d), p["cos_eq"]: sp.cos(ae), p["sin_eq"]: sp.sin(ae)}
    return out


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
    nq = len(syms.q)
    modal = [k for link in syms.link_deltas for k in link]
    order = [alg.index[syms.qd[k]] for k in modal + [k for k in range(nq) if k not in modal]]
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
    """Prove N x = -h - K q - D q' (and, without gravity, that the joint-angle columns vanish, an elastic
    joint's together with its rotor's)."""
    syms = alg.syms
    nq = len(syms.q)
    zero = alg.R.zero
    xs = [alg.g[v] for v in syms.x]
    for r in range(nq):
        lhs = sum((N[r][j] * xs[j] for j in range(2 * nq)), zero)
        rhs = -h[r] - sum((K[r][k] * alg.q[k] + D[r][k] * alg.qd[k] for k in range(nq)), zero)
        if lhs != rhs:
            raise DerivationError(f"SDC parameterisation '{name}' is not exact in row {r}")
    # a joint angle's column vanishes; an elastic joint's column cancels its rotor's (the spring sees only
    # theta_m - theta, so shifting both by a reference leaves A x unchanged); a locked joint has no column
    rotor_of = {j: d for j, d in zip(syms.joints, syms.driven) if j is not None and j != d}
    for k in (j for j in syms.joints if j is not None):
        for r in range(nq):
            col = N[r][2 * k] + (N[r][2 * rotor_of[k]] if k in rotor_of else zero)
            if not gravity and col:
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


def _modal(syms: ArmSymbols) -> list[int]:
    """The indices in q of the modal coordinates (after the joints' and the rotors' angles)."""
    return [k for link in syms.link_deltas for k in link]


def _sin_cos_parts(alg: Algebra, f: PolyElement, r: int) -> dict[int, tuple[PolyElement, PolyElement]]:
    """Per absolute angle i, (p_i, c_i) with f = sum_i p_i sin(alpha_i) + c_i cos(alpha_i), p_i and c_i free of
    the joint and rotor angles and of the absolute-angle placeholders (checked)."""
    modal = set(_modal(alg.syms))
    free = ([v for k, v in enumerate(alg.syms.q) if k not in modal] + list(alg.sin_abs_sym.values())
            + list(alg.cos_abs_sym.values()))
    out = {i: (f.diff(alg.sin_abs[i]), f.diff(alg.cos_abs[i])) for i in alg.cos_abs}
    rebuilt = sum((ps * alg.sin_abs[i] + pc * alg.cos_abs[i] for i, (ps, pc) in out.items()), alg.R.zero)
    if rebuilt != f or any(alg.has(e, v) for pair in out.values() for e in pair for v in free):
        raise DerivationError(f"gravity force row {r} is not linear in sin/cos of the absolute angles")
    return out


def _angle_steps(alg: Algebra) -> dict[int, PolyElement]:
    """alpha_i(q) - alpha_i(q_e) per link i (linear in q - q_e)."""
    to_eq = [(alg.q[k], alg.g[v]) for k, v in enumerate(alg.syms.q_eq)]
    return {i: a - a.compose(to_eq) for i, a in alg.absolute.items()}


def gravity_gamma(alg: Algebra, F: list) -> Matrix:
    """Gamma(q, q_e), (NQ, NQ), with F(q) - F(q_e) = Gamma (q - q_e) (module docstring)."""
    syms = alg.syms
    nq = len(syms.q)
    modal = _modal(syms)
    g = alg.g
    out = []
    for r in range(nq):
        row = [alg.R.zero] * nq
        P = alg.R.zero   # sum_i p_i(delta) sin(alpha_i,e) + c_i(delta) cos(alpha_i,e)
        for i, (ps, pc) in _sin_cos_parts(alg, F[r], r).items():
            p = {k: g[v] for k, v in _link_symbols(i).items()}
            w = (ps * p["cos_mean"] - pc * p["sin_mean"]) * p["sinc_half"]
            for k in range(nq):
                slope = alg.absolute[i].diff(alg.q[k])
                if slope:
                    row[k] += w * slope
            P += ps * p["sin_eq"] + pc * p["cos_eq"]
        # P(delta) - P(delta_e), telescoped over the modal coordinates
        for n, j in enumerate(modal):
            cur = P.compose([(alg.q[k], g[syms.q_eq[k]]) for k in modal[:n]]) if n else P
            row[j] += divided_difference(alg, cur, syms.q[j], syms.q_eq[j])
        out.append(row)
    return out


def prove_gravity(alg: Algebra, F: list, gamma: Matrix, unloaded: bool = True) -> None:
    """Prove Gamma(q, q_e) (q - q_e) = F(q) - F(q_e) and, for an arm *unloaded* at the origin (no locked
    joint, no payload offset), F(0) = 0 (module docstring)."""
    syms = alg.syms
    g = alg.g
    nq = len(syms.q)
    steps = _angle_steps(alg)
    links = {i: {k: g[v] for k, v in _link_symbols(i).items()} for i in alg.cos_abs}
    at_q, at_qe, eq_trig = [], [], []
    for i, p in links.items():   # alpha_i = m_i + d_i, alpha_i,e = m_i - d_i
        cm, sm, ch, sh = p["cos_mean"], p["sin_mean"], p["cos_half"], p["sin_half"]
        if not steps[i]:   # a constant angle (links held by locked joints from the base): d_i = 0
            ch, sh = alg.R.one, alg.R.zero
        at_q += [(alg.cos_abs[i], cm * ch - sm * sh), (alg.sin_abs[i], sm * ch + cm * sh)]
        at_qe += [(alg.cos_abs[i], cm * ch + sm * sh), (alg.sin_abs[i], sm * ch - cm * sh)]
        eq_trig += [(p["cos_eq"], cm * ch + sm * sh), (p["sin_eq"], sm * ch - cm * sh)]
    to_eq = [(alg.q[k], g[syms.q_eq[k]]) for k in _modal(syms)]
    rest = ([(alg.cos_abs[i], 1) for i in links] + [(alg.sin_abs[i], 0) for i in links]
            + [(v, 0) for v in alg.q])
    sincs = [_link_symbols(i)["sinc_half"] for i in links]
    for r in range(nq):
        lhs = sum((gamma[r][k] * (alg.q[k] - g[syms.q_eq[k]]) for k in range(nq)), alg.R.zero)
        plain = lhs
        for i, p in links.items():
            coeff = lhs.diff(p["sinc_half"])
            if not coeff:
                continue
            quotient, remainder = coeff.div([steps[i]])
            if remainder or any(alg.has(coeff, s) for s in sincs):
                raise DerivationError(f"gravity divided difference of row {r}: the sinc(d_{i}) terms are not "
                                      f"sinc(d_{i}) (alpha_{i} - alpha_{i},e) times a polynomial")
            plain += quotient[0] * 2 * p["sin_half"] - coeff * p["sinc_half"]  # sinc(d) (a - a_e) = 2 sin(d)
        if any(alg.has(plain, s) for s in sincs):
            raise DerivationError(f"gravity divided difference of row {r} is not linear in the sinc placeholders")
        lhs = plain.compose(eq_trig)
        rhs = F[r].compose(at_q) - F[r].compose(to_eq + at_qe)
        if lhs != rhs:
            raise DerivationError(f"gravity divided differences are not exact in row {r}")
        if unloaded and F[r].subs(rest) != 0:
            raise DerivationError(f"gravity force row {r} does not vanish at the origin")


def at_origin(gamma: sp.Matrix, syms: ArmSymbols) -> sp.Matrix:
    """Gamma(q, 0) from Gamma(q, q_e) (sympy, q_e -> 0)."""
    return gamma.xreplace({v: sp.Integer(0) for v in syms.q_eq})
