"""The emitted NumPy module against its symbolic source and against physics."""

from __future__ import annotations

import ast
import dataclasses

import numpy as np
import pytest
import scipy.integrate as si
import sympy as sp
from bounds import solve_agreement
from conftest import GENERATED, import_generated

from flmgen.derive.api import derive_model
from flmgen.derive.description.parse import parse_expressions
from flmgen.derive.spec.arm import ArmSpec

pytestmark = pytest.mark.numerics  # run under other BLAS kernels by make test-kernels


def _random_states(rng, n, count):
    scale = [3.0, 5.0] + [0.02, 2.0] * n
    return rng.normal(size=(count, 2 * n + 2)) * scale


@pytest.mark.parametrize("name", ["flm2", "flm2_hub"])
def test_module_matches_symbolic_source(name):
    """f, g, M, output, tip and energy against the sympy expressions of model.json."""
    import json

    folder = GENERATED / name
    mod = import_generated(folder)
    desc = json.loads((folder / "model.json").read_text())
    ex = parse_expressions(desc)
    syms = ex["syms"]
    consts = {syms.constants[k]: v for k, v in desc["constants"].items()}
    x_syms = list(syms.x)
    M = sp.lambdify(x_syms, ex["mass_matrix"].subs(consts))
    rhs = sp.lambdify(x_syms, (-ex["coriolis_vector"] - ex["stiffness"] * sp.Matrix(syms.q)).subs(consts))
    scalars = {k: sp.lambdify(x_syms, ex[k].subs(consts)) for k in ("output", "tip_deflection", "energy")}

    def value(k, x):
        return np.ravel(np.array(scalars[k](*x), dtype=float))
    rng = np.random.default_rng(2024)
    for x in _random_states(rng, mod.N_MODES, 20):
        u = rng.normal()
        Mx = np.array(M(*x), dtype=float)
        qdd = np.linalg.solve(Mx, np.array(rhs(*x), dtype=float).ravel() + u * np.eye(len(Mx))[0])
        ref = np.empty_like(x)
        ref[0::2], ref[1::2] = x[1::2], qdd
        tol = solve_agreement(Mx)  # both solve with M(q) (the module through LAPACK)
        assert np.allclose(mod.f(x, u), ref, rtol=tol, atol=tol * np.abs(ref).max())
        assert np.allclose(mod.mass_matrix(x[0::2]), Mx, rtol=1e-14, atol=0)
        assert np.allclose(mod.output(x), value("output", x), rtol=1e-14)
        assert np.allclose(mod.tip_deflection(x), value("tip_deflection", x), rtol=1e-14)
        assert np.isclose(mod.energy(x), value("energy", x)[0], rtol=1e-13)
        g = mod.f(x, 1.0) - mod.f(x, 0.0)
        assert mod.g(x).shape == (mod.N_STATES, 1)
        assert np.allclose(mod.g(x)[:, 0], g, rtol=1e-9, atol=1e-9 * np.abs(g).max())


def test_mass_matrix_symmetric_positive_definite(flm2, flm2_hub):
    rng = np.random.default_rng(1)
    for mod in (flm2, flm2_hub):
        Q = rng.normal(size=(3, 500)) * np.array([3.0, 0.05, 0.05])[:, None]
        M = mod.mass_matrix(Q)
        assert np.array_equal(M, np.transpose(M, (1, 0, 2)))
        assert np.all(np.linalg.eigvalsh(np.moveaxis(M, -1, 0)) > 0)


def test_theta_does_not_enter(flm2):
    rng = np.random.default_rng(3)
    X = _random_states(rng, 2, 50).T
    Y = X.copy()
    Y[0] += rng.uniform(-10, 10, size=X.shape[1])
    fx, fy = flm2.f(X, 0.3), flm2.f(Y, 0.3)
    assert np.array_equal(fx, fy)
    assert np.array_equal(flm2.sdc(X)[0], flm2.sdc(Y)[0])


@pytest.mark.parametrize("name", ["flm2", "flm2_hub"])
def test_energy_is_conserved_unforced(name):
    mod = import_generated(GENERATED / name)
    x0 = np.array([0.3, 4.0, 0.01, -0.5, -0.002, 1.0])
    sol = si.solve_ivp(lambda t, x: mod.f(x, 0.0), (0.0, 0.5), x0, method="DOP853", rtol=1e-13, atol=1e-15,
                       dense_output=False, t_eval=np.linspace(0, 0.5, 51))
    assert sol.success
    e = mod.energy(sol.y)
    assert np.max(np.abs(e - e[0])) / e[0] < 1e-8


def test_power_balance(flm2):
    """dE/dt = u * theta_dot along any state (the input is the only power source)."""
    rng = np.random.default_rng(5)
    for x in _random_states(rng, 2, 20):
        u = rng.normal()
        xd = flm2.f(x, u)
        eps = 1e-4 / np.linalg.norm(xd / (np.abs(x) + 1e-2))

        def central(h):
            return (flm2.energy(x + h * xd) - flm2.energy(x - h * xd)) / (2 * h)

        dE = (4 * central(eps / 2) - central(eps)) / 3       # Richardson, O(h^4)
        assert np.isclose(dE, u * x[1], rtol=1e-6, atol=1e-9)


