"""The audit of the printed model: consistent copies give no finding, altered copies exactly one.

The consistent copies are built here with sympy (Lagrange's equations from
T = 1/2 qdot^T M qdot, sympy's adjugate and determinant), independently of the
audit's own polynomial code.
"""

import json
import tomllib

import numpy as np
import pytest
import sympy as sp
from click.testing import CliRunner

from flmgen.cli.main import main
from flmgen.paper import audit as au
from flmgen.paper.transcription import default_path, from_mapping, load_transcription

X = sp.symbols("x1:7")
U = sp.Symbol("u")
NUM = "{:.12e}".format


def _terms(expr):
    """sympy expression in x1..x6, u -> [[coef, monomial], ...] (coefficients as 13-digit strings)."""
    expr = sp.expand(expr)
    if expr == 0:
        return []
    gens = list(X) + [U]
    out = []
    for exps, c in sp.Poly(expr, *gens).terms():
        c = float(c)
        if abs(c) < 1e-300:
            continue
        mono = "*".join(f"{g}^{e}" if e > 1 else str(g) for g, e in zip(gens, exps) if e) or "1"
        out.append([NUM(c), mono])
    return out


EQ10 = {"x1": "theta", "x2": "thetadot", "x3": "d1", "x4": "d1dot", "x5": "d2", "x6": "d2dot", "u": "tau"}


def _eq10_terms(expr):
    out = []
    for c, mono in _terms(expr):
        out.append([c, "*".join(EQ10[f.split("^")[0]] + (f"^{f.split('^')[1]}" if "^" in f else "") for f in mono.split("*"))
                    if mono != "1" else "1"])
    return out


def consistent_data(j, s, m, k, c, table1, scale5=None):
    """A self-consistent transcription (TOML structure) of the 2-mode model J, s, m, k with output y = theta + c.d."""
    th, thd, d1, d1d, d2, d2d = X
    q, qd = [th, d1, d2], [thd, d1d, d2d]
    mm = sp.Matrix([[j + m[0][0] * d1**2 + 2 * m[0][1] * d1 * d2 + m[1][1] * d2**2, s[0], s[1]],
                    [s[0], m[0][0], m[0][1]], [s[1], m[1][0], m[1][1]]])
    kk = sp.Matrix([[0, 0, 0], [0, k[0][0], k[0][1]], [0, k[1][0], k[1][1]]])
    t = (sp.Matrix(qd).T * mm * sp.Matrix(qd))[0] / 2
    # Lagrange: d/dt dT/dqd_i - dT/dq_i = (M qdd)_i + h_i
    h = [sp.expand(sum(sp.diff(t, qd[i], q[jj]) * qd[jj] for jj in range(3)) - sp.diff(t, q[i])) for i in range(3)]
    rhs = [U - h[0]] + [-h[i] - sum(kk[i, jj] * q[jj] for jj in range(3)) for i in (1, 2)]
    det = sp.expand(mm.det())
    adj = mm.adjugate()
    det0 = float(det.subs({d1: 0, d2: 0}))
    s22 = 1.0 / det0
    s5 = scale5 if scale5 is not None else 76.0 / det0

    def el(cite, expr, eq10=False, **extra):
        return {"cite": cite, "terms": (_eq10_terms if eq10 else _terms)(expr), **extra}

    data = {"schema": 1, "source": "synthetic", "table1": table1}
    data["eq10"] = {
        "M": {f"m{a}{b}": el(f"M[{a},{b}]", mm[a - 1, b - 1], True) for a in (1, 2, 3) for b in (1, 2, 3)},
        "Cxdot": {f"c{i + 1}": el(f"Cxdot row {i + 1}", h[i], True) for i in range(3)},
        "K": {f"k{a}{b}": el(f"K[{a},{b}]", kk[a - 1, b - 1], True) for a in (2, 3) for b in (2, 3) if kk[a - 1, b - 1] != 0},
        "U": {"u1": el("U[1]", U, True)},
        "output": {"y": el("y", th + c[0] * d1 + c[1] * d2, True)},
    }
    xdot = {f"xdot{i}": el(f"xdot{i}", X[i]) for i in (1, 3, 5)}
    for r, name in enumerate(("xdot2", "xdot4", "xdot6")):
        xdot[name] = el(name, s22 * sum(adj[r, i] * rhs[i] for i in range(3)), over="D")
    data["sec22"] = {"xdot": xdot, "denominator": {"D": el("D", s22 * det)}}

    def split(row, col):  # the paper's Section 5 split of row `row` (1..3) onto state column `col`
        expr = sp.expand(rhs[row - 1]).subs(U, 0)
        picked = 0
        for term in sp.Add.make_args(sp.expand(expr)):
            free = term.free_symbols
            owner = next((v for v in (X[3], X[5]) if v in free), None) or (X[1] if X[1] in free else None)
            owner = owner or next(iter(free), None)
            if owner == X[col - 1]:
                picked += term / X[col - 1]
        return sp.expand(picked)

    fmap = {"f1": (2, 2), "f2": (3, 2), "f3": (2, 3), "f4": (3, 3), "f5": (1, 4), "f6": (2, 5), "f7": (3, 5), "f8": (1, 6)}
    raw = tomllib.loads(default_path().read_text())
    data["sec5"] = {
        "b_divisor": "z",
        "z": {"z": el("z", s5 * det)},
        "H": {f"H{a}{b}": el(f"H{a}{b}", s5 * adj[a - 1, b - 1]) for a, b in ((1, 1), (1, 2), (1, 3), (2, 2), (2, 3), (3, 3))},
        "f": {name: el(name, split(*rc)) for name, rc in fmap.items()},
        "A": raw["sec5"]["A"],
        "B": raw["sec5"]["B"],
        "output": {"Y": el("Y", X[0] + c[0] * X[2] + c[1] * X[4])},
    }
    data["sec5"]["H"].update({"H21": {"cite": "H21", "alias": "H12"}, "H31": {"cite": "H31", "alias": "H13"},
                              "H32": {"cite": "H32", "alias": "H23"}})
    return data


