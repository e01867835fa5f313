"""The independent references of tests/physics_refs.py checked on their own.

Each reference is held to a published number, a closed-form limit or a second
independent method (determinant vs finite elements, Rayleigh-Ritz vs finite
elements), so the model tests in test_physics_models.py compare against
something that is itself verified.
"""

from __future__ import annotations

import numpy as np
import pytest
from bounds import solve_error
from physics_refs import (
    CANTILEVER_ROOTS,
    EI,
    RHO_A,
    TABLE1,
    bracket_roots,
    cantilever_tip_mass_eq,
    determinant_roots,
    fe_eigenvalues,
    fe_frequencies_hz,
    fe_matrices,
    fe_ritz_eigenvalues,
    fe_static,
    freq_scale,
    hub_exact_basis,
    payload_ratios,
    pendulum_frequency,
    quadratic_eigenvalues,
    southwell,
)

from flmgen.derive.modes.shapes import exact_frequencies_hz
from flmgen.derive.spec.parse import load_arm

pytestmark = pytest.mark.numerics  # run under other BLAS kernels by make test-kernels

PAYLOAD = dict(tip_mass=0.1, tip_inertia=1e-4)


def hz(u):
    return np.asarray(u) ** 2 * freq_scale() / (2 * np.pi)


def test_determinant_without_payload_is_todays_hub_beam_equation():
    eta, _, _ = payload_ratios()
    assert np.allclose(hz(determinant_roots(eta, n=6)), exact_frequencies_hz(load_arm().links[0], 6), rtol=1e-12)


def test_locked_determinant_is_the_cantilever():
    assert np.allclose(determinant_roots(0.0, n=4, locked=True), CANTILEVER_ROOTS, rtol=1e-12)
    # a huge hub acts as a clamp
    assert np.allclose(determinant_roots(1e9, n=3), CANTILEVER_ROOTS[:3], rtol=1e-8)


@pytest.mark.parametrize("mu,jay", [(0.5, 0.0), (1.0, 0.0), (0.3, 0.02), (2.0, 0.1)])
def test_classical_tip_mass_equation_matches_the_locked_determinant(mu, jay):
    classical = bracket_roots(lambda u: cantilever_tip_mass_eq(u, mu, jay), 4)
    assert np.allclose(determinant_roots(0.0, mu, jay, 4, locked=True), classical, rtol=1e-12)


def test_classical_tip_mass_published_root():
    # cantilever carrying a tip mass equal to its own mass: beta_1 L = 1.2479 (textbook tables)
    assert bracket_roots(lambda u: cantilever_tip_mass_eq(u, 1.0), 1)[0] == pytest.approx(1.24792, abs=1e-5)


def test_finite_elements_match_the_payload_determinant_and_converge():
    eta, mu, jay = payload_ratios(**PAYLOAD)
    exact = hz(determinant_roots(eta, mu, jay, 4))
    errors = [np.max(abs(fe_frequencies_hz(4, n_el=n, **PAYLOAD) / exact - 1)) for n in (6, 12, 24)]
    assert errors[2] < 3e-5
    # Hermite cubics: frequency error ~ h^4
    assert errors[0] / errors[1] > 10 and errors[1] / errors[2] > 10
    # locked hub with payload: the classical equation
    locked = hz(bracket_roots(lambda u: cantilever_tip_mass_eq(u, mu, jay), 3))
    assert np.allclose(fe_frequencies_hz(3, n_el=24, locked=True, **PAYLOAD), locked, rtol=1e-5)


def test_southwell_coefficients():
    u0, kappa = southwell(n_terms=12, n_modes=3)
    assert np.allclose(u0, CANTILEVER_ROOTS[:3], rtol=1e-7)
    assert kappa[0] == pytest.approx(1.193, abs=5e-4)  # textbook first flapwise coefficient
    # independent check: finite elements with the centrifugal tension, hub locked, small spin
    spin = 0.5
    w0 = fe_eigenvalues(n_el=24, locked=True)[:3]
    flap = (fe_eigenvalues(n_el=24, locked=True, spin=spin, inplane=False)[:3] - w0) / spin**2
    inplane = (fe_eigenvalues(n_el=24, locked=True, spin=spin, inplane=True)[:3] - w0) / spin**2
    assert np.allclose(flap, kappa, rtol=1e-4)
    assert np.allclose(inplane, kappa - 1, rtol=1e-4)
    assert inplane[0] == pytest.approx(0.193, abs=5e-4)


