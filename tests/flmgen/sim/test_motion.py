"""The motion profiles of flmgen/sim/motion.py against their formulas by hand and a splined polynomial."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flmgen.errors import ParameterError
from flmgen.sim.motion import parse_motion


def test_spinup_is_kane_ryan_banerjee_profile():
    motion = parse_motion("spinup:rate=6,ramp=15", 1)
    omega, T = 6.0, 15.0
    for t in (0.0, 3.0, 7.5, 14.9):
        theta = omega / T * (t * t / 2 + (T / (2 * math.pi)) ** 2 * (math.cos(2 * math.pi * t / T) - 1))
        a, r, acc = motion(t)
        assert a[0] == pytest.approx(theta, rel=1e-12, abs=1e-15)
        h = 1e-5  # the rate and the acceleration are the profile's derivatives
        assert r[0] == pytest.approx((motion(t + h)[0][0] - motion(t - h)[0][0]) / (2 * h) if t else 0.0, abs=1e-7)
        assert acc[0] == pytest.approx((motion(t + h)[1][0] - motion(t - h)[1][0]) / (2 * h) if t else 0.0, abs=1e-7)
    for t in (15.0, 20.0):
        a, r, acc = motion(t)
        assert (a[0], r[0], acc[0]) == pytest.approx((omega * (t - T / 2), omega, 0.0), abs=1e-12)


def test_step_is_rest_to_rest_and_per_joint():
    motion = parse_motion("step:angle=1.0/-0.5,rise=2/1", 2)
    a, r, acc = motion(0.0)
    assert np.all(a == 0) and np.all(r == 0) and np.all(acc == 0)
    a, r, acc = motion(3.0)
    np.testing.assert_allclose(a, [1.0, -0.5])
    assert np.all(r == 0) and np.all(acc == 0)
    a, r, _ = motion(1.0)  # mid-rise of joint 1: half way, at twice the mean rate
    assert a[0] == pytest.approx(0.5) and r[0] == pytest.approx(1.0)
    one = parse_motion("step:angle=1.2", 3)  # one value: joint 1, the others held at 0
    np.testing.assert_allclose(one(5.0)[0], [1.2, 0.0, 0.0])


def test_csv_is_splined_exactly_for_a_cubic(tmp_path):
    t = np.linspace(0.0, 2.0, 9)
    path = tmp_path / "angles.csv"
    np.savetxt(path, np.column_stack([t, 0.3 * t**3 - t, 2 * t**2]), delimiter=",", header="t,theta1,theta2",
               comments="")
    motion = parse_motion(f"csv:{path}", 2)
    assert motion.t_max == 2.0
    a, r, acc = motion(1.3)  # not-a-knot cubic splines reproduce cubics
    np.testing.assert_allclose(a, [0.3 * 1.3**3 - 1.3, 2 * 1.3**2], rtol=1e-12)
    np.testing.assert_allclose(r, [0.9 * 1.3**2 - 1, 4 * 1.3], rtol=1e-12)
    np.testing.assert_allclose(acc, [1.8 * 1.3, 4.0], rtol=1e-12)


@pytest.mark.parametrize("text, message", [
    ("spin:rate=1", "unknown profile 'spin'"),
    ("spinup:rate=6", "spinup needs ramp"),
    ("spinup:rate=6,ramp=-1", "ramp must be > 0"),
    ("spinup:rate=6,ramp=15,rate=2", "given twice"),
    ("spinup:rate=nan,ramp=15", "must be finite"),
    ("spinup:rate,ramp=15", "is not NAME=VALUE"),
    ("step:angle=1/2/3", "3 values, the arm has 2"),
    ("step:height=1", "no parameter 'height'"),
    ("csv:", "csv needs a file"),
])
def test_bad_profiles_name_the_problem(text, message):
    with pytest.raises(ParameterError, match=message):
        parse_motion(text, 2)


@pytest.mark.parametrize("rows, message", [
    ("t,a\n0,0\n1,1\n", "2 data rows"),
    ("0,0\n1,1\n1,2\n3,3\n", "times must increase"),
    ("0.5,0\n1,1\n2,2\n3,3\n", "start at 0"),
    ("0,0\n1,x\n2,2\n3,3\n", "not a number"),
    ("0,0,1\n1,1\n2,2\n3,3\n", "3 columns, expected 2"),
])
def test_bad_csv_names_the_problem(tmp_path, rows, message):
    path = tmp_path / "m.csv"
    path.write_text(rows)
    with pytest.raises(ParameterError, match=message):
        parse_motion(f"csv:{path}", 1)
