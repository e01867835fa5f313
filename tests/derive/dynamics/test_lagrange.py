"""The Euler-Lagrange derivation against a second, independent route.

Route 2 builds the kinetic energy with sympy.physics.mechanics (a hub frame
rotating about N.z, the beam point's inertial velocity from the vector
derivative, omega x r included), uses concrete polynomial admissible shapes
integrated exactly, and forms Lagrange's equations with LagrangesMethod.
"""

from __future__ import annotations

import sympy as sp
import sympy.physics.mechanics as me
from lagrange_route import christoffel_matrix, derive_equations


def test_second_derivation_route_agrees():
    n = 2
    eqs = derive_equations(n)
    syms = eqs.syms
    I_H, rhoA, EI, L, s = sp.symbols("I_H rhoA EI L s", positive=True)
    shapes = [(s / L) ** 2, (s / L) ** 3]

    th = me.dynamicsymbols("th")
    ds = me.dynamicsymbols("d1:3")
    N = me.ReferenceFrame("N")
    B = N.orientnew("B", "Axis", [th, N.z])
    v = sum(p * d for p, d in zip(shapes, ds))
    r = s * B.x + v * B.y
    vel = r.dt(N)
    T = I_H * th.diff() ** 2 / 2 + sp.integrate(sp.expand(rhoA * vel.dot(vel) / 2), (s, 0, L))
    V = sp.integrate(sp.expand(EI * sp.diff(v, s, 2) ** 2 / 2), (s, 0, L))
    lm = me.LagrangesMethod(sp.simplify(T - V), [th, *ds])
    lm.form_lagranges_equations()

    consts = syms.constants
    values = {consts["I_H"]: I_H, consts["J_B"]: rhoA * L**3 / 3, consts["L"]: L}
    for i in range(1, n + 1):
        pi = shapes[i - 1]
        values[consts[f"S_{i}"]] = sp.integrate(rhoA * s * pi, (s, 0, L))
        for j in range(i, n + 1):
            pj = shapes[j - 1]
            values[consts[f"M_{i}_{j}"]] = sp.integrate(rhoA * pi * pj, (s, 0, L))
            values[consts[f"K_{i}_{j}"]] = sp.integrate(EI * sp.diff(pi, s, 2) * sp.diff(pj, s, 2), (s, 0, L))
    to_dyn = {syms.q[0]: th, syms.qd[0]: th.diff()}
    for k, d in enumerate(ds, start=1):
        to_dyn[syms.q[k]] = d
        to_dyn[syms.qd[k]] = d.diff()

    M1 = eqs.M.subs(values).subs(to_dyn)
    rhs1 = (-(eqs.h + eqs.K * sp.Matrix(syms.q))).subs(values).subs(to_dyn)
    assert (M1 - lm.mass_matrix).applyfunc(sp.simplify) == sp.zeros(3, 3)
    assert (rhs1 - lm.forcing).applyfunc(sp.simplify) == sp.zeros(3, 1)


def test_structure_and_christoffel_properties():
    eqs = derive_equations(3)
    syms = eqs.syms
    # theta enters nothing: the manipulator is invariant to rotations of the hub.
    for m in (eqs.M, eqs.h, eqs.K, eqs.C):
        assert not any(e.has(syms.q[0]) for e in m)
    assert eqs.M == eqs.M.T
    assert eqs.K[0, :] == sp.zeros(1, 4) and eqs.K[:, 0] == sp.zeros(4, 1)
    # h is quadratic in the velocities: h(q, 2 q') = 4 h(q, q').
    scale = {v: 2 * v for v in syms.qd}
    assert (eqs.h.subs(scale, simultaneous=True) - 4 * eqs.h).applyfunc(sp.expand) == sp.zeros(4, 1)
    # C from Christoffel symbols, rebuilt here from the definition.
    assert christoffel_matrix(eqs.M, syms.q, syms.qd) == eqs.C
    qd = sp.Matrix(syms.qd)
    assert (eqs.C * qd - eqs.h).applyfunc(sp.expand) == sp.zeros(4, 1)
    # energy = q'^T M q' / 2 + q^T K q / 2
    q = sp.Matrix(syms.q)
    assert sp.expand((qd.T * eqs.M * qd / 2 + q.T * eqs.K * q / 2)[0] - eqs.energy) == 0
