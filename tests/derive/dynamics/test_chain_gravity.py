"""A two-link arm in a vertical plane (gravity, foreshortening) against independent references.

* rigid links: the frequencies about hanging are the compound double pendulum's (M0, G0 written out here);
* flexible links with foreshortening: the static equilibrium makes the equations of motion vanish and is
  a stationary point of the energy (central differences of ``energy``: dE/d delta = 0, dE/d theta = the
  holding torques); ``sdc_about`` factorises the error dynamics in NumPy and C; C and NumPy agree;
* the undamped unforced energy is conserved along a DOP853 integration;
* the compiled SDRE step (the whole loop in C) reaches the reference (1.0, 0.5) rad;
* what stays refused for a chain is refused by support.py with exit 2.

The flexible model is examples/vertical2.toml (the arm of examples/arm2.toml with links 8 mm wide in the
plane of motion, joint mass 0.5 kg, payload 0.1 kg, g = 9.81 m/s^2, foreshortening) with one mode per
link, derived once per session; the SDRE step uses examples/vertical2_weights.toml.
"""

from __future__ import annotations

import os
from dataclasses import replace

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import ROOT, import_generated
from scipy.integrate import solve_ivp

from flmgen.cli.main import main
from flmgen.control.design import paper_weights
from flmgen.control.weights_file import load_weights
from flmgen.errors import ModelError
from flmgen.model.loader import load_model
from flmgen.sim.scenario import Scenario, run_case

VERTICAL2 = (ROOT / "examples" / "vertical2.toml").read_text()
WEIGHTS = ROOT / "examples" / "vertical2_weights.toml"
#: the example's link: length (m), rho A (kg/m), hub inertia (kg m^2); the arm's joint mass, payload, g
L, RHO_A, J_H = 0.9, 2710.0 * 0.008 * 0.019, 5.8598e-4
M_JOINT, M_P, J_P, G = 0.5, 0.1, 1e-4, 9.81
RIGID = VERTICAL2.replace("hub_inertia = 5.8598e-4   # kg m^2, motor hub at joint 1",
                          "hub_inertia = 5.8598e-4\nmodes = 0").replace(
    "hub_inertia = 5.8598e-4   # kg m^2, motor hub at joint 2", "hub_inertia = 5.8598e-4\nmodes = 0")


@pytest.fixture(scope="module")
def flexible(derived):
    folder = derived("vertical11", VERTICAL2, n_modes=1)
    return import_generated(folder), load_model(folder, backend="c"), folder


def test_the_example_is_the_two_link_arm_in_a_vertical_plane():
    assert RIGID.count("modes = 0") == 2
    assert "[gravity]\ng = 9.81" in VERTICAL2 and "foreshortening = true" in VERTICAL2
    arm2 = (ROOT / "examples" / "arm2.toml").read_text()
    body = arm2[arm2.index("[[link]]"):]
    wider = (body.replace("width = 0.0032            # m, in the plane of motion",
                          "width = 0.008             # m, in the plane of motion (arm2.toml: 0.0032)")
             .replace("width = 0.0032\n", "width = 0.008\n")
             .replace("second_moment = 5.253e-11 # m^4", "second_moment = 8.1067e-10 # m^4, height * width^3 / 12")
             .replace("second_moment = 5.253e-11\n", "second_moment = 8.1067e-10\n"))
    assert wider != body and wider in VERTICAL2  # the links and payload of arm2.toml, only wider in the plane
    assert 0.019 * 0.008**3 / 12 == pytest.approx(8.1067e-10, rel=1e-4)


@pytest.mark.numerics
def test_rigid_links_hang_as_the_compound_double_pendulum(derived):
    mod = import_generated(derived("vertical_rigid", RIGID, n_modes=0))
    assert mod.N_STATES == 4 and mod.HAS_GRAVITY
    # absolute angles a1, a2 (a2 - a1 = theta2): uniform rods of mass m = rho A L, hub inertias turning with
    # a_i, the joint mass at the tip of link 1, the payload (mass, inertia) at the tip of link 2
    m = RHO_A * L
    outer = m + M_JOINT + M_P                    # what link 1's tip carries
    M0 = np.array([[J_H + m * L**2 / 3 + outer * L**2, (m * L / 2 + M_P * L) * L],
                   [(m * L / 2 + M_P * L) * L, J_H + m * L**2 / 3 + M_P * L**2 + J_P]])
    G0 = G * np.diag([m * L / 2 + (M_JOINT + m + M_P) * L, m * L / 2 + M_P * L])
    w_ref = np.sort(np.sqrt(np.linalg.eigvals(np.linalg.solve(M0, G0)).real))
    A = mod.linearize().A
    lam = np.linalg.eigvals(A)
    assert np.abs(lam.real).max() <= 1e-9 * np.abs(lam).max()  # undamped: a centre
    w = np.sort(np.abs(lam.imag))[::2]
    np.testing.assert_allclose(w, w_ref, rtol=1e-10)


