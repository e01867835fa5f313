"""The joints' drive: viscous and Coulomb friction and a DC motor driven by its armature voltage, against
results worked out here by hand (a rigid link's eigenvalue -b/J, the first-order speed response of a DC
motor, the energy balance with friction, damping and the motor), the SDC identity on both branches of
tanhc, NumPy against C, the FMU's inputs, and bad keys (exit 2 naming the key)."""

from __future__ import annotations

import dataclasses
import zipfile
from xml.etree import ElementTree as ET

import numpy as np
import pytest
from arms import TABLE1_BEAM
from click.testing import CliRunner
from derive_cache import derived_folder
from physics_refs import cumulative_work, driven_run
from scipy.integrate import solve_ivp

from flmgen.cli.main import main
from flmgen.derive.spec.arm import ArmSpec
from flmgen.derive.spec.parse import load_arm
from flmgen.model.loader import load_model

pytestmark = pytest.mark.numerics

#: Table 1's link (SI)
RHO_A = 2710.0 * 0.0032 * 0.019
L = 0.9
J_HUB = 5.8598e-4
J_RIGID = J_HUB + RHO_A * L**3 / 3   # the rigid link about its joint (kg m^2)
MOTOR = {"torque_constant": 0.05, "back_emf": 0.06, "resistance": 2.0, "gear_ratio": 5.0}

_CACHE: dict = {}


def _arm(n_links: int = 1, drives=None) -> ArmSpec:
    """Table 1's link *n_links* times, link i with the drive fields drives[i] (a dict)."""
    base = load_arm().links[0]
    links = tuple(dataclasses.replace(base, **(drives or [{}] * n_links)[i]) for i in range(n_links))
    return ArmSpec(links)


def _model(tmp_path_factory, key: str, n_modes: int, drives, n_links: int = 1, backend: str = "numpy"):
    if key not in _CACHE:
        _CACHE[key] = derived_folder(n_modes, _arm(n_links, drives), name=key)
    return load_model(_CACHE[key], backend)


def test_viscous_friction_gives_the_rigid_link_eigenvalue_minus_b_over_j(tmp_path_factory):
    b = 0.02
    m = _model(tmp_path_factory, "visc0", 0, [{"viscous_friction": b}])
    eig = np.sort(np.linalg.eigvals(m.linearize().A).real)
    assert eig[0] == pytest.approx(-b / J_RIGID, rel=1e-12) and abs(eig[1]) < 1e-14
    assert m.input_names == ("tau",)


def test_dc_motor_speed_is_first_order_with_the_hand_time_constant(tmp_path_factory):
    b, volts = 0.003, 3.0
    kt, kb, r, n = (MOTOR[k] for k in ("torque_constant", "back_emf", "resistance", "gear_ratio"))
    m = _model(tmp_path_factory, "motor0", 0, [{"viscous_friction": b, **MOTOR}])
    assert m.input_names == ("voltage",) and m.layout.input_units == ("V",)
    tau = J_RIGID * r / (r * b + n**2 * kt * kb)
    w_end = n * kt * volts / (r * b + n**2 * kt * kb)
    times = np.array([0.3, 1.0, 3.0, 8.0]) * tau
    sol = solve_ivp(lambda t, x: m.f(x, volts), (0.0, times[-1]), np.zeros(2), method="DOP853", rtol=1e-12,
                    atol=1e-14, t_eval=times)
    assert np.allclose(sol.y[1], w_end * (1 - np.exp(-times / tau)), rtol=1e-9, atol=0)
    assert np.allclose(sol.y[0], w_end * (times - tau * (1 - np.exp(-times / tau))), rtol=1e-9, atol=0)


def test_coulomb_friction_is_the_smoothed_torque_and_its_sdc_column_exact(tmp_path_factory):
    tc, eps = 0.05, 0.01
    m = _model(tmp_path_factory, "coul0", 0, [{"coulomb_friction": tc, "coulomb_smoothing": eps}])
    for w in (1e-9, 3e-7, 2e-3, 0.3, -5.0):   # both branches of tanhc (series below |w/eps| < 1e-4)
        x = np.array([0.4, w])
        assert m.f(x, 0.0)[1] == pytest.approx(-tc * np.tanh(w / eps) / J_RIGID, rel=1e-13)
        for alpha in (0.0, 1.0):
            A, B = m.sdc(x, alpha)
            assert np.allclose(A @ x + B @ [0.7], m.f(x, 0.7), rtol=1e-13, atol=1e-300)
    A = m.linearize().A
    assert A[1, 1] == pytest.approx(-tc / (eps * J_RIGID), rel=1e-12)


