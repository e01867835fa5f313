"""Prescribed motion of an arm with elastic joints: the motion drives the rotor angle theta_m (where the
motor acts), the link angle and the modes follow through the joint's spring. References written here: the
rigid link on a spring driven at constant rotor acceleration, solved by hand, and the work of the rotor
torque against the change of energy plus the dissipation of the joint damper and the viscous friction."""

from __future__ import annotations

import math

import numpy as np
import pytest
from arms import TABLE1_BEAM, TABLE1_LINK
from click.testing import CliRunner
from scipy.integrate import simpson

from flmgen.model.loader import load_model
from flmgen.sim.motion import parse_motion
from flmgen.sim.prescribed import prescribed

#: Table 1's link: rho A (kg/m), L (m), hub inertia (kg m^2); the rigid link's inertia about the joint
RHO_A, L, J_HUB = 2710.0 * 0.0032 * 0.019, 0.9, 5.8598e-4
J_LINK = J_HUB + RHO_A * L**3 / 3
K_J, J_R = 2.0, 1e-3     # the joint's stiffness (N m/rad) and the rotor's inertia (kg m^2)
SPRING = TABLE1_BEAM + f"[joint]\nstiffness = {K_J!r}\nrotor_inertia = {J_R!r}\n"


class _Ramp:
    """theta_m = a t^2 / 2: constant rotor acceleration a from rest."""

    def __init__(self, a: float):
        self.a = a

    def __call__(self, t):
        return np.array([self.a * t * t / 2]), np.array([self.a * t]), np.array([self.a])


@pytest.mark.numerics
def test_rigid_link_on_a_spring_follows_the_rotor_as_solved_by_hand(derived):
    """J theta'' = k (theta_m - theta), theta_m = a t^2/2, from rest: theta = a t^2/2 - (a/w^2)(1 - cos w t)
    with w^2 = k/J; the rotor torque J_r a + k (theta_m - theta) = J_r a + J a (1 - cos w t)."""
    model = load_model(derived("spring0", SPRING, 0))
    assert model.state_names == ("theta_m", "theta_m_dot", "theta", "theta_dot")
    a, w = 1.5, math.sqrt(K_J / J_LINK)
    run = prescribed(model, _Ramp(a), 2.0, 1e-3, rtol=1e-11, atol=1e-13)
    t = run.t
    theta = a * t * t / 2 - a / w**2 * (1 - np.cos(w * t))
    rate = a * t - a / w * np.sin(w * t)
    np.testing.assert_allclose(run.x[:, 0], a * t * t / 2, rtol=0, atol=1e-15)   # the motion's
    np.testing.assert_allclose(run.x[:, 2], theta, rtol=0, atol=1e-8 * np.abs(theta).max())
    np.testing.assert_allclose(run.x[:, 3], rate, rtol=0, atol=1e-8 * np.abs(rate).max())
    torque = J_R * a + J_LINK * a * (1 - np.cos(w * t))
    np.testing.assert_allclose(run.torque[:, 0], torque, rtol=0, atol=1e-8 * np.abs(torque).max())
    assert np.ptp(run.x[:, 2] - run.x[:, 0]) > 0.05   # the spring winds up: the link lags the rotor


@pytest.mark.numerics
def test_work_of_the_rotor_torque_is_the_energy_change_plus_the_dissipation(derived):
    """A flexible link (2 modes) behind a damped elastic joint with viscous friction on the rotor: the work
    of the torque on theta_m equals the change of energy plus int c (theta_m' - theta')^2 + b theta_m'^2."""
    c, b = 0.01, 0.004
    model = load_model(derived("spring2", SPRING + f"damping = {c!r}\nviscous_friction = {b!r}\n", 2))
    run = prescribed(model, parse_motion("step:angle=0.8,rise=0.4", 1), 1.2, 5e-4, rtol=1e-11, atol=1e-13)
    wm, wl = run.x[:, 1], run.x[:, 3]
    power = run.torque[:, 0] * wm
    dissipated = c * (wm - wl) ** 2 + b * wm**2
    energy = np.asarray(model.energy(run.x.T), dtype=float)
    scale = simpson(np.abs(power), x=run.t)
    assert simpson(dissipated, x=run.t) > 1e-2 * scale and np.abs(run.x[:, 4]).max() > 1e-5   # both matter
    assert abs(simpson(power - dissipated, x=run.t) - (energy[-1] - energy[0])) < 1e-6 * scale