def test_cantilever_coordinate_loses_its_stiffness_at_20_65_rad_s():
    # without foreshortening the in-plane hub-locked stiffness is K - Omega^2 M: zero at Omega = omega_1
    omega1 = CANTILEVER_ROOTS[0] ** 2 * freq_scale()
    assert omega1 == pytest.approx(20.65, abs=5e-3)
    w2 = fe_eigenvalues(n_el=24, locked=True, spin=omega1, foreshortening=False)
    assert abs(w2[0]) < 1e-6 * omega1**2
    # with foreshortening the same spin stiffens instead
    assert fe_eigenvalues(n_el=24, locked=True, spin=omega1)[0] > omega1**2


def test_hanging_beam_converges_and_has_the_pendulum_limit():
    runs = [fe_frequencies_hz(3, n_el=n, gravity=9.81, **PAYLOAD) for n in (6, 12, 24)]
    assert np.max(abs(runs[1] / runs[2] - 1)) < np.max(abs(runs[0] / runs[2] - 1)) / 10
    assert np.max(abs(runs[1] / runs[2] - 1)) < 1e-4
    pend = pendulum_frequency(**PAYLOAD) / (2 * np.pi)
    # a flexible pendulum swings a little slower than the rigid one, a stiff one like it
    assert runs[2][0] < pend and runs[2][0] == pytest.approx(pend, rel=1e-3)
    stiff = fe_frequencies_hz(1, n_el=8, ei=EI * 1e3, gravity=9.81, **PAYLOAD)[0]
    assert stiff == pytest.approx(pend, rel=1e-6)
    # tension raises every flexible frequency above the gravity-free one
    free = fe_frequencies_hz(3, n_el=24, **PAYLOAD)
    assert np.all(runs[2][1:] > free[:2])


def test_pendulum_formula_for_a_point_mass():
    # massless rod, tiny hub: the simple pendulum sqrt(g / L)
    w = pendulum_frequency(length=2.0, rho_a=1e-12, hub_inertia=1e-12, tip_mass=1.0, g=9.81)
    assert w == pytest.approx(np.sqrt(9.81 / 2.0), rel=1e-9)


def test_inverted_beam_is_unstable():
    w2 = fe_eigenvalues(n_el=12, gravity=-9.81, **PAYLOAD)
    assert w2[0] < 0 and np.all(w2[1:] > 0)
    # the rigid inverted pendulum diverges at sqrt(m g l_c / J_O); flexibility makes it a little faster
    rigid = pendulum_frequency(**PAYLOAD)
    assert np.sqrt(-w2[0]) > rigid and np.sqrt(-w2[0]) == pytest.approx(rigid, rel=2e-3)


def test_quadratic_eigenvalues_of_a_damped_oscillator():
    m, d, k = 2.0, 0.3, 50.0
    lam = quadratic_eigenvalues([[m]], [[d]], [[k]])
    wd = np.sqrt(4 * m * k - d * d) / (2 * m)
    assert np.allclose(sorted(lam, key=lambda z: z.imag), [-d / (2 * m) - 1j * wd, -d / (2 * m) + 1j * wd],
                       rtol=1e-13)
    over = quadratic_eigenvalues([[1.0]], [[10.0]], [[1.0]])
    assert np.allclose(sorted(over.real), sorted([-5 - np.sqrt(24), -5 + np.sqrt(24)]), rtol=1e-12)


def test_proportional_damping_ratios():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(3, 3))
    M = a @ a.T + 3 * np.eye(3)
    b = rng.normal(size=(3, 3))
    K = b @ b.T + np.eye(3)
    c = 0.01
    lam = quadratic_eigenvalues(M, c * K, K)
    w = np.sqrt(np.sort(np.linalg.eigvals(np.linalg.solve(M, K)).real))
    up = lam[lam.imag > 0]
    assert np.allclose(np.sort(abs(up)), w, rtol=1e-12)
    assert np.allclose(-up.real / abs(up), c * abs(up) / 2, rtol=1e-10)


def test_table1_constants():
    assert RHO_A == pytest.approx(TABLE1["density"] * 0.0032 * 0.019)
    assert EI == pytest.approx(71e9 * 5.253e-11)


