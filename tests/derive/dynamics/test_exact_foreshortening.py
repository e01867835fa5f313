"""Foreshortening in exact kinematics: M(q) positive definite at every state, the same physics to first order.

The exact model (derive_arm with foreshortening: a point of the link at [s - u_f(s), v(s)], u_f(s) =
1/2 int_0^s v'^2) against today's truncated model, the second-order kinetic energy of the independent
Lagrangian route (tests/derive/lagrange_route.py), both bound to the same 50-digit modal data:

* M(q) is a Gram matrix: equal to rho A int J^T J ds + the hub and payload terms computed here by an
  independent double-precision quadrature, and positive definite at random states with tip deflections
  up to the link's length, where the truncated M(q) is indefinite;
* to second order in the elastic coordinates the two models are the same (module ``truncation``), and
  the rest is of the order the truncation predicts (delta^4 in M_theta_theta, delta^2 elsewhere);
* about a steady spin (delta = 0) the linearisations agree: what the truncation dropped is of third and
  higher order in the elastic coordinates, so it adds nothing to the linear terms -- the bound on the
  frequency difference is zero, the tolerance only the eigenvalue solver's rounding; the in-plane
  Southwell coefficient is 1.193 as without the change.
"""

from __future__ import annotations

import dataclasses
import functools

import lagrange_route as lagrange
import numpy as np
import pytest
import scipy.linalg as sl
import sympy as sp
import truncation
from physics_refs import southwell
from scipy.integrate import cumulative_trapezoid, trapezoid

from flmgen.derive.description.build import constant_values, link_modal_data
from flmgen.derive.dynamics.arm import derive_arm
from flmgen.derive.modes.form import shape_values
from flmgen.derive.spec.parse import load_arm

pytestmark = pytest.mark.numerics

#: name -> (payload mass, payload inertia, mode family): Table 1, with the paper's payload, with a heavy one
CASES = {"plain": (None, None, "clamped-free"), "payload": (0.1, 1e-4, "clamped-free"),
         "hub15": (15.0, None, "hub-exact")}


def _spec(case: str, n: int):
    mass, inertia, family = CASES[case]
    spec = dataclasses.replace(load_arm(None, n), payload_mass=mass, payload_inertia=inertia, foreshortening=True)
    return spec, family


@functools.cache
def exact(case: str, n: int):
    """(equations, modal data, constants, numeric M(q), numeric expressions of x) of the exact model."""
    spec, family = _spec(case, n)
    data = link_modal_data(spec, family)
    values = constant_values(spec, data)
    eqs = derive_arm(spec.features())
    sub = {sym: sp.Float(values[name]) for name, sym in eqs.syms.constants.items()}
    q, x = eqs.syms.q, eqs.syms.x
    rest = -eqs.h - eqs.K * sp.Matrix(q) - eqs.D * sp.Matrix(eqs.syms.qd) - eqs.F
    fns = {"M": sp.lambdify([q], eqs.M.xreplace(sub)), "r": sp.lambdify([x], rest.xreplace(sub)),
           "jac": sp.lambdify([x], eqs.jacobian_rhs.xreplace(sub)),
           "energy": sp.lambdify([x], eqs.energy.xreplace(sub))}
    return eqs, data[0], values, fns


@functools.cache
def truncated(case: str, n: int):
    """Numeric functions of today's truncated model (the Lagrangian route), bound to the same modal data."""
    spec, _ = _spec(case, n)
    _, md, _, _ = exact(case, n)
    eqs = lagrange.derive_equations(n, lagrange.route_features(spec))
    values = lagrange.constant_values(md, spec)
    sub = {sym: sp.Float(values[name]) for name, sym in eqs.syms.constants.items()}
    q, x = eqs.syms.q, eqs.syms.x
    rest = -eqs.h - eqs.K * sp.Matrix(q) - eqs.D * sp.Matrix(eqs.syms.qd) - eqs.F
    jac = rest.jacobian(sp.Matrix(x))
    return {"M": sp.lambdify([q], eqs.M.xreplace(sub)), "r": sp.lambdify([x], rest.xreplace(sub)),
            "jac": sp.lambdify([x], jac.xreplace(sub)), "energy": sp.lambdify([x], eqs.energy.xreplace(sub))}


