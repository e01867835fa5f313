"""A plane frame finite-element model of an arm at rest, with hub radii, locked joints (joint 1 too), joint
masses and an offset rigid payload (a reference for the tests; it shares no code with derive/).

:func:`fe_arm` is a plane frame model: every link meshed with Hermite-cubic beam elements
along its rest direction (free joints at 0, locked joints at their angle), global dofs (X, Y, psi) per
node, inextensible (every node of a link moves along it as its root does), the root of link i joined to
its joint point by a rigid arm r0_i along the link (root translation = joint translation + psi_root
k x r0_i e_i), the joint point the ground for link 1 and the previous tip otherwise, the hub inertia on
the root rotation, a joint mass on the joint point's translations, a locked joint tying the root
rotation to the previous tip's (to the ground's for joint 1), and the payload a rigid body at the last
tip whose centre of mass sits at [a, b] in the tip frame: m [[1, 0, -c_y], [0, 1, c_x], [-c_y, c_x, |c|^2]]
+ J_c on (X, Y, psi), c the offset turned into the plane. The constraints are eliminated by a null
space; the free joints' rigid rotations (0 Hz) are left out.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sl

#: the paper's Table 1 link as fe_arm takes it (m, kg/m, N m^2, kg m^2)
TABLE1_FE = dict(length=0.9, rho_a=2710.0 * 0.0032 * 0.019, ei=71e9 * 5.253e-11, hub_inertia=5.8598e-4)


def _element(h, rho_a, ei):
    """Local (m, k) of a frame element, dofs (u1, w1, r1, u2, w2, r2); no axial stiffness (inextensible by
    constraint), consistent axial and bending mass."""
    m, k = np.zeros((6, 6)), np.zeros((6, 6))
    ax, bd = [0, 3], [1, 2, 4, 5]
    m[np.ix_(ax, ax)] = rho_a * h / 6 * np.array([[2.0, 1.0], [1.0, 2.0]])
    m[np.ix_(bd, bd)] = rho_a * h / 420 * np.array(
        [[156, 22 * h, 54, -13 * h], [22 * h, 4 * h * h, 13 * h, -3 * h * h],
         [54, 13 * h, 156, -22 * h], [-13 * h, -3 * h * h, -22 * h, 4 * h * h]])
    k[np.ix_(bd, bd)] = ei / h**3 * np.array(
        [[12, 6 * h, -12, 6 * h], [6 * h, 4 * h * h, -6 * h, 2 * h * h],
         [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h * h, -6 * h, 4 * h * h]])
    return m, k


def fe_arm_matrices(links, n_el=48, payload=(0.0, 0.0), offset=(0.0, 0.0)):
    """(M, K, C) of the module docstring's FE model before the constraints are eliminated: M, K over the
    global dofs (X, Y, psi) node by node, link by link (dof of link i, node j, component c: 3 (n_el + 1) i
    + 3 j + c); C, one row per constraint, C d = 0.

    *links*: dicts with length, rho_a, ei, hub_inertia, and optionally r0, joint_mass (at its joint, links
    2..n), locked (bool) and angle (rad, the joint's rest angle)."""
    per = 3 * (n_el + 1)
    size = per * len(links)
    M, K = np.zeros((size, size)), np.zeros((size, size))
    rows = []

    def dof(i, node, c):
        return per * i + 3 * node + c

    def row(pairs):
        r = np.zeros(size)
        for idx, val in pairs:
            r[idx] += val
        return r

    gamma = 0.0
    for i, link in enumerate(links):
        gamma += link.get("angle", 0.0)
        c, s = np.cos(gamma), np.sin(gamma)
        R = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        T6 = sl.block_diag(R, R)
        m_loc, k_loc = _element(link["length"] / n_el, link["rho_a"], link["ei"])
        for e in range(n_el):
            idx = np.arange(dof(i, e, 0), dof(i, e, 0) + 6)
            M[np.ix_(idx, idx)] += T6.T @ m_loc @ T6
            K[np.ix_(idx, idx)] += T6.T @ k_loc @ T6
        M[dof(i, 0, 2), dof(i, 0, 2)] += link["hub_inertia"]
        r0 = link.get("r0", 0.0)
        for cc, arm in ((0, -r0 * s), (1, r0 * c)):     # root = joint + psi_root k x (r0 e)
            pairs = [(dof(i, 0, cc), 1.0), (dof(i, 0, 2), -arm)]
            if i:
                pairs.append((dof(i - 1, n_el, cc), -1.0))
                M[dof(i - 1, n_el, cc), dof(i - 1, n_el, cc)] += link.get("joint_mass", 0.0)
            rows.append(row(pairs))
        if link.get("locked"):
            rows.append(row([(dof(i, 0, 2), 1.0)] + ([(dof(i - 1, n_el, 2), -1.0)] if i else [])))
        for node in range(1, n_el + 1):
            rows.append(row([(dof(i, node, 0), c), (dof(i, node, 1), s), (dof(i, 0, 0), -c), (dof(i, 0, 1), -s)]))
    mass, inertia = payload
    cx = offset[0] * np.cos(gamma) - offset[1] * np.sin(gamma)
    cy = offset[0] * np.sin(gamma) + offset[1] * np.cos(gamma)
    idx = np.arange(dof(len(links) - 1, n_el, 0), dof(len(links) - 1, n_el, 0) + 3)
    M[np.ix_(idx, idx)] += mass * np.array([[1.0, 0.0, -cy], [0.0, 1.0, cx], [-cy, cx, cx * cx + cy * cy]])
    M[idx[2], idx[2]] += inertia
    return M, K, np.array(rows)


def fe_arm(links, n_el=48, payload=(0.0, 0.0), offset=(0.0, 0.0)):
    """Flexible frequencies (Hz) of the module docstring's FE model, ascending (*links* as
    :func:`fe_arm_matrices`)."""
    M, K, C = fe_arm_matrices(links, n_el, payload, offset)
    Z = sl.null_space(C)
    w2 = np.sort(sl.eigh(Z.T @ K @ Z, Z.T @ M @ Z, eigvals_only=True))
    rigid = sum(not link.get("locked") for link in links)
    assert np.all(abs(w2[:rigid]) < 1e-6 * w2[rigid])
    return np.sqrt(w2[rigid:]) / (2 * np.pi)
