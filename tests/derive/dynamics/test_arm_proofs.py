"""The arm derivation's proofs reject what is wrong: an altered numerator, an altered divided difference
(one link and a chain), a kinetic energy that is not quadratic in the rates; the static stiffness is the
Jacobian of the static residual; and the placeholder algebra's chain rule against sympy's."""

from __future__ import annotations

import pytest
import sympy as sp
from sympy import QQ

from flmgen.derive.dynamics import factorisation
from flmgen.derive.dynamics.arm import algebra
from flmgen.derive.dynamics.equations import motion
from flmgen.derive.dynamics.equilibrium import static_equilibrium
from flmgen.derive.dynamics.features import ArmFeatures, make_symbols
from flmgen.derive.dynamics.kinetic import kinetic_energy
from flmgen.derive.dynamics.potential import gravity_energy, gravity_force, stiffness_and_damping
from flmgen.errors import DerivationError

FEATS = ArmFeatures(modes=(2,), damping=("kelvin_voigt",), payload_mass=True, gravity=True, foreshortening=True)
#: a vertical chain: gravity and foreshortening on two links, a joint mass and a payload
CHAIN = ArmFeatures(modes=(1, 2), joint_mass=(2,), payload_mass=True, gravity=True, foreshortening=True)


def _copy(rows):
    return [list(row) for row in rows]


def _parts(feats):
    syms = make_symbols(feats)
    alg = algebra(feats, syms)
    T = kinetic_energy(alg, feats)
    K, D = stiffness_and_damping(alg, feats)
    F = gravity_force(alg, gravity_energy(alg, feats))
    return alg, T, K, D, F, motion(alg, T)


@pytest.fixture(scope="module")
def parts():
    return _parts(FEATS)


@pytest.fixture(scope="module")
def chain_parts():
    return _parts(CHAIN)


def test_an_altered_numerator_is_rejected(parts):
    alg, T, K, D, F, mo = parts
    nums = factorisation.numerators(alg, mo.h, mo.C, K, D, gravity=True)  # proven
    for name in factorisation.PARAMETERISATIONS:
        N = _copy(nums[name])
        N[1][2] += QQ(1, 1000) * alg.c["K_1_1_1"]
        with pytest.raises(DerivationError, match="not exact"):
            factorisation.prove_numerator(alg, N, mo.h, K, D, name, gravity=True)


def test_a_joint_angle_column_is_rejected_without_gravity(parts):
    alg, T, K, D, F, mo = parts
    N = _copy(factorisation.numerators(alg, mo.h, mo.C, K, D, gravity=True)["christoffel"])
    # a term on theta's column, compensated on theta''s: still exact, but theta's column no longer vanishes
    N[1][0] += alg.qd[0]
    N[1][1] -= alg.q[0]
    with pytest.raises(DerivationError, match="joint-angle column"):
        factorisation.prove_numerator(alg, N, mo.h, K, D, "moved", gravity=False)


def test_altered_divided_differences_are_rejected(parts):
    alg, T, K, D, F, mo = parts
    gamma = factorisation.gravity_gamma(alg, F)
    factorisation.prove_gravity(alg, F, gamma)  # proven
    for r, k, delta in ((0, 0, alg.c["GRAV"]), (1, 2, alg.q[1]), (2, 1, QQ(1, 10**9) * alg.c["TG_1_1_2"])):
        bad = _copy(gamma)
        bad[r][k] += delta * (alg.g[sp.Symbol("sinc_half1", real=True)] if k == 0 else 1)
        with pytest.raises(DerivationError, match="not exact"):
            factorisation.prove_gravity(alg, F, bad)
    shifted = [e + alg.c["GRAV"] for e in F]  # F(0) != 0: Gamma(q, 0) q = F(q) would fail
    with pytest.raises(DerivationError):
        factorisation.prove_gravity(alg, shifted, factorisation.gravity_gamma(alg, shifted))


