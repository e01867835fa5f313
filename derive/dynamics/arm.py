"""The one derivation of an arm: :func:`derive_arm` (n >= 1 links, every option), checked and proven.

    M(q) q'' + h(q, q') + K q + D q' + F(q) + Ff(q') = E u

(E = [I; 0] for torque inputs; the joints' drives, friction and motors:
:mod:`flmgen.derive.dynamics.drive`)

from the exact kinetic energy of the chain kinematics (:mod:`flmgen.derive.dynamics.kinetic`), the
bending, damping and gravity terms (:mod:`flmgen.derive.dynamics.potential`) and Lagrange's equations
(:mod:`flmgen.derive.dynamics.equations`), with both SDC numerators and the gravity divided differences
(:mod:`flmgen.derive.dynamics.factorisation`) and the static equilibrium
(:mod:`flmgen.derive.dynamics.equilibrium`). Everything is derived and proven on placeholder
polynomials (:mod:`flmgen.derive.dynamics.algebra`) and handed out as sympy expressions in the named
constants (:mod:`flmgen.derive.dynamics.features`) and cos/sin of the angles.

Without gravity only angle differences enter: theta_1 enters nothing, theta_2..theta_n only M and C,
K and D have zero joint rows and columns, so the joint-angle columns of every numerator vanish and
A(x) x = A(x) (x - x_ref) for any joint-angle reference (checked). Gravity and foreshortening are
derived for every arm.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import sympy as sp

from flmgen.derive.dynamics import drive, equilibrium, factorisation
from flmgen.derive.dynamics.algebra import Algebra
from flmgen.derive.dynamics.equations import acceleration_numerator, jacobian_parts, motion
from flmgen.derive.dynamics.features import ArmFeatures, ArmSymbols, check_features, make_symbols
from flmgen.derive.dynamics.kinetic import kinetic_energy, tip_shortening
from flmgen.derive.dynamics.potential import elastic_energy, gravity_energy, gravity_force, stiffness_and_damping
from flmgen.errors import DerivationError


@dataclass(frozen=True)
class ArmEquations:
    """The equations of an arm as sympy expressions (NQ coordinates, NS = 2 NQ states, NL links, NJ free
    joints (NL without locked joints), NE elastic joints, NM = NQ - NJ - NE modal coordinates, NR = NE + NM
    unknowns of the static equilibrium).

    Attributes
    ----------
    features : ArmFeatures
    syms : ArmSymbols
    M, C, K, D : sympy.Matrix, (NQ, NQ)
        Mass matrix, Christoffel matrix (C q' = h, M' - 2C skew), stiffness, damping.
    h, F : sympy.Matrix, (NQ, 1)
        Coriolis and centrifugal vector; gravity force dV_g/dq (zero without gravity).
    friction : sympy.Matrix, (NQ, 1)
        The joints' Coulomb friction Ff (:mod:`flmgen.derive.dynamics.drive`; zero without it).
    input_matrix : sympy.Matrix, (NQ, NJ)
        E: the inputs enter as E u (the identity on the joint rows; a motor's gain KM_i).
    outputs, tips : list of sympy.Expr, (NL,)
        y_i = alpha_i + v_i(L_i)/L_i (rad) and v_i(L_i) (m).
    tip_position : sympy.Matrix, (2, 1)
        Position of the last tip (m, the beam's tip: r0 + L - u_f(L) along its link, without a payload
        offset), x along theta_1 = 0.
    numerators : dict of str -> sympy.Matrix, (NQ, NS)
        ``christoffel`` and ``paper``: N x = -h - K q - D q' - F(q) - Ff(q'), proven.
    gravity_gamma : sympy.Matrix, (NQ, NQ), or None
        Gamma(q, q_eq) with F(q) - F(q_eq) = Gamma (q - q_eq), proven (None without gravity).
    equilibrium_residual : sympy.Matrix, (NR, 1)
    equilibrium_stiffness : sympy.Matrix, (NR, NR)
    equilibrium_torque : sympy.Matrix, (NJ, 1)
        The static equilibrium at joint angles theta_eq: residual(theta_eq, z_eq) = 0 (N m on the elastic
        joints' rows, N on the modal ones) with its Jacobian in the unknowns z_eq (the rotor angles and
        delta_eq), the holding inputs (N m, or V for a motor), all in q_eq
        (:mod:`flmgen.derive.dynamics.equilibrium`).
    jacobian_rhs : sympy.Matrix, (NQ, NS)
        d r / d x, r = -h - K q - D q' - F(q) - Ff(q').
    mass_derivative_qdd : sympy.Matrix, (NQ, NQ)
        [i, k] = sum_j dM_ij/dq_k q''_j (in the symbols ``NAME_ddot``).
    M_rest : sympy.Matrix, (NQ, NQ)
        M at q = 0 (constants only).
    energy : sympy.Expr
        T + V + V_g (J).
    """

    features: ArmFeatures
    syms: ArmSymbols
    M: sp.Matrix
    C: sp.Matrix
    K: sp.Matrix
    D: sp.Matrix
    h: sp.Matrix
    F: sp.Matrix
    friction: sp.Matrix
    input_matrix: sp.Matrix
    outputs: list
    tips: list
    tip_position: sp.Matrix
    numerators: dict
    gravity_gamma: sp.Matrix | None
    equilibrium_residual: sp.Matrix
    equilibrium_stiffness: sp.Matrix
    equilibrium_torque: sp.Matrix
    jacobian_rhs: sp.Matrix
    mass_derivative_qdd: sp.Matrix
    M_rest: sp.Matrix
    energy: sp.Expr


def algebra(features: ArmFeatures, syms: ArmSymbols) -> Algebra:
    """The ring of the derivation of *features* (with gravity: the absolute angles, q_eq and the
    placeholders of the equilibrium and of the divided differences)."""
    tip = features.payload_offset
    if not features.gravity:
        return Algebra(syms, tip_frame=tip)
    return Algebra(syms, absolute=True, variables=syms.q_eq, placeholders=factorisation.placeholders(syms, tip),
                   tip_frame=tip)


@lru_cache(maxsize=32)
def derive_arm(features: ArmFeatures) -> ArmEquations:
    """Derive, check and prove the equations of the arm of *features* (module docstring).

    Raises
    ------
    DerivationError
        *features* describe no arm this derivation builds, or a check or proof fails.
    """
    check_features(features)
    syms = make_symbols(features)
    alg = algebra(features, syms)
    nq, nj = len(syms.q), syms.n_joints
    gravity = features.gravity
    T = kinetic_energy(alg, features)
    K, D = stiffness_and_damping(alg, features)
    V = elastic_energy(alg, K)
    Vg = gravity_energy(alg, features) if gravity else alg.R.zero
    F = gravity_force(alg, Vg) if gravity else [alg.R.zero] * nq
    mo = motion(alg, T)
    nums = factorisation.numerators(alg, mo.h, mo.C, K, D, gravity)
    gamma = None
    if gravity:
        gamma = factorisation.gravity_gamma(alg, F)
        factorisation.prove_gravity(alg, F, gamma, unloaded=not (features.locked or features.payload_offset))
    elif syms.joints[0] is not None:    # (a locked joint 1 has no angle: the arm is clamped to the ground)
        th1 = syms.q[syms.joints[0]]
        polys = [e for m in (mo.M, mo.C, *nums.values()) for row in m for e in row] + mo.h
        if any(alg.has(e, th1) for e in polys):
            raise DerivationError("theta_1 enters the dynamics (it must not without gravity: rotational invariance)")
    r = acceleration_numerator(alg, mo, K, D, F)
    jac, dmq = jacobian_parts(alg, mo, r)
    residual, stiffness, torque = equilibrium.static_equilibrium(alg, K, F)
    to_eq = dict(zip(syms.q, syms.q_eq))

    numerators = {name: alg.matrix(N) for name, N in nums.items()}
    gamma_expr = None
    if gamma is not None:
        gamma_expr = alg.matrix(gamma)
        gamma0 = factorisation.at_origin(gamma_expr, syms)
        for N in numerators.values():
            for i in range(nq):
                for k in range(nq):
                    N[i, 2 * k] -= gamma0[i, k]
    Ff, E = drive.coulomb_force(features, syms), drive.input_matrix(features, syms)
    if features.coulomb_friction:
        Nf = drive.coulomb_numerator(features, syms)
        drive.prove_coulomb(Ff, Nf, syms)
        numerators = {name: N + Nf for name, N in numerators.items()}
    outputs, tips, tip_position = kinematics(alg, features)
    nr = len(equilibrium.unknowns(syms))
    jac_expr = alg.matrix(jac)
    if features.coulomb_friction:
        jac_expr -= Ff.jacobian(sp.Matrix(syms.x))
    holding = [alg.expr(e).xreplace(to_eq) / E[i, i] for i, e in enumerate(torque)]
    return ArmEquations(
        features=features, syms=syms, M=alg.matrix(mo.M), C=alg.matrix(mo.C), K=alg.matrix(K), D=alg.matrix(D),
        h=sp.Matrix([alg.expr(e) for e in mo.h]), F=sp.Matrix([alg.expr(e) for e in F]), friction=Ff,
        input_matrix=E,
        outputs=outputs, tips=tips, tip_position=tip_position, numerators=numerators, gravity_gamma=gamma_expr,
        equilibrium_residual=sp.Matrix(nr, 1, [alg.expr(e).xreplace(to_eq) for e in residual]),
        equilibrium_stiffness=alg.matrix(stiffness).xreplace(to_eq) if nr else sp.zeros(0, 0),
        equilibrium_torque=sp.Matrix(nj, 1, holding),
        jacobian_rhs=jac_expr, mass_derivative_qdd=alg.matrix(dmq),
        M_rest=m_rest(alg, mo.M),
        energy=alg.expr(T + V + Vg))


def m_rest(alg: Algebra, M: list) -> sp.Matrix:
    """M at q = 0, constants only: the placeholders at 1 and 0, or, with locked joints (angles ANGLE{i} in
    the frames at rest), M's expression at q = 0."""
    if not any(j is None for j in alg.syms.joints):
        return sp.Matrix([[alg.at_rest(e).as_expr() for e in row] for row in M])
    return alg.matrix(M).xreplace({v: sp.Integer(0) for v in alg.syms.q})


def kinematics(alg: Algebra, features: ArmFeatures) -> tuple[list, list, sp.Matrix]:
    """Outputs y_i = alpha_i + v_i(L_i)/L_i, tips v_i(L_i) (NL each) and the last tip's position (2, 1)."""
    syms = alg.syms
    cs = syms.constants
    outputs, tips = [], []
    pos = sp.zeros(2, 1)
    for i in range(1, syms.n_links + 1):
        alpha = alg.absolute_expr[i]
        tip = alg.linear_expr("TIP", i)
        outputs.append(sp.expand(alpha + tip / cs[f"L{i}"]))
        tips.append(sp.expand(tip))
        length = cs[f"L{i}"] - (alg.expr(tip_shortening(alg, i)) if features.foreshortening else 0)
        if i in features.hub_radius:
            length += cs[f"R0{i}"]
        rot = sp.Matrix([[sp.cos(alpha), -sp.sin(alpha)], [sp.sin(alpha), sp.cos(alpha)]])
        pos += rot * sp.Matrix([length, tip])
    return outputs, tips, pos.applyfunc(sp.expand)