@pytest.mark.numerics
def test_on_a_chain_the_rotor_and_the_other_joint_are_driven_and_the_work_is_the_energy(derived):
    """Two links, joint 1 elastic: the motion drives theta_m1 and theta2; theta1 and the modes follow, and the
    work of both torques on their driven rates equals the change of energy (no dissipation)."""
    chain = TABLE1_LINK + f"joint_stiffness = {K_J!r}\nrotor_inertia = {J_R!r}\n" + TABLE1_LINK
    model = load_model(derived("spring_chain", chain, 1))
    lay = model.layout
    assert [model.state_names[i] for i in lay.encoder_states] == ["theta_m1", "theta2"]
    run = prescribed(model, parse_motion("step:angle=0.6/-0.4,rise=0.5", 2), 0.8, 5e-4, rtol=1e-11, atol=1e-13)
    driven = run.x[:, [i + 1 for i in lay.encoder_states]]
    np.testing.assert_allclose(run.x[-1, list(lay.encoder_states)], [0.6, -0.4], rtol=0, atol=1e-12)
    power = np.sum(run.torque * driven, axis=1)
    energy = np.asarray(model.energy(run.x.T), dtype=float)
    scale = simpson(np.abs(power), x=run.t)
    assert np.abs(run.x[:, 4] - run.x[:, 0]).max() > 1e-3   # theta1 lags its rotor
    assert abs(simpson(power, x=run.t) - (energy[-1] - energy[0])) < 1e-6 * scale


def test_a_motor_driven_link_records_the_voltage_worked_out_by_hand(derived, tmp_path):
    """Rigid link, viscous friction b, DC motor, a prescribed step: by hand the armature voltage is
    V = (J theta'' + b theta') R / (n K_t) + n K_b theta' (the back-emf on top), the torque the voltage's
    n K_t V / R; the CSV's input column holds V."""
    b, kt, kb, r, n = 0.003, 0.05, 0.06, 2.0, 5.0
    text = TABLE1_BEAM + (f"[joint]\nviscous_friction = {b!r}\n[motor]\ntorque_constant = {kt!r}\n"
                          f"back_emf = {kb!r}\nresistance = {r!r}\ngear_ratio = {n!r}\n")
    model = load_model(derived("motor_p", text, 0))
    run = prescribed(model, parse_motion("step:angle=0.8,rise=0.5", 1), 0.6, 1e-3)
    w, a = run.x[:, 1], run.qdd[:, 0]
    volts = (J_LINK * a + b * w) * r / (n * kt) + n * kb * w
    np.testing.assert_allclose(run.u[:, 0], volts, rtol=0, atol=1e-12 * np.abs(volts).max())
    np.testing.assert_allclose(run.torque[:, 0], n * kt / r * volts, rtol=0, atol=1e-12 * np.abs(volts).max())
    from flmgen.sim.prescribed_out import run_table

    header, rows = run_table(run)
    assert header[-1] == "voltage" and np.array_equal(rows[:, -1], run.u[:, 0])


def test_simulate_motion_on_an_elastic_joint_writes_the_rotor_torque(derived, tmp_path):
    from flmgen.cli.main import main

    folder = derived("spring0", SPRING, 0)
    out = tmp_path / "run"
    res = CliRunner().invoke(main, ["simulate", "--model", str(folder), "--motion", "step:angle=0.5,rise=0.5",
                                    "--duration", "1", "--out", str(out), "--no-figures", "-q"])
    assert res.exit_code == 0, res.output
    header = (out / "prescribed.csv").read_text().splitlines()[0].split(",")
    assert header == ["t", "theta_m", "theta_m_dot", "theta", "theta_dot", "tau"]
    rows = np.loadtxt(out / "prescribed.csv", delimiter=",", skiprows=1)
    assert rows[-1, 1] == pytest.approx(0.5, abs=1e-12) and abs(rows[-1, 3] - 0.5) > 1e-4   # the link swings on
