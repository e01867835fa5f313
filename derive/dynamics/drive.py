"""The drive of each joint: its Coulomb friction and its input, as generalised forces.

The drive of joint i acts on its driven coordinate (``syms.driven``: the rotor angle theta_m_i of an
elastic joint, else the joint angle theta_i; a locked joint has none and no drive), rate w:

* viscous friction BV_i and the motor's back-emf KM_i KE_i are linear damping, in D
  (:mod:`flmgen.derive.dynamics.potential`);
* Coulomb friction, smoothed: the generalised force -TC_i tanh(w / EPS_i), :func:`coulomb_force`
  (the equations carry ``+ Ff`` on the left, like the gravity force: r = -h - K q - D q' - F - Ff);
* the input u_i enters the joint row as E u (:func:`input_matrix`): a torque source (E_ii = 1) or a
  DC motor driven by its armature voltage V_i, torque n K_t (V_i - K_b n w)/R = KM_i (V_i - KE_i w)
  (KM = n K_t / R, KE = n K_b), E_ii = d(torque)/dV_i = KM_i.

The SDC factorisation stays exact: tanh(z) = tanhc(z) z with tanhc(z) = tanh(z)/z (tanhc(0) = 1; even,
smooth, 0 < tanhc <= 1), so -TC tanh(w / EPS) = [-TC / EPS tanhc(w / EPS)] w sits on the w column of
both numerators (:func:`coulomb_numerator`, proven by :func:`prove_coulomb`).
"""

from __future__ import annotations

import sympy as sp

from flmgen.derive.dynamics.features import ArmFeatures, ArmSymbols
from flmgen.errors import DerivationError

#: tanh(z)/z (tanhc(0) = 1) as an opaque sympy function (emitted with its series near 0, like sinc)
tanhc = sp.Function("tanhc", real=True)


def coulomb_force(features: ArmFeatures, syms: ArmSymbols) -> sp.Matrix:
    """Ff, (NQ, 1): TC_i tanh(theta_i' / EPS_i) on the rows of the joints with Coulomb friction (N m)."""
    out = sp.zeros(len(syms.q), 1)
    for i in features.coulomb_friction:
        c = syms.constants
        w = syms.driven[i - 1]
        out[w] = c[f"TC{i}"] * sp.tanh(syms.qd[w] / c[f"EPS{i}"])
    return out


def coulomb_numerator(features: ArmFeatures, syms: ArmSymbols) -> sp.Matrix:
    """Nf, (NQ, NS) with Nf x = -Ff: -TC_i / EPS_i tanhc(theta_i' / EPS_i) on the theta_i' column."""
    out = sp.zeros(len(syms.q), len(syms.x))
    for i in features.coulomb_friction:
        c = syms.constants
        w = syms.driven[i - 1]
        out[w, 2 * w + 1] = -c[f"TC{i}"] / c[f"EPS{i}"] * tanhc(syms.qd[w] / c[f"EPS{i}"])
    return out


def prove_coulomb(Ff: sp.Matrix, Nf: sp.Matrix, syms: ArmSymbols) -> None:
    """Nf x = -Ff with tanhc(z) = tanh(z)/z.

    Raises
    ------
    DerivationError
        If the identity fails.
    """
    lhs = (Nf * sp.Matrix(syms.x)).replace(tanhc, lambda z: sp.tanh(z) / z)
    if any(sp.cancel(e) != 0 for e in lhs + Ff):
        raise DerivationError("the Coulomb friction's SDC column does not reproduce -TC tanh(rate/EPS)")


def input_matrix(features: ArmFeatures, syms: ArmSymbols) -> sp.Matrix:
    """E, (NQ, NU): d(generalised force)/du; the identity on the driven rows (q[k] for the k-th free joint,
    NU = NJ), KM_i for a motor's voltage."""
    out = sp.zeros(len(syms.q), len(syms.tau))
    w = sp.Dummy("w")
    for i, k in enumerate(syms.driven, 1):
        if k is None:   # a locked joint: no input
            continue
        u = syms.tau[k]
        if i in features.motor:
            c = syms.constants
            torque = c[f"KM{i}"] * (u - c[f"KE{i}"] * w)
        else:
            torque = u
        out[k, k] = sp.diff(torque, u)
    return out
