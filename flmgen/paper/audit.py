"""Audit of the paper's printed model: checks computed from the transcription.

Each check is a function ``check(tr, ref) -> CheckResult`` over a
:class:`~flmgen.paper.transcription.Transcription` (and, for the comparisons
with a first-principles model, a :class:`Reference`); nothing here is a list of
known findings. A check computes what one printed piece implies for another
(the "implied" value), compares it with what is printed, and turns each
difference into a :class:`Comparison`:

* tolerance = half a unit in the last printed digit of the printed value
  + the implied value's sensitivity to the printed precision of every number it
  is computed from (first order: ``sum_k |g(p_k + h_k) - g(p_k - h_k)| / 2``),
  + a float floor of 1e-9 of the element's magnitude;
* status ``finding`` if ``|printed - implied| > tolerance``; ``indeterminate``
  if not, and the printed precision does not even fix the implied value's size
  (tolerance ``>= |implied|``); ``ok`` otherwise; ``info`` if there is no reference.

Where printed polynomials carry an unknown overall scale (Section 5's z and H;
Section 2.2's D and numerators), the scale is fitted as the median of the
coefficient ratios printed/implied (so a minority of wrong elements cannot move
it) and stated in the check's notes.

Variables are the state ``x1..x6 = [theta, theta_dot, d1, d1_dot, d2, d2_dot]``
and ``u``; eq. (10)'s ``q = [x1, x3, x5]``, ``qdot = [x2, x4, x6]``.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from flmgen.errors import ModelError
from flmgen.paper.transcription import (
    VARIABLES,
    Monomial,
    Poly,
    Transcription,
    format_monomial,
    load_transcription,
)

Q_VARS = ("x1", "x3", "x5")
QD_VARS = ("x2", "x4", "x6")
FLOAT_FLOOR = 1e-9


# --- results ------------------------------------------------------------------
@dataclass(frozen=True)
class Comparison:
    """One printed value against the value implied for it.

    ``printed`` is ``None``-free: an absent printed term has ``printed = 0`` and
    ``printed_text = "(absent)"``. ``rel`` is ``|diff| / |implied|`` (inf if implied = 0).
    """

    check: str
    equation: str
    element: str
    printed: float
    printed_text: str
    implied: float
    diff: float
    rel: float
    tol: float
    status: str
    basis: str

    @property
    def is_finding(self) -> bool:
        """Whether the comparison is a finding (``status == "finding"``)."""
        return self.status == "finding"


@dataclass(frozen=True)
class CheckResult:
    """One check of the audit: its id, title, comparisons and notes."""
    id: str
    title: str
    comparisons: tuple[Comparison, ...]
    notes: tuple[str, ...] = ()

    @property
    def findings(self) -> tuple[Comparison, ...]:
        """The comparisons of this check that are findings."""
        return tuple(c for c in self.comparisons if c.is_finding)


@dataclass(frozen=True)
class Reference:
    """A first-principles two-mode model of the Table-1 beam (contract normalisation).

    ``s_i = rho A int x phi_i``, ``m_ij = rho A int phi_i phi_j``, ``k_ij = EI int phi_i'' phi_j''``,
    ``tip_i = phi_i(L)`` with ``int phi_i^2 = L`` and ``phi_i(L) > 0``; ``exact_hz`` the first
    two nonzero roots of the exact hub-beam frequency equation.
    """

    label: str
    length: float
    rho_a: float
    j_rigid: float
    s: tuple[float, float]
    m: tuple[tuple[float, float], tuple[float, float]]
    k: tuple[tuple[float, float], tuple[float, float]]
    tip: tuple[float, float]
    exact_hz: tuple[float, float]

    def amm_frequencies_hz(self) -> tuple[float, float]:
        """Flexible-mode frequencies of this assumed-modes model (Hz)."""
        mm = np.zeros((3, 3))
        mm[0, 0] = self.j_rigid
        mm[0, 1:] = mm[1:, 0] = self.s
        mm[1:, 1:] = self.m
        kk = np.zeros((3, 3))
        kk[1:, 1:] = self.k
        return tuple(_flexible_hz(np.linalg.solve(mm, kk)))


def reference_from_derive(tr: Transcription | None = None) -> Reference:
    """The derived clamped-free two-mode model of the transcription's Table 1 (uses :mod:`derive`)."""
    try:
        from flmgen.derive.modes.shapes import exact_frequencies_hz, modal_data
        from flmgen.derive.spec.arm import LinkSpec
    except ImportError as exc:  # pragma: no cover - derive ships with flmgen
        raise ModelError(f"the derivation package is not available: {exc}") from exc
    tr = tr or load_transcription()
    params = LinkSpec(**tr.table1(), modes=2)
    d = modal_data(params, family="clamped-free")
    return Reference(
        label="derived clamped-free 2-mode model (flmgen.derive.modes.shapes)",
        length=params.length,
        rho_a=float(d.rho_a),
        j_rigid=float(d.j_rigid),
        s=tuple(float(v) for v in d.s),
        m=tuple(tuple(float(v) for v in row) for row in d.m),
        k=tuple(tuple(float(v) for v in row) for row in d.k),
        tip=tuple(float(v) for v in d.tip),
        exact_hz=tuple(float(v) for v in exact_frequencies_hz(params, 2)),
    )