@pytest.mark.parametrize("which,family", [("flm2", "clamped-free"), ("flm2_hub", "hub-exact")])
@pytest.mark.parametrize("spin", [0.0, 10.0])
def test_fe_ritz_reproduces_todays_models_about_a_steady_spin(request, which, family, spin):
    """The committed models (no foreshortening) linearised by central differences about a steady spin.

    Their flexible frequencies are those of the finite-element model projected
    on the same shapes (the frame softening -Omega^2 int rho A v^2, no tension):
    this ties the finite-element reference to today's derivation.
    """
    mod = request.getfixturevalue(which)
    n = mod.N_MODES
    x0 = np.zeros(2 * n + 2)
    x0[1] = spin
    A = np.zeros((x0.size, x0.size))
    for k in range(x0.size):
        e = np.zeros(x0.size)
        e[k] = 1e-6 * max(1.0, abs(x0[k]))
        A[:, k] = (mod.f(x0 + e, 0.0) - mod.f(x0 - e, 0.0)) / (2 * e[k])
    M = mod.mass_matrix(x0[0::2])
    w2 = np.sort(np.linalg.eigvals(np.linalg.solve(M, -M @ A[1::2, 0::2])).real)
    ref = fe_ritz_eigenvalues(n, family, n_el=24, spin=spin, foreshortening=False)
    w2, ref = np.delete(w2, np.argmin(abs(w2))), np.delete(ref, np.argmin(abs(ref)))
    assert np.allclose(np.sqrt(w2), np.sqrt(ref), rtol=1e-5)
    if spin:  # the frame softening lowers them
        assert np.all(w2 < np.delete(np.sort(fe_ritz_eigenvalues(n, family, n_el=24)), 0))


def test_static_sag_of_the_horizontal_link():
    # theta = pi/2: the textbook cantilever under its weight and a tip weight, v(L) = -(q L^4 / 8 + P L^3 / 3) / EI
    L, m_p, g = TABLE1["length"], 0.1, 9.81
    tip_ref = -(RHO_A * g * L**4 / 8 + m_p * g * L**3 / 3) / EI

    def deflection(s):
        return -(RHO_A * g * (s**4 - 4 * L * s**3 + 6 * L * L * s**2) / 24 + m_p * g * (3 * L * s**2 - s**3) / 6) / EI

    def slope(s):
        return -(RHO_A * g * (s**3 / 6 - L * s**2 / 2 + L * L * s / 2) + m_p * g * (L * s - s**2 / 2)) / EI

    def tip_tol(n_el):
        # Hermite cubics are nodally exact for a uniform load: in exact arithmetic the nodal
        # vector IS the beam's (v, v') at the nodes; the computed tip differs from it only by
        # the rounding of the solve with K (cond ~ 8e3 at 4 elements, ~ 1e7 at 24), whose
        # componentwise bound is taken at the tip (the shortening term g cos(pi/2) G~ ~ 1e-16 g G~
        # adds |K^-1| |g cos(pi/2) G~| |v|). A quadrature or load error would be O(h^4) ~ 1e-6.
        _, K, G = fe_matrices(n_el, L, RHO_A, EI, lambda s: RHO_A * (L - s) + m_p)
        K, G = K[2:, 2:], G[2:, 2:]
        nodes = np.linspace(0.0, L, n_el + 1)[1:]
        v = np.empty(2 * n_el)
        v[0::2], v[1::2] = deflection(nodes), slope(nodes)
        shortening = np.abs(np.linalg.inv(K)) @ (np.abs(g * np.cos(np.pi / 2) * G) @ np.abs(v))
        return (solve_error(K, v) + shortening)[-2]

    rigid_tau = g * (RHO_A * L * L / 2 + m_p * L)
    tip, tau = fe_static(np.pi / 2, g=g, foreshortening=False, n_el=4, tip_mass=m_p)
    assert tip == pytest.approx(tip_ref, rel=0, abs=tip_tol(4))
    assert tau == pytest.approx(rigid_tau, rel=1e-14)  # the sag has no moment arm about a vertical line
    # with the shortening the arm is s - u_f: tau drops by g/2 int (rho A (L - s) + m_p) v'^2
    tip, tau_fs = fe_static(np.pi / 2, g=g, n_el=24, tip_mass=m_p)
    assert tip == pytest.approx(tip_ref, rel=0, abs=tip_tol(24))
    L_s = np.linspace(0, L, 4001)
    drop = g / 2 * np.trapezoid((RHO_A * (L - L_s) + m_p) * slope(L_s) ** 2, L_s)
    assert rigid_tau - tau_fs == pytest.approx(drop, rel=1e-6)


def test_static_sag_converges_and_four_modes_are_close():
    runs = [fe_static(np.pi / 3, n_el=n, tip_mass=0.1) for n in (6, 24)]
    assert np.allclose(runs[0], runs[1], rtol=1e-6)
    four = fe_static(np.pi / 3, n_el=24, tip_mass=0.1, basis=hub_exact_basis(4, **PAYLOAD))
    assert np.allclose(four, runs[1], rtol=3e-3) and abs(four[0]) < abs(runs[1][0])  # Ritz is stiffer
