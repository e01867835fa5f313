"""The arm's inertial geometry (flmgen/geometry.py) against kinematics the tests write out themselves."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from flmgen.errors import ModelError, ParameterError
from flmgen.geometry import arm_geometry, arm_polylines
from flmgen.model import load_model


@pytest.fixture(scope="module", params=["flm2", "flm2_hub"])
def model(request):
    return load_model(request.param)


def shapes_by_hand(module, s):
    """phi_i(s) from the MODE_SHAPES coefficients (the stable form of derive/modes.py), written out here."""
    L = module.PARAMS["length"]
    rows = []
    for beta, (a, b, c, d, e) in module.MODE_SHAPES:
        rows.append(a * np.exp(beta * (s - L)) + b * np.exp(-beta * s) + c * np.cos(beta * s)
                    + d * np.sin(beta * s) + e * s / L)
    return np.array(rows)


def random_states(model, n=6, seed=3):
    rng = np.random.default_rng(seed)
    xs = rng.normal(size=(n, model.n_states))
    xs[:, 0] *= 2.0
    xs[:, 2::2] *= 0.02
    return xs


def test_polyline_is_rotated_deflection(model):
    L = model.params["length"]
    s = np.linspace(0.0, L, 37)
    for x in random_states(model):
        (beam,) = arm_polylines(model, x, n_points=37)
        assert beam.shape == (37, 2)
        v = np.asarray(x[2::2]) @ shapes_by_hand(model.module, s)
        z = (s + 1j * v) * np.exp(1j * x[0])  # Rot(theta) [s, v(s)] as a complex number
        np.testing.assert_allclose(beam[:, 0], z.real, rtol=0, atol=1e-12)
        np.testing.assert_allclose(beam[:, 1], z.imag, rtol=0, atol=1e-12)
        # and the generated module's own deflection(x, s), the function the issue names
        np.testing.assert_allclose(beam[:, 1] * np.cos(x[0]) - beam[:, 0] * np.sin(x[0]),
                                   model.module.deflection(x, s), rtol=0, atol=1e-12)


def test_tip_matches_tip_deflection_and_exaggeration_scales_only_v(model):
    L = model.params["length"]
    for x in random_states(model, seed=11):
        g1 = arm_geometry(model, x, n_points=11)
        v_tip = float(model.tip_deflection(x))  # TIP_i constants: a path independent of mode_shapes
        tip = (L + 1j * v_tip) * np.exp(1j * x[0])
        assert abs(g1.tip[0] - tip.real) < 1e-12 and abs(g1.tip[1] - tip.imag) < 1e-12
        g40 = arm_geometry(model, x, n_points=11, exaggerate=40.0)
        c, s_ = np.cos(x[0]), np.sin(x[0])
        loc1 = g1.links[0] @ np.array([[c, -s_], [s_, c]])  # back into the hub frame
        loc40 = g40.links[0] @ np.array([[c, -s_], [s_, c]])
        np.testing.assert_allclose(loc40[:, 0], loc1[:, 0], atol=1e-12)
        np.testing.assert_allclose(loc40[:, 1], 40.0 * loc1[:, 1], atol=1e-12)
        assert g1.payload is None and g1.joints.shape == (0, 2) and np.all(g1.hub == 0)


def test_rest_and_quarter_turn_are_straight(model):
    L = model.params["length"]
    x = np.zeros(model.n_states)
    (beam,) = arm_polylines(model, x, n_points=5)
    np.testing.assert_allclose(beam, np.column_stack((np.linspace(0, L, 5), np.zeros(5))), atol=1e-15)
    x[0] = np.pi / 2
    (beam,) = arm_polylines(model, x, n_points=5)
    np.testing.assert_allclose(beam, np.column_stack((np.zeros(5), np.linspace(0, L, 5))), atol=1e-15)


def test_payload_sits_at_the_tip_when_the_model_has_one():
    m = load_model("flm2")
    heavy = dataclasses.replace(m, params={**m.params, "payload_mass": 0.2})
    x = random_states(m, n=1)[0]
    g = arm_geometry(heavy, x, n_points=9)
    np.testing.assert_array_equal(g.payload, g.tip)


def test_chain_models_supply_their_own_geometry():
    """A chain module's arm_geometry is passed through unchanged (two links, one joint)."""
    def chain_geometry(x, n_points, exaggerate):
        a = np.column_stack((np.linspace(0, 1, n_points), np.zeros(n_points)))
        b = a + np.array([1.0, 0.0]) + exaggerate * np.column_stack((np.zeros(n_points), np.linspace(0, x[2], n_points)))
        return {"links": [a, b], "hub": [0.0, 0.0], "joints": [[1.0, 0.0]]}

    fake = SimpleNamespace(name="chain", n_states=4, params={}, module=SimpleNamespace(arm_geometry=chain_geometry))
    g = arm_geometry(fake, np.array([0.0, 0.0, 0.1, 0.0]), n_points=4, exaggerate=2.0)
    assert len(g.links) == 2 and g.joints.shape == (1, 2) and g.payload is None
    np.testing.assert_allclose(g.tip, [2.0, 0.2])


def test_paper_model_cannot_be_drawn():
    with pytest.raises(ModelError, match="no mode shapes"):
        arm_geometry(load_model("paper"), np.zeros(6))


@pytest.mark.parametrize("kwargs, match", [
    ({"x": np.zeros(5)}, "shape"),
    ({"n_points": 1}, "points per link"),
    ({"exaggerate": 0.0}, "exaggeration"),
    ({"exaggerate": float("nan")}, "exaggeration"),
])
def test_bad_arguments_are_parameter_errors(kwargs, match):
    m = load_model("flm2")
    args = {"x": np.zeros(6), "n_points": 11, "exaggerate": 1.0, **kwargs}
    with pytest.raises(ParameterError, match=match):
        arm_geometry(m, args["x"], args["n_points"], args["exaggerate"])
