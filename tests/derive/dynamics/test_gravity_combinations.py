"""Gravity with an elastic joint, an offset payload and a locked joint, against results set up here.

References written in this file (no code shared with derive/): the rigid link on an elastic joint hanging
under gravity is a rotor J_r joined by the spring k to a pendulum (J_l, m g l_c), whose linearisation about
theta_e is M = diag(J_r, J_l), K = [[k, -k], [-k, k + m g l_c cos theta_e]], and whose equilibrium puts the
rotor at theta_e + m g l_c sin(theta_e)/k; the rigid link with a point payload offset [a, b] in the tip
frame is a compound pendulum (its potential V = -g (m_l L/2 cos theta + m_p ((L + a) cos theta - b sin
theta)) differentiated by hand); a locked elbow is one rigid body of the combined inertia about joint 1.
Flexible arms: energy conservation of a free swing, the equilibrium at rest (f = 0) and the exact
factorisation about it at random states, NumPy against C, the embedded C step against the Python
SDRE law, and closed-loop runs reaching the reference with the rotor at theta + tau/k.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from click.testing import CliRunner
from derive_cache import derived_folder
from physics_refs import RHO_A, TABLE1
from scipy.integrate import solve_ivp

from flmgen.cli.main import main
from flmgen.control.embedded import EmbeddedSDRE
from flmgen.control.sdre import SDRERegulator
from flmgen.derive.spec.arm import ArmSpec
from flmgen.derive.spec.parse import load_arm
from flmgen.model.loader import load_model

pytestmark = pytest.mark.numerics

G = 9.81
L = TABLE1["length"]
JH = TABLE1["hub_inertia"]
M_LINK = RHO_A * L                      # kg
J_LINK = JH + RHO_A * L**3 / 3          # rigid link and hub about the joint (kg m^2)
K_J, J_R = 2.0, 2e-3                    # spring (N m/rad), rotor (kg m^2)
MP, JP = 0.05, 1e-4                     # payload (kg, kg m^2)
OFFSET = (0.06, 0.025)                  # payload centre of mass in the tip frame (m)
ANGLE = 0.6                             # the locked elbow (rad)
ELASTIC = {"joint_stiffness": K_J, "rotor_inertia": J_R}
MOTOR = {"torque_constant": 0.05, "back_emf": 0.06, "resistance": 2.0, "gear_ratio": 5.0}

_CACHE: dict = {}


def _arm(key: str) -> tuple[ArmSpec, int]:
    base = load_arm().links[0]
    elastic = dataclasses.replace(base, **ELASTIC)
    locked = dataclasses.replace(base, locked=True, angle=ANGLE)
    arms = {
        "ej0": (ArmSpec((elastic,), payload_mass=MP, gravity=G), 0),
        "ej0m": (ArmSpec((dataclasses.replace(elastic, **MOTOR),), payload_mass=MP, gravity=G), 0),
        "off0": (ArmSpec((base,), payload_mass=MP, payload_inertia=JP, payload_offset=OFFSET, gravity=G), 0),
        "lock0": (ArmSpec((base, locked), payload_mass=MP, payload_inertia=JP, gravity=G), 0),
        # every combination on a flexible arm: an elastic joint, an offset payload
        "ej1": (ArmSpec((elastic,), payload_mass=MP, payload_inertia=JP, payload_offset=OFFSET, gravity=G), 1),
        # a chain: elastic joint 1, joint 2 locked, an offset payload
        "chain": (ArmSpec((elastic, locked), payload_mass=MP, payload_inertia=JP, payload_offset=OFFSET,
                          gravity=G), 1),
        # both joints elastic (springs 2 and 3 N m/rad), an offset payload
        "chain2": (ArmSpec((elastic, dataclasses.replace(elastic, joint_stiffness=1.5 * K_J)), payload_mass=MP,
                           payload_inertia=JP, payload_offset=OFFSET, gravity=G), 1),
    }
    return arms[key]


def _folder(tmp_path_factory, key: str):
    if key not in _CACHE:
        spec, modes = _arm(key)
        _CACHE[key] = derived_folder(modes, spec, name=f"g_{key}")
    return _CACHE[key]


def _model(tmp_path_factory, key: str, backend: str = "numpy"):
    return load_model(_folder(tmp_path_factory, key), backend)


def _frequencies(A: np.ndarray) -> np.ndarray:
    """The undamped frequencies (rad/s) of a state matrix: the positive imaginary parts of its eigenvalues."""
    eig = np.linalg.eigvals(A)
    return np.sort(eig.imag[eig.imag > 1e-9])


def _squared(A: np.ndarray) -> np.ndarray:
    """w^2 = -lambda^2 of an undamped state matrix, each once, sorted (negative: an unstable equilibrium)."""
    return np.sort((-np.linalg.eigvals(A) ** 2).real)[::2]


# -- 1. an elastic joint under gravity ------------------------------------------------------------------

MGL = G * (M_LINK * L / 2 + MP * L)    # the pendulum's m g l_c (N m)
J_PEND = J_LINK + MP * L**2            # the link and the point payload about the joint (kg m^2)


@pytest.mark.parametrize("theta", [0.0, 0.7, -1.9])
def test_elastic_joint_equilibrium_and_frequencies_by_hand(tmp_path_factory, theta):
    """x_eq = (theta + m g l sin(theta)/k, 0, theta, 0), the holding torque m g l sin(theta), and the
    linearised frequencies about it: eig of M^-1 K of the rotor joined to the pendulum by k."""
    for backend in ("numpy", "c"):
        m = _model(tmp_path_factory, "ej0", backend)
        x_eq, u_eq = m.equilibrium([theta])
        tau = MGL * np.sin(theta)
        assert np.allclose(x_eq, [theta + tau / K_J, 0.0, theta, 0.0], rtol=1e-13, atol=1e-15)
        assert u_eq == pytest.approx([tau], rel=1e-13, abs=1e-15)
        assert np.abs(m.f(x_eq, u_eq)).max() < 1e-12
        Mh = np.diag([J_R, J_PEND])
        Kh = np.array([[K_J, -K_J], [-K_J, K_J + MGL * np.cos(theta)]])
        w2_ref = np.sort(np.linalg.eigvals(np.linalg.solve(Mh, Kh)).real)
        w2 = _squared(m.linearize(x_eq, u_eq).A)
        assert np.allclose(w2, w2_ref, rtol=1e-11, atol=1e-11 * np.abs(w2_ref).max())


def test_motor_holds_the_elastic_joint_with_the_holding_voltage(tmp_path_factory):
    """With a DC motor the feed-forward is the voltage n K_t V / R = tau (no speed: no back-emf)."""
    theta = 0.9
    km = MOTOR["gear_ratio"] * MOTOR["torque_constant"] / MOTOR["resistance"]
    tau = MGL * np.sin(theta)
    for backend in ("numpy", "c"):
        m = _model(tmp_path_factory, "ej0m", backend)
        x_eq, u_eq = m.equilibrium(theta)
        assert u_eq == pytest.approx([tau / km], rel=1e-13)
        assert x_eq[0] == pytest.approx(theta + tau / K_J, rel=1e-13)
        assert np.abs(m.f(x_eq, u_eq)).max() < 1e-12


def test_embedded_step_tracks_the_full_equilibrium(tmp_path_factory):
    """The compiled step's first voltage towards theta = 1 (the rotor state of the reference left at 0: the
    step takes the equilibrium's rotor angle) against the Python SDRE law about the same equilibrium,
    from rest and from a state off it."""
    folder = _folder(tmp_path_factory, "ej0m")
    model = load_model(folder)
    reg = SDRERegulator(model)
    emb = EmbeddedSDRE(folder)
    cfg = emb.paper_sdre_config()
    x_ref = np.array([0.0, 0.0, 1.0, 0.0])
    x_eq, u_eq = model.equilibrium(1.0)
    for x in (np.zeros(4), x_eq + [0.05, -0.2, 0.02, 0.1], x_eq):
        emb.reset()
        u, status = emb.control(cfg, x, x_ref)
        assert status == 0
        want = reg.control(x, x_ref)
        assert np.allclose(u, want, rtol=1e-7, atol=1e-9 * abs(u_eq[0]))
    assert u == pytest.approx(u_eq, rel=1e-12)   # at the equilibrium: the feed-forward alone


@pytest.mark.parametrize("backend,case", [("numpy", "sdre"), ("c", "kf-hub")])
def test_closed_loop_reaches_the_reference_with_the_spring_loaded(tmp_path_factory, tmp_path, backend, case):
    """The SDRE loops (Python law, compiled loop with the filter) hold the link at the reference under
    gravity, the rotor theta_ref + m g l sin(theta_ref)/k ahead of it."""
    folder = _folder(tmp_path_factory, "ej0m")
    res = CliRunner().invoke(main, ["simulate", "--model", str(folder), "--backend", backend, "--case", case,
                                    "--duration", "4", "--no-figures", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    rows = np.genfromtxt(tmp_path / f"{case}.csv", delimiter=",", names=True)
    ref = 1.57      # the runs' default reference
    tau = MGL * np.sin(ref)
    assert abs(rows["theta"][-1] - ref) < 0.01
    assert abs(rows["theta_m"][-1] - (ref + tau / K_J)) < 0.01
    held = json.loads((tmp_path / "metrics.json").read_text())["cases"][case]["equilibrium"]
    km = MOTOR["gear_ratio"] * MOTOR["torque_constant"] / MOTOR["resistance"]
    assert held["theta_m"] == pytest.approx(ref + tau / K_J, rel=1e-12)
    assert held["u_eq_Nm"] == pytest.approx([tau / km], rel=1e-12)


# -- 2. a payload offset under gravity ------------------------------------------------------------------

def _offset_pendulum(theta: float) -> tuple[float, float]:
    """(holding torque dV/dtheta (N m), frequency sqrt(V''/J) (rad/s)) of the rigid link with the point payload
    at [L + a, b] in the link frame (its own inertia JP), by hand."""
    a, b = OFFSET
    dV = G * (M_LINK * L / 2 * np.sin(theta) + MP * ((L + a) * np.sin(theta) + b * np.cos(theta)))
    d2V = G * (M_LINK * L / 2 * np.cos(theta) + MP * ((L + a) * np.cos(theta) - b * np.sin(theta)))
    J = J_LINK + MP * ((L + a) ** 2 + b**2) + JP
    return dV, np.sqrt(d2V / J)


@pytest.mark.parametrize("theta", [0.0, 0.4, -1.2])
def test_offset_payload_is_the_compound_pendulum(tmp_path_factory, theta):
    tau, w = _offset_pendulum(theta)
    for backend in ("numpy", "c"):
        m = _model(tmp_path_factory, "off0", backend)
        x_eq, u_eq = m.equilibrium(theta)
        assert u_eq == pytest.approx([tau], rel=1e-13)
        assert _frequencies(m.linearize(x_eq, u_eq).A) == pytest.approx([w], rel=1e-12)
    # the free equilibrium: the payload's centre of mass straight below the joint
    theta0 = -np.arctan2(MP * OFFSET[1], M_LINK * L / 2 + MP * (L + OFFSET[0]))
    assert m.equilibrium(theta0)[1] == pytest.approx([0.0], abs=1e-15)


# -- 3. a locked joint under gravity --------------------------------------------------------------------

def _locked_body(theta: float) -> tuple[float, float]:
    """(holding torque, frequency) of the two rigid links welded at ANGLE with the payload at the tip, as one
    body about joint 1: link 2's points at L [cos theta, sin theta] + s [cos(theta + ANGLE), sin(...)]."""
    c = np.cos(ANGLE)
    J = (J_LINK + JH + RHO_A * (L**2 * L + L * L**2 * c + L**3 / 3) + MP * (2 * L**2 + 2 * L**2 * c) + JP)
    # V = -g [m_l L/2 cos t + m_l (L cos t + L/2 cos(t + A)) + MP (L cos t + L cos(t + A))]: V' with sin, V'' with cos
    def derivative(f):
        return G * (M_LINK * L / 2 * f(theta) + M_LINK * (L * f(theta) + L / 2 * f(theta + ANGLE))
                    + MP * L * (f(theta) + f(theta + ANGLE)))
    return derivative(np.sin), np.sqrt(derivative(np.cos) / J)


