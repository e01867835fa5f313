"""The arm's inertial geometry (flmgen/model/geometry.py) against kinematics the tests write out themselves."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from flmgen.errors import ModelError, ParameterError
from flmgen.model.geometry import arm_geometry, arm_polylines
from flmgen.model.layout import Layout, layout_of
from flmgen.model.loader import load_model


@pytest.fixture(scope="module", params=["flm2", "flm2_hub"])
def model(request):
    return load_model(request.param)


def shapes_by_hand(module, s):
    """phi_i(s) from the LINK_MODE_SHAPES coefficients (the stable form of derive/modes/shapes.py), written out here."""
    L = module.PARAMS["links"][0]["length"]
    rows = []
    for beta, (a, b, c, d, e) in module.LINK_MODE_SHAPES[0]:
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
    L = model.layout.link_lengths[0]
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
                                   model.module.deflection(x, s, 1), rtol=0, atol=1e-12)


def test_tip_matches_tip_deflection_and_exaggeration_scales_only_v(model):
    L = model.layout.link_lengths[0]
    for x in random_states(model, seed=11):
        g1 = arm_geometry(model, x, n_points=11)
        (v_tip,) = model.tip_deflection(x)  # TIP_i constants: a path independent of mode_shapes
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
    L = model.layout.link_lengths[0]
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


# --- chains of links ------------------------------------------------------------


@pytest.fixture(scope="module")
def arm2():
    return load_model("arm2")


def chain_states(mod, n=6, seed=5, scale_d=0.02):
    rng = np.random.default_rng(seed)
    xs = rng.normal(size=(n, mod.N_STATES))
    for i in mod.JOINT_STATES:
        xs[:, i] *= 2.0
    for idx in mod.LINK_MODE_STATES:
        xs[:, list(idx)] *= scale_d
    return xs


def test_chain_tip_is_the_modules_tip_position_and_links_join(arm2):
    """Forward kinematics of the drawn links (mode_shapes per link) against the generated tip_position(x)
    (TIP/SLOPE constants, a separate path); link 2 starts where link 1 ends, at the one joint."""
    mod = arm2.module
    for x in chain_states(mod):
        g = arm_geometry(arm2, x, n_points=21, exaggerate=1.0)
        assert len(g.links) == mod.N_LINKS == 2 and all(p.shape == (21, 2) for p in g.links)
        np.testing.assert_allclose(g.tip, mod.tip_position(x), rtol=0, atol=1e-12)
        np.testing.assert_allclose(g.links[1][0], g.links[0][-1], rtol=0, atol=1e-15)  # v_2(0) ~ 1e-17
        assert g.joints.shape == (mod.N_LINKS - 1, 2)
        np.testing.assert_array_equal(g.joints[0], g.links[0][-1])
        np.testing.assert_array_equal(g.hub, [0.0, 0.0])
        np.testing.assert_allclose(g.links[0][0], g.hub, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(g.payload, g.tip)  # examples/arm2.toml carries a payload


def test_chain_links_bend_by_their_own_deflection_in_their_frames(arm2):
    """Link i's polyline, taken back into its frame (root P_i, angle alpha_i), is [s, v_i(s)] with
    v_i = deflection(x, s, link=i); alpha_i itself from the generated outputs y_i = alpha_i + v_i(L)/L."""
    mod = arm2.module
    for x in chain_states(mod, seed=8):
        g = arm_geometry(arm2, x, n_points=17)
        alpha = mod.output(x) - mod.tip_deflection(x) / np.array([lp["length"] for lp in arm2.params["links"]])
        np.testing.assert_allclose(g.angles, alpha, rtol=0, atol=1e-12)
        for i, p in enumerate(g.links):
            length = arm2.params["links"][i]["length"]
            s = np.linspace(0.0, length, 17)
            z = ((p[:, 0] - p[0, 0]) + 1j * (p[:, 1] - p[0, 1])) * np.exp(-1j * alpha[i])
            np.testing.assert_allclose(z.real, s, rtol=0, atol=1e-12)
            np.testing.assert_allclose(z.imag, mod.deflection(x, s, link=i + 1), rtol=0, atol=1e-12)


def test_chain_exaggeration_is_the_chain_at_scaled_deltas(arm2):
    """exaggerate = K draws the true chain of the state with every delta_ik times K (so its tip is
    tip_position of that state), and with all deltas zero the links are the rigid arm written out here."""
    mod = arm2.module
    deltas = [i for idx in mod.LINK_MODE_STATES for i in idx]
    for x in chain_states(mod, seed=13, scale_d=0.002):
        xk = x.copy()
        xk[deltas] *= 30.0
        g = arm_geometry(arm2, x, n_points=9, exaggerate=30.0)
        np.testing.assert_allclose(g.tip, mod.tip_position(xk), rtol=0, atol=1e-12)
        x0 = x.copy()
        x0[deltas] = 0.0
        r = arm_geometry(arm2, x0, n_points=5, exaggerate=30.0)
        th1, th2 = x[mod.JOINT_STATES[0]], x[mod.JOINT_STATES[1]]
        L1, L2 = (lp["length"] for lp in arm2.params["links"])
        p2 = L1 * np.exp(1j * th1)
        tip = p2 + L2 * np.exp(1j * (th1 + th2))
        np.testing.assert_allclose(r.joints[0], [p2.real, p2.imag], atol=1e-12)
        np.testing.assert_allclose(r.tip, [tip.real, tip.imag], atol=1e-12)
        mid = (p2 + L2 / 2 * np.exp(1j * (th1 + th2)))
        np.testing.assert_allclose(r.links[1][2], [mid.real, mid.imag], atol=1e-12)


def fake_chain(lengths, modes):
    """A chain module written here: link i has modes[i] shapes phi_ik(s) = (s/L)^(k+1) (k = 1, 2, ...)."""
    n = len(lengths)
    states, at = [], 2 * n
    for m in modes:
        states.append(tuple(range(at, at + 2 * m, 2)))
        at += 2 * m

    def mode_shapes(s, deriv=0, link=1):
        s, L = np.asarray(s, dtype=float), lengths[link - 1]
        rows = []
        for k in range(modes[link - 1]):
            p = k + 2
            rows.append((s / L) ** p if deriv == 0 else p * s ** (p - 1) / L ** p if deriv == 1
                        else p * (p - 1) * s ** (p - 2) / L ** p)
        return np.array(rows).reshape((len(rows),) + s.shape)

    module = SimpleNamespace(LINK_MODE_STATES=tuple(states), JOINT_STATES=tuple(range(0, 2 * n, 2)),
                             mode_shapes=mode_shapes)
    names = tuple(f"x{i}" for i in range(at))
    layout = Layout(n, module.JOINT_STATES, module.LINK_MODE_STATES, tuple(lengths), names,
                    tuple(f"tau{i + 1}" for i in range(n)), ())
    return SimpleNamespace(name="chain3", n_states=at, n_modes=sum(modes), layout=layout,
                           params={"links": [{"length": L} for L in lengths]}, module=module)


def test_three_link_chain_with_a_rigid_link_by_hand():
    """n = 3 (link 2 rigid): two joints, and every point from the kinematics of docs/theory/conventions.md written out with
    complex numbers here (phi = (s/L)^2 and (s/L)^3: v(L) = sum delta, v'(L) = sum p delta / L)."""
    lengths, modes = (0.5, 0.4, 0.3), (2, 0, 1)
    model = fake_chain(lengths, modes)
    rng = np.random.default_rng(2)
    for _ in range(4):
        x = rng.normal(size=model.n_states) * 0.3
        K = 3.0
        g = arm_geometry(model, x, n_points=6, exaggerate=K)
        assert len(g.links) == 3 and g.joints.shape == (2, 2) and g.payload is None
        d1, d3 = K * x[[6, 8]], K * x[[10]]
        a1 = x[0]
        s1 = np.linspace(0, 0.5, 6)
        z1 = (s1 + 1j * (d1[0] * (s1 / 0.5) ** 2 + d1[1] * (s1 / 0.5) ** 3)) * np.exp(1j * a1)
        a2 = a1 + (2 * d1[0] + 3 * d1[1]) / 0.5 + x[2]
        z2 = z1[-1] + np.linspace(0, 0.4, 6) * np.exp(1j * a2)
        a3 = a2 + 0.0 + x[4]
        s3 = np.linspace(0, 0.3, 6)
        z3 = z2[-1] + (s3 + 1j * d3[0] * (s3 / 0.3) ** 2) * np.exp(1j * a3)
        for p, z in zip(g.links, (z1, z2, z3)):
            np.testing.assert_allclose(p, np.column_stack((z.real, z.imag)), rtol=0, atol=1e-12)
        np.testing.assert_allclose(g.joints, [[z1[-1].real, z1[-1].imag], [z2[-1].real, z2[-1].imag]], atol=1e-12)
        np.testing.assert_allclose(g.angles, [a1, a2, a3], atol=1e-12)


def test_a_model_without_link_lengths_is_a_model_error(arm2):
    """The layout (read once, when the model is loaded) needs every link's length."""
    module = arm2.module
    broken = SimpleNamespace(**{k: getattr(module, k) for k in ("N_STATES", "N_INPUTS", "N_MODES", "JOINT_STATES",
                                                                 "LINK_MODE_STATES", "STATE_NAMES", "INPUT_NAMES",
                                                                 "OUTPUT_NAMES")},
                             PARAMS={**module.PARAMS, "links": [{"density": 1.0}, {"density": 1.0}]})
    with pytest.raises(ModelError, match="PARAMS\\['links'\\]"):
        layout_of(broken)