# --- machinery ----------------------------------------------------------------
Values = Mapping[str, "Poly | float"]


def _flat(values: Values) -> dict[tuple[str, Monomial | None], float]:
    out = {}
    for name, v in values.items():
        if isinstance(v, Poly):
            for m, c in v.terms.items():
                out[(name, m)] = c
        else:
            out[(name, None)] = float(v)
    return out


def _propagate(tr: Transcription, fn: Callable[[Transcription], Values], keys: Sequence[str]):
    """``(base, tol)``: fn's values and their first-order sensitivity to the printed precision of *keys*."""
    base = _flat(fn(tr))
    tol: dict = defaultdict(float)
    for k in dict.fromkeys(keys):
        p = tr.numbers[k]
        if p.half_ulp == 0.0:
            continue
        up = _flat(fn(tr.with_value(k, p.value + p.half_ulp)))
        dn = _flat(fn(tr.with_value(k, p.value - p.half_ulp)))
        for lab in set(up) | set(dn) | set(base):
            a, b = up.get(lab, 0.0), dn.get(lab, 0.0)
            if math.isfinite(a) and math.isfinite(b):
                tol[lab] += abs(a - b) / 2.0
            else:
                tol[lab] = math.inf
    return base, tol


def _comparison(check, equation, element, printed, text, half, implied, tol_implied, basis, scale):
    diff = printed - implied
    floor = FLOAT_FLOOR * max(abs(printed), abs(implied), scale)
    tol = half + tol_implied + floor
    rel = abs(diff) / abs(implied) if implied != 0.0 else (0.0 if diff == 0.0 else math.inf)
    if not math.isfinite(implied):
        status = "info"
    elif abs(diff) > tol:
        status = "finding"
    elif (implied != 0.0 and tol_implied >= abs(implied)) or (printed != 0.0 and half >= abs(printed)):
        status = "indeterminate"
    else:
        status = "ok"
    return Comparison(check, equation, element, printed, text, implied, diff, rel, tol, status, basis)


def printed_terms(tr: Transcription, name: str) -> dict[Monomial, tuple[float, float, str]]:
    """Printed coefficients of element *name*: monomial -> (value, half_ulp, text), prefactor applied."""
    el = tr.element(name)
    fac = tr.numbers[el.factor] if el.factor else None
    out = {}
    for t in el.terms:
        p = tr.numbers[t.key]
        if fac is None:
            out[t.monomial] = (p.value, p.half_ulp, p.text)
        else:
            out[t.monomial] = (
                fac.value * p.value,
                abs(fac.value) * p.half_ulp + abs(p.value) * fac.half_ulp,
                f"{fac.text}*{p.text}",
            )
    return out


def _compare_polys(check, tr, labels, base, tol, basis, scale=1.0, keep=None):
    """Compare printed elements ``labels`` (label -> element name) with implied polys, term by term."""
    out = []
    for label, name in labels.items():
        printed = printed_terms(tr, name)
        implied = {m: c * scale for (lab, m), c in base.items() if lab == label}
        monos = set(printed) | set(implied)
        if keep is not None:
            monos = {m for m in monos if keep(m)}
        mag = max([abs(v[0]) for v in printed.values()] + [abs(v) for v in implied.values()] + [0.0])
        for m in sorted(monos, key=lambda mm: (sum(mm), mm)):
            p, half, text = printed.get(m, (0.0, 0.0, "(absent)"))
            g = implied.get(m, 0.0)
            t = tol.get((label, m), 0.0) * abs(scale)
            if p == 0.0 and abs(g) <= FLOAT_FLOOR * mag + t and m not in printed:
                continue  # nothing printed, nothing (significant) implied
            out.append(
                _comparison(check, tr.elements[name].cite, f"coefficient of {format_monomial(m, name.split('.')[0])}",
                            p, text, half, g, t, basis.get(label, ""), mag)
            )
    return out