def large_states(md, count: int, seed: int) -> np.ndarray:
    """Coordinates q = (theta, delta) with the tip deflection |v(L)| uniform in (0.05 L, L], random directions
    (a direction whose tip value is small against its size is drawn again: its delta would be huge)."""
    rng = np.random.default_rng(seed)
    tip = np.asarray(md.tip)
    out = []
    while len(out) < count:
        d = rng.normal(size=tip.size)
        d /= np.linalg.norm(d)
        if abs(tip @ d) < 0.2 * np.linalg.norm(tip):
            continue
        out.append(np.concatenate([[rng.uniform(-3, 3)], d * rng.uniform(0.05, 1.0) * md.length / abs(tip @ d)]))
    return np.array(out)


def scaled_min_eigenvalue(M: np.ndarray) -> float:
    """The smallest eigenvalue of D M D, D = diag(M)^-1/2 (scale-free; 1 for a diagonal M)."""
    d = 1.0 / np.sqrt(np.abs(np.diag(M)))
    return float(np.linalg.eigvalsh(M * np.outer(d, d))[0])


# ------------------------------------------------------------------ positive definite by construction


def gram_mass_matrix(case: str, n: int, q: np.ndarray, points: int = 40001) -> np.ndarray:
    """rho A int_0^L J^T J ds + JH e_theta e_theta^T + the payload's terms, by the trapezoid rule on the shapes
    in double precision (independent of the derivation and of its modal constants): J = d r / d q of
    r(s) = [s - u_f(s), v(s)] (link frame), u_f(s) = delta^T P(s) delta / 2, P(s) = int_0^s phi' phi'^T."""
    spec, _ = _spec(case, n)
    _, md, _, _ = exact(case, n)
    link = spec.links[0]
    L, rho_a = link.length, link.density * link.width * link.height
    s = np.linspace(0.0, L, points)
    phi = np.array([shape_values(sh, L, s, 0) for sh in md.shapes])            # (N, S)
    dphi = np.array([shape_values(sh, L, s, 1) for sh in md.shapes])
    P = cumulative_trapezoid(dphi[:, None, :] * dphi[None, :, :], s, axis=2, initial=0.0)   # (N, N, S)
    delta = q[1:]
    v = delta @ phi
    Pd = np.einsum("jks,k->js", P, delta)                                        # d u_f / d delta_j
    uf = 0.5 * delta @ Pd
    # columns of J: theta -> Rot' r = [-v, s - u_f]; delta_j -> [-(P delta)_j, phi_j]
    Jx = np.vstack([-v, -Pd])
    Jy = np.vstack([s - uf, phi])
    M = rho_a * trapezoid(Jx[:, None, :] * Jx[None, :, :] + Jy[:, None, :] * Jy[None, :, :], s, axis=2)
    M[0, 0] += link.hub_inertia
    if spec.payload_mass:   # the tip at [L - u_f(L), v(L)]
        tip = np.concatenate([[-v[-1]], -Pd[:, -1]]), np.concatenate([[L - uf[-1]], phi[:, -1]])
        M += spec.payload_mass * (np.outer(tip[0], tip[0]) + np.outer(tip[1], tip[1]))
    if spec.payload_inertia:  # turns with theta + v'(L)
        e = np.concatenate([[1.0], dphi[:, -1]])
        M += spec.payload_inertia * np.outer(e, e)
    return M


