"""The description's text: printed as sympy prints it, read back into the same trees, and a fresh
derivation's expressions kept in process equal to what any process reads from model.json."""

from __future__ import annotations

from pathlib import Path

import sympy as sp

from flmgen.derive.api import resolve_arm
from flmgen.derive.description import parse
from flmgen.derive.description.build import build_description
from flmgen.derive.description.schema import EXPRESSIONS, TextPrinter
from flmgen.derive.spec.parse import default_text

#: one link with every physics option (gravity gives the numerators products of a number and a sum)
EVERY_OPTION = default_text() + """
[payload]
mass = 0.1
inertia = 1e-4
[damping]
kelvin_voigt = 1.5e-3
[gravity]
g = 9.81
[options]
foreshortening = true
"""


def _entries(value, kind: str) -> list:
    if kind == "":
        return [value]
    return list(value)


def _every(ex: dict) -> list:
    out = []
    for key, kind in EXPRESSIONS.items():
        value = ex[key]
        for v in (value.values() if key == "sdc_numerator" else [value]):
            out += _entries(v, kind)
    return out


def test_a_number_times_a_sum_does_not_round_trip_and_is_detected():
    x, y, z = sp.symbols("x y z", real=True)
    e = sp.Mul(-1, x + y, sp.cos(z))      # canonical, printed "-(x + y)*cos(z)"
    read = parse.parser({"x": x, "y": y, "z": z})(sp.sstr(e, order="none"))
    assert sp.sstr(e, order="none") == "-(x + y)*cos(z)"
    assert read != e and sp.expand(read - e) == 0     # eval distributes the sign into the sum
    assert not parse._round_trips(e, set())
    assert parse._round_trips(sp.Mul(sp.Rational(1, 2), x + y, z) * sp.cos(x + y), set()) is False
    assert parse._round_trips(z * sp.cos(x + 2 * y) + x**2 * (y + z), set())


def test_term_factors_split_at_top_level_products_only():
    assert parse.top_level_factors("-a**2*(b + c*d)/(2*e)*f") == [
        ("", "-a**2"), ("*", "(b + c*d)"), ("/", "(2*e)"), ("*", "f")]
    assert parse.top_level_factors("cos(a*b)") is None


def test_kept_expressions_equal_the_text_read_back(tmp_path):
    """For a one-link arm with every option and a two-link chain: each entry of the description's text
    is sympy's own str, and the expressions kept in process equal the text parsed from scratch."""
    path = tmp_path / "every.toml"
    path.write_text(EVERY_OPTION)
    for params, n_modes in ((str(path), 2), (str(Path(__file__).resolve().parents[3] / "examples" / "arm2.toml"), 1)):
        desc = build_description(resolve_arm(params, n_modes), "clamped-free", "m")
        kept = parse.parse_expressions(desc)
        table = parse.symbol_table(kept["syms"])
        read = parse._shaped(desc, parse.parser(table))
        printer = TextPrinter()
        for a, b in zip(_every(kept), _every(read), strict=True):
            assert a == b
            assert printer.doprint(a) == sp.sstr(a, order="none")