def test_altered_divided_differences_of_a_chain_are_rejected(chain_parts):
    alg, T, K, D, F, mo = chain_parts
    gamma = factorisation.gravity_gamma(alg, F)
    factorisation.prove_gravity(alg, F, gamma)  # proven: every absolute angle, the tip slopes in alpha_2
    sinc2 = alg.g[sp.Symbol("sinc_half2", real=True)]
    # theta_2 and the slope coordinate delta1_1 (q[2]) both enter alpha_2: a sinc(d_2) term moved from one
    # column to the other is still a multiple of sinc(d_2) but no longer sinc(d_2) (alpha_2 - alpha_2,e)
    moved = _copy(gamma)
    part = moved[0][1]
    moved[0][1] = alg.R.zero
    moved[0][2] += part
    with pytest.raises(DerivationError, match="sinc"):
        factorisation.prove_gravity(alg, F, moved)
    for r, k, delta in ((0, 1, alg.c["GRAV"] * sinc2 * alg.c["SLOPE_1_1"]), (3, 4, QQ(1, 10**9) * alg.c["TG_2_1_2"])):
        bad = _copy(gamma)
        bad[r][k] += delta
        with pytest.raises(DerivationError):
            factorisation.prove_gravity(alg, F, bad)


def test_a_kinetic_energy_not_quadratic_in_the_rates_is_rejected(parts):
    alg, T, *_ = parts
    with pytest.raises(DerivationError, match="q'\\^T M q'"):
        motion(alg, T + alg.qd[0] ** 3)
    with pytest.raises(DerivationError, match="q'\\^T M q'"):
        motion(alg, T + alg.q[1] * alg.qd[0])     # a gyroscopic term linear in the rates


@pytest.mark.parametrize("which", ["one link", "chain"])
def test_the_static_stiffness_is_the_jacobian_of_the_static_residual(which, parts, chain_parts):
    alg, T, K, D, F, mo = parts if which == "one link" else chain_parts
    residual, stiffness, torque = static_equilibrium(alg, K, F)
    nl, nq = alg.syms.n_links, len(alg.q)
    e = [alg.expr(p) for p in residual]
    for i, row in enumerate(stiffness):
        for j, k in enumerate(range(nl, nq)):
            assert sp.expand(alg.expr(row[j]) - sp.diff(e[i], alg.syms.q[k])) == 0
    assert [alg.expr(p) for p in torque] == [alg.expr(F[i]) for i in range(nl)]
    # one link: the residual is linear in delta (one Newton step is exact); a chain: it is not (alpha_2
    # depends on link 1's deltas through the tip slope)
    linear = all(alg.dq(alg.dq(p, k), m) == 0 for p in residual for k in range(nl, nq) for m in range(nl, nq))
    assert linear == (which == "one link")


def test_the_chain_rule_through_the_placeholders_is_sympys():
    feats = ArmFeatures(modes=(1, 2), gravity=False)
    syms = make_symbols(feats)
    alg = algebra(feats, syms)
    # a polynomial in q, q' and the relative placeholders, differentiated both ways
    p = alg.cos[(1, 2)] * alg.q[3] ** 2 * alg.qd[0] + alg.sin[(1, 2)] * alg.c["SLOPE_1_1"] * alg.q[2]
    e = alg.expr(p)
    for k in range(len(syms.q)):
        assert sp.expand(alg.expr(alg.dq(p, k)) - sp.diff(e, syms.q[k])) == 0
    dt = sum((sp.diff(e, a) * b for a, b in zip(syms.q + syms.qd, syms.qd + syms.qdd)), sp.Integer(0))
    assert sp.expand(alg.expr(alg.ddt(p)) - dt) == 0


def test_the_chain_rule_through_the_absolute_angle(parts):
    alg, *_ = parts
    syms = alg.syms
    p = alg.cos_abs[1] * alg.q[1] * alg.qd[2] + alg.sin_abs[1] ** 2 * alg.c["TG_1_1_2"]
    e = alg.expr(p)
    for k in range(len(syms.q)):
        assert sp.expand(alg.expr(alg.dq(p, k)) - sp.diff(e, syms.q[k])) == 0
