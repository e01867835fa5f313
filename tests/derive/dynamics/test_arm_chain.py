"""Chains: derive_arm against the chain derivation as it was before the arm derivation replaced it
(derive/dynamics/chain.py at BASE_COMMIT, loaded from git), Kelvin-Voigt damping on a chain link, the
naming rule, and what the derivation refuses."""

from __future__ import annotations

import functools
import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from flmgen.derive.dynamics.algebra import Algebra
from flmgen.derive.dynamics.arm import derive_arm
from flmgen.derive.dynamics.features import (
    ArmFeatures,
    constant_names,
    coord_names,
    input_names,
    make_symbols,
    output_names,
    state_names,
)
from flmgen.derive.dynamics.potential import gravity_energy, gravity_force
from flmgen.errors import DerivationError

pytestmark = pytest.mark.numerics

REPO = Path(__file__).resolve().parents[3]
#: the last commit with the chain's own derivation
BASE_COMMIT = "478f03a"
RTOL = 1e-12

#: (modes, joint masses, payload mass, payload inertia, modally damped links)
CASES = {
    "arm2-damped": ((2, 2), (2,), True, True, (2,)),
    "rigid-middle": ((1, 0, 1), (2, 3), True, False, (1, 3)),
    "rigid-first": ((0, 2), (2,), False, True, (2,)),
}


@functools.cache
def old_chain_module(tmp: str):
    try:
        text = subprocess.run(["git", "show", f"{BASE_COMMIT}:derive/dynamics/chain.py"], cwd=REPO,
                              capture_output=True, text=True, check=True, timeout=60).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    path = Path(tmp) / "old_chain.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location("_old_chain_derivation", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def _fields(eqs) -> dict:
    return {"M": eqs.M, "h": eqs.h, "C": eqs.C, "K": eqs.K, "D": eqs.D, **eqs.numerators,
            "outputs": sp.Matrix(eqs.outputs), "tips": sp.Matrix(eqs.tips), "tip_position": eqs.tip_position,
            "energy": sp.Matrix([eqs.energy]), "jacobian_rhs": eqs.jacobian_rhs,
            "mass_derivative_qdd": eqs.mass_derivative_qdd, "M_rest": eqs.M_rest}


@pytest.mark.parametrize("case", sorted(CASES))
def test_chain_equations_are_the_chain_derivations(case, tmp_path_factory):
    old_mod = old_chain_module(str(tmp_path_factory.mktemp("oldchain")))
    if old_mod is None:
        pytest.skip(f"commit {BASE_COMMIT} is not available")
    modes, jm, pm, pi, damped = CASES[case]
    old = old_mod.derive_chain(old_mod.ChainFeatures(modes=modes, joint_mass=jm, payload_mass=pm, payload_inertia=pi,
                                                     damped=damped))
    new = derive_arm(ArmFeatures(modes=modes, joint_mass=jm, payload_mass=pm, payload_inertia=pi,
                                 damping=tuple("modal" if i in damped else None for i in range(1, len(modes) + 1))))
    assert [s.name for s in new.syms.x] == [s.name for s in old.syms.x]
    assert set(new.syms.constants) == set(old.syms.constants)
    # both to the same sympy symbols by name, then the same numbers for the constants
    rng = np.random.default_rng(5)
    values = {name: rng.uniform(0.5, 2.0) for name in sorted(new.syms.constants)}
    args = list(new.syms.x) + list(new.syms.qdd)
    rename = {s: sp.Symbol(s.name, real=True) for s in list(old.syms.x) + list(old.syms.qdd)}
    rename.update({s: new.syms.constants[name] for name, s in old.syms.constants.items()})
    sub = {new.syms.constants[k]: sp.Float(v) for k, v in values.items()}
    old_f, new_f = _fields(old), _fields(new)
    assert set(old_f) == set(new_f)
    points = rng.normal(size=(5, len(args)))
    for key in sorted(new_f):
        a = sp.lambdify(args, new_f[key].xreplace(sub))
        b = sp.lambdify(args, old_f[key].xreplace(rename).xreplace(sub))
        for p in points:
            va, vb = np.array(a(*p), dtype=float), np.array(b(*p), dtype=float)
            assert va.shape == vb.shape, key
            assert np.all(np.abs(va - vb) <= RTOL * max(np.abs(vb).max(), 1e-300)), key


def test_kelvin_voigt_on_a_chain_link():
    arm = derive_arm(ArmFeatures(modes=(2, 1), joint_mass=(2,), damping=("kelvin_voigt", "modal"), payload_mass=True))
    c = arm.syms.constants
    D = arm.D
    assert D[2:4, 2:4] == sp.Matrix([[c["D_1_1_1"], c["D_1_1_2"]], [c["D_1_1_2"], c["D_1_2_2"]]])
    assert D[4, 4] == c["D_2_1_1"] and D[:2, :] == sp.zeros(2, 5) and D[2:4, 4] == sp.zeros(2, 1)
    # both numerators factorise r = -h - K q - D q' at random states and constants
    rng = np.random.default_rng(8)
    sub = {s: sp.Float(rng.uniform(0.5, 2.0)) for s in c.values()}
    x = sp.Matrix(arm.syms.x)
    r = (-arm.h - arm.K * sp.Matrix(arm.syms.q) - arm.D * sp.Matrix(arm.syms.qd)).xreplace(sub)
    for N in arm.numerators.values():
        fn = sp.lambdify(arm.syms.x, (N.xreplace(sub) * x - r))
        for p in rng.normal(size=(4, len(arm.syms.x))):
            res = np.array(fn(*p), dtype=float)
            assert np.abs(res).max() <= 1e-12 * (1 + np.abs(np.array(sp.lambdify(arm.syms.x, r)(*p), dtype=float)).max())
        assert N[:, 0] == sp.zeros(5, 1) and N[:, 2] == sp.zeros(5, 1)  # joint-angle columns