def _fit_scale(tr, labels, base, tol):
    """Median of printed/implied coefficient ratios over well-determined implied coefficients."""
    ratios, loose = [], []
    for label, name in labels.items():
        for m, (p, _h, _t) in printed_terms(tr, name).items():
            g = base.get((label, m), 0.0)
            if p != 0.0 and g != 0.0:
                (ratios if tol.get((label, m), 0.0) < abs(g) else loose).append(p / g)
    pool = ratios or loose
    return float(np.median(pool)) if pool else math.nan


# --- eq. (10) helpers -----------------------------------------------------------
def mass_polys(tr: Transcription) -> list[list[Poly]]:
    """eq. (10)'s M as a 3x3 nested list of polynomials."""
    return [[tr.poly(f"eq10.M.m{i}{j}") for j in (1, 2, 3)] for i in (1, 2, 3)]


def stiffness_polys(tr: Transcription) -> list[list[Poly]]:
    """eq. (10)'s printed K (3x3, zeros where not printed)."""
    k = [[Poly() for _ in range(3)] for _ in range(3)]
    for i, j in ((2, 2), (2, 3), (3, 2), (3, 3)):
        name = f"eq10.K.k{i}{j}"
        if tr.has(name):
            k[i - 1][j - 1] = tr.poly(name)
    return k


def rhs_polys(tr: Transcription) -> list[Poly]:
    """``U - C xdot - K q`` of eq. (10), one polynomial per row."""
    k = stiffness_polys(tr)
    q = [Poly.var(v) for v in Q_VARS]
    out = []
    for i in range(3):
        r = tr.poly(f"eq10.U.u{i + 1}") if tr.has(f"eq10.U.u{i + 1}") else Poly()
        r = r - tr.poly(f"eq10.Cxdot.c{i + 1}")
        for j in range(3):
            r = r - k[i][j] * q[j]
        out.append(r)
    return out


def det3(m):
    """Determinant of a 3 x 3 matrix given as nested sequences (works on numbers and polynomials)."""
    return (m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]))


def adj3(m):
    """Adjugate (transposed cofactor matrix), so that ``M adj(M) = det(M) I``."""
    def minor(i, j):
        r = [a for a in range(3) if a != i]
        c = [b for b in range(3) if b != j]
        return m[r[0]][c[0]] * m[r[1]][c[1]] - m[r[0]][c[1]] * m[r[1]][c[0]]

    cof = [[minor(i, j) * (1.0 if (i + j) % 2 == 0 else -1.0) for j in range(3)] for i in range(3)]
    return [[cof[j][i] for j in range(3)] for i in range(3)]


def christoffel_h(m) -> list[Poly]:
    """``h_k = sum_ij (dM_kj/dq_i - 1/2 dM_ij/dq_k) qdot_i qdot_j`` for a polynomial M(q)."""
    qd = [Poly.var(v) for v in QD_VARS]
    out = []
    for k in range(3):
        h = Poly()
        for i in range(3):
            for j in range(3):
                c = m[k][j].diff(Q_VARS[i]) - m[i][j].diff(Q_VARS[k]) * 0.5
                if c.terms:
                    h = h + c * qd[i] * qd[j]
        out.append(h)
    return out


def sdc_columns(rhs: Sequence[Poly]) -> dict[tuple[int, str], Poly]:
    """Section 5's split of eq. (10)'s right side: ``{(row 1..3, column var): entry}`` with rhs = F x + ...

    Rule (the paper's): a term with a d_dot goes to that d_dot's column; else a
    term with theta_dot to the theta_dot column; else a term linear in one q to
    that q's column. Terms in u are B's and are left out.
    """
    out: dict[tuple[int, str], Poly] = defaultdict(Poly)
    iu = VARIABLES.index("u")
    for r, p in enumerate(rhs, start=1):
        for m, c in p.terms.items():
            if m[iu]:
                continue
            col = next((v for v in ("x4", "x6") if m[VARIABLES.index(v)]), None)
            if col is None and m[VARIABLES.index("x2")]:
                col = "x2"
            if col is None:
                present = [v for v, e in zip(VARIABLES, m) if e]
                if not present:  # a constant: f(0) != 0, no SDC column can hold it
                    out[(r, "1")] = out[(r, "1")] + Poly({m: c})
                    continue
                col = present[0]
            out[(r, col)] = out[(r, col)] + Poly({m: c}).divide_by(col)
    return dict(out)


def _flexible_hz(w: np.ndarray) -> list[float]:
    """Flexible-mode frequencies (Hz) of ``qddot = -W q`` with W's theta column zero (rigid mode).

    A negative value -f means a real eigenvalue pair (divergence) of rate 2 pi f.
    """
    lam = np.linalg.eigvals(np.asarray(w, dtype=float)[1:, 1:]).real
    return sorted(float(np.sign(v) * math.sqrt(abs(v)) / (2.0 * math.pi)) for v in lam)


