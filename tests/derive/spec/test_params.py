"""Parameter file validation ([beam] form): every bad input names the problem."""

from __future__ import annotations

import math
import warnings

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flmgen.derive.spec.arm import ArmSpec, LinkSpec
from flmgen.derive.spec.limits import ETA_MAX, ParameterWarning
from flmgen.derive.spec.parse import arm_from_mapping, default_text, load_arm
from flmgen.errors import FlmgenError, ParameterError

GOOD = {
    "beam": {"length": 0.9, "width": 0.0032, "height": 0.019, "youngs_modulus": 71e9,
             "density": 2710.0, "second_moment": 5.253e-11},
    "hub": {"inertia": 5.8598e-4},
}


def _with(table, key, value):
    data = {t: dict(v) for t, v in GOOD.items()}
    if value is None:
        del data[table][key]
    else:
        data[table][key] = value
    return data


def test_default_is_table1():
    arm = load_arm()
    assert arm == ArmSpec((LinkSpec(0.9, 0.0032, 0.019, 71e9, 2710.0, 5.253e-11, 5.8598e-4),))
    p = arm.links[0]
    assert p.rho_a == pytest.approx(2710.0 * 0.0032 * 0.019)
    assert p.ei == pytest.approx(71e9 * 5.253e-11)


def test_second_moment_defaults_to_rectangle():
    p = arm_from_mapping(_with("beam", "second_moment", None)).links[0]
    assert p.second_moment == pytest.approx(0.019 * 0.0032**3 / 12)


@pytest.mark.parametrize("table,key,value,words", [
    ("beam", "length", None, "missing parameter 'beam.length'"),
    ("hub", "inertia", None, "missing parameter 'hub.inertia'"),
    ("beam", "lenght", 0.9, "unknown parameter 'beam.lenght'"),
    ("beam", "length", -0.9, "'beam.length' must be positive"),
    ("beam", "width", 0.0, "'beam.width' must be positive"),
    ("beam", "density", math.nan, "'beam.density' must be finite"),
    ("beam", "youngs_modulus", math.inf, "'beam.youngs_modulus' must be finite"),
    ("beam", "height", "0.019", "'beam.height' must be a number"),
    ("hub", "inertia", True, "'hub.inertia' must be a number"),
])
def test_bad_values_name_the_key(table, key, value, words):
    with pytest.raises(ParameterError, match=words.replace("(", r"\(")):
        arm_from_mapping(_with(table, key, value))


def test_unknown_and_missing_tables():
    with pytest.raises(ParameterError, match=r"unknown table \[tip_load\]"):
        arm_from_mapping({**GOOD, "tip_load": {"mass": 1.0}})
    with pytest.raises(ParameterError, match=r"missing table \[hub\]"):
        arm_from_mapping({"beam": GOOD["beam"]})


def test_files(tmp_path):
    with pytest.raises(ParameterError, match="not found"):
        load_arm(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[beam\nlength = 1\n")
    with pytest.raises(ParameterError, match="malformed TOML"):
        load_arm(bad)
    nan = tmp_path / "nan.toml"
    nan.write_text(default_text().replace("density = 2710.0", "density = nan"))
    with pytest.raises(ParameterError, match="beam.density"):
        load_arm(nan)


def test_error_hierarchy():
    assert issubclass(ParameterError, FlmgenError) and issubclass(ParameterError, ValueError)


@settings(max_examples=30, deadline=None)
@given(st.floats(1e-3, 1e3), st.floats(1e-6, 1.0), st.floats(1e-6, 1e2))
def test_positive_numbers_are_accepted_unless_the_hub_is_a_clamp(length, width, inertia):
    """Within the hard limits every positive value is accepted; the only limit these ranges can
    reach is eta = I_H / (rho A L^3) above ETA_MAX, computed here independently."""
    data = _with("beam", "length", length)
    data["beam"]["width"] = width
    data["hub"]["inertia"] = inertia
    eta = inertia / (2710.0 * width * 0.019 * length**3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParameterWarning)
        if eta > ETA_MAX * (1 + 1e-12):
            with pytest.raises(ParameterError, match="'hub.inertia'.*clamp"):
                arm_from_mapping(data)
            return
        if eta < ETA_MAX * (1 - 1e-12):
            arm = arm_from_mapping(data)
            p = arm.links[0]
            assert (p.length, p.width, p.hub_inertia) == (length, width, inertia)
            assert len(arm.digest()) == 64
