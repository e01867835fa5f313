"""One link: derive_arm against the independent single-link Lagrangian route (tests/derive/lagrange_route.py:
the Euler-Lagrange derivation, its SDC and feature expressions), for every combination of payload mass, payload inertia, damping,
gravity and foreshortening; the gravity equilibrium and the SDC about it; a rigid link by hand.

The two routes share nothing but the sympy symbols of the states: the Lagrangian route integrates the
beam's |r'|^2 symbolically with its own constants (I_H, J_B, S_i, ...), the arm route builds the exact
chain kinetic energy in placeholder polynomials. Both are bound to the numbers of
:mod:`flmgen.derive.modes.shapes` (the Lagrangian route by its own binding, the arm route by the
pipeline's, :func:`flmgen.derive.description.build.constant_values`).
"""

from __future__ import annotations

import dataclasses
import functools
import itertools

import lagrange_route as lagrange
import numpy as np
import pytest
import sympy as sp
import truncation
from bounds import solve_agreement

from flmgen.derive.description.build import constant_values as arm_constant_values
from flmgen.derive.dynamics.arm import derive_arm
from flmgen.derive.dynamics.features import ArmFeatures
from flmgen.derive.modes.shapes import modal_data
from flmgen.derive.spec.parse import load_arm

pytestmark = pytest.mark.numerics

N_MODES = 2
TABLE1 = load_arm(None, N_MODES)
#: (payload mass, payload inertia, damping, gravity, foreshortening)
COMBOS = list(itertools.product((False, True), (False, True), (None, "modal", "kelvin_voigt"), (False, True),
                                (False, True)))
RTOL = 1e-12
_MODULES = [{"sinc": lambda z: np.sinc(z / np.pi)}, "numpy"]


def combo_id(c) -> str:
    pm, pi, damping, grav, fore = c
    return "-".join([w for w, on in (("mp", pm), ("jp", pi), ("g", grav), ("fs", fore)) if on] + [damping or "undamped"])


def _params(c):
    pm, pi, damping, grav, fore = c
    link = dataclasses.replace(TABLE1.links[0], modal_ratios=(0.01, 0.02) if damping == "modal" else None,
                               kelvin_voigt=1e-3 if damping == "kelvin_voigt" else None)
    return dataclasses.replace(TABLE1, links=(link,), payload_mass=0.1 if pm else None,
                               payload_inertia=1e-4 if pi else None, gravity=9.81 if grav else None,
                               foreshortening=fore)


class Route:
    """Numerical functions of one route's expressions (constants bound)."""

    def __init__(self, syms_x, qdd, q_eq, constants: dict, values: dict, ex: dict):
        self.sub = {s: sp.Float(values[name]) for name, s in constants.items()}
        self.args = list(syms_x) + list(qdd) + list(q_eq)
        self.fn = {k: sp.lambdify(self.args, sp.Matrix(e).xreplace(self.sub) if e is not None else None,
                                  modules=_MODULES) for k, e in ex.items()}
        self.nq = len(qdd)

    def __call__(self, name: str, x, qdd=None, q_eq=None) -> np.ndarray:
        zq = np.zeros(self.nq)
        return np.array(self.fn[name](*x, *(zq if qdd is None else qdd), *(zq if q_eq is None else q_eq)),
                        dtype=float)


def _vector(e) -> sp.Matrix:
    return sp.Matrix(e) if isinstance(e, (list, tuple, sp.MatrixBase)) else sp.Matrix([e])