# --- the checks ---------------------------------------------------------------
def check_mass_symmetry(tr: Transcription, ref: Reference | None = None) -> CheckResult:
    """eq. (10): is the printed M symmetric? (M[j,i] printed vs M[i,j] printed)."""
    labels = {f"m{j}{i}": f"eq10.M.m{j}{i}" for i, j in ((1, 2), (1, 3), (2, 3))}

    def fn(t):
        return {f"m{j}{i}": t.poly(f"eq10.M.m{i}{j}") for i, j in ((1, 2), (1, 3), (2, 3))}

    keys = tr.keys_of(f"eq10.M.m{i}{j}" for i, j in ((1, 2), (1, 3), (2, 3)))
    base, tol = _propagate(tr, fn, keys)
    basis = {lab: f"M[{lab[2]},{lab[1]}] (symmetry)" for lab in labels}
    return CheckResult("eq10-symmetry", "eq. (10): M symmetric", tuple(_compare_polys("eq10-symmetry", tr, labels, base, tol, basis)))


def check_m11_kinematics(tr: Transcription, ref: Reference | None = None) -> CheckResult:
    """eq. (10): is m11's d-dependence d^T M_dd d (the beam's inertia about the hub, eq. 2-3)?"""
    names = ["eq10.M.m22", "eq10.M.m23", "eq10.M.m32", "eq10.M.m33"]

    def fn(t):
        d1, d2 = Poly.var("x3"), Poly.var("x5")
        return {"m11": t.poly("eq10.M.m22") * d1 * d1 + (t.poly("eq10.M.m23") + t.poly("eq10.M.m32")) * d1 * d2
                + t.poly("eq10.M.m33") * d2 * d2}

    base, tol = _propagate(tr, fn, tr.keys_of(names))
    comps = _compare_polys("eq10-m11", tr, {"m11": "eq10.M.m11"}, base, tol,
                           {"m11": "d^T M[2:3,2:3] d from eq. (10) M"}, keep=lambda m: sum(m) > 0)
    return CheckResult("eq10-m11", "eq. (10): m11(d) vs the printed M block", tuple(comps))


