"""Hub radii on a two-link chain: the exact chain kinematics with r0_i, and the frequencies against FE.

Kinematics (docs/theory/conventions.md): alpha_1 = theta_1, alpha_2 = alpha_1 + v_1'(L_1) + theta_2,
P_1 = 0, P_2 = Rot(alpha_1) [r0_1 + L_1, v_1(L_1)], a point of link i at P_i + Rot(alpha_i) [r0_i + s, v_i(s)];
the hub inertia J_hi turns with alpha_i, the joint mass sits at P_2, the payload at the last tip. References
written here:

* the mass matrix as the Gram matrix sum_i rho A int J_i^T J_i ds + the hub, joint-mass and payload terms,
  J = dr/dq by central differences of those positions (double precision, Simpson's rule), at random states;
* a finite-element frame model (the elements of tests/chain_refs.py) in which the beam of link i starts r0_i
  out from its joint along the link: the root node's translations are the joint's plus r0_i times its
  rotation (a rigid hub arm), the joint mass on the joint. Two modes per link bound its frequencies from
  above (Rayleigh-Ritz).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg as sl
from arms import TABLE1_LINK
from chain_refs import table1_link
from conftest import import_generated
from derive_cache import derived_text
from geometry_fe import TABLE1_FE, fe_arm_matrices
from scipy.integrate import simpson
from step_harness import first_step

pytestmark = pytest.mark.numerics

R0 = (0.05, 0.08)      # m
JOINT_MASS = 0.5
PAYLOAD = (0.1, 1e-4)
L = 0.9


@pytest.fixture(scope="module")
def arm(tmp_path_factory):
    text = (TABLE1_LINK + f"hub_radius = {R0[0]!r}\n\n" + TABLE1_LINK + f"hub_radius = {R0[1]!r}\n"
            + f"joint_mass = {JOINT_MASS!r}\n\n[payload]\nmass = {PAYLOAD[0]!r}\ninertia = {PAYLOAD[1]!r}\n")
    folder = derived_text(text, "r0chain", 2)
    return import_generated(folder), json.loads((folder / "model.json").read_text())


def rot(a):
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


def shape(mode):
    """phi and phi' of model.json's stable form a e^{beta (s - L)} + b e^{-beta s} + c cos + d sin + e s / L."""
    beta, (a, b, c, d, e) = mode["beta"], mode["coeffs"]

    def phi(s):
        return a * np.exp(beta * (s - L)) + b * np.exp(-beta * s) + c * np.cos(beta * s) + d * np.sin(beta * s) \
            + e * s / L

    def dphi(s):
        return beta * (a * np.exp(beta * (s - L)) - b * np.exp(-beta * s) - c * np.sin(beta * s)
                       + d * np.cos(beta * s)) + e / L
    return phi, dphi


def positions(q, modes, s):
    """(points of link 1 (2, S), points of link 2, P_2, P_3, alpha_1, alpha_2, tip angle) at q =
    (theta1, theta2, delta1_1, .., delta2_1, ..); *modes*: per link the (phi, phi') of its modes."""
    n1 = len(modes[0])
    d1, d2 = q[2:2 + n1], q[2 + n1:]

    def v(link, d, x, k=0):
        return sum(dk * mode[k](x) for dk, mode in zip(d, modes[link]))

    a1 = q[0]
    a2 = a1 + v(0, d1, L, 1) + q[1]
    r1 = rot(a1) @ np.array([R0[0] + s, v(0, d1, s)])
    P2 = rot(a1) @ np.array([R0[0] + L, v(0, d1, L)])
    r2 = P2[:, None] + rot(a2) @ np.array([R0[1] + s, v(1, d2, s)])
    P3 = P2 + rot(a2) @ np.array([R0[1] + L, v(1, d2, L)])
    return r1, r2, P2, P3, a1, a2, a2 + v(1, d2, L, 1)


def gram(q, modes, rho_a, hub_inertia, h=1e-6, points=4001, free=None):
    """The Gram matrix over the coordinates *free* (indices into the full q = (theta1, theta2, deltas);
    default all): a locked joint is left out, held at its value in *q*."""
    s = np.linspace(0.0, L, points)
    free = list(range(len(q))) if free is None else list(free)
    cols = []
    for k in free:
        dq = np.zeros(len(q))
        dq[k] = h
        plus, minus = positions(q + dq, modes, s), positions(q - dq, modes, s)
        cols.append([(np.asarray(a) - np.asarray(b)) / (2 * h) for a, b in zip(plus, minus)])
    n = len(free)
    M = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            ci, cj = cols[i], cols[j]
            M[i, j] = (simpson(rho_a * np.sum(ci[0] * cj[0], axis=0), x=s)
                       + simpson(rho_a * np.sum(ci[1] * cj[1], axis=0), x=s)
                       + JOINT_MASS * ci[2] @ cj[2] + PAYLOAD[0] * ci[3] @ cj[3]
                       + hub_inertia * (ci[4] * cj[4] + ci[5] * cj[5]) + PAYLOAD[1] * ci[6] * cj[6])
    return M


def test_chain_mass_matrix_is_the_gram_matrix_of_the_chain_with_hub_radii(arm):
    mod, desc = arm
    modes = [[shape(m) for m in link] for link in desc["link_modes"]]
    link = table1_link()
    rng = np.random.default_rng(11)
    for _ in range(4):   # |delta_k| <= 0.1 m: tip deflections up to about 0.4 L
        q = np.concatenate([rng.uniform(-3, 3, 2), rng.uniform(-0.1, 0.1, 4)])
        want = gram(q, modes, link.rho_a, link.hub_inertia)
        assert np.allclose(mod.mass_matrix(q), want, rtol=1e-7, atol=1e-9 * np.max(abs(want)))


def fe_chain_r0(thetas, n_el=24, r0=R0, welded=False, full=False):
    """Reduced (M, K) of the frame model with hub radii (module docstring; :func:`geometry_fe.fe_arm_matrices`),
    two Table 1 links at rest angles *thetas*; *welded*: joint 2 locked, link 2's root turning with link 1's
    tip; *full*: the unreduced (M, K, constraint matrix C), the global dofs (X, Y, psi) node by node, link by
    link."""
    links = [dict(TABLE1_FE, r0=r0[0], angle=float(thetas[0])),
             dict(TABLE1_FE, r0=r0[1], angle=float(thetas[1]), joint_mass=JOINT_MASS, locked=welded)]
    M, K, C = fe_arm_matrices(links, n_el, payload=PAYLOAD)
    if full:
        return M, K, C
    Z = sl.null_space(C)
    return Z.T @ M @ Z, Z.T @ K @ Z


def fe_hz(thetas, n_el=24, r0=R0, welded=False):
    w2 = np.sort(sl.eigh(*reversed(fe_chain_r0(thetas, n_el, r0, welded)), eigvals_only=True))
    rigid = 1 if welded else 2
    return np.sqrt(w2[rigid:rigid + 2]) / (2 * np.pi)


@pytest.mark.parametrize("theta2", [0.0, 1.1])
def test_chain_rest_frequencies_bound_the_fe_model_with_hub_radii(arm, theta2):
    mod, _ = arm
    x0 = np.zeros(mod.N_STATES)
    x0[2] = theta2
    A, _ = mod.jacobian(x0, np.zeros(mod.N_INPUTS))
    w2 = np.sort(np.linalg.eigvals(-A[1::2, 0::2]).real)
    got = np.sqrt(w2[2:4]) / (2 * np.pi)
    fe = fe_hz([0.0, theta2])
    assert np.allclose(fe, fe_hz([0.0, theta2], n_el=48), rtol=1e-6)    # the reference is converged
    # two clamped-free modes per link: above the FE frequencies (Ritz), within the 1.5 % of the chain
    # without hub radii (test_chain_physics.py: FE_TOL[2], the basis fitting link 1's loaded tip slowly)
    assert np.all(got > fe * (1 - 1e-9)) and np.allclose(got, fe, rtol=1.5e-2)
    # and the hub radii matter: the FE model without them differs by more than that
    assert abs(fe_hz([0.0, theta2], r0=(0.0, 0.0))[0] / fe[0] - 1) > 0.03


# ------------------------------------------------------------------ a locked joint

LOCK = 0.7     # rad, joint 2 held there


@pytest.fixture(scope="module")
def locked(tmp_path_factory):
    text = (TABLE1_LINK + f"hub_radius = {R0[0]!r}\n\n" + TABLE1_LINK + f"hub_radius = {R0[1]!r}\n"
            + f"joint_mass = {JOINT_MASS!r}\nlocked = true\nangle = {LOCK!r}\n\n"
            + f"[payload]\nmass = {PAYLOAD[0]!r}\ninertia = {PAYLOAD[1]!r}\n")
    folder = derived_text(text, "locked2", 2)
    return import_generated(folder), folder


def test_a_locked_joint_has_no_coordinate_and_no_input(locked):
    mod, _ = locked
    assert mod.STATE_NAMES == ("theta1", "theta1_dot", "delta1_1", "delta1_1_dot", "delta1_2", "delta1_2_dot",
                               "delta2_1", "delta2_1_dot", "delta2_2", "delta2_2_dot")
    assert mod.INPUT_NAMES == ("tau1",) and mod.N_INPUTS == 1 and mod.N_LINKS == 2 and mod.N_COORDS == 5
    assert mod.OUTPUT_NAMES[0] == "theta1" and "theta2" not in mod.OUTPUT_NAMES


def test_locked_mass_matrix_is_the_gram_matrix_with_the_joint_held(locked):
    mod, folder = locked
    desc = json.loads((folder / "model.json").read_text())
    modes = [[shape(m) for m in link] for link in desc["link_modes"]]
    link = table1_link()
    rng = np.random.default_rng(12)
    for _ in range(3):
        q = np.concatenate([[rng.uniform(-3, 3), LOCK], rng.uniform(-0.1, 0.1, 4)])
        want = gram(q, modes, link.rho_a, link.hub_inertia, free=[0, 2, 3, 4, 5])
        assert np.allclose(mod.mass_matrix(np.delete(q, 1)), want, rtol=1e-7, atol=1e-9 * np.max(abs(want)))


def test_locked_frequencies_bound_the_welded_fe_chain(locked):
    mod, folder = locked
    A, _ = mod.jacobian(np.zeros(mod.N_STATES), np.zeros(1))
    w2 = np.sort(np.linalg.eigvals(-A[1::2, 0::2]).real)
    assert abs(w2[0]) < 1e-8 * w2[1]          # the one free joint
    got = np.sqrt(w2[1:3]) / (2 * np.pi)
    fe = fe_hz([0.0, LOCK], welded=True)
    assert np.allclose(fe, fe_hz([0.0, LOCK], n_el=48, welded=True), rtol=1e-6)
    assert np.all(got > fe * (1 - 1e-9)) and np.allclose(got, fe, rtol=TOL_LOCKED)
    # the truncation is all of it: the FE model projected onto the same trial space is the model
    desc = json.loads((folder / "model.json").read_text())
    modes = [[shape(m) for m in link] for link in desc["link_modes"]]
    assert np.allclose(np.sqrt(w2[1:]) / (2 * np.pi), ritz_locked_hz(modes), rtol=1e-4)
    # welded differs from pinned by far more than that
    assert abs(fe_hz([0.0, LOCK])[0] / fe[0] - 1) > 0.5


def test_locked_arm_runs_on_every_backend(locked, tmp_path):
    """C against NumPy, the embedded SDRE step (one input) and the plant FMU (Co-Simulation)."""


    from flmgen.export.fmu import export_fmu
    from flmgen.model.loader import load_model

    _, folder = locked
    nmodel, cmodel = load_model(folder), load_model(folder, backend="c")
    rng = np.random.default_rng(2)
    for _ in range(4):
        x = rng.uniform(-1, 1, nmodel.n_states) * np.array([3.0, 2.0] + [0.05, 1.0] * 4)
        u = rng.uniform(-0.2, 0.2, 1)
        want = np.asarray(nmodel.f(x, u))
        assert np.allclose(cmodel.f(x, u), want, rtol=1e-11, atol=1e-11 * np.max(abs(want)))
    nu, u0 = first_step(folder, folder.name, tmp_path)
    assert nu == 1 and u0 > 0, (nu, u0)
    fmpy = pytest.importorskip("fmpy")
    fmu = export_fmu(folder, tmp_path / "fmu")
    signal = np.array([(0.0, 0.02), (0.1, 0.02)], dtype=[("time", float), ("tau1", float)])
    res = fmpy.simulate_fmu(str(fmu), fmi_type="CoSimulation", stop_time=0.1, output_interval=1e-3, input=signal,
                            output=list(nmodel.state_names))
    from scipy.integrate import solve_ivp
    ref = solve_ivp(lambda t, x: nmodel.f(x, np.array([0.02])), (0.0, 0.1), np.zeros(nmodel.n_states),
                    method="DOP853", rtol=1e-10, atol=1e-13).y[:, -1]
    got = np.array([res[n][-1] for n in nmodel.state_names])
    assert np.allclose(got, ref, rtol=0, atol=1e-5 * np.max(abs(ref)))


def ritz_locked_hz(modes, n_el=48):
    """The welded FE chain projected onto the locked model's trial space, linearised at rest (theta1 = 0,
    theta2 = LOCK): the rigid rotation about the axis, link 1's shapes (link 2 riding rigidly on its tip),
    link 2's shapes; nodal displacements and slopes from the shapes, (X, Y, psi) per node."""
    M, K, C = fe_chain_r0([0.0, LOCK], n_el, welded=True, full=True)
    per = 3 * (n_el + 1)
    s = np.linspace(0.0, L, n_el + 1)
    e = [np.array([1.0, 0.0]), np.array([np.cos(LOCK), np.sin(LOCK)])]
    n = [np.array([0.0, 1.0]), np.array([-np.sin(LOCK), np.cos(LOCK)])]
    pos = [(R0[0] + s)[:, None] * e[0], (R0[0] + L) * e[0] + (R0[1] + s)[:, None] * e[1]]

    def field(disp, rot):
        out = np.zeros(2 * per)
        for i in range(2):
            out[per * i:per * (i + 1)] = np.column_stack([disp[i], rot[i]]).ravel()
        return out

    basis = [field([np.column_stack([-p[:, 1], p[:, 0]]) for p in pos], [np.ones_like(s)] * 2)]
    for phi, dphi in modes[0]:
        tip, slope = phi(np.array(L)), dphi(np.array(L))
        basis.append(field([phi(s)[:, None] * n[0], tip * n[0] + slope * (R0[1] + s)[:, None] * n[1]],
                           [dphi(s), np.full_like(s, slope)]))
    for phi, dphi in modes[1]:
        basis.append(field([np.zeros((len(s), 2)), phi(s)[:, None] * n[1]], [np.zeros_like(s), dphi(s)]))
    B = np.column_stack(basis)
    assert np.max(abs(C @ B)) < 1e-12 * np.max(abs(B))     # the trial space meets every constraint
    w2 = np.sort(sl.eigh(B.T @ K @ B, B.T @ M @ B, eigvals_only=True))
    return np.sqrt(w2[1:]) / (2 * np.pi)


#: relative tolerance of the locked arm's two lowest flexible frequencies against the welded FE chain:
#: link 1's cantilever shapes (no moment at the tip) carry the welded outboard arm slowly (measured +17 %)
TOL_LOCKED = 0.2

@pytest.mark.parametrize("link2,args,key", [
    ("locked = true\n", [], "link[2].angle"),
    ("angle = 0.3\n", [], "link[2].angle"),
    ("locked = true\nangle = nan\n", [], "link[2].angle"),
    ("locked = 1\nangle = 0.3\n", [], "link[2].locked"),
    ("locked = true\nangle = 0.3\n", ["--parametric", "--shapes", "hub-exact"], "--parametric needs clamped-free"),
])
def test_bad_locks_exit_2(tmp_path, link2, args, key):
    from click.testing import CliRunner

    from flmgen.cli.main import main

    params = tmp_path / "bad.toml"
    params.write_text(TABLE1_LINK + "\n" + TABLE1_LINK + link2)
    res = CliRunner().invoke(main, ["derive", "--modes", "1", "--params", str(params), "--out", str(tmp_path), "-q",
                                    *args])
    assert res.exit_code == 2 and key in res.output and "Traceback" not in res.output, res.output
    assert not any(p.is_dir() for p in tmp_path.iterdir())
