"""Hub radii on a two-link chain: the exact chain kinematics with r0_i, and the frequencies against FE.

Kinematics (the README's physics conventions): alpha_1 = theta_1, alpha_2 = alpha_1 + v_1'(L_1) + theta_2,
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
from chain_refs import _frame_element, table1_link
from conftest import import_generated
from scipy.integrate import simpson

pytestmark = pytest.mark.numerics

R0 = (0.05, 0.08)      # m
JOINT_MASS = 0.5
PAYLOAD = (0.1, 1e-4)
L = 0.9


@pytest.fixture(scope="module")
def arm(tmp_path_factory):
    from flmgen.derive.api import derive_model

    folder = tmp_path_factory.mktemp("r0chain")
    text = (TABLE1_LINK + f"hub_radius = {R0[0]!r}\n\n" + TABLE1_LINK + f"hub_radius = {R0[1]!r}\n"
            + f"joint_mass = {JOINT_MASS!r}\n\n[payload]\nmass = {PAYLOAD[0]!r}\ninertia = {PAYLOAD[1]!r}\n")
    (folder / "r0chain.toml").write_text(text)
    result = derive_model(n_modes=2, params=folder / "r0chain.toml", name="r0chain", out_dir=folder / "out")
    return import_generated(result.folder), json.loads((result.folder / "model.json").read_text())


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


def gram(q, modes, rho_a, hub_inertia, h=1e-6, points=4001):
    s = np.linspace(0.0, L, points)
    nq = len(q)
    cols = []
    for k in range(nq):
        dq = np.zeros(nq)
        dq[k] = h
        plus, minus = positions(q + dq, modes, s), positions(q - dq, modes, s)
        cols.append([(np.asarray(a) - np.asarray(b)) / (2 * h) for a, b in zip(plus, minus)])
    M = np.zeros((nq, nq))
    for i in range(nq):
        for j in range(nq):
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


def fe_chain_r0(thetas, n_el=24, r0=R0):
    """Reduced (M, K) of the frame model with hub radii (module docstring), two Table 1 links."""
    links = [table1_link(), table1_link(joint_mass=JOINT_MASS)]
    per = 3 * (n_el + 1)
    size = per * 2
    M, K = np.zeros((size, size)), np.zeros((size, size))
    rows = []

    def dof(i, node, c):
        return per * i + 3 * node + c

    def row(pairs):
        r = np.zeros(size)
        for idx, val in pairs:
            r[idx] += val
        return r

    angle = 0.0
    for i, link in enumerate(links):
        angle += float(thetas[i])
        c, s = np.cos(angle), np.sin(angle)
        R = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        T6 = sl.block_diag(R, R)
        m_loc, k_loc = _frame_element(link.length / n_el, link.rho_a, link.ei, 0.0)
        for e in range(n_el):
            idx = np.arange(dof(i, e, 0), dof(i, e, 0) + 6)
            M[np.ix_(idx, idx)] += T6.T @ m_loc @ T6
            K[np.ix_(idx, idx)] += T6.T @ k_loc @ T6
        M[dof(i, 0, 2), dof(i, 0, 2)] += link.hub_inertia
        # root translations = the joint's + r0 psi_root [-sin, cos] (the joint: ground, or the previous tip)
        arm_ = (-r0[i] * s, r0[i] * c)
        for cc in (0, 1):
            pairs = [(dof(i, 0, cc), 1.0), (dof(i, 0, 2), -arm_[cc])]
            if i:
                pairs.append((dof(i - 1, n_el, cc), -1.0))
                M[dof(i - 1, n_el, cc), dof(i - 1, n_el, cc)] += link.joint_mass
            rows.append(row(pairs))
        for node in range(1, n_el + 1):     # inextensible: every node moves axially as the root
            rows.append(row([(dof(i, node, 0), c), (dof(i, node, 1), s), (dof(i, 0, 0), -c), (dof(i, 0, 1), -s)]))
    for cc in (0, 1):
        M[dof(1, n_el, cc), dof(1, n_el, cc)] += PAYLOAD[0]
    M[dof(1, n_el, 2), dof(1, n_el, 2)] += PAYLOAD[1]
    Z = sl.null_space(np.array(rows))
    return Z.T @ M @ Z, Z.T @ K @ Z


def fe_hz(thetas, n_el=24, r0=R0):
    w2 = sl.eigh(*reversed(fe_chain_r0(thetas, n_el, r0)), eigvals_only=True)
    return np.sqrt(np.sort(w2)[2:4]) / (2 * np.pi)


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