@pytest.mark.parametrize("theta", [0.0, 0.8, -0.5])
def test_locked_elbow_is_one_rigid_body(tmp_path_factory, theta):
    tau, w = _locked_body(theta)
    for backend in ("numpy", "c"):
        m = _model(tmp_path_factory, "lock0", backend)
        assert m.state_names == ("theta1", "theta1_dot")
        x_eq, u_eq = m.equilibrium(theta)
        assert u_eq == pytest.approx([tau], rel=1e-13)
        assert _frequencies(m.linearize(x_eq, u_eq).A) == pytest.approx([w], rel=1e-12)


# -- the flexible arms: energy, the exact factorisation, NumPy against C --------------------------------

@pytest.mark.parametrize("key", ["ej1", "chain", "chain2", "lock0", "off0"])
def test_factorisation_about_the_equilibrium_is_exact_and_c_matches_numpy(tmp_path_factory, key):
    """f(x, u_eq + v) = A(x) (x - x_eq) + B(x) v at seeded random states about a random equilibrium; the
    equilibrium is at rest; C against NumPy (f, sdc_about, equilibrium)."""
    nm, cm = _model(tmp_path_factory, key), _model(tmp_path_factory, key, "c")
    rng = np.random.default_rng(21)
    lay = nm.layout
    for _ in range(5):
        theta = rng.uniform(-1.5, 1.5, nm.n_inputs)
        x_eq, u_eq = nm.equilibrium(theta)
        xc, uc = cm.equilibrium(theta)
        assert np.allclose(xc, x_eq, rtol=1e-12, atol=1e-15) and np.allclose(uc, u_eq, rtol=1e-12, atol=1e-15)
        assert np.allclose(x_eq[list(lay.joint_states)], theta, rtol=0, atol=0)
        scale = np.maximum(np.abs(nm.f(x_eq + 1e-3, u_eq)), 1.0).max()
        assert np.abs(nm.f(x_eq, u_eq)).max() < 1e-12 * scale
        dx = rng.normal(size=nm.n_states) * np.where(np.isin(np.arange(nm.n_states), lay.mode_states), 0.01, 0.5)
        x, v = x_eq + dx, rng.normal(size=nm.n_inputs)
        want = nm.f(x, u_eq + v)
        for m in (nm, cm):
            A, B = m.sdc_about(x, x_eq)
            tol = 1e-11 * np.abs(want).max()
            assert np.allclose(A @ (x - x_eq) + B @ v, want, rtol=0, atol=tol)
        assert np.allclose(cm.f(x, u_eq + v), want, rtol=0, atol=1e-11 * np.abs(want).max())


