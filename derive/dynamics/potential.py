"""Potential energy of an arm: bending stiffness, damping, and gravity exact in the chain kinematics.

Bending: V = q^T K q / 2 with K block diagonal over the links' modal coordinates (K_i_j_k), zero on
the joint angles but for the elastic joints: V_i = KJ_i (theta_m_i - theta_i)^2 / 2 between rotor and
hub, and its damping CJ_i (theta_m_i' - theta_i') in D. Damping, per link: modal (D_i_k_k on the
diagonal) or Kelvin-Voigt (D_i_j_k, a full block, the constants' values c K_i_j_k); the generalised
force is -D q'. The drive of joint i adds to D on its driven coordinate w_i (the rotor angle of an
elastic joint, else the joint angle: ``syms.driven``) the viscous friction BV_i and the motor's back-emf
damping: the motor torque KM_i (V_i - KE_i w_i') is the generalised force of the input KM_i V_i and
of the damping KM_i KE_i w_i' (KM = n K_t / R, KE = n K_b). The Coulomb friction, not linear, is
:func:`flmgen.derive.dynamics.drive.coulomb_force`.

Gravity (the inertial x axis along the downward vertical, theta_1 from it): a point of link i at
arclength s is at height x = P_i.x + cos(alpha_i) (r0_i + s - u_f(s)) - sin(alpha_i) v_i(s) with
P_{i+1}.x = P_i.x + cos(alpha_i) (r0_i + L_i - u_f(L_i)) - sin(alpha_i) v_i(L_i) (u_f the foreshortening of
:mod:`flmgen.derive.dynamics.kinetic`, zero without it; r0_i the hub radius, zero without it), so

    V_g = -GRAV [sum_i (MASS_i P_i.x + (SR_i + r0_i MASS_i) cos alpha_i - sin alpha_i S0_i . delta_i
                        - cos alpha_i delta_i^T TG_i delta_i / 2)
                 + sum_i MH_i P_i.x + MP (P_{n+1}.x + PA cos alpha_{n+1} - PB sin alpha_{n+1})],

exact (no truncation), linear in the absolute-angle placeholders cos/sin(alpha_i) (alpha_{n+1} = alpha_n +
v_n'(L_n) the tip frame of an offset payload, its centre of mass at [PA, PB] there; no PA, PB term
without an offset; a locked joint's angle ANGLE{i} enters alpha_i as a constant; an elastic joint's rotor
turns about its axis and has no height). Its force is F(q) = dV_g/dq (chain rule through alpha_i).
"""

from __future__ import annotations

from sympy import QQ
from sympy.polys.rings import PolyElement

from flmgen.derive.dynamics.algebra import Algebra
from flmgen.derive.dynamics.features import ArmFeatures, link_damping
from flmgen.derive.dynamics.kinetic import tip_shortening

Matrix = list  # list of rows of PolyElement


def stiffness_and_damping(alg: Algebra, features: ArmFeatures) -> tuple[Matrix, Matrix]:
    """K and D, (NQ, NQ) each; on the joints only the elastic joints' springs and dampers and the drive's
    linear damping."""
    nq = len(alg.q)
    zero = alg.R.zero
    K = [[zero] * nq for _ in range(nq)]
    D = [[zero] * nq for _ in range(nq)]
    for i, idx in enumerate(alg.syms.link_deltas, 1):
        kind = link_damping(features, i)
        for a, ia in enumerate(idx, 1):
            for b, ib in enumerate(idx, 1):
                K[ia][ib] = alg.c[f"K_{i}_{min(a, b)}_{max(a, b)}"]
                if kind == "kelvin_voigt" or (kind == "modal" and a == b):
                    D[ia][ib] = alg.c[f"D_{i}_{min(a, b)}_{max(a, b)}"]
    for i in features.elastic:     # k (theta_m - theta) and c (theta_m' - theta') between rotor and hub
        m, j = alg.syms.driven[i - 1], alg.syms.joints[i - 1]
        for mat, name, present in ((K, f"KJ{i}", True), (D, f"CJ{i}", i in features.joint_damping)):
            if present:
                mat[m][m] += alg.c[name]
                mat[j][j] += alg.c[name]
                mat[m][j] -= alg.c[name]
                mat[j][m] -= alg.c[name]
    for i, w in enumerate(alg.syms.driven, 1):     # on the driven coordinate w (none: a locked joint)
        if i in features.viscous_friction:
            D[w][w] += alg.c[f"BV{i}"]
        if i in features.motor:
            D[w][w] += alg.c[f"KM{i}"] * alg.c[f"KE{i}"]
    return K, D


def elastic_energy(alg: Algebra, K: Matrix) -> PolyElement:
    """V = q^T K q / 2."""
    q = alg.q
    return QQ(1, 2) * sum((K[i][j] * q[i] * q[j] for i in range(len(q)) for j in range(len(q)) if K[i][j]),
                          alg.R.zero)


def gravity_energy(alg: Algebra, features: ArmFeatures) -> PolyElement:
    """V_g (module docstring); needs *alg* with the absolute-angle placeholders."""
    c, q = alg.c, alg.q
    n = alg.syms.n_links
    height = alg.R.zero      # P_i.x
    mass = alg.R.zero        # sum of m x
    for i in range(1, n + 1):
        ca, sa = alg.cos_abs[i], alg.sin_abs[i]
        mass += c[f"MASS{i}"] * height + c[f"SR{i}"] * ca - sa * alg.linear("S0", i, q)
        if i in features.joint_mass:
            mass += c[f"MH{i}"] * height
        length = c[f"L{i}"]
        if i in features.hub_radius:    # the beam from r0 to r0 + L
            mass += c[f"R0{i}"] * c[f"MASS{i}"] * ca
            length = length + c[f"R0{i}"]
        if features.foreshortening:
            mass -= ca * QQ(1, 2) * alg.quadratic("TG", i, q, q)
            length = length - tip_shortening(alg, i)
        height = height + ca * length - sa * alg.linear("TIP", i, q)
    if features.payload_mass:
        mass += c["MP"] * height
    if features.payload_offset:     # the centre of mass at P_{n+1} + Rot(alpha_{n+1}) [PA, PB]
        tip = n + 1
        mass += c["MP"] * (c["PA"] * alg.cos_abs[tip] - c["PB"] * alg.sin_abs[tip])
    return -c["GRAV"] * mass


def gravity_force(alg: Algebra, Vg: PolyElement) -> list[PolyElement]:
    """F(q) = dV_g/dq, (NQ,)."""
    return [alg.dq(Vg, k) for k in range(len(alg.q))]
