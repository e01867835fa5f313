"""Tip payload, damping, gravity and foreshortening: energy, SDC identities, Jacobians, equilibria,
limits, C vs NumPy, bad inputs and the SDRE about gravity (the plain models against the committed ones
of before: tests/derive/emit/test_committed_agreement.py)."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
from arms import one_link
from bounds import solve_agreement
from click.testing import CliRunner
from derive_cache import derived_folder
from scipy.integrate import solve_ivp

from flmgen.cli.main import main
from flmgen.model.loader import load_model
from flmgen.model.numpy_import import import_numpy_module

pytestmark = pytest.mark.numerics  # run under other BLAS kernels by make test-kernels

REPO = Path(__file__).resolve().parents[3]

PAYLOAD = {"payload_mass": 0.1, "payload_inertia": 1e-4}
GRAVITY = {"gravity": 9.81}
FORE = {"foreshortening": True}
ALL = {**PAYLOAD, **GRAVITY, **FORE, "kelvin_voigt": 1e-3}


def _params(**extra):
    return one_link(**extra)


_CACHE: dict = {}


def _model(tmp_path_factory, key: str, n: int = 2, family: str = "clamped-free", **extra):
    """A derived model (NumPy module) for *extra* features, cached for the session."""
    if key not in _CACHE:
        folder = derived_folder(n, _params(**extra), family, key)
        _CACHE[key] = (import_numpy_module(folder, key), folder)
    return _CACHE[key]


COMBOS = {f"c{i}": {**(PAYLOAD if p else {}), **(GRAVITY if g else {}), **(FORE if f else {})}
          for i, (p, g, f) in enumerate(itertools.product((0, 1), repeat=3)) if p or g or f}


def _random_states(ns: int, k: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    scale = np.ones(ns)
    scale[0], scale[1] = 2.0, 3.0
    scale[2::2], scale[3::2] = 0.01, 0.5
    return rng.uniform(-1, 1, (k, ns)) * scale


@pytest.mark.parametrize("key", sorted(COMBOS))
def test_energy_is_conserved_without_damping(tmp_path_factory, key):
    m, _ = _model(tmp_path_factory, key, **COMBOS[key])
    x0 = _random_states(m.N_STATES, 1, seed=3)[0]
    sol = solve_ivp(lambda t, x: m.f(x, 0.0), (0.0, 0.3), x0, method="DOP853", rtol=1e-12, atol=1e-14,
                    dense_output=False)
    assert sol.success
    e = m.energy(sol.y)
    t0 = float(np.sum(0.5 * x0[1::2] ** 2)) + 1.0
    assert np.max(np.abs(e - e[0])) < 1e-8 * max(1.0, abs(e[0]), t0)


@pytest.mark.parametrize("damping", [{"damping_ratios": (0.02, 0.05)}, {"kelvin_voigt": 1.5e-3}])
def test_dissipation_balance(tmp_path_factory, damping):
    key = "damped_" + next(iter(damping))
    m, _ = _model(tmp_path_factory, key, **PAYLOAD, **GRAVITY, **FORE, **damping)
    D = m.damping()
    assert np.all(D[0] == 0) and np.all(D[:, 0] == 0) and np.all(np.linalg.eigvalsh(D[1:, 1:]) > 0)

    def tau(t):
        return 0.2 * np.sin(7.0 * t)

    def rhs(t, z):
        x = z[:-1]
        qd = x[1::2]
        return np.append(m.f(x, tau(t)), tau(t) * qd[0] - qd @ D @ qd)

    x0 = _random_states(m.N_STATES, 1, seed=5)[0]
    sol = solve_ivp(rhs, (0.0, 0.4), np.append(x0, 0.0), method="DOP853", rtol=1e-12, atol=1e-14)
    assert sol.success
    e = m.energy(sol.y[:-1])
    dissipated = -np.trapezoid(np.array([sol.y[1::2, k][1:] @ D[1:, 1:] @ sol.y[1::2, k][1:]
                                     for k in range(sol.y.shape[1])]), sol.t)
    assert dissipated < -1e-6  # the damping does take energy out
    assert abs((e[-1] - e[0]) - sol.y[-1, -1]) < 1e-8 * max(1.0, abs(e[0]))


@pytest.mark.parametrize("key", sorted(COMBOS) + ["all"])
def test_sdc_identities_at_random_states(tmp_path_factory, key):
    extra = COMBOS.get(key) or ALL
    m, _ = _model(tmp_path_factory, key, **extra)
    X = _random_states(m.N_STATES, 20, seed=1)
    rng = np.random.default_rng(2)
    for x in X:
        u = float(rng.normal())
        f = m.f(x, u)
        scale = 1.0 + np.max(np.abs(f))
        for alpha in (1.0, 0.0, 0.37):
            A, B = m.sdc(x, alpha)
            assert B.shape == (m.N_STATES, 1)
            assert np.max(np.abs(A @ x + B @ [u] - f)) < 1e-11 * scale
        for theta_ref in (0.0, 0.8, -2.5):
            x_eq, u_eq = m.equilibrium(theta_ref)
            A, B = m.sdc_about(x, x_eq, 0.6)
            v = u - u_eq
            assert u_eq.shape == (1,)
            assert np.max(np.abs(A @ (x - x_eq) + B @ v - f)) < 1e-11 * scale
            # the equilibrium is one: f(x_eq, u_eq) = 0
            assert np.max(np.abs(m.f(x_eq, u_eq))) < 1e-10
            assert x_eq[0] == theta_ref and np.all(x_eq[1::2] == 0)
    assert m.SYMMETRY == ("none" if extra.get("gravity") else "rotation")


@pytest.mark.parametrize("key", ["c3", "all"])
def test_jacobian_matches_finite_differences(tmp_path_factory, key):
    extra = COMBOS.get(key) or ALL
    m, _ = _model(tmp_path_factory, key, **extra)
    for x in _random_states(m.N_STATES, 4, seed=7):
        u = 0.3
        A, B = m.jacobian(x, u)
        h = 1e-6 * np.maximum(1e-3, np.abs(x))
        fd = np.array([(m.f(x + hk * e, u) - m.f(x - hk * e, u)) / (2 * hk)
                       for hk, e in zip(h, np.eye(m.N_STATES))]).T
        assert np.max(np.abs(A - fd)) < 1e-6 * np.max(np.abs(A))
        fdu = (m.f(x, u + 1e-4) - m.f(x, u - 1e-4)) / 2e-4
        assert np.max(np.abs(B[:, 0] - fdu)) < 1e-7 * np.max(np.abs(B))
    # linearize() at the origin equals the SDC there (the old definition)
    A0, B0, _, _ = m.linearize()
    B0 = B0[:, 0]
    As, Bs = m.sdc(np.zeros(m.N_STATES))
    assert np.allclose(A0, As, rtol=1e-12, atol=1e-9) and np.allclose(B0, Bs[:, 0], rtol=1e-12, atol=1e-12)


def test_rigid_pendulum_limit(tmp_path_factory):
    p = one_link().links[0]
    stiff = {"youngs_modulus": p.youngs_modulus * 1e10, **PAYLOAD, **GRAVITY}
    m, _ = _model(tmp_path_factory, "rigid", **stiff)
    mass = p.rho_a * p.length + PAYLOAD["payload_mass"]
    first_moment = p.rho_a * p.length**2 / 2 + PAYLOAD["payload_mass"] * p.length
    J = p.hub_inertia + p.rho_a * p.length**3 / 3 + PAYLOAD["payload_mass"] * p.length**2 \
        + PAYLOAD["payload_inertia"]
    expected = np.sqrt(9.81 * first_moment / J)   # sqrt(m g l_c / J), m l_c = first moment
    assert mass > 0
    A = m.linearize().A
    w = np.sort(np.abs(np.linalg.eigvals(A).imag))
    assert abs(w[0] - expected) < 1e-6 * expected


def test_inverted_configuration_is_unstable(tmp_path_factory):
    m, _ = _model(tmp_path_factory, "c3", **COMBOS["c3"])
    x_eq, u_eq = m.equilibrium(np.pi)
    assert abs(u_eq) < 1e-9  # upright: no holding torque
    A = m.linearize(x_eq, u_eq).A
    assert np.max(np.linalg.eigvals(A).real) > 1.0
    A0 = m.linearize().A  # hanging: marginally stable (no damping)
    assert np.max(np.linalg.eigvals(A0).real) < 1e-6


def test_c_backend_agrees_with_numpy(tmp_path_factory):
    _, folder = _model(tmp_path_factory, "all", **ALL)
    mn, mc = load_model(folder, "numpy"), load_model(folder, "c")
    X = _random_states(mn.n_states, 5, seed=9)

    def tol(x):  # jacobian, sdc and linearize solve with M(q): NumPy through LAPACK, C through its Cholesky
        return solve_agreement(mn.mass_matrix(x[0::2]))

    for x in X:
        for a, b in zip(mn.jacobian(x, 0.2), mc.jacobian(x, 0.2)):
            assert np.allclose(a, b, rtol=tol(x), atol=1e-10)
        x_eq, u_eq = mn.equilibrium(0.9)
        xc, uc = mc.equilibrium(0.9)
        assert np.allclose(x_eq, xc, rtol=1e-13, atol=1e-16) and abs(u_eq - uc) < 1e-13
        for a, b in zip(mn.sdc_about(x, x_eq, 0.4), mc.sdc_about(x, x_eq, 0.4)):
            assert np.allclose(a, b, rtol=tol(x), atol=1e-10)
        for a, b in zip(mn.sdc(x, 0.4), mc.sdc(x, 0.4)):
            assert np.allclose(a, b, rtol=tol(x), atol=1e-10)
        assert np.allclose(mn.module.tip_position(x), mc.module.tip_position(x), rtol=1e-14, atol=1e-15)
    for a, b in zip(mn.linearize(X[0], 0.1), mc.linearize(X[0], 0.1)):
        assert np.allclose(a, b, rtol=tol(X[0]), atol=1e-10)
    for a, b in zip(mn.linearize(), mc.linearize()):
        assert np.allclose(a, b, rtol=tol(np.zeros(mn.n_states)), atol=1e-10)
    assert np.array_equal(mn.module.damping(), mc.module.damping())


def test_tip_position_against_hand_kinematics(tmp_path_factory):
    m, _ = _model(tmp_path_factory, "c5", **COMBOS["c5"])   # payload + foreshortening
    x = _random_states(m.N_STATES, 1, seed=11)[0]
    s = np.linspace(0.0, m.L1, 4001)
    slopes = np.tensordot(x[2::2], m.mode_shapes(s, 1), axes=(0, 0))
    uf = np.trapezoid(slopes**2, s) / 2
    v = float(m.deflection(x, np.array([m.L1]))[0])
    a, b = m.L1 - uf, v
    th = x[0]
    want = np.array([a * np.cos(th) - b * np.sin(th), a * np.sin(th) + b * np.cos(th)])
    assert np.allclose(m.tip_position(x), want, rtol=1e-9, atol=1e-12)


BAD = [
    ("[payload]\nmass = 0.1\nvolume = 2\n", "payload.volume"),
    ("[damping]\nmodal_ratios = [0.01]\n", "damping.modal_ratios"),
    ("[damping]\nmodal_ratios = [0.01, 0.02]\nkelvin_voigt = 1e-3\n", "damping.kelvin_voigt"),
    ("[payload]\nmass = -0.1\n", "payload.mass"),
    ("[payload]\ninertia = nan\n", "payload.inertia"),
    ("[gravity]\ng = 0.0\n", "gravity.g"),
    ("[gravity]\ng = -9.81\n", "gravity.g"),
    ("[options]\nforeshortening = 1\n", "options.foreshortening"),
    ("[damping]\nkelvin_voigt = \"fast\"\n", "damping.kelvin_voigt"),
]


@pytest.mark.parametrize("extra,key", BAD)
def test_bad_feature_tables_exit_2_naming_the_key(tmp_path, extra, key):
    base = (REPO / "flmgen" / "data" / "table1.toml").read_text()
    path = tmp_path / "p.toml"
    path.write_text(base + "\n" + extra)
    res = CliRunner().invoke(main, ["derive", "--modes", "2", "--params", str(path), "--out", str(tmp_path / "g")])
    assert res.exit_code == 2, res.output
    assert key in res.output and "Traceback" not in res.output


def test_derive_prints_the_physics(tmp_path):
    base = (REPO / "flmgen" / "data" / "table1.toml").read_text()
    path = tmp_path / "p.toml"
    path.write_text(base + "\n[payload]\nmass = 0.1\n[damping]\nkelvin_voigt = 1e-3\n[gravity]\ng = 9.81\n")
    res = CliRunner().invoke(main, ["derive", "--modes", "1", "--params", str(path), "--out", str(tmp_path / "g")])
    assert res.exit_code == 0, res.output
    for words in ("payload: mass 0.1 kg", "Kelvin-Voigt c = 0.001 s", "g = 9.81 m/s^2", "stiffening: off"):
        assert words in res.output


def test_sdre_reaches_the_gravity_equilibrium(tmp_path_factory):
    from flmgen.control.design import Weights
    from flmgen.control.sdre import SDRERegulator

    _, folder = _model(tmp_path_factory, "c3", **COMBOS["c3"])
    model = load_model(folder)
    model.require_theta_free()  # SYMMETRY "none" checked against the dynamics
    ns = model.n_states
    weights = Weights(base=np.array([1e3, 1.0] + [1.0, 1.0] * model.n_modes), gain=np.zeros(ns), r=1.0)
    reg = SDRERegulator(model, weights=weights)
    data = reg.new_data()
    x_ref = np.zeros(ns)
    x_ref[0] = 0.5
    x_eq, u_eq = reg.equilibrium(x_ref, data)
    assert u_eq > 0.1 and x_eq[2] != 0.0  # a holding torque and a static sag

    def rhs(t, x):
        return model.f(x, reg.control(x, x_ref, data))

    sol = solve_ivp(rhs, (0.0, 3.0), np.zeros(ns), method="LSODA", rtol=1e-9, atol=1e-12)
    assert sol.success
    xf = sol.y[:, -1]
    assert abs(xf[0] - 0.5) < 1e-4 and np.max(np.abs(xf - x_eq)) < 1e-4


def test_simulate_runs_on_a_vertical_plane_model(tmp_path_factory, tmp_path):
    _, folder = _model(tmp_path_factory, "c3", **COMBOS["c3"])
    res = CliRunner().invoke(main, ["simulate", "--model", str(folder), "--backend", "numpy", "--case", "sdre",
                                    "--duration", "0.2", "--reference", "0.5", "--out", str(tmp_path / "r")])
    assert res.exit_code == 0, res.output
    assert "settle s" in res.output and (tmp_path / "r" / "metrics.json").is_file()
    import json

    metrics = json.loads((tmp_path / "r" / "metrics.json").read_text())["cases"]["sdre"]
    x_eq, u_eq = load_model(folder).equilibrium(0.5)
    assert metrics["equilibrium"]["u_eq_Nm"] == pytest.approx(u_eq, rel=1e-12)
    assert metrics["equilibrium"]["delta1"] == pytest.approx(x_eq[2], rel=1e-12)
    # the compiled closed loop tracks about the same equilibrium
    res = CliRunner().invoke(main, ["simulate", "--model", str(folder), "--backend", "c", "--solver", "fast",
                                    "--case", "sdre", "--duration", "0.2", "--reference", "0.5", "--no-figures",
                                    "--out", str(tmp_path / "c")])
    assert res.exit_code == 0, res.output


def test_hub_exact_with_payload_reproduces_the_exact_frequencies(tmp_path_factory):
    """hub-exact shapes with a payload are the hub-beam-payload eigenfunctions: an N-mode model has
    the first N exact frequencies (the exact ones from flmgen.derive.modes.bvp's frequency equation; the
    independent determinant is in tests/test_physics_models.py)."""
    mod, _ = _model(tmp_path_factory, "hub_payload", family="hub-exact", **PAYLOAD)
    np.testing.assert_allclose(mod.NATURAL_FREQUENCIES_HZ, mod.EXACT_FREQUENCIES_HZ, rtol=1e-9)
    plain, _ = _model(tmp_path_factory, "hub_plain", family="hub-exact")
    assert mod.NATURAL_FREQUENCIES_HZ[0] < 0.8 * plain.NATURAL_FREQUENCIES_HZ[0]  # the payload lowers them


def test_models_without_the_new_functions_keep_working():
    paper = load_model("paper")
    A0, B0, C0, _ = paper.linearize()  # Linearization even for the paper's printed model
    assert A0.shape == (6, 6) and B0.shape == (6, 1) and C0.shape == (5, 6)
    x_eq, u_eq = paper.equilibrium(0.3)
    assert x_eq[0] == 0.3 and np.all(x_eq[1:] == 0) and u_eq == 0.0
    with pytest.raises(Exception, match="only at the origin"):
        paper.linearize(np.ones(6))
    paper.require_theta_free()  # declared (implicitly) rotation symmetric, and it is


def test_regenerating_from_model_json_keeps_the_physics(tmp_path_factory, tmp_path):
    _, folder = _model(tmp_path_factory, "damped_modal", **PAYLOAD, **GRAVITY, **FORE, damping_ratios=(0.02, 0.05))
    res = CliRunner().invoke(main, ["derive", "--from", str(folder / "model.json"), "--out", str(tmp_path), "-q"])
    assert res.exit_code == 0, res.output
    for f in folder.iterdir():
        assert (tmp_path / folder.name / f.name).read_text() == f.read_text(), f.name


def test_fast_loop_agrees_on_a_payload_damped_model(tmp_path_factory):
    from flmgen.control.kalman import TrueNoise
    from flmgen.control.sdre import SDRERegulator
    from flmgen.sim.compiled_loop import run_sampled_fast
    from flmgen.sim.loops import run_sampled

    _, folder = _model(tmp_path_factory, "payload_damped", **PAYLOAD, **FORE, damping_ratios=(0.01, 0.01))
    model = load_model(folder, "c")
    x_ref = np.array([1.57, 0, 0, 0, 0, 0])
    runs = [runner(model, SDRERegulator(model), x_ref, 0.05, noise=TrueNoise(), rng=np.random.default_rng(9),
                   case="sdre") for runner in (run_sampled, run_sampled_fast)]
    py, c = runs
    assert np.allclose(c.x, py.x, rtol=0, atol=1e-8)
    assert np.allclose(c.u, py.u, rtol=0, atol=1e-7 * np.abs(py.u).max())


@pytest.mark.parametrize("case", ["sdre", "kf-hub"])
def test_fast_loop_agrees_on_a_vertical_plane_model(tmp_path_factory, case):
    """The embedded step (compiled path) tracks about the gravity equilibrium exactly as the Python
    reference path does (u = u_eq - K (x - x_eq), A from sdc_about, Q on x - x_eq)."""
    from flmgen.control.kalman import SDREKalmanFilter, TrueNoise
    from flmgen.control.sdre import SDRERegulator
    from flmgen.sim.compiled_loop import run_sampled_fast
    from flmgen.sim.loops import run_sampled

    _, folder = _model(tmp_path_factory, "c7", **COMBOS["c7"])
    model = load_model(folder, "c")
    x_ref = np.zeros(model.n_states)
    x_ref[0] = 0.8
    est = None if case == "sdre" else SDREKalmanFilter(model, case)
    runs = [runner(model, SDRERegulator(model), x_ref, 0.05, estimator=est, noise=TrueNoise(),
                   rng=np.random.default_rng(3), case=case) for runner in (run_sampled, run_sampled_fast)]
    py, c = runs
    assert np.allclose(c.x, py.x, rtol=0, atol=1e-8)
    assert np.allclose(c.u, py.u, rtol=0, atol=1e-7 * np.abs(py.u).max())


def test_compiled_vertical_plane_step_reaches_the_equilibrium_without_steady_state_error(tmp_path_factory):
    from flmgen.control.sdre import SDRERegulator
    from flmgen.sim.compiled_loop import run_sampled_fast

    _, folder = _model(tmp_path_factory, "c7", **COMBOS["c7"])
    model = load_model(folder, "c")
    x_ref = np.zeros(model.n_states)
    x_ref[0] = 1.2
    run = run_sampled_fast(model, SDRERegulator(model), x_ref, 6.0)
    x_eq, u_eq = model.equilibrium(1.2)
    assert abs(run.x[-1, 0] - 1.2) < 2e-3                      # no steady-state error in the hub angle
    assert np.allclose(run.x[-1, 2::2], x_eq[2::2], rtol=0, atol=2e-5)  # the beam settles at its static sag
    assert run.u[-1] == pytest.approx(u_eq, rel=2e-3)         # holding torque
    assert abs(u_eq) > 0.3                                     # (gravity really is acting)
