"""The transcription of the paper's printed model (flmgen/paper/printed.toml)."""

import copy
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from flmgen.errors import ParameterError
from flmgen.paper.transcription import (
    VARIABLES,
    Poly,
    default_path,
    file_hash,
    format_monomial,
    from_mapping,
    load_transcription,
    parse_monomial,
    parse_number,
)

#: the paper's text, where the workplace provides it beside the repository (the tests
#: that read it are skipped elsewhere)
PAPER = Path(__file__).resolve().parents[4] / "shared" / "paper" / "sdre-kalman-flm.txt"


@pytest.fixture(scope="module")
def tr():
    return load_transcription()


@pytest.fixture()
def raw():
    return tomllib.loads(default_path().read_text())


def test_loads_and_hash_is_the_files(tr):
    assert tr.source_hash == file_hash()
    assert len(tr.numbers) > 100


@pytest.mark.skipif(not PAPER.is_file(), reason="paper text not available")
def test_every_printed_number_occurs_in_the_paper(tr):
    text = PAPER.read_text().replace("−", "-")
    # the paper's numbers as digit strings (with an optional leading sign)
    printed = set(re.findall(r"\d+(?:\.\d+)?", text))
    for key, p in tr.numbers.items():
        if key.startswith("table1."):
            continue
        digits = p.text.lstrip("+-")
        if digits == "1" and key.endswith(("[x2]", "[x4]", "[x6]", "[tau]", "[theta]", "[x1]")):
            continue  # unit coefficients (xdot1 = x2, U = tau, y = theta + ...) are not printed as numbers
        assert digits in printed, f"{key} = {p.text} is not a number printed in the paper"


def test_selected_numbers_as_printed(tr):
    # typos are kept, not corrected
    assert tr.numbers["sec5.f.f7[1]"].text == "-3050.92"
    assert tr.numbers["sec5.f.f4[1]"].text == "-747.74"
    assert tr.numbers["eq10.K.k33[1]"].text == "3040.92"
    assert tr.numbers["sec5.H.H22[factor]"].value == 266666
    assert tr.numbers["sec22.xdot.xdot6[x3]"].text == "-81726.140"
    assert tr.b_divisor == "k"
    m11 = tr.poly("eq10.M.m11")
    assert m11.coeff(parse_monomial("1")) == 0.04
    assert m11.coeff(parse_monomial("x3*x5")) == 0.318
    # aliases resolve to the printed equal element
    assert tr.poly("sec5.H.H32").terms == tr.poly("sec5.H.H23").terms
    assert tr.poly("sec5.H.H21").terms == tr.poly("sec5.H.H12").terms
    t1 = tr.table1()
    assert t1["youngs_modulus"] == 71e9 and t1["second_moment"] == 5.253e-11 and t1["hub_inertia"] == 5.8598e-4


def test_corrections_are_separate_and_applied_only_on_request(tr, raw):
    assert raw["corrections"] and all("why" in c and "finding" in c for c in raw["corrections"])
    fixed = load_transcription(corrected=True)
    assert tr.value("sec5.f.f7[1]") == -3050.92 and fixed.value("sec5.f.f7[1]") == -3040.92
    assert fixed.value("sec5.H.H22[factor]") == 2666.66 and fixed.b_divisor == "z"
    assert fixed.has("eq10.K.k23") and not tr.has("eq10.K.k23")
    assert parse_monomial("x3^3*x2^2") in fixed.poly("sec22.xdot.xdot4").monomials()
    assert fixed.source_hash == tr.source_hash + "+corrections"


def test_bad_correction(raw):
    from flmgen.paper.transcription import apply_corrections

    data = copy.deepcopy(raw)
    data["corrections"] = [{"target": "sec5.f.f7", "monomial": "x2", "value": "1"}]
    with pytest.raises(ParameterError, match="prints no"):
        apply_corrections(data)
    data["corrections"] = [{"target": "sec5.f.f99", "monomial": "1", "value": "1"}]
    with pytest.raises(ParameterError, match="unknown element"):
        apply_corrections(data)