def test_the_naming_rule():
    assert state_names((2,)) == ("theta", "theta_dot", "delta1", "delta1_dot", "delta2", "delta2_dot")
    assert state_names((0,)) == ("theta", "theta_dot")
    assert state_names((1, 0, 2)) == ("theta1", "theta1_dot", "theta2", "theta2_dot", "theta3", "theta3_dot",
                                      "delta1_1", "delta1_1_dot", "delta3_1", "delta3_1_dot", "delta3_2", "delta3_2_dot")
    assert coord_names((1, 2)) == ("theta1", "theta2", "delta1_1", "delta2_1", "delta2_2")
    assert input_names((3,)) == ("tau",) and input_names((1, 1)) == ("tau1", "tau2")
    assert output_names((2,)) == ("theta", "y", "tip_deflection", "tip_x", "tip_y")
    assert output_names((1, 0)) == ("theta1", "theta2", "y1", "y2", "tip_deflection1", "tip_deflection2",
                                    "tip_x", "tip_y")


def test_constant_names_follow_the_features():
    one = constant_names(ArmFeatures(modes=(2,), damping=("kelvin_voigt",), payload_mass=True, payload_inertia=True,
                                     gravity=True, foreshortening=True))
    assert {"L1", "MASS1", "SR1", "JB1", "JH1", "MP", "JP", "GRAV", "S0_1_2", "SLOPE_1_1", "M_1_1_2", "K_1_2_2",
            "D_1_1_2", "FS_1_1_2", "G_1_2_2", "TG_1_1_1"} <= set(one)
    assert len(one) == len(set(one))
    modal = constant_names(ArmFeatures(modes=(2,), damping=("modal",)))
    assert "D_1_1_1" in modal and "D_1_1_2" not in modal and not any(n.startswith(("FS", "G_", "TG", "GRAV")) for n in modal)
    chain = constant_names(ArmFeatures(modes=(1, 0), joint_mass=(2,)))
    assert chain == ["L1", "MASS1", "SR1", "JB1", "JH1", "S0_1_1", "S_1_1", "TIP_1_1", "SLOPE_1_1", "M_1_1_1", "K_1_1_1",
                     "L2", "MASS2", "SR2", "JB2", "JH2", "MH2"]
    # every constant is a symbol of the derivation and the derivation uses no other
    for feats in (ArmFeatures(modes=(2,), damping=("kelvin_voigt",), payload_mass=True, payload_inertia=True,
                              gravity=True, foreshortening=True), ArmFeatures(modes=(1, 2), joint_mass=(2,))):
        arm = derive_arm(feats)
        assert list(arm.syms.constants) == constant_names(feats)
        used = set().union(*(e.free_symbols for e in (*arm.M, *arm.h, *arm.K, *arm.D, *arm.F, arm.energy)))
        assert used <= set(arm.syms.constants.values()) | set(arm.syms.x)


@pytest.mark.parametrize("feats,words", [
    (ArmFeatures(modes=(1,), joint_mass=(1,)), "joint masses"),
    (ArmFeatures(modes=(1, 1), damping=("modal",)), "one entry per link"),
    (ArmFeatures(modes=(1,), damping=("viscous",)), "damping kinds"),
    (ArmFeatures(modes=()), "modes"),
])
def test_what_the_derivation_refuses(feats, words):
    with pytest.raises(DerivationError, match=words):
        derive_arm(feats)


def test_gravity_potential_of_a_two_link_chain_by_hand():
    # the potential is exact for any number of links
    feats = ArmFeatures(modes=(1, 1), joint_mass=(2,), payload_mass=True, gravity=True)
    syms = make_symbols(feats)
    alg = Algebra(syms, absolute=True)
    c = syms.constants
    th1, th2, d1, d2 = syms.q
    a1, a2 = th1, th1 + th2 + c["SLOPE_1_1"] * d1
    x2 = c["L1"] * sp.cos(a1) - c["TIP_1_1"] * d1 * sp.sin(a1)      # height of joint 2 (x down)
    x3 = x2 + c["L2"] * sp.cos(a2) - c["TIP_2_1"] * d2 * sp.sin(a2)  # height of the tip
    by_hand = -c["GRAV"] * (c["SR1"] * sp.cos(a1) - c["S0_1_1"] * d1 * sp.sin(a1)
                            + c["MASS2"] * x2 + c["SR2"] * sp.cos(a2) - c["S0_2_1"] * d2 * sp.sin(a2)
                            + c["MH2"] * x2 + c["MP"] * x3)
    Vg = gravity_energy(alg, feats)
    assert sp.expand(alg.expr(Vg) - by_hand) == 0
    for k, F in enumerate(gravity_force(alg, Vg)):
        assert sp.expand(alg.expr(F) - sp.diff(by_hand, syms.q[k])) == 0