@functools.cache
def routes(c):
    pm, pi, damping, grav, fore = c
    spec = _params(c)
    md = modal_data(spec.links[0], "clamped-free")
    # the Lagrangian route (today's single-link derivation)
    feats = lagrange.Features(payload_mass=pm, payload_inertia=pi, damping=damping, gravity=grav, foreshortening=fore)
    eqs = lagrange.derive_equations(N_MODES, feats)
    nums = lagrange.numerators(eqs)
    extra = lagrange.feature_expressions(eqs)
    q, qd = sp.Matrix(eqs.syms.q), sp.Matrix(eqs.syms.qd)
    old_ex = {"M": eqs.M, "r": -eqs.h - eqs.K * q - eqs.D * qd - eqs.F, "christoffel": nums["christoffel"],
              "paper": nums["paper"], "output": _vector(eqs.output), "tip": _vector(eqs.tip),
              "tip_position": eqs.tip_position, "energy": _vector(eqs.energy), "jacobian_rhs": extra["jacobian_rhs"],
              "mass_derivative_qdd": extra["mass_derivative_qdd"], "gamma": extra["gravity_gamma"],
              "torque": _vector(extra["equilibrium_torque"]), "F": eqs.F, "K": eqs.K}
    qe = lagrange.equilibrium_symbols(eqs)
    # the Lagrangian route's linear equilibrium equations as the residual and its Jacobian in delta_eq
    old_ex["emat"] = extra["equilibrium_matrix"]
    old_ex["eres"] = extra["equilibrium_matrix"] * sp.Matrix(qe[1:]) - extra["equilibrium_vector"]
    old = Route(eqs.syms.x, eqs.syms.qdd, qe, eqs.syms.constants, lagrange.constant_values(md, spec), old_ex)
    # the arm route
    arm = derive_arm(ArmFeatures(modes=(N_MODES,), damping=(damping,) if damping else (), payload_mass=pm,
                                 payload_inertia=pi, gravity=grav, foreshortening=fore))
    s = arm.syms
    assert s.x == eqs.syms.x and s.qdd == eqs.syms.qdd and s.q_eq == qe  # the paper's names, one rule
    q, qd = sp.Matrix(s.q), sp.Matrix(s.qd)
    new_ex = {"M": arm.M, "r": -arm.h - arm.K * q - arm.D * qd - arm.F, **arm.numerators,
              "output": _vector(arm.outputs), "tip": _vector(arm.tips), "tip_position": arm.tip_position,
              "energy": _vector(arm.energy), "jacobian_rhs": arm.jacobian_rhs,
              "mass_derivative_qdd": arm.mass_derivative_qdd,
              "gamma": arm.gravity_gamma if grav else sp.zeros(N_MODES + 1, N_MODES + 1),
              "emat": arm.equilibrium_stiffness, "eres": arm.equilibrium_residual, "torque": arm.equilibrium_torque,
              "F": arm.F, "K": arm.K, "M_rest": arm.M_rest, "C": arm.C, "h": arm.h}
    if fore:
        new_ex = second_order_expressions(new_ex, s)
        md = modal_data(spec.links[0], "clamped-free", foreshortening=True)
    values = arm_constant_values(spec, [md])  # the pipeline's binding (derive/description/build.py)
    new = Route(s.x, s.qdd, s.q_eq, s.constants, {k: values[k] for k in s.constants}, new_ex)
    return old, new, arm


def second_order_expressions(ex: dict, syms) -> dict:
    """With foreshortening the arm route's kinetic energy is exact, the Lagrangian route's the second-order
    truncation of it: cut the arm route's inertial expressions to what the truncation keeps (module
    ``truncation``) -- then they agree with the Lagrangian route identically, as polynomials in the elastic
    coordinates, so the comparison stays at RTOL. The potential, the kinematics and the gravity parts are
    exact in both routes and stay whole."""
    elastic = truncation.elastic_symbols(syms)
    wq, wx = truncation.weights(len(syms.q)), truncation.weights(len(syms.q), states=True)
    out = dict(ex)
    for name, cols in (("M", wq), ("C", wq), ("mass_derivative_qdd", wq), ("christoffel", wx), ("paper", wx),
                       ("jacobian_rhs", wx), ("r", [0]), ("h", [0]), ("energy", [0])):
        rows = [0] if name == "energy" else wq
        out[name] = truncation.second_order(sp.Matrix(ex[name]), elastic, rows, cols)
    return out