@pytest.fixture(scope="module")
def paper():
    return load_transcription()


@pytest.fixture(scope="module")
def ref():
    return au.reference_from_derive()


@pytest.fixture(scope="module")
def derived_copy(paper, ref):
    """The derived model written out as the paper would print it (with the paper's negative mode signs)."""
    sig = (-1.0, -1.0)
    data = consistent_data(
        ref.j_rigid, [sig[i] * ref.s[i] for i in (0, 1)],
        [[ref.m[a][b] * sig[a] * sig[b] for b in (0, 1)] for a in (0, 1)],
        [[ref.k[a][b] * sig[a] * sig[b] for b in (0, 1)] for a in (0, 1)],
        [sig[i] * ref.tip[i] / ref.length for i in (0, 1)], dict(paper.raw["table1"]),
    )
    return from_mapping(data)


@pytest.fixture(scope="module")
def madeup_copy(paper):
    """A made-up consistent model with mode coupling in M and K (so f4, f6 and k23 are nonzero)."""
    data = consistent_data(0.05, [0.03, -0.012], [[0.15, 0.011], [0.011, 0.12]], [[60.0, 5.5], [5.5, 2000.0]],
                           [2.1, -1.7], dict(paper.raw["table1"]), scale5=1.0e6)
    return from_mapping(data)


def _findings(tr, ref=None, checks=au.CHECKS):
    return au.run_audit(tr, ref=ref, checks=checks).findings


def test_consistent_derived_copy_has_no_finding(derived_copy, ref):
    audit = au.run_audit(derived_copy, ref=ref)
    assert audit.findings == ()
    assert sum(len(r.comparisons) for r in audit.results) > 60
    statuses = {c.status for r in audit.results for c in r.comparisons}
    assert "info" not in statuses


def test_consistent_madeup_copy_has_no_finding(madeup_copy):
    audit = au.run_audit(madeup_copy, ref=None)
    assert audit.findings == ()
    # without a reference the comparisons with the derivation are only informative
    freq = next(r for r in audit.results if r.id == "frequencies")
    assert {c.status for c in freq.comparisons} == {"info"}


# (key, new text, check id, equation contains, element contains); each alteration is to a
# piece no other printed piece is computed from, so the whole audit must flag exactly it.
TERMINAL = [
    ("sec5.f.f7[1]", "-1.999000000000e+03", "sec5-f", "f7", "coefficient of 1"),
    ("sec5.f.f5[x2*x3]", "1.000000000000e-01", "sec5-f", "f5", "x2*x3"),
    ("sec5.H.H22[x3^2]", "3.000000000000e+00", "sec5-inverse", "H22", "x3^2"),
    ("sec5.z.z[1]", "1.000000000000e+00", "sec5-inverse", "z", "coefficient of 1"),
    ("sec22.xdot.xdot4[u]", "1.000000000000e+00", "sec22-equations", "xdot4", "coefficient of u"),
    ("sec22.denominator.D[x3*x5]", "1.000000000000e+00", "sec22-equations", "D", "x3*x5"),
    ("sec5.output.Y[x5]", "-1.000000000000e+00", "sec5-output", "Y", "x5"),
]


