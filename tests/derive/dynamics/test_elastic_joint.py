"""The elastic joint: a rotor (theta_m, J_r) driving the link hub through a spring k and a damper c.

Held to results set up here: the rigid limit (modes = 0) against the two-mass spring system by hand,
the flexible link against a converged finite-element beam on its hub with the rotor and the spring
(an extension of :func:`physics_refs.fe_model`), the energy balance with the motor, the joint damper
and the friction on the rotor, the SDC identity and the tracking invariance (theta and theta_m shifted
together), NumPy against C, the state layout and the encoder on the motor side."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg as sl
from arms import TABLE1_BEAM
from click.testing import CliRunner
from derive_cache import derived_folder
from physics_refs import EI, RHO_A, TABLE1, cumulative_work, driven_run, fe_model, two_mass_state_matrix
from scipy.integrate import solve_ivp

from flmgen.cli.main import main
from flmgen.control.design import measured_indices
from flmgen.derive.spec.arm import ArmSpec
from flmgen.derive.spec.parse import load_arm
from flmgen.model.loader import load_model

pytestmark = pytest.mark.numerics

L = TABLE1["length"]
J_LINK = TABLE1["hub_inertia"] + RHO_A * L**3 / 3   # rigid link and hub about the joint (kg m^2)
K_J, J_R = 2.0, 2e-3                                # spring (N m/rad), rotor (kg m^2)
ELASTIC = {"joint_stiffness": K_J, "rotor_inertia": J_R}
MOTOR = {"torque_constant": 0.05, "back_emf": 0.06, "resistance": 2.0, "gear_ratio": 5.0}

_CACHE: dict = {}


def _model(tmp_path_factory, key: str, n_modes: int, drives, backend: str = "numpy", **arm):
    if key not in _CACHE:
        base = load_arm().links[0]
        spec = ArmSpec(tuple(dataclasses.replace(base, **d) for d in drives), **arm)
        _CACHE[key] = derived_folder(n_modes, spec, name=key)
    return load_model(_CACHE[key], backend)


def test_rigid_limit_is_the_two_mass_spring_system(tmp_path_factory):
    m = _model(tmp_path_factory, "ej0", 0, [ELASTIC])
    assert m.state_names == ("theta_m", "theta_m_dot", "theta", "theta_dot")
    assert m.layout.joint_states == (2,) and m.layout.rotor_states == (0,) and m.layout.encoder_states == (0,)
    w = np.sqrt(K_J * (1 / J_R + 1 / J_LINK))
    assert np.allclose(m.natural_frequencies_hz, [w / (2 * np.pi)], rtol=1e-13)
    eig = np.linalg.eigvals(m.linearize().A)
    assert np.sort(np.abs(eig.imag))[-1] == pytest.approx(w, rel=1e-12) and np.abs(eig.real).max() < 1e-12


def test_rigid_limit_with_the_joint_damper_and_the_motor(tmp_path_factory):
    """lambda^2 J_eff + c lambda + k = 0 for the relative motion (J_eff = J_r J_l/(J_r + J_l)); the motor's
    back-emf and the friction act on the rotor: with both the characteristic polynomial is the one of
    [[J_r, 0], [0, J_l]] s^2 + [[c + b_m, -c], [-c, c]] s + [[k, -k], [-k, k]]."""
    c, b = 0.004, 0.002
    km, ke = MOTOR["gear_ratio"] * MOTOR["torque_constant"] / MOTOR["resistance"], MOTOR["gear_ratio"] * MOTOR["back_emf"]
    m = _model(tmp_path_factory, "ej0m", 0, [{**ELASTIC, "joint_damping": c, "viscous_friction": b, **MOTOR}])
    assert m.input_names == ("voltage",)
    lin = m.linearize()
    assert np.allclose(lin.A, two_mass_state_matrix(J_R, J_LINK, c, b + km * ke, K_J), rtol=1e-12, atol=1e-12)
    assert np.allclose(lin.B[:, 0], [0.0, km / J_R, 0.0, 0.0], rtol=1e-12, atol=1e-14)


def _fe_frequencies_hz(n: int, n_el: int = 48) -> np.ndarray:
    """The FE beam on its hub (Y_0' = theta the first dof) with the rotor as one more dof joined by k."""
    M, K = fe_model(n_el=n_el)
    size = M.shape[0] + 1
    Me, Ke = np.zeros((size, size)), np.zeros((size, size))
    Me[:-1, :-1], Ke[:-1, :-1] = M, K
    Me[-1, -1] = J_R
    for i, j, s in ((0, 0, 1.0), (-1, -1, 1.0), (0, -1, -1.0), (-1, 0, -1.0)):
        Ke[i, j] += s * K_J
    w2 = np.sort(sl.eigh(Ke, Me, eigvals_only=True))
    w2 = np.delete(w2, np.argmin(abs(w2)))     # the rigid rotation
    return np.sqrt(w2[:n]) / (2 * np.pi)


def test_flexible_link_frequencies_against_the_fe_model_with_rotor_and_spring(tmp_path_factory):
    fe = _fe_frequencies_hz(3)
    assert np.allclose(fe, _fe_frequencies_hz(3, 96), rtol=1e-7)   # converged
    m = _model(tmp_path_factory, "ej6", 6, [ELASTIC])
    assumed = np.array(m.natural_frequencies_hz[:3])
    # the linearisation's own eigenvalues agree with the printed frequencies
    eig = np.sort(np.abs(np.linalg.eigvals(m.linearize().A).imag))[::2][1:4] / (2 * np.pi)
    assert np.allclose(eig, assumed, rtol=1e-10)
    assert np.allclose(assumed, fe, rtol=2e-4), (assumed, fe)
    assert np.all(assumed >= fe * (1 - 1e-9))    # Rayleigh-Ritz: from above


def test_energy_balance_with_spring_damper_friction_and_motor(tmp_path_factory):
    c, b, tc, eps = 0.004, 0.002, 0.01, 0.05
    km, ke = MOTOR["gear_ratio"] * MOTOR["torque_constant"] / MOTOR["resistance"], MOTOR["gear_ratio"] * MOTOR["back_emf"]
    kv = 2e-3
    m = _model(tmp_path_factory, "ej2", 2, [{**ELASTIC, "joint_damping": c, "viscous_friction": b,
                                             "coulomb_friction": tc, "coulomb_smoothing": eps, "kelvin_voigt": kv,
                                             **MOTOR}])
    mod = m.module

    K = mod.stiffness()
    t, v, q, qd = driven_run(m.f, m.n_states)
    th_m, th, dm, dth, dd, d = q[0], q[1], qd[0], qd[1], qd[2:], q[2:]
    Km = K[2:, 2:]  # the beam's modal stiffness
    energy = (0.5 * np.einsum("ik,ijk,jk->k", qd, mod.mass_matrix(q), qd) + 0.5 * K_J * (th_m - th) ** 2
              + 0.5 * np.einsum("ik,ij,jk->k", d, Km, d))
    power = (v * km * dm - (b + km * ke) * dm**2 - tc * dm * np.tanh(dm / eps) - c * (dm - dth) ** 2
             - kv * np.einsum("ik,ij,jk->k", dd, Km, dd))
    work = cumulative_work(t, power)
    scale = np.trapezoid(np.abs(v * km * dm), t)
    assert scale > 1e-3
    assert np.max(np.abs(energy - energy[0] - work)) < 1e-7 * scale


def test_sdc_exact_tracking_invariant_and_c_agrees(tmp_path_factory):
    drives = [{**ELASTIC, "joint_damping": 0.004, "coulomb_friction": 0.01, **MOTOR}]
    mn = _model(tmp_path_factory, "ej2s", 2, drives)
    mc = _model(tmp_path_factory, "ej2s", 2, drives, backend="c")
    rng = np.random.default_rng(2)
    shift = np.zeros(mn.n_states)
    shift[[0, 2]] = 0.8     # theta_m and theta together
    for _ in range(5):
        x = rng.uniform(-1, 1, mn.n_states) * np.array([2.0, 3.0, 2.0, 3.0, 0.01, 0.5, 0.01, 0.5])
        u = rng.uniform(-5, 5, 1)
        assert np.allclose(mn.f(x, u), mc.f(x, u), rtol=1e-11, atol=1e-11)
        for alpha in (0.0, 0.5, 1.0):
            A, B = mn.sdc(x, alpha)
            assert np.allclose(A @ x + B @ u, mn.f(x, u), rtol=1e-10, atol=1e-10)
            assert np.allclose(A @ shift, 0.0, atol=1e-10)
            Ac, Bc = mc.sdc(x, alpha)
            assert np.allclose(Ac, A, rtol=1e-10, atol=1e-10) and np.allclose(Bc, B, rtol=1e-10, atol=1e-12)
    x_eq, u_eq = mn.equilibrium(0.6)
    assert np.allclose(x_eq[[0, 2]], 0.6) and np.allclose(mn.f(x_eq, u_eq), 0.0, atol=1e-13)
    # the encoder on the motor side: the filter measures theta_m
    assert measured_indices(mn.layout, "kf-hub") == (0,)


def test_a_chain_with_one_elastic_joint_orders_the_driven_coordinates_first(tmp_path_factory):
    m = _model(tmp_path_factory, "ejc", 0, [{}, ELASTIC])
    assert m.state_names == ("theta1", "theta1_dot", "theta_m2", "theta_m2_dot", "theta2", "theta2_dot")
    assert m.layout.joint_states == (0, 4) and m.layout.rotor_states == (2,) and m.layout.encoder_states == (0, 2)
    # no input: energy is conserved along a large motion (the rotor turning with link 1, its carrier)
    x0 = np.array([0.0, 2.0, 0.3, -1.0, 0.0, 0.5])
    sol = solve_ivp(lambda t, x: m.f(x, [0.0, 0.0]), (0.0, 0.5), x0, method="DOP853", rtol=1e-12, atol=1e-14)
    e = [float(np.ravel(m.module.energy(x))[0]) for x in sol.y.T]
    assert np.ptp(e) < 1e-9 * abs(e[0])
    # the rotor's kinetic energy 1/2 J_r (theta1' + theta_m2')^2 by hand: M's rotor entries
    M = m.module.mass_matrix(np.zeros(3))
    assert M[1, 1] == pytest.approx(J_R, rel=1e-14) and M[0, 1] == pytest.approx(J_R, rel=1e-14)
    assert M[1, 2] == 0.0


def test_the_sdre_loop_tracks_with_the_spring(tmp_path_factory, tmp_path):
    _model(tmp_path_factory, "ej1", 1, [{**ELASTIC, "joint_damping": 0.004}])
    for backend, case in (("numpy", "sdre"), ("c", "kf-hub")):
        out = tmp_path / backend
        res = CliRunner().invoke(main, ["simulate", "--model", str(_CACHE["ej1"]), "--backend", backend,
                                        "--case", case, "--duration", "4", "--no-figures", "--out", str(out)])
        assert res.exit_code == 0, res.output
        rows = np.genfromtxt(out / f"{case}.csv", delimiter=",", names=True)
        assert abs(rows["theta"][-1] - 1.57) < 0.05 and abs(rows["theta_m"][-1] - 1.57) < 0.05


BAD = {
    "rotor without stiffness": ("[joint]\nrotor_inertia = 1e-3\n", "joint.rotor_inertia"),
    "damping without stiffness": ("[joint]\ndamping = 1e-3\n", "joint.damping"),
    "stiffness without rotor": ("[joint]\nstiffness = 2.0\n", "joint.rotor_inertia"),
    "zero stiffness": ("[joint]\nstiffness = 0.0\nrotor_inertia = 1e-3\n", "joint.stiffness"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_elastic_joint_keys_exit_2_naming_the_key(tmp_path, case):
    text, key = BAD[case]
    path = tmp_path / "bad.toml"
    path.write_text(TABLE1_BEAM + text)
    res = CliRunner().invoke(main, ["derive", "--params", str(path), "--modes", "0", "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and key in res.output and "Traceback" not in res.output, res.output


def test_fe_reference_is_the_hub_beam_without_the_spring():
    """The extension's base: without the rotor the FE model reproduces the classical hub-beam frequencies
    (first one 13.39 Hz for Table 1, docs/guide/modes.md)."""
    M, K = fe_model(n_el=48)
    w2 = np.sort(sl.eigh(K, M, eigvals_only=True))
    assert np.sqrt(w2[1]) / (2 * np.pi) == pytest.approx(13.3909, abs=2e-4)
    assert EI > 0


def test_both_fmus_of_an_elastic_joint_validate(tmp_path_factory, tmp_path):
    pytest.importorskip("fmpy", reason="fmpy is not installed")
    import zipfile
    from xml.etree import ElementTree as ET

    from fmpy import simulate_fmu
    from fmpy.validation import validate_fmu

    from flmgen.export.fmu import export_fmu
    m = _model(tmp_path_factory, "ej1", 1, [{**ELASTIC, "joint_damping": 0.004}])
    plant = export_fmu(_CACHE["ej1"], tmp_path / "plant")
    loop = export_fmu(_CACHE["ej1"], tmp_path / "loop", controller=True)
    for fmu in (plant, loop):
        assert validate_fmu(str(fmu)) == []
    with zipfile.ZipFile(plant) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    outputs = {v.get("name") for v in root.iter("ScalarVariable") if v.get("causality") == "output"}
    assert {"theta_m", "theta", "delta1"} <= outputs
    # the closed loop reaches the reference with the rotor (x_ref has both angles)
    res = simulate_fmu(str(loop), stop_time=4.0, output=["theta", "theta_m"])
    assert abs(res["theta"][-1] - res["theta_m"][-1]) < 0.05 and res["theta"][-1] > 0.5
    assert m.n_states == 6
