"""The `paper` preset (flmgen/paper/model.py): eq. (10) as printed, under the module contract."""

import ast
import inspect

import numpy as np
import pytest
from bounds import solve_agreement

import flmgen.paper.model as pm
from flmgen.paper.transcription import VARIABLES, file_hash, load_transcription

pytestmark = pytest.mark.numerics  # run under other BLAS kernels by make test-kernels

SCALE = np.array([1.0, 2.0, 0.02, 0.5, 0.02, 0.5])


@pytest.fixture(scope="module")
def tr():
    return load_transcription()


def states(n, seed=0):
    return np.random.default_rng(seed).uniform(-1, 1, (6, n)) * SCALE[:, None]


def _vals(x):
    return dict(zip(VARIABLES, list(x) + [0.0]))


def printed_eq10(tr, x, u):
    """M, C xdot, K q, U of eq. (10), evaluated from the transcription (not from the module)."""
    v = _vals(x)
    v["u"] = u
    m = np.array([[tr.poly(f"eq10.M.m{i}{j}")(v) for j in (1, 2, 3)] for i in (1, 2, 3)])
    c = np.array([tr.poly(f"eq10.Cxdot.c{i}")(v) for i in (1, 2, 3)])
    q = np.array([x[0], x[2], x[4]])
    k = np.zeros((3, 3))
    k[1, 1], k[2, 2] = tr.value("eq10.K.k22[1]"), tr.value("eq10.K.k33[1]")
    return m, c, k @ q, np.array([tr.poly("eq10.U.u1")(v), 0.0, 0.0])


def test_contract_constants():
    assert pm.N_MODES == 2 and pm.N_STATES == 6
    assert pm.STATE_NAMES == ("theta", "theta_dot", "delta1", "delta1_dot", "delta2", "delta2_dot")
    assert pm.MODE_FAMILY == "paper-printed"
    assert pm.SOURCE_HASH == file_hash()


def test_params_are_table1(tr):
    assert pm.TABLE1 == pytest.approx(tr.table1())
    assert set(pm.TABLE1) == set(tr.table1())
    assert pm.PARAMS == {"links": ({**pm.TABLE1, "modes": 2},)}


def test_imports_only_numpy():
    tree = ast.parse(inspect.getsource(pm))
    mods = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    mods |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert mods == {"numpy"}


def test_pieces_equal_the_transcription(tr):
    for x in states(6).T:
        m, c, kq, _ = printed_eq10(tr, x, 0.0)
        np.testing.assert_allclose(pm.mass_matrix(x[0::2]), m, rtol=1e-14, atol=1e-16)
        # the velocity-free part of C xdot is folded into stiffness()
        np.testing.assert_allclose(pm.coriolis_vector(x) + pm.stiffness() @ x[0::2], c + kq, rtol=1e-12, atol=1e-12)
        y = tr.poly("eq10.output.y")(_vals(x))
        assert pm.output(x) == pytest.approx([y], rel=1e-14)
        assert pm.tip_deflection(x) == pytest.approx([tr.table1()["length"] * (y - x[0])], rel=1e-14)
    qd_free = np.zeros(6)
    np.testing.assert_array_equal(pm.coriolis_vector(qd_free), 0.0)


def test_f_solves_printed_eq10(tr):
    xs = states(8, 1)
    us = np.linspace(-2, 2, 8)
    fx = pm.f(xs, us[None])
    for x, u, xd in zip(xs.T, us, fx.T):
        m, c, kq, uvec = printed_eq10(tr, x, u)
        np.testing.assert_allclose(xd[0::2], x[1::2])
        np.testing.assert_allclose(m @ xd[1::2] + c + kq, uvec, atol=1e-9 * (1 + abs(u)))
        tol = solve_agreement(pm.mass_matrix(x[0::2]))  # single == batch column, to the rounding of the solves
        np.testing.assert_allclose(pm.f(x, u), xd, rtol=tol, atol=tol)


@pytest.mark.parametrize("alpha", [0.0, 0.37, 1.0])
def test_sdc_identity(alpha):
    xs = states(10, 2)
    us = np.random.default_rng(3).normal(size=(1, 10))
    a, b = pm.sdc(xs, alpha)
    assert a.shape == (6, 6, 10) and b.shape == (6, 1, 10)
    lhs = np.einsum("ijk,jk->ik", a, xs) + np.einsum("ijk,jk->ik", b, us)
    np.testing.assert_allclose(lhs, pm.f(xs, us), rtol=1e-10, atol=1e-10)
    a1, b1 = pm.sdc(xs[:, 4], alpha)
    tol = solve_agreement(pm.mass_matrix(xs[0::2, 4]))  # single == batch column, to the rounding of the solves
    np.testing.assert_allclose(a1, a[..., 4], rtol=tol, atol=tol)
    np.testing.assert_allclose(b1, b[..., 4], rtol=tol, atol=tol)
    np.testing.assert_allclose(pm.g(xs), b, rtol=1e-12)


def test_alpha_split_of_the_hub_term():
    x = states(1, 4)[:, 0]
    m = pm.mass_matrix(x)
    td, d, dd = x[1], x[2::2], x[3::2]
    b = d @ pm.P_HUB @ dd
    ma0 = m @ pm.sdc(x, 0.0)[0][1::2]
    ma1 = m @ pm.sdc(x, 1.0)[0][1::2]
    # Section 5's split: nothing of h1 on the theta_dot column; alpha = 1: half of it
    assert ma0[0, 1] == pytest.approx(0.0, abs=1e-12)
    assert ma1[0, 1] == pytest.approx(-0.5 * b, rel=1e-9)
    # Section 5's f5, f8 (as eq. 10 prints C: f8 without the 0.318 x2 x3 term)
    assert ma0[0, 3] == pytest.approx(-(0.324 * d[0] + 0.318 * d[1]) * td, rel=1e-9)
    assert ma0[0, 5] == pytest.approx(-0.336 * d[1] * td, rel=1e-9)