@pytest.mark.numerics
def test_the_equilibrium_is_a_static_solution_and_a_stationary_point_of_the_energy(flexible):
    mod, cmod, _ = flexible
    nl = mod.N_LINKS
    for theta in ((1.0, 0.5), (-0.4, 1.2), (0.0, 0.0), (2.5, -0.7)):
        x_eq, u_eq = mod.equilibrium(np.array(theta))
        assert np.array_equal(x_eq[list(mod.JOINT_STATES)], theta) and not x_eq[1::2].any()
        # the equations of motion at rest: M(q) q'' = r(q) + [u_eq; 0] = 0
        qdd = mod.f(x_eq, u_eq)[1::2]
        force = np.abs(mod.stiffness()) @ np.abs(x_eq[::2]) + np.abs(u_eq).max()
        np.testing.assert_allclose(mod.mass_matrix(x_eq[::2]) @ qdd, 0.0, atol=1e-11 * force.max())
        # dE/dq at rest by central differences of the energy (T = 0): zero on the deltas, u_eq on the joints
        h = 1e-6
        grad = np.empty(mod.N_COORDS)
        for k in range(mod.N_COORDS):
            step = np.zeros(mod.N_STATES)
            step[2 * k] = h * (1.0 if k < nl else 0.01)
            grad[k] = (mod.energy(x_eq + step) - mod.energy(x_eq - step)) / (2 * step[2 * k])
        scale = np.abs(u_eq).max() + 1.0
        np.testing.assert_allclose(grad[:nl], u_eq, atol=1e-6 * scale)
        np.testing.assert_allclose(grad[nl:], 0.0, atol=1e-5 * force.max())
        # the C equilibrium (its own Newton loop) agrees
        xc, uc = cmod.equilibrium(theta)
        np.testing.assert_allclose(xc, x_eq, rtol=0, atol=1e-13)
        np.testing.assert_allclose(uc, u_eq, rtol=1e-12, atol=1e-13)
    # the sag is real: a holding torque on both joints and static deflections
    x_eq, u_eq = mod.equilibrium([1.0, 0.5])
    assert np.all(u_eq > 0.5) and np.abs(x_eq[2 * nl::2]).min() > 1e-3


def test_no_equilibrium_is_the_error_status_on_both_backends(flexible):
    _, cmod, folder = flexible
    for model in (load_model(folder), cmod):
        with pytest.raises(ModelError, match="no static equilibrium"):
            model.equilibrium([np.nan, 0.5])
    with pytest.raises(ModelError, match="no static equilibrium"):
        cmod.module.equilibrium([0.3, np.inf])


@pytest.mark.numerics
def test_sdc_about_factorises_the_error_dynamics_in_numpy_and_c(flexible):
    mod, cmod, _ = flexible
    rng = np.random.default_rng(20)
    x_eq, u_eq = mod.equilibrium([1.0, 0.5])
    nl = mod.N_LINKS
    scale = np.where(np.arange(mod.N_STATES) < 2 * nl, 0.4, 0.004)
    for _ in range(8):
        x = x_eq + rng.normal(size=mod.N_STATES) * scale
        v = rng.normal(size=mod.N_INPUTS)
        alpha = rng.uniform()
        A, B = mod.sdc_about(x, x_eq, alpha)
        f = mod.f(x, u_eq + v)
        lhs = A @ (x - x_eq) + B @ v
        np.testing.assert_allclose(lhs, f, rtol=0, atol=1e-11 * (np.abs(A) @ np.abs(x - x_eq) + np.abs(f)).max())
        Ac, Bc = cmod.sdc_about(x, x_eq, alpha)
        np.testing.assert_allclose(Ac, A, rtol=0, atol=1e-12 * np.abs(A).max())
        np.testing.assert_allclose(Bc, B, rtol=0, atol=1e-12 * np.abs(B).max())
        np.testing.assert_allclose(cmod.f(x, u_eq + v), f, rtol=0, atol=1e-12 * np.abs(f).max())


