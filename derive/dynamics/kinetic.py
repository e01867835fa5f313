"""The kinetic energy of an arm, exact in the chain kinematics, built recursively in link frames.

Kinematics (:mod:`flmgen.derive.dynamics.algebra`): P_1 = 0, P_{i+1} = P_i + Rot(alpha_i) [L_i, v_i(L_i)],
a point of link i at arclength s is P_i + Rot(alpha_i) [s, v_i(s)], v_i(s, t) = sum_k phi_ik(s)
delta_ik(t). With w_i = Rot(alpha_i)^T P_i', that point has the body-frame velocity

    w_i + alpha_i' [-v_i(s), s] + [0, v_i'(s)]        (' = d/dt),

and w_{i+1} = Rot(phi_i)^T u_i with u_i = w_i + b_i, b_i = alpha_i' [-v_i(L_i), L_i] + [0, v_i'(L_i)]
(the velocity of P_{i+1} in frame i). Integrating |.|^2 over s needs only the per-link constants of
:mod:`flmgen.derive.dynamics.features` (MASS, SR, JB, S0, S, M, TIP, SLOPE). w_i = sum_{j<i}
Rot(alpha_i - alpha_j)^T b_j, and a dot product of two such sums is sum_{j,k} b_j^T Rot(alpha_k -
alpha_j) b_k, so T is a polynomial in the relative-angle placeholders and in q, q' (no truncation in
delta). The hub inertia JH_i turns with alpha_i, the joint mass MH_i moves with P_i, the payload
(MP, JP) sits at P_{n+1} and turns with alpha_n + v_n'(L_n).

Foreshortening (one link, second order): a point moves to [s - u_f(s), v(s)] in the link frame,
u_f(s) = 1/2 int_0^s v'^2. Of what it adds to |r'|^2 only -2 alpha_1'^2 s u_f is of second order in
the elastic coordinates; integrated by parts it is -alpha_1'^2 delta^T G delta / 2 (centrifugal
stiffening), and the payload mass adds -alpha_1'^2 MP L u_f(L), u_f(L) = delta^T FS delta / 2.
"""

from __future__ import annotations

import itertools

from sympy import QQ
from sympy.polys.rings import PolyElement

from flmgen.derive.dynamics.algebra import Algebra
from flmgen.derive.dynamics.features import ArmFeatures

Frames = list  # [(frame j, [x, y])]: the vector sum_j Rot(alpha_i - alpha_j)^T [x, y] seen from frame i


def dot_sum(xs: Frames, ys: Frames, alg: Algebra) -> PolyElement:
    """(sum_j Rot(alpha_i - alpha_j)^T x_j) . (sum_k Rot(alpha_i - alpha_k)^T y_k) = sum x_j^T Rot(alpha_k - alpha_j) y_k.

    The frame i cancels.
    """
    out = alg.R.zero
    for (j, xv), (k, yv) in itertools.product(xs, ys):
        r = alg.rot(j, k)
        out += xv[0] * (r[0][0] * yv[0] + r[0][1] * yv[1]) + xv[1] * (r[1][0] * yv[0] + r[1][1] * yv[1])
    return out


def components(vs: Frames, i: int, alg: Algebra) -> list[PolyElement]:
    """Components in frame i of sum_j Rot(alpha_i - alpha_j)^T v_j."""
    out = [alg.R.zero, alg.R.zero]
    for j, v in vs:
        r = alg.rot(j, i)   # Rot(alpha_i - alpha_j); use its transpose
        out[0] += r[0][0] * v[0] + r[1][0] * v[1]
        out[1] += r[0][1] * v[0] + r[1][1] * v[1]
    return out


def angular_rates(alg: Algebra) -> list[PolyElement]:
    """alpha_i' = sum_{j<=i} theta_j' + sum_{j<i} v_j'(L_j)' (i = 1..n)."""
    out, acc = [], alg.R.zero
    for i in range(1, alg.syms.n_links + 1):
        acc = acc + alg.qd[i - 1]
        out.append(acc)
        acc = acc + alg.linear("SLOPE", i, alg.qd)
    return out


def kinetic_energy(alg: Algebra, features: ArmFeatures) -> PolyElement:
    """T(q, q') of the arm of *features* (module docstring), a polynomial of *alg*."""
    c, q, qd = alg.c, alg.q, alg.qd
    n = alg.syms.n_links
    half = QQ(1, 2)
    rates = angular_rates(alg)
    T = alg.R.zero
    w: Frames = []
    for i in range(1, n + 1):
        ad = rates[i - 1]
        # rho A int |w + alpha' [-v, s] + [0, v']|^2 ds
        link = (c[f"MASS{i}"] * dot_sum(w, w, alg) + ad**2 * (alg.quadratic("M", i, q, q) + c[f"JB{i}"])
                + alg.quadratic("M", i, qd, qd) + 2 * ad * alg.linear("S", i, qd))
        if w:
            wc = components(w, i, alg)
            link += (-2 * wc[0] * ad * alg.linear("S0", i, q)
                     + 2 * wc[1] * (ad * c[f"SR{i}"] + alg.linear("S0", i, qd)))
        T += half * link + half * c[f"JH{i}"] * ad**2
        if i in features.joint_mass:
            T += half * c[f"MH{i}"] * dot_sum(w, w, alg)
        b = [-ad * alg.linear("TIP", i, q), ad * c[f"L{i}"] + alg.linear("TIP", i, qd)]
        w = w + [(i, b)]    # u_i = w_i + b_i, the velocity of P_{i+1} (frame i); w_{i+1} = Rot(phi_i)^T u_i
    if features.payload_mass:
        T += half * c["MP"] * dot_sum(w, w, alg)
    if features.payload_inertia:
        T += half * c["JP"] * (rates[n - 1] + alg.linear("SLOPE", n, qd)) ** 2
    if features.foreshortening:
        T += foreshortening_energy(alg, features, rates[0])
    return T


def foreshortening_energy(alg: Algebra, features: ArmFeatures, rate: PolyElement) -> PolyElement:
    """-alpha_1'^2 (delta^T G delta / 2 + MP L u_f(L)), the second-order foreshortening terms of link 1."""
    q = alg.q
    stiffening = QQ(1, 2) * alg.quadratic("G", 1, q, q)
    if features.payload_mass:
        stiffening += alg.c["MP"] * alg.c["L1"] * tip_shortening(alg, 1)
    return -rate**2 * stiffening


def tip_shortening(alg: Algebra, link: int) -> PolyElement:
    """u_f(L) = delta^T FS delta / 2, the axial shortening of *link* at its tip (m)."""
    return QQ(1, 2) * alg.quadratic("FS", link, alg.q, alg.q)