@pytest.mark.parametrize("case", list(CASES))
def test_the_mass_matrix_is_the_gram_matrix_of_the_foreshortened_kinematics(case):
    n = 3
    _, md, _, fns = exact(case, n)
    for q in large_states(md, 4, seed=3):
        M, G = np.asarray(fns["M"](q), dtype=float), gram_mass_matrix(case, n, q)
        # trapezoid error ~ h^2 (h = L / 40000) on smooth integrands: 1e-7 of the largest entry is far above it
        np.testing.assert_allclose(M, G, rtol=0, atol=1e-7 * np.abs(G).max())


@pytest.mark.parametrize("n", [2, 4])
@pytest.mark.parametrize("case", list(CASES))
def test_the_mass_matrix_is_positive_definite_where_the_truncated_one_is_not(case, n):
    _, md, _, fns = exact(case, n)
    old = truncated(case, n)
    states = large_states(md, 200, seed=7 + n)
    new_min = [scaled_min_eigenvalue(np.asarray(fns["M"](q), dtype=float)) for q in states]
    old_min = [scaled_min_eigenvalue(np.asarray(old["M"](q), dtype=float)) for q in states]
    # a Gram matrix of independent columns: positive definite, and far from the rounding of the evaluation
    assert min(new_min) > 1e-8, min(new_min)
    # the truncated model: indefinite at some of the very same states
    assert min(old_min) < 0 and sum(v < 0 for v in old_min) >= 5, (min(old_min), sum(v < 0 for v in old_min))


# ------------------------------------------------------------------ the same to second order


def _full_state(q: np.ndarray, rng) -> np.ndarray:
    x = np.empty(2 * q.size)
    x[0::2], x[1::2] = q, rng.normal(size=q.size) * np.concatenate([[2.0], np.full(q.size - 1, 0.5)])
    return x


@pytest.mark.parametrize("case", list(CASES))
def test_to_second_order_the_exact_model_is_the_truncated_one(case):
    """The exact model's T (energy) and M cut at second order (module ``truncation``) are the truncated
    model's, at any state (polynomial identities in the elastic coordinates): checked at large states."""
    n = 2
    eqs, md, values, fns = exact(case, n)
    old = truncated(case, n)
    syms = eqs.syms
    elastic = truncation.elastic_symbols(syms)
    wq = truncation.weights(len(syms.q))
    sub = {sym: sp.Float(values[name]) for name, sym in syms.constants.items()}
    M2 = sp.lambdify([syms.q], truncation.second_order(eqs.M, elastic, wq, wq).xreplace(sub))
    E2 = sp.lambdify([syms.x], truncation.cut(eqs.energy, elastic, 2).xreplace(sub))
    rng = np.random.default_rng(17)
    differs = 0
    for q in large_states(md, 12, seed=19):
        x = _full_state(q, rng)
        M_old = np.asarray(old["M"](q), dtype=float)
        np.testing.assert_allclose(np.asarray(M2(q), dtype=float), M_old, rtol=0, atol=1e-12 * np.abs(M_old).max())
        assert E2(x) == pytest.approx(old["energy"](x), rel=1e-12)
        differs += not np.allclose(np.asarray(fns["M"](q), dtype=float), M_old, rtol=1e-3)
    assert differs == 12      # at these deflections the exact model is not the truncated one