@pytest.mark.numerics
def test_the_energy_is_conserved_without_damping_and_torque(flexible):
    mod, _, _ = flexible
    x0 = np.zeros(mod.N_STATES)
    x0[list(mod.JOINT_STATES)] = (0.8, -0.5)
    x0[2 * mod.N_LINKS::2] = (0.01, -0.005)
    rtol, atol = 1e-11, 1e-13
    sol = solve_ivp(lambda t, x: mod.f(x), (0.0, 1.0), x0, method="DOP853", rtol=rtol, atol=atol,
                    dense_output=False, t_eval=np.linspace(0.0, 1.0, 41))
    assert sol.success
    energy = np.array([mod.energy(x) for x in sol.y.T])
    rest = mod.energy(np.zeros(mod.N_STATES))  # the minimum: hanging straight
    # the local error per step is ~ rtol of the state; a few hundred steps bound the relative drift of the
    # energy above rest by ~1e3 rtol
    drift = np.abs(energy - energy[0]).max() / (energy[0] - rest)
    assert drift < 1e3 * rtol, drift
    assert np.ptp(sol.y[0]) > 0.5  # it did swing


@pytest.mark.numerics
def test_the_compiled_sdre_step_reaches_the_reference(flexible):
    _, cmod, _ = flexible
    weights = load_weights(WEIGHTS, cmod.state_names, paper_weights(cmod.layout))
    run = run_case(cmod, "sdre", Scenario(reference=(1.0, 0.5), duration=12.0, solver="fast", weights=weights))
    joints = list(cmod.layout.joint_states)
    assert run.t[-1] == pytest.approx(12.0)
    err = np.abs(run.x[-1, joints] - (1.0, 0.5))
    assert err.max() < 5e-3, err
    # it settles about the equilibrium: the links keep their static sag
    x_eq, _ = cmod.equilibrium((1.0, 0.5))
    modes = [i for link in cmod.layout.link_mode_states for i in link]
    np.testing.assert_allclose(run.x[-1, modes], x_eq[modes], atol=0.05 * np.abs(x_eq[modes]).max())


@pytest.mark.numerics
@pytest.mark.parametrize("case", ["sdre", "kf-full"])
def test_the_python_and_the_compiled_loops_track_the_same_equilibrium(flexible, case):
    mod, cmod, folder = flexible
    scenario = Scenario(reference=(1.0, 0.5), duration=0.05, loop="sampled")
    run_py = run_case(load_model(folder), case, replace(scenario, solver="scipy"))
    run_c = run_case(cmod, case, replace(scenario, solver="fast"))
    assert run_py.x.shape == run_c.x.shape
    # the same loop, noise and law about the same equilibrium; they differ by the Riccati solvers' rounding
    np.testing.assert_allclose(run_c.x, run_py.x, rtol=0, atol=1e-6 * np.abs(run_py.x).max())
    np.testing.assert_allclose(run_c.u, run_py.u, rtol=0, atol=1e-6 * np.abs(run_py.u).max())
    assert np.all(run_py.u[0] > 1.0)  # at the start both joints push towards the reference against gravity


def _derive(tmp_path, text, extra):
    (tmp_path / "arm.toml").write_text(text)
    old = os.getcwd()
    os.chdir(tmp_path)
    try:
        return CliRunner().invoke(main, ["derive", "--params", "arm.toml", "--modes", "1", "--name", "armx",
                                         "--out", "gen", *extra])
    finally:
        os.chdir(old)


def test_a_parametric_vertical_chain_with_hub_exact_shapes_exits_2(tmp_path):
    """The one combination still refused, for a vertical chain too: --parametric with hub-exact shapes."""
    res = _derive(tmp_path, VERTICAL2, ["--parametric", "--shapes", "hub-exact"])
    assert res.exit_code == 2, res.output
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("error: ")]
    assert len(errors) == 1 and "--parametric needs clamped-free shapes" in errors[0], res.output
    assert "Traceback" not in res.output and not (tmp_path / "gen").exists()


def test_a_bad_gravity_on_a_chain_exits_2(tmp_path):
    res = _derive(tmp_path, VERTICAL2.replace("g = 9.81", "g = -9.81"), [])
    assert res.exit_code == 2 and "gravity.g" in res.stderr and "Traceback" not in res.output, res.output


def test_the_docs_quote_the_vertical_arm(flexible):
    mod, _, _ = flexible
    page = (ROOT / "docs" / "guide" / "chains.md").read_text()
    text = page[page.index("**Two links in a vertical plane.**"):]
    f1, f2 = mod.NATURAL_FREQUENCIES_HZ
    x_eq, u_eq = mod.equilibrium([1.0, 0.5])
    sag = -mod.tip_deflection(x_eq)[0] / L
    assert f"frequencies are {f1:.4f} and\n{f2:.4f} Hz" in text
    assert f"holding torques are {u_eq[0]:.4f} and {u_eq[1]:.4f} N m" in text
    assert f"sags\nby {sag:.2f} L" in text
