"""Code generation of serial chains: NumPy vs C, Jacobians, batches, byte-identical
regeneration, the C contract, and the single-link modules' new constants."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from bounds import solve_agreement
from chain_models import ARM3, LINK, derived, module, random_states
from click.testing import CliRunner

from flmgen.cli.main import main
from flmgen.model.loader import load_model

pytestmark = pytest.mark.numerics  # run under other BLAS kernels by make test-kernels


@pytest.fixture(scope="module")
def arm2():
    return module("arm2")


@pytest.fixture(scope="module")
def arm3():
    return module("arm3", ARM3)


@pytest.mark.parametrize("which", ["arm2", "arm3"])
def test_numpy_and_c_agree(which):
    folder = derived("arm2") if which == "arm2" else derived("arm3", ARM3)
    mn, mc = load_model(folder), load_model(folder, backend="c")
    X = random_states(mn.module, 10, seed=31)
    U = np.random.default_rng(32).normal(size=(mn.module.N_INPUTS, 10))
    for k in range(10):
        x, u = X[:, k], U[:, k]
        # f, g, sdc and jacobian solve with M(q) (NumPy: LAPACK, C: its own Cholesky); the others are formulas
        solved = solve_agreement(mn.mass_matrix(x[::2]))
        for fn, args in (("f", (x, u)), ("g", (x,)), ("sdc", (x, 0.3)), ("jacobian", (x, u)),
                         ("energy", (x,)), ("output", (x,)), ("tip_deflection", (x,)), ("tip_position", (x,))):
            a, b = getattr(mn.module, fn)(*args), getattr(mc.module, fn)(*args)
            tol = solved if fn in ("f", "g", "sdc", "jacobian") else 1e-12
            for p, q in zip(a if isinstance(a, tuple) else (a,), b if isinstance(b, tuple) else (b,)):
                np.testing.assert_allclose(q, p, rtol=0, atol=tol * (1 + np.abs(p).max()), err_msg=fn)
        np.testing.assert_allclose(mc.mass_matrix(x[::2]), mn.mass_matrix(x[::2]), rtol=1e-14, atol=1e-16)
    np.testing.assert_array_equal(mc.module.damping(), mn.module.damping())
    # batches (NS, K) through the C backend keep the NumPy shapes
    A, B = mc.sdc(X)
    assert A.shape == (mn.n_states, mn.n_states, 10) and B.shape == (mn.n_states, mn.module.N_INPUTS, 10)
    assert mc.f(X, U).shape == X.shape and mc.module.output(X).shape == (mn.module.N_LINKS, 10)


def test_jacobian_against_finite_differences(arm3):
    x = random_states(arm3, 1, seed=41)[:, 0]
    u = np.array([0.4, -0.3, 0.2])
    A, B = arm3.jacobian(x, u)
    for j in range(arm3.N_STATES):
        h = 1e-6 * (1 + abs(x[j]))
        e = np.zeros_like(x)
        e[j] = h
        col = (arm3.f(x + e, u) - arm3.f(x - e, u)) / (2 * h)
        np.testing.assert_allclose(A[:, j], col, rtol=1e-5, atol=1e-5 * (1 + np.abs(col).max()))
    tol = solve_agreement(arm3.mass_matrix(x[::2]))  # f is linear in u: equal to the rounding of the solves
    for j in range(arm3.N_INPUTS):
        e = np.zeros(3)
        e[j] = 1.0
        df = arm3.f(x, u + e) - arm3.f(x, u)
        np.testing.assert_allclose(B[:, j], df, rtol=0, atol=tol * (1 + np.abs(arm3.f(x, u + e)).max()))


def test_linearize_outputs(arm2):
    lin = arm2.linearize()
    A, B, C, D = lin
    assert A.shape == (12, 12) and B.shape == (12, 2) and C.shape == (len(arm2.OUTPUT_NAMES), 12)
    assert D.shape == (len(arm2.OUTPUT_NAMES), 2) and not D.any()
    x = random_states(arm2, 1, seed=5)[:, 0]
    C = arm2.linearize(x).C
    names = arm2.OUTPUT_NAMES
    h = 1e-7
    for j in range(12):
        e = np.zeros(12)
        e[j] = h
        rows = np.concatenate([(x + e)[list(arm2.JOINT_STATES)] - x[list(arm2.JOINT_STATES)],
                               arm2.output(x + e) - arm2.output(x),
                               arm2.tip_deflection(x + e) - arm2.tip_deflection(x),
                               arm2.tip_position(x + e) - arm2.tip_position(x)]) / h
        np.testing.assert_allclose(C[:, j], rows, rtol=1e-5, atol=1e-6, err_msg=str(names))
    # at the origin B is g(0) and the flexible frequencies are NATURAL_FREQUENCIES_HZ
    np.testing.assert_allclose(lin.B, arm2.g(np.zeros(12)), rtol=1e-13)
    w = np.sort(np.abs(np.linalg.eigvals(lin.A).imag))[::2]
    flex = np.sort(w[w > 1.0]) / (2 * np.pi)
    np.testing.assert_allclose(flex, arm2.NATURAL_FREQUENCIES_HZ, rtol=1e-9)


def test_contract_constants(arm2, arm3):
    assert arm2.N_LINKS == arm2.N_INPUTS == 2 and arm2.MODES_PER_LINK == (2, 2)
    assert arm2.INPUT_NAMES == ("tau1", "tau2") and arm2.JOINT_STATES == (0, 2)
    assert arm2.LINK_MODE_STATES == ((4, 6), (8, 10))
    assert arm2.STATE_NAMES[:6] == ("theta1", "theta1_dot", "theta2", "theta2_dot", "delta1_1", "delta1_1_dot")
    assert arm3.LINK_MODE_STATES == ((6,), (8,), (10,)) and arm3.SYMMETRY == "rotation"
    model = load_model(derived("arm3", ARM3))
    model.require_theta_free()  # the runtime's numerical symmetry check accepts the declaration
    assert model.n_inputs == 3 and model.n_links == 3


def test_c_compiles_strictly_and_header_carries_the_link_table():
    from flmgen.model.cbuild import STRICT_FLAGS, build_shared

    folder = derived("arm3", ARM3)
    build_shared([folder / "arm3.c"], "arm3strict", flags=STRICT_FLAGS, symbols=("arm3_f", "arm3_jacobian"))
    header = (folder / "arm3.h").read_text()
    for text in ("int arm3_f(const double x[12], const double u[3], double xdot[12]);",
                 "int arm3_g(const double x[12], double G[36]);", "#define arm3_N_INPUTS 3",
                 "link 2: L = 0.4 m", "joint mass 0.3 kg", "flmgen derive --from arm3/model.json"):
        assert text in header, text


def test_regeneration_is_byte_identical(tmp_path):
    text = (LINK.format(length=0.9, hub=5.8598e-4, extra="modes = 1")
            + LINK.format(length=0.5, hub=1e-4, extra="modes = 1\njoint_mass = 0.2"))
    (tmp_path / "a.toml").write_text(text)
    old = os.getcwd()
    os.chdir(tmp_path)
    try:
        res = CliRunner().invoke(main, ["derive", "--params", "a.toml", "--name", "duo", "--out", "g", "-q"])
        assert res.exit_code == 0, res.output
        first = {p.name: p.read_bytes() for p in (tmp_path / "g" / "duo").iterdir()}
        assert {"duo_sdre.c", "duo_sdre.h", "duo_care.c", "duo_care.h"} <= set(first)  # the embedded step, two inputs
        res = CliRunner().invoke(main, ["derive", "--from", "g/duo/model.json", "--force", "-q"])
        assert res.exit_code == 0, res.output
        second = {p.name: p.read_bytes() for p in (tmp_path / "g" / "duo").iterdir()}
        res = CliRunner().invoke(main, ["derive", "--params", "a.toml", "--name", "duo", "--out", "h", "-q",
                                        "--force"])
        third = {p.name: p.read_bytes() for p in (tmp_path / "h" / "duo").iterdir()}
        # a damaged model.json is not reused: derived again with a notice
        path = tmp_path / "h" / "duo" / "model.json"
        path.write_text(path.read_text().replace('"JH1": 0.00058598', '"JH1": 0.0006'))
        res = CliRunner().invoke(main, ["derive", "--params", "a.toml", "--name", "duo", "--out", "h"])
        assert "failed validation" in res.output
    finally:
        os.chdir(old)
    assert first == second == third
    assert {p.name: p.read_bytes() for p in (tmp_path / "h" / "duo").iterdir()} == first


def test_single_link_module_gains_the_chain_constants(tmp_path):
    from conftest import import_generated

    from flmgen.derive.api import derive_model

    m = import_generated(derive_model(n_modes=2, name="one2", out_dir=tmp_path).folder)
    assert m.N_LINKS == 1 and m.INPUT_NAMES == ("tau",) and m.JOINT_STATES == (0,)
    assert m.LINK_MODE_STATES == ((2, 4),)


def test_flmgen_check_runs_on_a_chain():
    folder = derived("arm3", ARM3)
    res = CliRunner().invoke(main, ["check", "--model", str(folder), "--samples", "5", "--json"])
    assert res.exit_code == 0, res.output
    rep = json.loads(res.output)
    assert rep["controllability"]["all_controllable"] is True
    assert set(rep["observability"]) >= {"hub", "output"}
