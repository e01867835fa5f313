"""The kinetic energy of an arm, exact in the chain kinematics, built recursively in link frames.

Kinematics (:mod:`flmgen.derive.dynamics.algebra`): P_1 = 0, P_{i+1} = P_i + Rot(alpha_i) [L_i, v_i(L_i)],
a point of link i at arclength s is P_i + Rot(alpha_i) [s, v_i(s)] (with a hub radius r0_i: s -> r0_i + s
in the first component, :func:`hub_radius_link`, and P_{i+1} = P_i + Rot(alpha_i) [r0_i + L_i, v_i(L_i)]), v_i(s, t) = sum_k phi_ik(s)
delta_ik(t). With w_i = Rot(alpha_i)^T P_i', that point has the body-frame velocity

    w_i + alpha_i' [-v_i(s), s] + [0, v_i'(s)]        (' = d/dt),

and w_{i+1} = Rot(phi_i)^T u_i with u_i = w_i + b_i, b_i = alpha_i' [-v_i(L_i), L_i] + [0, v_i'(L_i)]
(the velocity of P_{i+1} in frame i). Integrating |.|^2 over s needs only the per-link constants of
:mod:`flmgen.derive.dynamics.features` (MASS, SR, JB, S0, S, M, TIP, SLOPE). w_i = sum_{j<i}
Rot(alpha_i - alpha_j)^T b_j, and a dot product of two such sums is sum_{j,k} b_j^T Rot(alpha_k -
alpha_j) b_k, so T is a polynomial in the relative-angle placeholders and in q, q' (no truncation in
delta). The hub inertia JH_i turns with alpha_i, the joint mass MH_i moves with P_i, the payload
(MP, JP) sits at P_{n+1} and turns with alpha_{n+1} = alpha_n + v_n'(L_n); with an offset [a, b] its
centre of mass is at P_{n+1} + Rot(alpha_{n+1}) [a, b] (the tip frame n + 1 of the algebra), JP about it.

Foreshortening (exact): a point of link i moves to [s - u_f(s), v_i(s)] in the link frame, the
arclength kept (inextensible), u_f(s) = 1/2 int_0^s v_i'^2 = delta_i^T P(s) delta_i / 2 with
P_jk(s) = int_0^s phi_j' phi_k' (:mod:`flmgen.derive.dynamics.features`). Its body-frame velocity is

    w_i + alpha_i' [-v_i, s - u_f] + [-u_f', v_i'],

and rho A int |.|^2 ds is, exactly (' = d/dt, the integrals of u_f by their modal constants),

    MASS |w|^2 + 2 w.x (-alpha' S0.delta - delta^T TG delta') + 2 w.y (alpha' (SR - delta^T TG delta / 2)
    + S0.delta') + alpha'^2 (JB - delta^T G delta + rho A int u_f^2 + delta^T M delta)
    + 2 alpha' (S.delta' - rho A int u_f v' + rho A int v u_f') + rho A int u_f'^2 + delta'^T M delta',

rho A int u_f^2 = 1/4 sum FF_jklm delta_j delta_k delta_l delta_m, rho A int u_f'^2 = sum FF_jklm
delta_j delta_k' delta_l delta_m', rho A int u_f v' = 1/2 sum FV_jkl delta_j delta_k delta_l',
rho A int v u_f' = sum FV_jkl delta_l delta_j delta_k'. The tip P_{i+1} is at [L_i - u_f(L_i), v_i(L_i)]
(u_f(L) = delta^T FS delta / 2), so b_i = alpha_i' [-v_i(L_i), L_i - u_f(L_i)] + [-u_f(L_i)', v_i'(L_i)]
carries the joint masses and the payload there. Then T = 1/2 q'^T M(q) q' with M(q) = int rho A J^T J ds
+ the hub, joint-mass and payload terms, J = dr/dq: a Gram matrix (positive definite for every q,
README). To second order in the elastic coordinates only -alpha'^2 delta^T G delta / 2 (centrifugal
stiffening) and the payload's -alpha'^2 MP L u_f(L) remain of it.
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
    """alpha_i' = sum_{j<=i} theta_j' + sum_{j<i} v_j'(L_j)' (i = 1..n; a locked theta_j' is zero)."""
    out, acc = [], alg.R.zero
    for i in range(1, alg.syms.n_links + 1):
        acc = acc + alg.joint_angle(i, alg.qd)
        out.append(acc)
        acc = acc + alg.linear("SLOPE", i, alg.qd)
    return out


def kinetic_energy(alg: Algebra, features: ArmFeatures) -> PolyElement:
    """T(q, q') of the arm of *features* (module docstring), a polynomial of *alg*."""
    c, q, qd = alg.c, alg.q, alg.qd
    n = alg.syms.n_links
    half = QQ(1, 2)
    rates = angular_rates(alg)
    fore = features.foreshortening
    T = alg.R.zero
    w: Frames = []
    for i in range(1, n + 1):
        ad = rates[i - 1]
        # rho A int |w + alpha' [-v, s] + [0, v']|^2 ds
        link = (c[f"MASS{i}"] * dot_sum(w, w, alg) + ad**2 * (alg.quadratic("M", i, q, q) + c[f"JB{i}"])
                + alg.quadratic("M", i, qd, qd) + 2 * ad * alg.linear("S", i, qd))
        if fore:
            link += foreshortened_link(alg, i, ad)
        if w:
            wc = components(w, i, alg)
            link += (-2 * wc[0] * ad * alg.linear("S0", i, q)
                     + 2 * wc[1] * (ad * c[f"SR{i}"] + alg.linear("S0", i, qd)))
            if fore:    # rho A int -u_f' (along x) and -alpha' u_f (along y)
                link += (-2 * wc[0] * alg.quadratic("TG", i, q, qd)
                         - wc[1] * ad * alg.quadratic("TG", i, q, q))
        if i in features.hub_radius:
            link += hub_radius_link(alg, i, ad, w, fore)
        T += half * link + half * c[f"JH{i}"] * ad**2
        if i in features.joint_mass:
            T += half * c[f"MH{i}"] * dot_sum(w, w, alg)
        b = [-ad * alg.linear("TIP", i, q), ad * c[f"L{i}"] + alg.linear("TIP", i, qd)]
        if fore:        # the tip at [L - u_f(L), v(L)]
            b = [b[0] - alg.quadratic("FS", i, q, qd), b[1] - ad * tip_shortening(alg, i)]
        if i in features.hub_radius:    # ... + [r0, 0]
            b = [b[0], b[1] + ad * c[f"R0{i}"]]
        w = w + [(i, b)]    # u_i = w_i + b_i, the velocity of P_{i+1} (frame i); w_{i+1} = Rot(phi_i)^T u_i
    tip_rate = rates[n - 1] + alg.linear("SLOPE", n, qd)
    if features.payload_mass:
        T += half * c["MP"] * dot_sum(w, w, alg)
        if features.payload_offset:
            # the centre of mass at P_{n+1} + Rot(alpha_{n+1}) [a, b]: its velocity in the tip frame n + 1
            # is Rot(alpha_{n+1})^T P_{n+1}' + alpha_{n+1}' [-b, a]
            a_, b_ = c["PA"], c["PB"]
            T += c["MP"] * dot_sum(w, [(n + 1, [-b_ * tip_rate, a_ * tip_rate])], alg)
            T += half * c["MP"] * (a_**2 + b_**2) * tip_rate**2
    if features.payload_inertia:
        T += half * c["JP"] * tip_rate**2
    for i in features.elastic:  # the rotor turns with its carrier (alpha_i - theta_i) and by its own theta_m_i
        T += half * c[f"JR{i}"] * (rates[i - 1] - alg.joint_angle(i, qd) + qd[alg.syms.driven[i - 1]]) ** 2
    return T


def hub_radius_link(alg: Algebra, link: int, rate: PolyElement, w: Frames, fore: bool) -> PolyElement:
    """What the hub radius r0 adds to rho A int |r'|^2 ds of *link* in its own frame, exact.

    The beam point at [r0 + s - u_f, v] adds alpha' r0 to the y component of the body-frame velocity
    (module docstring), so rho A int |.|^2 gains 2 alpha' r0 (MASS w.y + alpha' (SR - delta^T TG delta / 2)
    + S0.delta') + alpha'^2 r0^2 MASS (the TG term with foreshortening only).
    """
    c, q, qd = alg.c, alg.q, alg.qd
    r0 = c[f"R0{link}"]
    along = rate * c[f"SR{link}"] + alg.linear("S0", link, qd)
    if w:
        along += c[f"MASS{link}"] * components(w, link, alg)[1]
    if fore:
        along -= rate * QQ(1, 2) * alg.quadratic("TG", link, q, q)
    return 2 * rate * r0 * along + rate**2 * r0**2 * c[f"MASS{link}"]


def foreshortened_link(alg: Algebra, link: int, rate: PolyElement) -> PolyElement:
    """What u_f adds to rho A int |r'|^2 ds of *link* in its own frame (module docstring):
    alpha'^2 (-delta^T G delta + rho A int u_f^2) + rho A int u_f'^2 + 2 alpha' (rho A int v u_f' -
    rho A int u_f v'), exact."""
    q, qd = alg.q, alg.qd
    idx = alg.syms.link_deltas[link - 1]
    fv, ff = foreshortening_constants(alg, link)
    zero = alg.R.zero
    uf2 = ufd2 = cross = zero
    for (a, ja), (b, jb) in itertools.product(enumerate(idx), enumerate(idx)):
        for m, jm in enumerate(idx):
            # rho A int v u_f' - rho A int u_f v' (FV_abm: P_ab against phi_m)
            cross += fv[a, b, m] * (q[jm] * q[ja] * qd[jb] - QQ(1, 2) * q[ja] * q[jb] * qd[jm])
        for (d, jd), (e, je) in itertools.product(enumerate(idx), enumerate(idx)):
            coeff = ff[a, b, d, e]
            uf2 += coeff * q[ja] * q[jb] * q[jd] * q[je]
            ufd2 += coeff * q[ja] * qd[jb] * q[jd] * qd[je]
    return rate**2 * (-alg.quadratic("G", link, q, q) + QQ(1, 4) * uf2) + ufd2 + 2 * rate * cross


def foreshortening_constants(alg: Algebra, link: int) -> tuple[dict, dict]:
    """FV and FF of *link* as full symmetric tables over 0-based mode indices: fv[a, b, m] =
    FV_{link}_{a}_{b}_{m} (P_ab symmetric), ff[a, b, d, e] = FF (symmetric in each pair and between
    the pairs)."""
    n = len(alg.syms.link_deltas[link - 1])
    c = alg.c
    fv, ff = {}, {}
    for a, b in itertools.product(range(n), range(n)):
        j, k = min(a, b) + 1, max(a, b) + 1
        for m in range(n):
            fv[a, b, m] = c[f"FV_{link}_{j}_{k}_{m + 1}"]
        for d, e in itertools.product(range(n), range(n)):
            p1, p2 = sorted([(j, k), (min(d, e) + 1, max(d, e) + 1)])
            ff[a, b, d, e] = c[f"FF_{link}_{p1[0]}_{p1[1]}_{p2[0]}_{p2[1]}"]
    return fv, ff


def tip_shortening(alg: Algebra, link: int) -> PolyElement:
    """u_f(L) = delta^T FS delta / 2, the axial shortening of *link* at its tip (m)."""
    return QQ(1, 2) * alg.quadratic("FS", link, alg.q, alg.q)