def check_christoffel(tr: Transcription, ref: Reference | None = None) -> CheckResult:
    """eq. (10): is the printed C xdot what the printed M implies through Christoffel symbols?"""
    mnames = [f"eq10.M.m{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)]

    def fn(t):
        return {f"c{k + 1}": h for k, h in enumerate(christoffel_h(mass_polys(t)))}

    base, tol = _propagate(tr, fn, tr.keys_of(mnames))
    labels = {f"c{k}": f"eq10.Cxdot.c{k}" for k in (1, 2, 3)}
    basis = {lab: "Christoffel symbols of eq. (10) M(q)" for lab in labels}
    return CheckResult("eq10-christoffel", "eq. (10): C xdot vs Christoffel symbols of M",
                       tuple(_compare_polys("eq10-christoffel", tr, labels, base, tol, basis)))


def _rhs_keys(tr):
    names = [f"eq10.Cxdot.c{k}" for k in (1, 2, 3)] + [n for n in tr.elements if n.startswith("eq10.K.")]
    names += [n for n in tr.elements if n.startswith("eq10.U.")]
    return tr.keys_of(names)


def check_sdc_f(tr: Transcription, ref: Reference | None = None) -> CheckResult:
    """Section 5: do f_1..f_8 (placed by the A structure) match eq. (10)'s printed C xdot and K?

    A_rc = (1/z) sum H[j', j] f is read as: f is entry (rhs row j, state column c)
    of eq. (10)'s right side split by :func:`sdc_columns`.
    """
    uses: dict[str, set] = defaultdict(set)
    covered = set()
    for a, pairs in tr.sec5_a.items():
        col = f"x{a[2]}"
        for h, fname in pairs:
            row = int(h[-1])  # H[r, j] multiplies rhs row j
            uses[fname].add((row, col))
            covered.add((row, col))
    problems = [f"{fn} is used as more than one entry: {sorted(u)}" for fn, u in uses.items() if len(u) > 1]
    labels, where = {}, {}
    for fname, u in sorted(uses.items()):
        for row, col in sorted(u):
            lab = f"{fname}@{row}{col}"
            labels[lab] = f"sec5.f.{fname}"
            where[lab] = (row, col)

    def fn(t):
        cols = sdc_columns(rhs_polys(t))
        out = {lab: cols.get(rc, Poly()) for lab, rc in where.items()}
        for rc, p in cols.items():
            if rc not in covered and p.terms:
                out[("missing",) + rc] = p
        return out

    base, tol = _propagate(tr, fn, _rhs_keys(tr))
    basis = {lab: f"eq. (10) (U - C xdot - K q) row {rc[0]}, {rc[1]} column (Section 5 split)"
             for lab, rc in where.items()}
    comps = _compare_polys("sec5-f", tr, labels, base, tol, basis)
    for (lab, m), g in sorted(base.items(), key=lambda item: str(item[0])):
        if isinstance(lab, tuple):  # a term of eq. (10)'s right side that no f carries
            _, row, col = lab
            comps.append(_comparison("sec5-f", "Section 5, A(x) structure",
                                     f"rhs row {row}, {col} column: coefficient of {format_monomial(m)} (no f)",
                                     0.0, "(absent)", 0.0, g, tol.get((lab, m), 0.0),
                                     "eq. (10) (U - C xdot - K q), Section 5 split", abs(g)))
    notes = list(problems)
    if tr.b_divisor != "z":
        notes.append(f"B's divisor is printed as {tr.b_divisor!r}, which the paper does not define; read as z.")
    return CheckResult("sec5-f", "Section 5: f1..f8 vs eq. (10) C xdot and K", tuple(comps), tuple(notes))


def _inverse_check(tr, check_id, title, det_label, det_name, adj_labels, rhs_rows=None):
    """Shared by Sections 5 and 2.2: printed ~ s * det(M) and s * adj(M) (times rhs)."""
    mnames = [f"eq10.M.m{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)]
    keys = list(tr.keys_of(mnames)) + (list(_rhs_keys(tr)) if rhs_rows else [])

    def fn(t):
        m = mass_polys(t)
        adj = adj3(m)
        out = {det_label: det3(m)}
        if rhs_rows is None:
            for lab, (i, j) in adj_labels.items():
                out[lab] = adj[i][j]
        else:
            rhs = rhs_polys(t)
            for lab, i in adj_labels.items():
                out[lab] = adj[i][0] * rhs[0] + adj[i][1] * rhs[1] + adj[i][2] * rhs[2]
        return out

    base, tol = _propagate(tr, fn, keys)
    labels = {det_label: det_name}
    labels.update({lab: (f"sec5.H.{lab}" if rhs_rows is None else f"sec22.xdot.{lab}") for lab in adj_labels})
    s = _fit_scale(tr, labels, base, tol)
    if rhs_rows is None:
        basis = {lab: f"s * adj(M)[{i + 1},{j + 1}]" for lab, (i, j) in adj_labels.items()}
    else:
        basis = {lab: f"s * (adj(M) (U - C xdot - K q))[{i + 1}]" for lab, i in adj_labels.items()}
    basis[det_label] = "s * det M(q)"
    comps = _compare_polys(check_id, tr, labels, base, tol, basis, scale=s)
    m0 = [[t.coeff((0,) * 7) for t in row] for row in mass_polys(tr)]
    det0 = float(np.linalg.det(np.array(m0)))
    d0_tol = tol.get((det_label, (0,) * 7), 0.0)
    notes = [
        f"scale s = {s:.6g} (median of printed/implied coefficient ratios); "
        f"{'z' if rhs_rows is None else 'D'}(0)/det M(0) would give {printed_terms(tr, det_name).get((0,) * 7, (math.nan,))[0] / det0:.6g}",
        f"det M(0) of the printed M = {det0:.4g} +- {d0_tol:.2g} at printed precision"
        + (" (not even its sign is fixed)" if d0_tol >= abs(det0) else ""),
    ]
    return CheckResult(check_id, title, tuple(comps), tuple(notes))


def check_sec5_inverse(tr: Transcription, ref: Reference | None = None) -> CheckResult:
    """Section 5: is H/z the inverse of eq. (10)'s M (z = s det M, H = s adj M, for all d)?"""
    names = {n.split(".")[-1] for n in tr.elements if n.startswith("sec5.H.") and tr.elements[n].alias is None}
    adj_labels = {n: (int(n[1]) - 1, int(n[2]) - 1) for n in sorted(names)}
    return _inverse_check(tr, "sec5-inverse", "Section 5: H/z vs M^-1 = adj(M)/det(M) of eq. (10)",
                          "z", "sec5.z.z", adj_labels)


def check_sec22_equations(tr: Transcription, ref: Reference | None = None) -> CheckResult:
    """Section 2.2: are xdot2,4,6 = numerator/D what eq. (10) gives (M^-1 (U - C xdot - K q))?"""
    res = _inverse_check(tr, "sec22-equations", "Section 2.2: state equations vs eq. (10)",
                         "D", "sec22.denominator.D", {"xdot2": 0, "xdot4": 1, "xdot6": 2}, rhs_rows=True)
    kin = []
    for i, v in ((1, "x2"), (3, "x4"), (5, "x6")):
        base = {(f"xdot{i}", m): c for m, c in Poly.var(v).terms.items()}
        kin += _compare_polys("sec22-equations", tr, {f"xdot{i}": f"sec22.xdot.xdot{i}"}, base, {}, {f"xdot{i}": v})
    return CheckResult(res.id, res.title, tuple(kin) + res.comparisons, res.notes)


def check_output(tr: Transcription, ref: Reference | None = None) -> CheckResult:
    """Section 5: is Y the normalised output printed after eq. (10)?"""
    base, tol = _propagate(tr, lambda t: {"Y": t.poly("eq10.output.y")}, tr.keys_of(["eq10.output.y"]))
    comps = _compare_polys("sec5-output", tr, {"Y": "sec5.output.Y"}, base, tol, {"Y": "eq. (10) y(t)"})
    return CheckResult("sec5-output", "Section 5: Y vs eq. (10) output", tuple(comps))


def _printed_models(tr: Transcription) -> dict[str, tuple[str, Callable[[Transcription], list[float]]]]:
    """Each printed linear model: label -> (prefix of the numbers it uses, frequency function in Hz)."""
    zero = (0,) * 7

    def eq10(t, with_c):
        m = np.array([[p.coeff(zero) for p in row] for row in mass_polys(t)])
        k = np.array([[p.coeff(zero) for p in row] for row in stiffness_polys(t)])
        if with_c:  # velocity-free linear terms of C xdot act as stiffness
            for i in range(3):
                c = t.poly(f"eq10.Cxdot.c{i + 1}")
                for j, v in enumerate(Q_VARS):
                    k[i, j] += c.coeff(Poly.var(v).monomials().pop())
        return _flexible_hz(np.linalg.solve(m, k))

    def sec22(t):
        d0 = t.poly("sec22.denominator.D").coeff(zero)
        w = np.zeros((3, 3))
        for r, name in enumerate(("xdot2", "xdot4", "xdot6")):
            p = t.poly(f"sec22.xdot.{name}")
            for j, v in enumerate(Q_VARS):
                w[r, j] = -p.coeff(Poly.var(v).monomials().pop()) / d0
        return _flexible_hz(w)

    def sec5(t):
        z0 = t.poly("sec5.z.z").coeff(zero)
        w = np.zeros((3, 3))
        for a, pairs in t.sec5_a.items():
            r, c = int(a[1]) // 2 - 1, int(a[2])
            if c in (1, 3, 5):
                val = sum(t.poly(f"sec5.H.{h}").coeff(zero) * t.poly(f"sec5.f.{f}").coeff(zero) for h, f in pairs)
                w[r, (c - 1) // 2] = -val / z0
        return _flexible_hz(w)

    return {
        "eq. (10) M(0), K": ("eq10.", lambda t: eq10(t, False)),
        "eq. (10) M(0), K + velocity-free C xdot terms": ("eq10.", lambda t: eq10(t, True)),
        "Section 2.2, linearised at x = 0": ("sec22.", sec22),
        "Section 5, A(0)": ("sec5.", sec5),
    }


def check_frequencies(tr: Transcription, ref: Reference | None = None) -> CheckResult:
    """Frequencies of each printed model vs the exact hub-beam frequencies of Table 1.

    Tolerance adds the derived two-mode model's own distance from the exact
    frequencies (a two-mode assumed-modes model cannot be expected to be closer).
    """
    comps, notes = [], []
    amm = ref.amm_frequencies_hz() if ref else (math.nan, math.nan)
    exact = ref.exact_hz if ref else (math.nan, math.nan)
    for label, (prefix, func) in _printed_models(tr).items():
        keys = [k for k in tr.numbers if k.startswith(prefix)]
        base, tol = _propagate(tr, lambda t, f=func: {f"mode{i + 1}": v for i, v in enumerate(f(t))}, keys)
        for i in range(2):
            lab = (f"mode{i + 1}", None)
            fp = base.get(lab, math.nan)
            allowance = abs(amm[i] - exact[i])
            c = _comparison("frequencies", label, f"flexible mode {i + 1} (Hz)", fp, f"{fp:.4g}", tol.get(lab, 0.0),
                            exact[i], allowance, "exact hub-beam frequency equation, Table 1", abs(exact[i]))
            comps.append(c)
    if ref:
        notes.append(f"{ref.label}: {amm[0]:.4g} Hz, {amm[1]:.4g} Hz; exact hub-beam: {exact[0]:.4g} Hz, "
                     f"{exact[1]:.4g} Hz; their difference is part of the tolerance.")
    notes.append("printed-side tolerance = sensitivity of the printed model's frequency to its printed precision; "
                 "a negative frequency -f is a real eigenvalue pair (divergence) of rate 2 pi f.")
    return CheckResult("frequencies", "Natural frequencies of each printed model", tuple(comps), tuple(notes))


def _modal_values(t: Transcription) -> dict[str, float]:
    """What the printed eq. (10) and output imply, re-normalised to int phi^2 = L, phi(L) > 0."""
    zero = (0,) * 7
    tb = t.table1()
    rho_a = tb["density"] * tb["width"] * tb["height"]
    length = tb["length"]
    m = [[p.coeff(zero) for p in row] for row in mass_polys(t)]
    k = [[p.coeff(zero) for p in row] for row in stiffness_polys(t)]
    y = t.poly("eq10.output.y")
    c = [y.coeff(Poly.var("x3").monomials().pop()), y.coeff(Poly.var("x5").monomials().pop())]
    cx = [t.poly("eq10.Cxdot.c2").coeff(Poly.var("x5").monomials().pop()),
          t.poly("eq10.Cxdot.c3").coeff(Poly.var("x3").monomials().pop())]
    sig = [1.0 if v >= 0 else -1.0 for v in c]
    n = [math.sqrt(abs(m[i][i]) / (rho_a * length)) for i in (1, 2)]
    out = {
        "j": m[0][0],
        "norm1": m[1][1] / rho_a,
        "norm2": m[2][2] / rho_a,
        "s1": sig[0] * m[0][1] / n[0],
        "s2": sig[1] * m[0][2] / n[1],
        "m12": sig[0] * sig[1] * m[1][2] / (n[0] * n[1]),
        "k11": k[1][1] / n[0] ** 2,
        "k22": k[2][2] / n[1] ** 2,
        "k12": sig[0] * sig[1] * (k[1][2] + cx[0]) / (n[0] * n[1]),
        "k21": sig[0] * sig[1] * (k[2][1] + cx[1]) / (n[0] * n[1]),
        "tip1": sig[0] * c[0] / n[0],
        "tip2": sig[1] * c[1] / n[1],
    }
    return out


_MODAL_ROWS = (
    ("j", "eq. (10) m11(0)", "I_H + rho A L^3/3 (kg m^2)"),
    ("norm1", "eq. (10) M[2,2] / (rho A)", "int phi_1^2 dx = L (m; the contract's normalisation)"),
    ("norm2", "eq. (10) M[3,3] / (rho A)", "int phi_2^2 dx = L (m)"),
    ("s1", "eq. (10) M[1,2], normalised", "rho A int x phi_1 dx (kg m)"),
    ("s2", "eq. (10) M[1,3], normalised", "rho A int x phi_2 dx (kg m)"),
    ("m12", "eq. (10) M[2,3], normalised", "rho A int phi_1 phi_2 dx (kg)"),
    ("k11", "eq. (10) K[2,2], normalised", "EI int phi_1''^2 dx (N/m)"),
    ("k22", "eq. (10) K[3,3], normalised", "EI int phi_2''^2 dx (N/m)"),
    ("k12", "eq. (10) K[2,3] + C xdot row 2 d2 term, normalised", "EI int phi_1'' phi_2'' dx (N/m)"),
    ("k21", "eq. (10) K[3,2] + C xdot row 3 d1 term, normalised", "EI int phi_2'' phi_1'' dx (N/m)"),
    ("tip1", "eq. (10) output coefficient of d1, normalised", "phi_1(L)/L (1/m)"),
    ("tip2", "eq. (10) output coefficient of d2, normalised", "phi_2(L)/L (1/m)"),
)


def check_modal_integrals(tr: Transcription, ref: Reference | None = None) -> CheckResult:
    """The modal integrals the printed numbers imply vs those of the derived model.

    Printed coordinates are re-normalised before comparing: signs so that the
    output coefficients are positive (phi_i(L) > 0), scales so that
    ``M[i,i] = rho A L`` (int phi_i^2 = L); ``norm_i`` reports the printed scale.
    """
    keys = [k for k in tr.numbers if k.startswith(("table1.", "eq10.M.", "eq10.K.", "eq10.output.", "eq10.Cxdot."))]
    base, tol = _propagate(tr, _modal_values, keys)
    ref_vals = {}
    if ref:
        ref_vals = {
            "j": ref.j_rigid, "norm1": ref.length, "norm2": ref.length, "s1": ref.s[0], "s2": ref.s[1],
            "m12": ref.m[0][1], "k11": ref.k[0][0], "k22": ref.k[1][1], "k12": ref.k[0][1], "k21": ref.k[1][0],
            "tip1": ref.tip[0] / ref.length, "tip2": ref.tip[1] / ref.length,
        }
    comps = []
    for key, equation, what in _MODAL_ROWS:
        v = base[(key, None)]
        g = ref_vals.get(key, math.nan)
        comps.append(_comparison("modal-integrals", equation, what, v, f"{v:.4g}", tol.get((key, None), 0.0), g, 0.0,
                                 ref.label if ref else "(no reference)", max(abs(v), abs(g) if math.isfinite(g) else 0.0)))
    y = tr.poly("eq10.output.y")
    signs = ["-" if y.coeff(Poly.var(v).monomials().pop()) < 0 else "+" for v in ("x3", "x5")]
    notes = (f"printed output signs ({signs[0]}, {signs[1]}): coordinates whose output coefficient is negative "
             "(phi_i(L) < 0) are flipped before comparing",
             "eq. (9) prints y = theta + sum phi_i(l) delta_i (no 1/l); the printed coefficients are read as "
             "phi_i(L)/L, which makes y an angle (the contract's output)")
    return CheckResult("modal-integrals", "Modal integrals implied by eq. (10) vs the derived model", tuple(comps), notes)


#: All checks, in report order.
CHECKS: tuple[Callable[[Transcription, Reference | None], CheckResult], ...] = (
    check_mass_symmetry,
    check_m11_kinematics,
    check_christoffel,
    check_sdc_f,
    check_sec5_inverse,
    check_output,
    check_sec22_equations,
    check_frequencies,
    check_modal_integrals,
)


@dataclass(frozen=True)
class Audit:
    """The audit of a transcription: every check's result, the transcription's hash and the reference used."""
    results: tuple[CheckResult, ...]
    source_hash: str
    reference: str

    @property
    def findings(self) -> tuple[Comparison, ...]:
        """Every finding of every check, in check order."""
        return tuple(c for r in self.results for c in r.findings)

    def to_dict(self) -> dict:
        """The audit as a JSON-ready dict (``flmgen audit-paper --json``)."""
        return {
            "source_hash": self.source_hash,
            "reference": self.reference,
            "checks": [
                {"id": r.id, "title": r.title, "notes": list(r.notes),
                 "comparisons": [_json_safe(asdict(c)) for c in r.comparisons]}
                for r in self.results
            ],
            "n_findings": len(self.findings),
        }


def _json_safe(d: dict) -> dict:
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


def run_audit(tr: Transcription | None = None, ref: Reference | None | str = "derive",
              checks: Sequence[Callable] = CHECKS) -> Audit:
    """Run *checks* on *tr* (default: the packaged transcription).

    ``ref="derive"`` builds the reference from :mod:`derive` for the
    transcription's Table 1; ``None`` runs without one (frequency and modal
    comparisons become ``info``).
    """
    tr = tr or load_transcription()
    if isinstance(ref, str):
        ref = reference_from_derive(tr)
    results = tuple(c(tr, ref) for c in checks)
    return Audit(results, tr.source_hash, ref.label if ref else "(none)")


# --- text report --------------------------------------------------------------
def _fmt(v: float) -> str:
    if not math.isfinite(v):
        return "inf" if v > 0 else ("-" if math.isnan(v) else "-inf")
    return f"{v:.6g}"


def format_text(audit: Audit, show_all: bool = False) -> str:
    """The audit as a plain-text table: findings (and indeterminate rows), or every row with *show_all*."""
    head = ("status", "equation", "element", "printed", "implied", "diff", "rel", "tol")
    lines = [f"audit of the printed model (transcription sha256 {audit.source_hash[:12]}), reference: {audit.reference}"]
    for r in audit.results:
        rows = [c for c in r.comparisons if show_all or c.status in ("finding", "indeterminate")]
        counts = defaultdict(int)
        for c in r.comparisons:
            counts[c.status] += 1
        summary = ", ".join(f"{counts[k]} {k}" for k in ("finding", "indeterminate", "ok", "info") if counts[k])
        lines += ["", f"[{r.id}] {r.title}: {summary or 'nothing to compare'}"]
        lines += [f"  note: {n}" for n in r.notes]
        if not rows:
            continue
        table = [head] + [
            (c.status, c.equation, c.element, c.printed_text, _fmt(c.implied), _fmt(c.diff),
             "inf" if math.isinf(c.rel) else f"{c.rel:.3g}", f"{c.tol:.3g}")
            for c in rows
        ]
        widths = [max(len(row[i]) for row in table) for i in range(len(head))]
        for row in table:
            lines.append("  " + "  ".join(cell.ljust(w) if i < 3 else cell.rjust(w)
                                          for i, (cell, w) in enumerate(zip(row, widths))).rstrip())
    n = len(audit.findings)
    total = sum(len(r.comparisons) for r in audit.results)
    lines += ["", f"{n} findings in {total} comparisons" + ("" if show_all else " (--all shows every comparison)")]
    return "\n".join(lines)