@pytest.mark.parametrize("key, text, check, equation, element", TERMINAL)
def test_terminal_alteration_gives_exactly_that_finding(madeup_copy, key, text, check, equation, element):
    key = madeup_copy.key(key.split("[")[0], key.split("[")[1][:-1])
    found = _findings(madeup_copy.replace(key, text))
    assert len(found) == 1, [(c.check, c.equation, c.element) for c in found]
    f = found[0]
    assert f.check == check and equation in f.equation and element in f.element
    assert f.printed == pytest.approx(float(text))
    assert abs(f.diff) > f.tol


# alterations of pieces other checks build on: the check about that piece flags exactly it
UPSTREAM = [
    ("eq10.M.m21[1]", au.check_mass_symmetry, "M[2,1]", "coefficient of 1"),
    ("eq10.M.m11[d1^2]", au.check_m11_kinematics, "M[1,1]", "d1^2"),
    ("eq10.Cxdot.c1[d1*d1dot*thetadot]", au.check_christoffel, "row 1", "d1*thetadot*d1dot"),
    ("eq10.Cxdot.c2[d1*thetadot^2]", au.check_christoffel, "row 2", "d1*thetadot^2"),
]


@pytest.mark.parametrize("key, check, equation, element", UPSTREAM)
def test_upstream_alteration_flagged_by_its_check(madeup_copy, key, check, equation, element):
    key = madeup_copy.key(key.split("[")[0], key.split("[")[1][:-1])
    old = madeup_copy.value(key)
    found = _findings(madeup_copy.replace(key, NUM(old * 1.5)), checks=[check])
    assert len(found) == 1, [(c.equation, c.element) for c in found]
    assert equation in found[0].equation and element in found[0].element


def test_a_term_no_f_carries_is_flagged(madeup_copy):
    import copy

    data = copy.deepcopy(dict(madeup_copy.raw))
    for a in ("A24", "A44", "A64"):  # drop f5 (the x4 column of the hub row) from A(x)
        del data["sec5"]["A"][a]
    found = _findings(from_mapping(data), checks=[au.check_sdc_f])
    assert found and all(c.equation == "Section 5, A(x) structure" and "rhs row 1, x4 column" in c.element
                         for c in found)
    assert {c.element.split(": ")[1] for c in found} == {"coefficient of x2*x3 (no f)", "coefficient of x2*x5 (no f)"}


def test_reference_comparisons_flag_altered_modal_numbers(derived_copy, ref):
    checks = [au.check_modal_integrals]
    key = "eq10.K.k22[1]"
    found = _findings(derived_copy.replace(key, NUM(derived_copy.value(key) * 1.2)), ref, checks)
    assert [c.element for c in found] == ["EI int phi_1''^2 dx (N/m)"]
    key = "eq10.output.y[d2]"
    found = _findings(derived_copy.replace(key, NUM(derived_copy.value(key) * 1.2)), ref, checks)
    assert [c.element for c in found] == ["phi_2(L)/L (1/m)"]


def test_frequencies_of_a_stiffer_copy_are_flagged(derived_copy, ref):
    key = "eq10.K.k33[1]"
    t = derived_copy.replace(key, NUM(derived_copy.value(key) * 2.0))
    found = _findings(t, ref, [au.check_frequencies])
    assert {c.equation for c in found} == {"eq. (10) M(0), K", "eq. (10) M(0), K + velocity-free C xdot terms"}


# --- the paper itself: spot checks against hand computations ------------------------
@pytest.fixture(scope="module")
def paper_audit(paper, ref):
    return au.run_audit(paper, ref=ref)


def _row(audit, check, equation, element):
    res = next(r for r in audit.results if r.id == check)
    rows = [c for c in res.comparisons if c.equation.endswith(equation) and c.element == element]
    assert len(rows) == 1, rows
    return rows[0]


def test_paper_h22_is_a_hundred_times_the_adjugate(paper_audit):
    scale = 107500 / (0.162 * 0.168 - 0.159**2)  # H11 / adj(M)_11
    row = _row(paper_audit, "sec5-inverse", "H22", "coefficient of 1")
    assert row.status == "finding"
    assert row.implied == pytest.approx(scale * (0.168 * 0.04 - 0.072**2), rel=1e-3)
    assert row.printed / row.implied == pytest.approx(100.0, rel=0.01)
    assert _row(paper_audit, "sec5-inverse", "H11", "coefficient of 1").status == "ok"


def test_paper_f_typos(paper_audit):
    assert _row(paper_audit, "sec5-f", "f7", "coefficient of 1").implied == pytest.approx(-3040.92)
    assert _row(paper_audit, "sec5-f", "f4", "coefficient of 1").diff == pytest.approx(-0.02)
    assert _row(paper_audit, "sec5-f", "f3", "coefficient of 1").status == "ok"
    missing = _row(paper_audit, "eq10-christoffel", "row 1", "coefficient of d1*thetadot*d2dot")
    assert missing.printed_text == "(absent)" and missing.implied == pytest.approx(0.318)


