"""The joint drive together with the geometry: an elastic, motor-driven joint 1 on an arm with hub radii, a
locked joint 2 and an offset payload, and the refusal of a drive on a locked joint.

Held to the two-mass spring system by hand: with rigid links and joint 2 locked the arm is one rigid body
about joint 1, its inertia J_arm integrated here from the geometry (the beams from their hub radii, link 2
at the locked angle, the joint mass, the payload's offset centre of mass), the rotor J_r coupled to it by
the spring k and the damper c, the motor's gain and back-emf and the viscous friction on the rotor."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from click.testing import CliRunner
from derive_cache import derived_folder
from physics_refs import RHO_A, TABLE1, two_mass_state_matrix

from flmgen.cli.main import main
from flmgen.derive.api import derive_model
from flmgen.derive.spec.arm import ArmSpec
from flmgen.derive.spec.parse import load_arm
from flmgen.model.loader import load_model

pytestmark = pytest.mark.numerics

K_J, C_J, J_R, B_V = 2.0, 0.004, 2e-3, 0.002         # spring, damper, rotor, viscous friction (SI)
MOTOR = {"torque_constant": 0.05, "back_emf": 0.06, "resistance": 2.0, "gear_ratio": 5.0}
R1, R2, PHI, MH2 = 0.03, 0.02, 0.6, 0.05             # hub radii (m), locked angle (rad), joint mass (kg)
MP, JP, OFFSET = 0.1, 1e-4, (0.02, -0.01)             # payload mass, inertia about its centre, offset (m)


def _arm_inertia() -> float:
    """J_arm about joint 1 (kg m^2): hub 1, beam 1 from R1 to R1 + L, hub 2 and the joint mass at P2, beam 2
    at the angle PHI from R2, the payload at P3 + Rot(PHI) OFFSET with its own inertia."""
    L, jh = TABLE1["length"], TABLE1["hub_inertia"]
    s = np.linspace(0.0, L, 20001)
    p2 = np.array([R1 + L, 0.0])
    e, n = np.array([np.cos(PHI), np.sin(PHI)]), np.array([-np.sin(PHI), np.cos(PHI)])
    beam1 = RHO_A * ((R1 + L) ** 3 - R1**3) / 3
    pts = p2[None, :] + (R2 + s)[:, None] * e[None, :]
    beam2 = RHO_A * np.trapezoid(np.sum(pts**2, axis=1), s)
    payload = p2 + (R2 + L) * e + OFFSET[0] * e + OFFSET[1] * n
    return jh + beam1 + jh + MH2 * p2 @ p2 + beam2 + MP * payload @ payload + JP


@pytest.fixture(scope="module")
def geometry_drive(tmp_path_factory):
    base = load_arm().links[0]
    first = dataclasses.replace(base, hub_radius=R1, joint_stiffness=K_J, joint_damping=C_J, rotor_inertia=J_R,
                                viscous_friction=B_V, **MOTOR)
    second = dataclasses.replace(base, hub_radius=R2, joint_mass=MH2, locked=True, angle=PHI)
    spec = ArmSpec((first, second), payload_mass=MP, payload_inertia=JP, payload_offset=OFFSET)
    return derived_folder(0, spec, name="drivegeo")


def test_the_locked_arm_with_an_elastic_joint_has_the_rotor_and_one_input(geometry_drive):
    m = load_model(geometry_drive, "numpy")
    assert m.state_names == ("theta_m1", "theta_m1_dot", "theta1", "theta1_dot")
    assert m.input_names == ("voltage1",) and m.layout.input_units == ("V",)
    lay = m.layout
    assert lay.joint_states == (2,) and lay.rotor_states == (0,) and lay.encoder_states == (0,)
    assert lay.locked_angles == (None, PHI) and lay.hub_radii == (R1, R2)
    assert np.allclose(lay.joint_angles(np.array([0.1, 0.0, 0.3, 0.0])), [0.3, PHI])


@pytest.mark.parametrize("backend", ["numpy", "c"])
def test_the_rigid_limit_is_the_two_mass_system_with_the_arm_inertia(geometry_drive, backend):
    """[[J_r, 0], [0, J_arm]] s^2 + [[c + b + KM KE, -c], [-c, c]] s + k [[1, -1], [-1, 1]], input KM on the
    rotor; the one natural frequency sqrt(k (1/J_r + 1/J_arm))."""
    m = load_model(geometry_drive, backend)
    j_arm = _arm_inertia()
    km = MOTOR["gear_ratio"] * MOTOR["torque_constant"] / MOTOR["resistance"]
    ke = MOTOR["gear_ratio"] * MOTOR["back_emf"]
    lin = m.linearize()
    # the trapezoid rule on 20000 intervals: J_arm to ~1e-10
    assert np.allclose(lin.A, two_mass_state_matrix(J_R, j_arm, C_J, B_V + km * ke, K_J), rtol=1e-8, atol=1e-10)
    assert np.allclose(lin.B[:, 0], [0.0, km / J_R, 0.0, 0.0], rtol=1e-12, atol=1e-14)
    w = np.sqrt(K_J * (1 / J_R + 1 / j_arm))
    assert np.allclose(m.natural_frequencies_hz, [w / (2 * np.pi)], rtol=1e-8)


@pytest.mark.parametrize("keys", [
    "joint_stiffness = 2.0\nrotor_inertia = 2e-3\n",
    "viscous_friction = 0.01\n",
    "motor_torque_constant = 0.05\nmotor_back_emf = 0.06\nmotor_resistance = 2.0\n",
])
def test_a_drive_on_a_locked_joint_is_refused_naming_the_keys(tmp_path, keys):
    link = "".join(f"{k} = {v!r}\n" for k, v in TABLE1.items())
    text = f"[[link]]\n{link}\n[[link]]\n{link}locked = true\nangle = 0.3\n{keys}"
    path = tmp_path / "arm.toml"
    path.write_text(text)
    res = CliRunner().invoke(main, ["derive", "--params", str(path), "--modes", "0", "--out", str(tmp_path / "o")])
    assert res.exit_code == 2, res.output
    first = keys.split(" = ")[0]
    assert f"link[2].{first}" in res.output and "link[2].locked" in res.output and "Traceback" not in res.output
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_a_flexible_locked_arm_with_an_elastic_joint_turns_as_a_whole(tmp_path_factory):
    """One mode per link: the derivation proves its SDC numerators (joint-angle columns cancelling the
    rotor's); theta1 and theta_m1 shifted together leave f and the SDC unchanged, and C agrees with NumPy."""
    base = load_arm().links[0]
    first = dataclasses.replace(base, hub_radius=R1, joint_stiffness=K_J, rotor_inertia=J_R, **MOTOR)
    second = dataclasses.replace(base, hub_radius=R2, locked=True, angle=PHI)
    spec = ArmSpec((first, second), payload_mass=MP, payload_offset=OFFSET)
    folder = derive_model(n_modes=1, params=spec, name="drivegeo1",
                          out_dir=tmp_path_factory.mktemp("drivegeo1")).folder
    m, mc = load_model(folder, "numpy"), load_model(folder, "c")
    assert m.state_names == ("theta_m1", "theta_m1_dot", "theta1", "theta1_dot", "delta1_1", "delta1_1_dot",
                             "delta2_1", "delta2_1_dot")
    assert not m.theta_enters_dynamics()
    x = np.array([0.4, 0.3, 0.2, -0.5, 0.01, 0.2, -0.008, 0.1])
    assert np.allclose(mc.f(x, [1.5]), m.f(x, [1.5]), rtol=1e-10, atol=1e-12)