ALL = {"viscous_friction": 0.004, "coulomb_friction": 0.01, "coulomb_smoothing": 0.05, "kelvin_voigt": 2e-3, **MOTOR}


def test_energy_balance_with_friction_damping_and_motor(tmp_path_factory):
    """dE/dt = V KM theta' - (b + KM KE) theta'^2 - tc theta' tanh(theta'/eps) - c delta'^T K delta', integrated."""
    m = _model(tmp_path_factory, "all2", 2, [ALL])
    mod = m.module
    kt, kb, r, n = (MOTOR[k] for k in ("torque_constant", "back_emf", "resistance", "gear_ratio"))
    km, ke = n * kt / r, n * kb
    b, tc, eps, c = ALL["viscous_friction"], ALL["coulomb_friction"], ALL["coulomb_smoothing"], ALL["kelvin_voigt"]

    K = mod.stiffness()
    t, v, q, qd = driven_run(m.f, m.n_states)
    M = mod.mass_matrix(q)
    energy = 0.5 * np.einsum("ik,ijk,jk->k", qd, M, qd) + 0.5 * np.einsum("ik,ij,jk->k", q, K, q)
    w, dd = qd[0], qd[1:]
    power = (v * km * w - (b + km * ke) * w**2 - tc * w * np.tanh(w / eps)
             - c * np.einsum("ik,ij,jk->k", dd, K[1:, 1:], dd))
    work = cumulative_work(t, power)
    scale = np.trapezoid(np.abs(v * km * w), t)
    assert scale > 1e-3
    assert np.max(np.abs(energy - energy[0] - work)) < 1e-7 * scale


def test_c_agrees_with_numpy_and_the_sdc_is_exact_with_every_drive_term(tmp_path_factory):
    mn = _model(tmp_path_factory, "all2", 2, [ALL])
    mc = _model(tmp_path_factory, "all2", 2, [ALL], backend="c")
    rng = np.random.default_rng(4)
    for k in range(6):
        x = rng.uniform(-1, 1, mn.n_states) * np.array([2.0, 3.0, 0.01, 0.5, 0.01, 0.5])
        if k == 0:
            x[1] = 1e-8   # the tanhc series branch
        u = rng.uniform(-5, 5, 1)
        assert np.allclose(mn.f(x, u), mc.f(x, u), rtol=1e-11, atol=1e-12)
        for alpha in (0.0, 0.4, 1.0):
            for mm in (mn, mc):
                A, B = mm.sdc(x, alpha)
                assert np.allclose(A @ x + B @ u, mn.f(x, u), rtol=1e-10, atol=1e-10)
        for a, b in zip(mn.jacobian(x, u), mc.jacobian(x, u)):
            assert np.allclose(a, b, rtol=1e-10, atol=1e-10)
        # the Jacobian against central differences of f
        h = 1e-6
        fd = np.column_stack([(mn.f(x + h * e, u) - mn.f(x - h * e, u)) / (2 * h) for e in np.eye(mn.n_states)])
        assert np.allclose(mn.jacobian(x, u)[0], fd, rtol=1e-5, atol=1e-5)


def test_a_chain_names_each_joint_by_its_drive_and_scales_the_motor_input(tmp_path_factory):
    m = _model(tmp_path_factory, "chain0", 0, [{}, dict(MOTOR)], n_links=2)
    assert m.input_names == ("tau1", "voltage2") and m.layout.input_units == ("N m", "V")
    x = np.zeros(4)
    km = MOTOR["gear_ratio"] * MOTOR["torque_constant"] / MOTOR["resistance"]
    qdd = m.f(x, [0.3, 2.0])[1::2]
    M = m.module.mass_matrix(np.zeros(2))
    assert np.allclose(M @ qdd, [0.3, km * 2.0], rtol=1e-13, atol=0)
    # the back-emf brakes joint 2: at rest with a rate on joint 2 alone the joint-2 row carries -KM KE w
    x[3] = 1.5
    r = M @ m.f(x, [0.0, 0.0])[1::2] + m.module.coriolis_vector(x)
    ke = MOTOR["gear_ratio"] * MOTOR["back_emf"]
    assert r[1] == pytest.approx(-km * ke * 1.5, rel=1e-12)