def test_paper_sec22_denominator_is_76_times_too_large(paper_audit):
    # xdot2's u coefficient is adj11/det M(0); so D(0) should be 1, not 76
    m0 = np.array([[0.04, -0.078, -0.072], [-0.078, 0.162, 0.159], [-0.072, 0.159, 0.168]])
    assert 0.001935 / np.linalg.det(m0) == pytest.approx(1414.474, rel=1e-3)
    row = _row(paper_audit, "sec22-equations", "D", "coefficient of x3^2")
    assert row.status == "finding"
    assert row.implied == pytest.approx(0.162 * 0.001935 / np.linalg.det(m0), rel=2e-3)


def test_paper_frequencies_match_the_preset_and_a_hand_linearisation(paper_audit):
    import flmgen.paper.model as pm

    rows = [c for r in paper_audit.results if r.id == "frequencies" for c in r.comparisons]
    preset = [c.printed for c in rows if c.equation == "eq. (10) M(0), K + velocity-free C xdot terms"]
    np.testing.assert_allclose(preset, pm.NATURAL_FREQUENCIES_HZ, rtol=1e-9)
    # Section 2.2 at x = 0: qdd_flex = -W q with W from the printed linear coefficients over D(0) = 76
    w = -np.array([[103514.47, 746784.736], [128523.85, 825318.59], [-81726.140, -479214.73]]) / 76.0
    hz = np.sort(np.sqrt(np.linalg.eigvals(w[1:, :]).real)) / (2 * np.pi)
    got = [c.printed for c in rows if c.equation.startswith("Section 2.2")]
    np.testing.assert_allclose(got, hz, rtol=1e-9)
    assert all(c.implied == pytest.approx(e) for c, e in zip(rows[:2], au.reference_from_derive().exact_hz))


def test_json_and_text(paper_audit):
    d = paper_audit.to_dict()
    json.dumps(d)  # serialisable
    assert d["n_findings"] == len(paper_audit.findings) > 0
    text = au.format_text(paper_audit)
    assert "f7" in text and "H22" in text and f"{len(paper_audit.findings)} findings" in text


def test_cli(tmp_path):
    runner = CliRunner()
    res = runner.invoke(main, ["audit-paper", "--no-derived"])
    assert res.exit_code == 0, res.output
    assert "[sec5-f]" in res.output and "findings in" in res.output
    res = runner.invoke(main, ["audit-paper", "--json", "--no-derived"])
    data = json.loads(res.output)
    assert data["reference"] == "(none)" and any(c["id"] == "sec5-inverse" for c in data["checks"])
    bad = tmp_path / "bad.toml"
    bad.write_text("schema = 2\n")
    res = runner.invoke(main, ["audit-paper", "--transcription", str(bad)])
    assert res.exit_code == 2 and "error:" in res.output


CONSISTENCY = {"eq10-symmetry", "eq10-m11", "eq10-christoffel", "sec5-f", "sec5-inverse", "sec5-output", "sec22-equations"}


def test_corrections_remove_every_consistency_finding(ref):
    audit = au.run_audit(load_transcription(corrected=True), ref=ref)
    assert [c for c in audit.findings if c.check in CONSISTENCY] == []
    # what remains is the printed model against the derivation
    assert {c.check for c in audit.findings} <= {"frequencies", "modal-integrals"}


def test_each_correction_answers_a_finding(paper, paper_audit):
    from flmgen.paper.transcription import format_monomial, parse_monomial

    raw = tomllib.loads(default_path().read_text())
    for corr in raw["corrections"]:
        target, mono = corr["target"], corr.get("monomial")
        if target == "sec5.b_divisor":
            res = next(r for r in paper_audit.results if r.id == corr["finding"])
            assert any("'k'" in n for n in res.notes)
            continue
        if target not in paper.elements:
            continue  # an element created by a correction (K[2,3]): backed by its companion correction
        cite = paper.elements[target].cite
        rows = [c for c in paper_audit.findings if c.check == corr["finding"] and c.equation == cite]
        if mono not in (None, "factor"):
            want = f"coefficient of {format_monomial(parse_monomial(mono, target.split('.')[0]), target.split('.')[0])}"
            rows = [c for c in rows if c.element == want]
        assert rows, f"correction of {target} {mono} has no finding to answer"


def test_cli_corrected():
    res = CliRunner().invoke(main, ["audit-paper", "--corrected", "--no-derived", "--json"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    assert data["source_hash"].endswith("+corrections")
    assert all(c["status"] != "finding" for chk in data["checks"] for c in chk["comparisons"])