def test_chain_springs_hold_the_holding_torques(tmp_path_factory):
    """Each elastic joint's spring carries its joint's holding torque: theta_m,i - theta_i = tau_i / k_i."""
    for backend in ("numpy", "c"):
        m = _model(tmp_path_factory, "chain2", backend)
        assert m.state_names[:8] == ("theta_m1", "theta_m1_dot", "theta_m2", "theta_m2_dot", "theta1", "theta1_dot",
                                     "theta2", "theta2_dot")
        x_eq, u_eq = m.equilibrium([0.8, 0.6])
        assert np.all(np.abs(u_eq) > 0.05)
        assert np.allclose(x_eq[[0, 2]] - x_eq[[4, 6]], u_eq / [K_J, 1.5 * K_J], rtol=1e-12, atol=0)


@pytest.mark.parametrize("key", ["ej1", "chain", "chain2"])
def test_free_swing_conserves_energy(tmp_path_factory, key):
    """Released from a displaced state without input (no damping), T + V + V_g stays constant: the gravity
    force in f is the gradient of the potential in energy()."""
    m = _model(tmp_path_factory, key)
    x0 = np.zeros(m.n_states)
    x0[list(m.layout.joint_states)] = 1.0
    x0[list(m.layout.encoder_states)] = 1.1
    x0[list(m.layout.mode_states)] = 0.005
    sol = solve_ivp(lambda t, x: m.f(x, np.zeros(m.n_inputs)), (0.0, 0.3), x0, method="DOP853", rtol=1e-11,
                    atol=1e-13, t_eval=np.linspace(0.0, 0.3, 31))
    assert sol.success
    e = np.array([m.energy(x) for x in sol.y.T])
    at_rest = sol.y.copy()
    at_rest[1::2] = 0.0
    swing = np.ptp([m.energy(x) for x in at_rest.T])   # the potential energy exchanged with the kinetic
    assert swing > 1e-3
    assert np.ptp(e) < 1e-8 * swing