@pytest.mark.parametrize("case", list(CASES))
def test_the_difference_is_of_the_order_the_truncation_drops(case):
    """At states eps x the difference new - old of M is O(eps^4) on theta-theta (rho A int u_f^2, MP u_f(L)^2)
    and O(eps^2) elsewhere (the cubic and quartic terms of T); of r = -h - K q - D q' - F it is O(eps^3) in
    the theta row and O(eps^2) in the modal rows (the third-order terms of T lose one order per modal index):
    halving eps divides it by 2^p, to within the next order's share, eps times the leading one (M at
    eps = 0.02, 10 %; r at eps = 2e-4, where the eps^3 terms of the modal rows are below 1 % of the eps^2
    ones; smaller eps would leave M's eps^4 difference in the rounding of M)."""
    n = 2
    _, md, _, fns = exact(case, n)
    old = truncated(case, n)
    rng = np.random.default_rng(23)
    q = large_states(md, 1, seed=29)[0]
    x = _full_state(q, rng)
    x[1] = 3.0
    orders = np.array([[4, 2, 2], [2, 2, 2], [2, 2, 2]])

    def parts(eps):
        xe = x.copy()
        xe[2:] *= eps
        qe = xe[0::2]
        dM = np.asarray(fns["M"](qe), dtype=float) - np.asarray(old["M"](qe), dtype=float)
        dr = np.asarray(fns["r"](xe), dtype=float)[:, 0] - np.asarray(old["r"](xe), dtype=float)[:, 0]
        return dM, dr

    (m1, _), (m2, _) = parts(0.02), parts(0.01)
    np.testing.assert_allclose(m1 / m2, 2.0**orders, rtol=0.1)
    (_, r1), (_, r2) = parts(2e-4), parts(1e-4)
    np.testing.assert_allclose(r1 / r2, [8.0, 4.0, 4.0], rtol=0.02)


# ------------------------------------------------------------------ centrifugal stiffening


def _linear(fns, x: np.ndarray):
    """(M, K_lin, G_lin) of the linearisation at x (a steady state: q'' = 0): M q'' + G q' + K q = 0."""
    M = np.asarray(fns["M"](x[0::2]), dtype=float)
    jac = np.asarray(fns["jac"](x), dtype=float)
    return M, -jac[:, 0::2], -jac[:, 1::2]


def _state_space(fns, x):
    M, K, G = _linear(fns, x)
    nq = M.shape[0]
    return np.block([[np.zeros((nq, nq)), np.eye(nq)], [-np.linalg.solve(M, K), -np.linalg.solve(M, G)]])


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("spin", [5.0, 10.0])
def test_spinning_frequencies_are_unchanged(case, spin):
    """About theta' = spin, delta = 0 (an equilibrium of both: f has no elastic part there) the state-space
    eigenvalues agree: what differs between the models is of degree >= 3 in the elastic coordinates and
    contributes nothing to the linear terms (bound 0); the tolerance is the eigenvalue solver's rounding,
    amplified by the conditioning of the linearisation (1e-9 of the largest |lambda|)."""
    n = 3
    _, _, _, fns = exact(case, n)
    old = truncated(case, n)
    x = np.zeros(2 * (n + 1))
    x[1] = spin
    for f in (fns, old):
        assert np.max(np.abs(np.asarray(f["r"](x), dtype=float))) < 1e-12 * spin**2
    lam_new, lam_old = (np.linalg.eigvals(_state_space(f, x)) for f in (fns, old))
    lam_new, lam_old = (lam[np.argsort(lam.imag, kind="stable")] for lam in (lam_new, lam_old))
    scale = np.abs(lam_old).max()
    np.testing.assert_allclose(lam_new.imag, lam_old.imag, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(lam_new.real, lam_old.real, rtol=0, atol=1e-9 * scale)
    assert np.abs(lam_new.imag).max() > 10.0      # flexible frequencies are there


def test_southwell_coefficient_is_unchanged():
    """Hub locked, in-plane: omega_k^2 = omega_k0^2 + (kappa_k - 1) Omega^2, kappa_1 = 1.193 (Southwell);
    the exact model's delta block at a small spin, against the independent Rayleigh-Ritz reference."""
    n = 4
    _, _, _, fns = exact("plain", n)
    _, kappa = southwell(n_terms=12, n_modes=2)
    spin = 1.0

    def w2(omega):
        x = np.zeros(2 * (n + 1))
        x[1] = omega
        M, K, _ = _linear(fns, x)
        return np.sort(sl.eigvalsh((K[1:, 1:] + K[1:, 1:].T) / 2, M[1:, 1:]))[:2]

    got = (w2(spin) - w2(0.0)) / spin**2 + 1.0
    assert got[0] == pytest.approx(1.193, abs=2e-3)
    np.testing.assert_allclose(got, kappa, rtol=2e-3)
