"""Derivation of serial chains: rigid limit, exact SDC, the description's symbolic expressions against the
generated module, bad parameter files (one link in either file form: tests/derive/emit/test_one_arm.py)."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
import sympy as sp
from bounds import solve_agreement
from chain_models import ARM3, LINK, derived, module, random_states
from click.testing import CliRunner

from flmgen.cli.main import main

pytestmark = pytest.mark.numerics  # run under other BLAS kernels by make test-kernels


@pytest.fixture(scope="module")
def arm2():
    return module("arm2")


@pytest.fixture(scope="module")
def arm3():
    return module("arm3", ARM3)


def test_rigid_limit_of_the_two_link_mass_matrix(arm2):
    # hand derivation: a rigid two-link arm with hubs, the joint mass at the first tip and a payload
    p = arm2.PARAMS
    l1, l2 = (lk["length"] for lk in p["links"])
    m1, m2 = (lk["density"] * lk["width"] * lk["height"] * lk["length"] for lk in p["links"])
    jh1, jh2 = (lk["hub_inertia"] for lk in p["links"])
    mh2 = p["links"][1]["joint_mass"]
    mp, jp = p["payload_mass"], p["payload_inertia"]
    c = jh2 + m2 * l2**2 / 3 + mp * l2**2 + jp
    b = (m2 / 2 + mp) * l1 * l2
    a = jh1 + m1 * l1**2 / 3 + (mh2 + m2 + mp) * l1**2 + c
    for th1, th2 in ((0.0, 0.0), (0.3, 1.1), (-2.0, 2.9)):
        q = np.zeros(arm2.N_COORDS)
        q[0], q[1] = th1, th2
        M = arm2.mass_matrix(q)[:2, :2]
        ref = np.array([[a + 2 * b * np.cos(th2), c + b * np.cos(th2)], [c + b * np.cos(th2), c]])
        np.testing.assert_allclose(M, ref, rtol=1e-13, atol=0)


@pytest.mark.parametrize("which", ["arm2", "arm3"])
def test_sdc_is_exact_at_random_states(which, arm2, arm3):
    mod = arm2 if which == "arm2" else arm3
    X = random_states(mod, 30, seed=11)
    U = np.random.default_rng(12).normal(size=(mod.N_INPUTS, 30))
    for alpha in (1.0, 0.0, 0.35):
        A, B = mod.sdc(X, alpha)
        fx = mod.f(X, U)
        lhs = np.einsum("ijk,jk->ik", A, X) + np.einsum("ijk,jk->ik", B, U)
        # two formulas through M(q)^-1: the identity holds to the rounding of both solves
        tol = max(solve_agreement(mod.mass_matrix(X[::2, k])) for k in range(X.shape[1]))
        np.testing.assert_allclose(lhs, fx, rtol=0, atol=tol * (1 + np.abs(fx).max()))
        # the joint-angle columns of A vanish: tracking on x - x_ref is exact
        assert np.all(A[:, list(mod.JOINT_STATES), :] == 0.0)
    # B is M^-1 [I; 0] interleaved, the same as g
    G = mod.g(X)
    np.testing.assert_allclose(mod.sdc(X)[1], G, rtol=0, atol=1e-9 * np.abs(G).max())


def test_theta1_enters_nothing_but_theta2_does(arm3):
    x = random_states(arm3, 1, seed=5)[:, 0]
    u = np.array([0.3, -0.2, 0.1])
    shifted = x.copy()
    shifted[0] += 1.7
    np.testing.assert_allclose(arm3.f(shifted, u), arm3.f(x, u), rtol=1e-13, atol=1e-13)
    other = x.copy()
    other[2] += 0.7
    assert np.abs(arm3.f(other, u) - arm3.f(x, u)).max() > 1e-3


def _lambdified(folder):
    from flmgen.derive.description.parse import parse_expressions

    desc = json.loads((folder / "model.json").read_text())
    ex = parse_expressions(desc)
    syms = ex["syms"]
    consts = {syms.constants[k]: sp.Float(v, 17) for k, v in desc["constants"].items()}

    def lam(expr):
        e = expr.xreplace(consts) if isinstance(expr, sp.Basic) else expr.applyfunc(lambda z: z.xreplace(consts))
        return sp.lambdify([syms.x], e, "numpy")

    r = -ex["coriolis_vector"] - ex["stiffness"] * sp.Matrix(syms.q) - ex["damping"] * sp.Matrix(syms.qd)
    return {"M": lam(ex["mass_matrix"]), "r": lam(r), "energy": lam(ex["energy"]), "output": lam(ex["output"]),
            "tip_position": lam(ex["tip_position"])}


@pytest.mark.parametrize("which", ["arm2", "arm3"])
def test_symbolic_description_agrees_with_the_module(which, arm2, arm3):
    mod = arm2 if which == "arm2" else arm3
    folder = derived("arm2") if which == "arm2" else derived("arm3", ARM3)
    fn = _lambdified(folder)
    X = random_states(mod, 8, seed=21)
    U = np.random.default_rng(22).normal(size=(mod.N_INPUTS, 8))
    for k in range(8):
        x, u = X[:, k], U[:, k]
        M = np.array(fn["M"](x), dtype=float)
        np.testing.assert_allclose(mod.mass_matrix(x[::2]), M, rtol=1e-12, atol=1e-15)
        r = np.array(fn["r"](x), dtype=float).ravel()
        r[:mod.N_INPUTS] += u
        qdd = np.linalg.solve(M, r)
        xd = mod.f(x, u)
        np.testing.assert_allclose(xd[1::2], qdd, rtol=0, atol=solve_agreement(M) * (1 + np.abs(qdd).max()))
        np.testing.assert_allclose(xd[0::2], x[1::2], rtol=0, atol=0)
        np.testing.assert_allclose(mod.energy(x), float(fn["energy"](x)), rtol=1e-12)
        np.testing.assert_allclose(mod.output(x), np.array(fn["output"](x), dtype=float).ravel(), rtol=1e-13)
        np.testing.assert_allclose(mod.tip_position(x), np.array(fn["tip_position"](x), dtype=float).ravel(),
                                   rtol=1e-13, atol=1e-15)


def test_energy_balance_along_a_trajectory(arm3):
    # dE/dt = sum_i tau_i theta_i' - q'^T D q' (an independent check of f against energy)
    x = random_states(arm3, 1, seed=8)[:, 0]
    u = np.array([0.2, -0.1, 0.05])
    D = arm3.damping()
    h = 1e-6
    dE = (arm3.energy(x + h * arm3.f(x, u)) - arm3.energy(x - h * arm3.f(x, u))) / (2 * h)
    qd = x[1::2]
    power = float(u @ qd[:3]) - float(qd @ D @ qd)
    assert abs(dE - power) < 1e-6 * (1 + abs(power))


# --- parameter files ------------------------------------------------------------------------
GOOD = LINK.format(length=0.9, hub=5.8598e-4, extra="") + LINK.format(length=0.9, hub=5.8598e-4,
                                                                         extra="joint_mass = 0.5")


@pytest.mark.parametrize("text, words", [
    (GOOD.replace("joint_mass = 0.5", "joint_mas = 0.5"), ["link[2].joint_mas", "unknown"]),
    (LINK.format(length=0.9, hub=1e-4, extra="joint_mass = 0.1"), ["link[1].joint_mass"]),
    (GOOD.replace("density = 2710.0\n", "", 1), ["missing", "link[1].density"]),
    ("[beam]\nlength = 0.9\n" + GOOD, ["[beam]", "[[link]]"]),
    (GOOD.replace("joint_mass = 0.5", "joint_mass = 0.5\nmodes = -1"), ["link[2].modes"]),
    (GOOD.replace("length = 0.9", "length = -0.9", 1), ["link[1].length", "positive"]),
    (GOOD.replace("length = 0.9", "length = nan", 1), ["link[1].length", "finite"]),
    (GOOD + "[gravity]\ng = -9.81\n", ["arm.toml", "gravity.g", "positive"]),
    (GOOD + "[options]\nforeshortening = 1\n", ["arm.toml", "foreshortening"]),
    (GOOD.replace("hub_inertia = 0.00058598", "hub_inertia = 1e80", 1), ["link[1].hub_inertia"]),
    (GOOD.replace("joint_mass = 0.5", "joint_mass = 0.5\nmodal_ratios = [0.01]"), ["link[2].modal_ratios", "2 mode"]),
])
def test_bad_chain_files_exit_2_naming_the_key(tmp_path, text, words):
    path = tmp_path / "arm.toml"
    path.write_text(text)
    old = os.getcwd()
    os.chdir(tmp_path)
    try:
        res = CliRunner().invoke(main, ["derive", "--params", "arm.toml", "--name", "armx", "--out", "gen"])
    finally:
        os.chdir(old)
    assert res.exit_code == 2, res.output
    assert "error:" in res.output and "Traceback" not in res.output
    for w in words:
        assert w in res.output, res.output
    assert not (tmp_path / "gen").exists()


def test_unit_warnings_name_the_link(tmp_path):
    from flmgen.derive.spec.limits import ParameterWarning
    from flmgen.derive.spec.parse import load_arm

    path = tmp_path / "arm.toml"
    path.write_text(GOOD.replace("length = 0.9", "length = 90.0", 1))
    with pytest.warns(ParameterWarning, match=r"link\[1\]\.length"):
        chain = load_arm(path)
    assert chain.n_links == 2 and chain.links[1].joint_mass == 0.5