@pytest.mark.parametrize(
    "text, value, half",
    [("0.04", 0.04, 0.005), ("107500", 107500.0, 50.0), ("76", 76.0, 0.5), ("81726.140", 81726.14, 5e-4),
     ("71e9", 71e9, 0.5e9), ("5.253e-11", 5.253e-11, 5e-15), ("-3040.92", -3040.92, 5e-3),
     ("1.250000000000e+02", 125.0, 5e-11)],
)
def test_parse_number_precision(text, value, half):
    v, h = parse_number(text)
    assert v == pytest.approx(value, rel=1e-15) and h == pytest.approx(half, rel=1e-12)


def test_monomials_roundtrip_and_eq10_names():
    m = parse_monomial("d1*thetadot^2", "eq10")
    assert m == parse_monomial("x3*x2^2")
    assert format_monomial(m, "eq10") == "d1*thetadot^2"
    assert parse_monomial(format_monomial(m)) == m
    with pytest.raises(ParameterError):
        parse_monomial("x7*x2")
    with pytest.raises(ParameterError):
        parse_monomial("theta*x2", "eq10")


def test_poly_arithmetic_matches_evaluation():
    rng = np.random.default_rng(1)
    a = Poly({parse_monomial("x2*x3"): 1.5, parse_monomial("1"): -2.0})
    b = Poly({parse_monomial("x3^2"): 0.5, parse_monomial("u"): 3.0})
    for _ in range(5):
        vals = dict(zip(VARIABLES, rng.normal(size=len(VARIABLES))))
        assert (a * b)(vals) == pytest.approx(a(vals) * b(vals))
        assert (a - b * 2.0)(vals) == pytest.approx(a(vals) - 2 * b(vals))
        h = 1e-6
        up = dict(vals, x3=vals["x3"] + h)
        dn = dict(vals, x3=vals["x3"] - h)
        assert (a * b).diff("x3")(vals) == pytest.approx(((a * b)(up) - (a * b)(dn)) / (2 * h), rel=1e-6)


def test_replace_returns_a_copy(tr):
    t2 = tr.replace("sec5.f.f7[1]", "-3040.92")
    assert t2.value("sec5.f.f7[1]") == -3040.92 and t2.numbers["sec5.f.f7[1]"].half_ulp == 0.005
    assert tr.value("sec5.f.f7[1]") == -3050.92
    with pytest.raises(ParameterError):
        tr.replace("no.such[key]", "1")
    with pytest.raises(TypeError):
        tr.numbers["sec5.f.f7[1]"] = None  # read-only mapping


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda d: d["eq10"]["M"].pop("m23"), "eq10.M.m23"),
        (lambda d: d["sec5"]["f"]["f1"].__setitem__("terms", [[0.162, "x2*x3"]]), "strings"),
        (lambda d: d["sec5"]["f"]["f1"].__setitem__("terms", [["0.162", "x2*q3"]]), "monomial"),
        (lambda d: d["sec5"]["H"]["H21"].__setitem__("alias", "H99"), "alias"),
        (lambda d: d["sec5"]["A"].__setitem__("A22", [["H12", "f9"]]), "unknown"),
        (lambda d: d.__setitem__("schema", 2), "schema"),
        (lambda d: d["table1"].pop("density"), "density"),
        (lambda d: d["sec5"]["f"]["f1"].__setitem__("terms", [["1", "x2*x3"], ["2", "x3*x2"]]), "twice"),
    ],
)
def test_validation_errors(raw, mutate, match):
    data = copy.deepcopy(raw)
    mutate(data)
    with pytest.raises(ParameterError, match=match):
        from_mapping(data)


def test_unreadable_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("schema = [")
    with pytest.raises(ParameterError, match="cannot read"):
        load_transcription(bad)