@pytest.mark.parametrize("key", ["lock0", "off0", "chain"])
def test_sdc_about_the_loaded_origin_misses_only_its_load(tmp_path_factory, key):
    """A joint locked at an angle or an offset payload loads the origin (f(0, 0) != 0): sdc(x) factors f up to
    that load, A(x) x + B(x) u - f(x, u) = [0; M(q)^-1 F(0)] with F(0) = -M(0) q''(0) from f at the origin."""
    for backend in ("numpy", "c"):
        m = _model(tmp_path_factory, key, backend)
        nu = m.n_inputs
        origin = np.zeros(m.n_states)
        F0 = -m.mass_matrix(origin[0::2]) @ m.f(origin, np.zeros(nu))[1::2]
        assert np.abs(F0).max() > 1e-3
        rng = np.random.default_rng(5)
        for _ in range(4):
            x = rng.normal(size=m.n_states) * 0.3
            u = rng.normal(size=nu)
            A, B = m.sdc(x)
            gap = A @ x + B @ u - m.f(x, u)
            want = np.linalg.solve(m.mass_matrix(x[0::2]), F0)
            assert np.allclose(gap[0::2], 0.0, atol=1e-14)
            assert np.allclose(gap[1::2], want, rtol=1e-10, atol=1e-10 * np.abs(want).max())