def test_rigid_limit(tmp_path, table1):
    """EI -> infinity: theta responds as a rigid hub-beam, J theta'' = tau, J = I_H + rho A L^3 / 3."""
    stiff = dataclasses.replace(table1, youngs_modulus=table1.youngs_modulus * 1e10)
    res = derive_model(2, params=ArmSpec((stiff,)), out_dir=tmp_path, name="rigid")
    mod = import_generated(res.folder)
    J = table1.hub_inertia + table1.rho_a * table1.length**3 / 3
    A0, B0 = mod.linearize()[:2]
    B0 = B0[:, 0]
    for w in (0.5, 2.0, 10.0):                         # well below the (now huge) flexible frequencies
        G = np.linalg.solve(1j * w * np.eye(6) - A0, B0)[0]
        assert np.isclose(G * (-(w**2) * J), 1.0, rtol=1e-6)
    x = np.array([0.7, 3.0, 0, 0, 0, 0])
    assert np.isclose(mod.energy(x), 0.5 * J * 9.0, rtol=1e-14)
    assert min(mod.NATURAL_FREQUENCIES_HZ) > 1e4 * 13.0


def test_linearised_frequencies(flm2, flm2_hub):
    for mod in (flm2, flm2_hub):
        A0 = mod.linearize().A
        w = np.sort(np.abs(np.linalg.eigvals(A0).imag))[2::2] / (2 * np.pi)
        assert np.allclose(w, mod.NATURAL_FREQUENCIES_HZ, rtol=1e-9)
    assert np.allclose(flm2_hub.NATURAL_FREQUENCIES_HZ, flm2_hub.EXACT_FREQUENCIES_HZ, rtol=1e-9)
    assert all(a > b for a, b in zip(flm2.NATURAL_FREQUENCIES_HZ, flm2.EXACT_FREQUENCIES_HZ))


def test_deflection_at_tip_and_root(flm2):
    x = np.array([0.0, 0.0, 0.01, 0.0, -0.003, 0.0])
    v = flm2.deflection(x, [0.0, flm2.L1])
    assert abs(v[0]) < 1e-15
    assert np.isclose(v[1], flm2.tip_deflection(x)[0], rtol=1e-12)
    assert np.isclose(flm2.output(x)[0], flm2.tip_deflection(x)[0] / flm2.L1)


COMMITTED = sorted(p.parent.name for p in GENERATED.glob("*/model.json"))


@pytest.mark.parametrize("name", COMMITTED)
def test_committed_models_are_fresh_and_deterministic(tmp_path, name):
    """Every folder of generated/ derived again from its model.json (what ``--from`` reads) twice: the same
    bytes both times and the committed bytes (CI's freshness check: ``make generate`` after a change)."""
    from flmgen.derive.regen import read_inputs

    assert {"flm2", "flm2_hub", "arm2"} <= set(COMMITTED)
    inputs = read_inputs(GENERATED / name / "model.json")
    runs = [derive_model(params=inputs["arm"], family=inputs["family"], name=name, out_dir=tmp_path / w,
                         parametric=inputs["parametric"], force=True) for w in ("a", "b")]
    committed = sorted(p.name for p in (GENERATED / name).iterdir() if p.name != "__pycache__")
    assert sorted(p.name for p in runs[0].files) == committed
    for p in runs[0].files:
        assert p.read_bytes() == (tmp_path / "b" / name / p.name).read_bytes()
        assert p.read_bytes() == (GENERATED / name / p.name).read_bytes(), f"{name}/{p.name} is stale: make generate"
    assert not runs[1].reused


def test_header_and_imports(flm2):
    text = (GENERATED / "flm2" / "flm2.py").read_text()
    head = text[:3000]
    for words in ("DO NOT EDIT", flm2.SOURCE_HASH, "State ordering", "theta (rad)", "delta1 (m)",
                  "Inputs u = [tau] (N m)", "Parameters hash", "E = 71000000000.0 Pa"):
        assert words in head
    imports = [n for n in ast.walk(ast.parse(text)) if isinstance(n, (ast.Import, ast.ImportFrom))]
    assert [a.name for n in imports for a in n.names] == ["numpy"]


@pytest.mark.parametrize("n,family", [(1, "clamped-free"), (3, "hub-exact")])
def test_other_mode_counts(tmp_path_factory, n, family):
    """Freshly derived N = 1 and N = 3 models: SDC identity, energy drift, C = NumPy."""
    from flmgen import load_model

    out = tmp_path_factory.mktemp(f"n{n}")
    res = derive_model(n, family=family, out_dir=out, name=f"m{n}")
    py = load_model(res.folder)
    c = load_model(res.folder, backend="c")
    rng = np.random.default_rng(n)
    X = _random_states(rng, n, 40).T
    # sdc and f solve with M(q): two formulas, or NumPy (LAPACK) and C (Cholesky), agree to the rounding of both
    tols = [solve_agreement(py.mass_matrix(X[0::2, k])) for k in range(X.shape[1])]
    for alpha in (0.0, 1.0):
        A, B = py.sdc(X, alpha)
        lhs = np.einsum("ijk,jk->ik", A, X) + B[:, 0] * 0.4
        assert np.allclose(lhs, py.f(X, 0.4), rtol=max(tols), atol=max(tols) * np.abs(lhs).max())
        Ac, _ = c.sdc(X[:, 0], alpha)
        assert np.allclose(Ac, A[..., 0], rtol=tols[0], atol=tols[0] * np.abs(Ac).max())
    x0 = np.zeros(2 * n + 2)
    x0[1], x0[2] = 3.0, 0.01
    sol = si.solve_ivp(lambda t, x: py.f(x, 0.0), (0, 0.2), x0, method="DOP853", rtol=1e-13, atol=1e-15)
    e = py.energy(sol.y)
    assert np.max(np.abs(e - e[0])) / e[0] < 1e-8