def test_theta_does_not_enter():
    xs = states(5, 5)
    shifted = xs.copy()
    shifted[0] += 3.0
    np.testing.assert_array_equal(pm.f(xs, 0.3)[1:], pm.f(shifted, 0.3)[1:])
    np.testing.assert_array_equal(pm.sdc(xs)[0], pm.sdc(shifted)[0])


def test_coriolis_matrix_and_energy_rate():
    xs = states(6, 6)
    c = pm.coriolis_matrix(xs)
    np.testing.assert_allclose(np.einsum("ijk,jk->ik", c, xs[1::2]), pm.coriolis_vector(xs), atol=1e-14)
    # documented: the printed C is not Christoffel, dE/dt (u = 0) = theta_dot^2 * 0.318 d1 d2_dot
    for x in xs.T:
        xd = pm.f(x, 0.0)
        h = 1e-4 / np.max(np.abs(xd))
        rate = (pm.energy(x + h * xd) - pm.energy(x - h * xd)) / (2 * h)
        assert rate == pytest.approx(x[1] ** 2 * 0.318 * x[2] * x[5], rel=1e-4, abs=1e-8)


def test_linearize_and_frequencies():
    a0, b0, c0, d0 = pm.linearize()
    a, b = pm.sdc(np.zeros(6))
    np.testing.assert_array_equal(a0, a)
    np.testing.assert_array_equal(b0, b)
    # the rows theta, y, tip_deflection, tip_x, tip_y: the printed output and Rot(theta) [L, v(L)] at rest
    e = np.eye(6)
    np.testing.assert_array_equal(c0[1], pm.output(e)[0])
    np.testing.assert_array_equal(c0[2], pm.tip_deflection(e)[0])
    h = 1e-7
    for i in range(6):
        np.testing.assert_allclose(c0[3:, i], (pm.tip_position(h * e[i]) - pm.tip_position(-h * e[i])) / (2 * h),
                                   rtol=1e-6, atol=1e-9)
    assert d0.shape == (5, 1) and not d0.any()
    with pytest.raises(ValueError, match="origin"):
        pm.linearize(np.ones(6))
    lam = np.linalg.eigvals(a0)
    hz = np.sort(np.abs(lam.imag[lam.imag > 1e-9])) / (2 * np.pi)
    np.testing.assert_allclose(hz, pm.NATURAL_FREQUENCIES_HZ, rtol=1e-9)
    # independently: generalised eigenproblem of M(0) and K (with the 747.72 terms)
    import scipy.linalg

    w2 = scipy.linalg.eigh(pm.stiffness() + 0.0, pm.mass_matrix(np.zeros(3)), eigvals_only=True)
    np.testing.assert_allclose(np.sqrt(np.sort(w2)[1:]) / (2 * np.pi), pm.NATURAL_FREQUENCIES_HZ, rtol=1e-7)


def test_load_model_paper():
    import flmgen

    model = flmgen.load_model("paper")
    assert model.name == "paper" and model.n_states == 6 and model.mode_family == "paper-printed"
    assert model.natural_frequencies_hz == pm.NATURAL_FREQUENCIES_HZ
    assert not model.theta_enters_dynamics()
    x = states(1, 7)[:, 0]
    np.testing.assert_array_equal(model.f(x, 0.1), pm.f(x, 0.1))


def test_bad_shape():
    with pytest.raises(ValueError):
        pm.f(np.zeros(5), 0.0)


def test_same_interface_as_a_generated_model():
    import flmgen

    gen = flmgen.load_model("flm2").module
    for name in ("N_LINKS", "N_INPUTS", "N_MODES", "N_STATES", "N_COORDS", "MODES_PER_LINK", "STATE_NAMES",
                 "STATE_UNITS", "INPUT_NAMES", "OUTPUT_NAMES", "JOINT_STATES", "LINK_MODE_STATES"):
        assert getattr(pm, name) == getattr(gen, name), name
    assert pm.PARAMS["links"][0]["length"] == gen.PARAMS["links"][0]["length"]
    for xs in (states(1, 8)[:, 0], states(4, 9)):
        for fname in ("g", "output", "tip_deflection", "energy", "coriolis_vector", "coriolis_matrix"):
            assert np.shape(getattr(pm, fname)(xs)) == np.shape(getattr(gen, fname)(xs)), fname
        assert pm.f(xs, 0.2).shape == gen.f(xs, 0.2).shape == pm.f(xs).shape
        for got, want in zip(pm.sdc(xs, 0.5), gen.sdc(xs, 0.5)):
            assert got.shape == want.shape
        assert pm.mass_matrix(xs[0::2]).shape == gen.mass_matrix(xs[0::2]).shape
    assert pm.stiffness().shape == gen.stiffness().shape
    assert [np.shape(a) for a in pm.linearize()] == [np.shape(a) for a in gen.linearize()]


def test_q_shaped_input_only_for_mass_matrix():
    assert pm.mass_matrix(np.zeros(3)).shape == (3, 3)
    for fn in (pm.sdc, pm.g, pm.energy, pm.coriolis_vector):
        with pytest.raises(ValueError):
            fn(np.zeros(3))
    with pytest.raises(ValueError):
        pm.M_CONST[0, 0] = 1.0  # read-only constants