def test_fmu_inputs_are_the_armature_voltages(tmp_path_factory, tmp_path):
    pytest.importorskip("fmpy", reason="fmpy is not installed")
    from fmpy.validation import validate_fmu

    from flmgen.export.fmu import export_fmu
    _model(tmp_path_factory, "motor0", 0, [{"viscous_friction": 0.003, **MOTOR}])
    fmu = export_fmu(_CACHE["motor0"], tmp_path)
    assert validate_fmu(str(fmu)) == []
    with zipfile.ZipFile(fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    inputs = [v for v in root.iter("ScalarVariable") if v.get("causality") == "input"]
    assert [v.get("name") for v in inputs] == ["voltage"]
    assert inputs[0].find("Real").get("unit") == "V"


BAD = {
    "motor without resistance": ("[motor]\ntorque_constant = 0.05\nback_emf = 0.05\n", [], "motor.resistance"),
    "gear ratio alone": ("[motor]\ngear_ratio = 3.0\n", [], "motor.torque_constant"),
    "smoothing alone": ("[joint]\ncoulomb_smoothing = 0.01\n", [], "joint.coulomb_smoothing"),
    "negative friction": ("[joint]\nviscous_friction = -1.0\n", [], "joint.viscous_friction"),
    "zero resistance": ("[motor]\ntorque_constant = 0.05\nback_emf = 0.05\nresistance = 0.0\n", [],
                        "motor.resistance"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_drive_keys_exit_2_naming_the_key(tmp_path, case):
    text, extra, key = BAD[case]
    path = tmp_path / "bad.toml"
    path.write_text(TABLE1_BEAM + text)
    res = CliRunner().invoke(main, ["derive", "--params", str(path), "--modes", "0", "--out", str(tmp_path / "o"),
                                    *extra])
    assert res.exit_code == 2, res.output
    assert key in res.output and "Traceback" not in res.output
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_link_form_names_the_key_in_its_link(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(TABLE1_BEAM.replace("[beam]", "[[link]]").replace("[hub]\ninertia", "hub_inertia")
                    + "[[link]]\n" + TABLE1_BEAM.split("\n", 1)[1].replace("[hub]\ninertia", "hub_inertia")
                    + "motor_torque_constant = 0.05\n")
    res = CliRunner().invoke(main, ["derive", "--params", str(path), "--modes", "0", "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "link[2].motor_back_emf" in res.output, res.output


def test_a_motor_holds_a_vertical_link_with_the_hand_voltage(tmp_path_factory):
    """Rigid link in a vertical plane: the holding torque g rho A L^2/2 sin(theta) needs the voltage
    torque / (n K_t / R) (the back-emf vanishes at rest); NumPy and C agree."""
    g, theta = 9.81, 0.7
    km = MOTOR["gear_ratio"] * MOTOR["torque_constant"] / MOTOR["resistance"]
    key = "vmotor0"
    if key not in _CACHE:
        arm = dataclasses.replace(_arm(1, [{"viscous_friction": 0.01, "coulomb_friction": 0.02, **MOTOR}]), gravity=g)
        _CACHE[key] = derived_folder(0, arm, name=key)
    for backend in ("numpy", "c"):
        m = load_model(_CACHE[key], backend)
        x_eq, u_eq = m.equilibrium(theta)
        assert float(np.ravel(u_eq)[0]) == pytest.approx(g * RHO_A * L**2 / 2 * np.sin(theta) / km, rel=1e-12)
        assert np.allclose(m.f(x_eq, u_eq), 0.0, atol=1e-12)


def test_the_sdre_loop_drives_a_motor_by_its_voltage(tmp_path_factory, tmp_path):
    _model(tmp_path_factory, "motor1", 1, [{"viscous_friction": 0.003, **MOTOR}])
    for backend in ("numpy", "c"):
        out = tmp_path / backend
        res = CliRunner().invoke(main, ["simulate", "--model", str(_CACHE["motor1"]), "--backend", backend,
                                        "--case", "sdre", "--duration", "1.5", "--no-figures", "--out", str(out)])
        assert res.exit_code == 0, res.output
        rows = np.genfromtxt(out / "sdre.csv", delimiter=",", names=True)
        # the default 1.57 rad step: the voltage starts positive, the angle climbs towards it, no overshoot
        assert rows["u"][0] > 0 and 0.5 * 1.57 < rows["theta"][-1] < 1.57 * 1.02
        assert np.all(np.diff(rows["theta"]) > -1e-9)