def _states(count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    scale = np.array([2.0, 3.0] + [0.01, 0.5] * N_MODES)
    return rng.uniform(-1, 1, (count, scale.size)) * scale


def _close(new, old, scale=None):
    """|new - old| <= RTOL scale (default: the largest |old|; an array: elementwise)."""
    new, old = np.asarray(new, dtype=float), np.asarray(old, dtype=float)
    scale = np.abs(old).max() if scale is None else np.asarray(scale, dtype=float)
    scale = np.broadcast_to(scale.reshape(old.shape) if scale.size > 1 else scale, old.shape)
    assert new.shape == old.shape
    bad = np.abs(new - old) > RTOL * scale
    assert not bad.any(), f"{new[bad]} != {old[bad]} (scale {scale[bad]})"


def _interleave(qd, qdd):
    out = np.empty(2 * qd.size)
    out[0::2], out[1::2] = qd, qdd
    return out


@pytest.mark.parametrize("c", COMBOS, ids=combo_id)
def test_arm_route_agrees_with_the_lagrangian_route(c):
    """With foreshortening: the arm route's second-order part (:func:`second_order_expressions`)."""
    old, new, arm = routes(c)
    X = _states(12, seed=11)
    U = np.random.default_rng(12).normal(size=12)
    QDD = np.random.default_rng(13).normal(size=(12, N_MODES + 1))
    QE = _states(12, seed=14)[:, ::2]
    e1 = np.eye(N_MODES + 1)[0]
    for x, u, qdd, qe in zip(X, U, QDD, QE):
        M_old, M_new = old("M", x), new("M", x)
        _close(M_new, M_old)
        r_old, r_new = old("r", x)[:, 0], new("r", x)[:, 0]
        _close(r_new, r_old)
        for name in ("christoffel", "paper"):
            N_new = new(name, x)
            _close(N_new, old(name, x))
            # the numerator factorises the acceleration numerator: A(x) x + B u = f
            _close(N_new @ x, r_old, scale=np.abs(N_new) @ np.abs(x) + np.abs(r_old))
        # f and g through a solve with M: the inputs' discrepancy, amplified by cond(M), plus the solves' rounding
        b_old, b_new = r_old + u * e1, r_new + u * e1
        cond = np.linalg.cond(M_old)
        spread = cond * (np.abs(M_new - M_old).max() / np.abs(M_old).max()
                         + np.abs(b_new - b_old).max() / np.abs(b_old).max()) + solve_agreement(M_old)
        f_old = _interleave(x[1::2], np.linalg.solve(M_old, b_old))
        f_new = _interleave(x[1::2], np.linalg.solve(M_new, b_new))
        np.testing.assert_allclose(f_new, f_old, rtol=0, atol=spread * np.abs(f_old).max())
        g_old, g_new = np.linalg.solve(M_old, e1), np.linalg.solve(M_new, e1)
        np.testing.assert_allclose(g_new, g_old, rtol=0, atol=(spread + RTOL * cond) * np.abs(g_old).max())
        for name in ("output", "tip", "tip_position", "energy", "jacobian_rhs", "F", "K"):
            _close(new(name, x), old(name, x))
        _close(new("mass_derivative_qdd", x, qdd=qdd), old("mass_derivative_qdd", x, qdd=qdd))
        _close(new("gamma", x, q_eq=qe), old("gamma", x, q_eq=qe))
        _close(new("emat", x, q_eq=qe), old("emat", x, q_eq=qe))
        _close(new("eres", x, q_eq=qe), old("eres", x, q_eq=qe))
        _close(new("torque", x, q_eq=qe), old("torque", x, q_eq=qe))
    _close(new("M_rest", np.zeros(X.shape[1])), old("M", np.zeros(X.shape[1])))
    # the Christoffel matrix reproduces h numerically too (the symbolic checks ran in derive_arm)
    x = X[0]
    _close(new("C", x) @ x[1::2], new("h", x)[:, 0])


@pytest.mark.parametrize("c", [c for c in COMBOS if c[3]], ids=combo_id)
def test_gravity_equilibrium_and_the_sdc_about_it(c):
    old, new, arm = routes(c)
    nq = N_MODES + 1
    rng = np.random.default_rng(21)
    for theta_eq in rng.uniform(-3, 3, 4):
        qe = np.zeros(nq)
        qe[0] = theta_eq
        # one link: the static residual is linear in delta, one Newton step from delta = 0 is exact
        emat, res0 = new("emat", np.zeros(2 * nq), q_eq=qe), new("eres", np.zeros(2 * nq), q_eq=qe)[:, 0]
        qe[1:] = -np.linalg.solve(emat, res0)
        u_eq = new("torque", np.zeros(2 * nq), q_eq=qe)[0, 0]
        x_eq = _interleave(qe, np.zeros(nq))
        # f(x_eq, u_eq) = 0: the acceleration numerator vanishes (to the rounding of the solve for delta_eq)
        r = new("r", x_eq)[:, 0] + u_eq * np.eye(nq)[0]
        forces = np.abs(new("K", x_eq)) @ np.abs(qe) + np.abs(new("F", x_eq)[:, 0]) + abs(u_eq)
        np.testing.assert_allclose(r, 0, rtol=0, atol=(RTOL + solve_agreement(emat)) * forces.max())
        # sdc_about: N_e(x, x_eq) (x - x_eq) = r(x) + [u_eq; 0], N_e = N with -K - Gamma(q, q_eq) on the positions
        for x in _states(6, seed=22):
            gamma0, gamma_e = new("gamma", x), new("gamma", x, q_eq=qe)
            for name in ("christoffel", "paper"):
                N_e = new(name, x)
                N_e[:, 0::2] += gamma0 - gamma_e
                lhs = N_e @ (x - x_eq)
                rhs = new("r", x)[:, 0] + u_eq * np.eye(nq)[0]
                _close(lhs, rhs, scale=np.abs(N_e) @ np.abs(x - x_eq) + np.abs(rhs))


def test_rigid_link_by_hand():
    arm = derive_arm(ArmFeatures(modes=(0,), payload_mass=True, payload_inertia=True, gravity=True))
    s, c = arm.syms, arm.syms.constants
    th, thd = s.q[0], s.qd[0]
    assert s.x == (th, thd) and [v.name for v in s.x] == ["theta", "theta_dot"]
    J = c["JH1"] + c["JB1"] + c["MP"] * c["L1"] ** 2 + c["JP"]
    assert sp.expand(arm.M[0, 0] - J) == 0 and arm.h == sp.zeros(1, 1) and arm.C == sp.zeros(1, 1)
    assert sp.expand(arm.F[0] - c["GRAV"] * (c["SR1"] + c["MP"] * c["L1"]) * sp.sin(th)) == 0
    assert sp.expand(arm.energy - (J * thd**2 / 2 - c["GRAV"] * (c["SR1"] + c["MP"] * c["L1"]) * sp.cos(th))) == 0
    assert sp.expand(arm.equilibrium_torque[0] - c["GRAV"] * (c["SR1"] + c["MP"] * c["L1"]) * sp.sin(s.q_eq[0])) == 0
    assert arm.equilibrium_stiffness.shape == (0, 0) and arm.equilibrium_residual.shape == (0, 1)
    assert sp.expand(arm.tip_position[0] - c["L1"] * sp.cos(th)) == 0
    # both numerators: -Gamma(theta, 0) = -GRAV (SR1 + MP L1) cos(theta/2) sinc(theta/2) on theta, N x = -F
    values = {v: 1.0 + 0.1 * k for k, v in enumerate(c.values())}
    for N in arm.numerators.values():
        residual = sp.lambdify(s.x, ((N * sp.Matrix(s.x))[0] + arm.F[0]).xreplace(values), modules=_MODULES)
        for theta in (-3.0, -0.4, 1e-9, 0.7, 2.9):
            assert abs(residual(theta, 0.3)) <= 1e-14
