"""Mode shapes and frequencies against independent results.

The hub-beam frequency equation is set up here on its own, as the 4x4
determinant of the boundary conditions of Y = a1 cosh + a2 sinh + a3 cos + a4 sin
(Y(0) = 0, I_H w^2 Y'(0) + EI Y''(0) = 0, Y''(L) = Y'''(L) = 0), not with the
closed form that derive/modes/shapes.py uses.
"""

from __future__ import annotations

import dataclasses

import mpmath
import numpy as np
import pytest
import scipy.integrate as si
import scipy.linalg as sl
from hypothesis import given, settings
from hypothesis import strategies as st

from flmgen.derive.modes import shapes as modes
from flmgen.derive.modes.shapes import exact_frequencies_hz, modal_data, shape_values
from flmgen.derive.spec.parse import load_arm
from flmgen.errors import ParameterError

pytestmark = pytest.mark.numerics  # run under other BLAS kernels by make test-kernels

CANTILEVER_ROOTS = [1.8751040687119611, 4.6940911329741745, 7.8547574382376126, 10.995540734875467]
PINNED_FREE_ROOTS = [3.9266023120479220, 7.0685827456237200, 10.210176122813031]


def determinant_roots(eta: float, n: int) -> list[float]:
    """Roots u = beta L of the boundary-condition determinant, eta = I_H / (rho A L^3)."""
    mpmath.mp.dps = 40

    def det(u):
        u = mpmath.mpf(u)
        r = eta * u**3
        C, S, c, s = mpmath.cosh(u), mpmath.sinh(u), mpmath.cos(u), mpmath.sin(u)
        e = mpmath.exp(-u)
        return mpmath.det(mpmath.matrix([[1, 0, 1, 0], [1, r, -1, r],
                                         [C * e, S * e, -c * e, -s * e], [S * e, C * e, s * e, -c * e]]))

    grid = np.arange(0.05, 3.5 * n + 4, 0.02)
    vals = [det(u) for u in grid]
    roots = []
    for a, b, fa, fb in zip(grid[:-1], grid[1:], vals[:-1], vals[1:]):
        if fa * fb < 0:
            roots.append(float(mpmath.findroot(det, (a, b), solver="illinois")))
        if len(roots) == n:
            break
    return roots


def test_exact_frequencies_match_the_determinant(table1):
    eta = table1.hub_inertia / (table1.rho_a * table1.length**3)
    u = np.array(determinant_roots(eta, 4))
    hz = u**2 * np.sqrt(table1.ei / table1.rho_a) / table1.length**2 / (2 * np.pi)
    assert np.allclose(exact_frequencies_hz(table1, 4), hz, rtol=1e-10)


@pytest.mark.parametrize("hub,expected", [(1e6, CANTILEVER_ROOTS[:3]), (1e-12, PINNED_FREE_ROOTS)])
def test_frequency_equation_limits(table1, hub, expected):
    p = dataclasses.replace(table1, hub_inertia=hub)
    u = np.sqrt(np.array(exact_frequencies_hz(p, 3)) * 2 * np.pi / np.sqrt(p.ei / p.rho_a)) * p.length
    assert np.allclose(u, expected, rtol=1e-6)


def test_clamped_free_analytic_integrals(table1):
    md = modal_data(table1, "clamped-free", 6)
    L, rho_a, ei = table1.length, table1.rho_a, table1.ei
    u = np.array(md.beta) * L
    assert np.allclose(u[:4], CANTILEVER_ROOTS, rtol=1e-12)
    assert np.allclose(md.m, rho_a * L * np.eye(6), rtol=1e-12, atol=1e-15)
    assert np.allclose(md.k, np.diag(ei * np.array(md.beta) ** 4 * L), rtol=1e-12, atol=1e-9)
    # Textbook cantilever modes have phi_i(L) = 2 (-1)^(i+1); flmgen flips them to phi_i(L) > 0.
    sign = (-1.0) ** np.arange(6)
    assert np.allclose(md.s, sign * 2 * rho_a * L**2 / u**2, rtol=1e-12)
    assert np.allclose(md.tip, 2.0, rtol=1e-12)


def test_stable_shapes_in_double_precision(table1):
    """The stable form agrees with the textbook form evaluated at 60 digits; the
    textbook form in double precision does not, from mode ~6 on."""
    md = modal_data(table1, "clamped-free", 12)
    L = table1.length
    s = np.linspace(0, L, 41)
    mpmath.mp.dps = 60
    worst_textbook = 0.0
    for shape in md.shapes:
        u = mpmath.mpf(shape.beta) * mpmath.mpf(L)
        sigma = (mpmath.cosh(u) + mpmath.cos(u)) / (mpmath.sinh(u) + mpmath.sin(u))
        z = [mpmath.mpf(shape.beta) * mpmath.mpf(v) for v in s]
        ref = np.array([float(mpmath.cosh(t) - mpmath.cos(t) - sigma * (mpmath.sinh(t) - mpmath.sin(t)))
                        for t in z])
        flip = np.sign(ref[-1])
        ref *= flip  # flmgen's convention phi(L) > 0
        assert np.allclose(shape_values(shape, L, s), ref, atol=1e-11)
        zf, sf = shape.beta * s, float(sigma)
        textbook = flip * (np.cosh(zf) - np.cos(zf) - sf * (np.sinh(zf) - np.sin(zf)))
        worst_textbook = max(worst_textbook, np.abs(textbook - ref).max())
    assert worst_textbook > 1e-3


def test_quadrature_is_converged(table1, monkeypatch):
    a = modal_data(table1, "hub-exact", 12)
    monkeypatch.setattr(modes, "GL_DEGREE", 8)
    b = modal_data(table1, "hub-exact", 12)
    for x, y in [(a.m, b.m), (a.k, b.k), (a.s, b.s)]:
        assert np.allclose(x, y, rtol=1e-13, atol=1e-13 * np.abs(x).max())


def test_hub_exact_shapes_are_admissible_and_orthogonal_with_the_hub(table1):
    """phi(0) = phi'(0) = 0; Y_i = s Y_i'(0) + phi_i are orthogonal in the hub-beam mass."""
    md = modal_data(table1, "hub-exact", 4)
    L, rho_a = table1.length, table1.rho_a
    for sh in md.shapes:
        assert abs(shape_values(sh, L, 0.0)) < 1e-12
        assert abs(shape_values(sh, L, 0.0, 1)) < 1e-10 * sh.beta
    # Rigid-rotation content of each exact eigenfunction, from the model's own
    # coupling: Y_i = c_i s + phi_i; orthogonality to the rigid mode s fixes c_i.
    ys = []
    for sh in md.shapes:
        c_i = -si.quad(lambda v: rho_a * v * shape_values(sh, L, v), 0, L)[0] / (
            table1.hub_inertia + rho_a * L**3 / 3)
        ys.append((c_i, sh))
    for i in range(4):
        for j in range(i + 1, 4):
            ci, si_ = ys[i]
            cj, sj = ys[j]
            inner = table1.hub_inertia * ci * cj + si.quad(
                lambda v: rho_a * (ci * v + shape_values(si_, L, v)) * (cj * v + shape_values(sj, L, v)),
                0, L, limit=200)[0]
            assert abs(inner) < 1e-8


def _linear_frequencies(md):
    n = md.n_modes
    M = np.zeros((n + 1, n + 1))
    M[0, 0], M[0, 1:], M[1:, 0], M[1:, 1:] = md.j_rigid, md.s, md.s, md.m
    K = np.zeros_like(M)
    K[1:, 1:] = md.k
    w2 = np.sort(sl.eigh(K, M, eigvals_only=True))[1:]
    return np.sqrt(np.abs(w2)) / (2 * np.pi)


def test_clamped_free_converges_from_above(table1):
    exact = np.array(exact_frequencies_hz(table1, 3))
    previous = np.full(3, np.inf)
    for n in range(3, 9):
        f = _linear_frequencies(modal_data(table1, "clamped-free", n))[:3]
        assert np.all(f >= exact * (1 - 1e-12))
        assert np.all(f <= previous * (1 + 1e-12))
        previous = f
    assert np.allclose(previous, exact, rtol=1e-4)


@pytest.mark.parametrize("n", [1, 2, 4])
def test_hub_exact_reproduces_first_n_frequencies(table1, n):
    f = _linear_frequencies(modal_data(table1, "hub-exact", n))
    assert np.allclose(f, exact_frequencies_hz(table1, n), rtol=1e-3)
    assert np.allclose(f, exact_frequencies_hz(table1, n), rtol=1e-9)


@pytest.mark.parametrize("n,family,words", [(-1, "clamped-free", "between 0 and"), (13, "clamped-free", "between 0"),
                                            (2.5, "clamped-free", "integer"), (2, "free-free", "--shapes. must be one of clamped-free")])
def test_bad_mode_requests(table1, n, family, words):
    with pytest.raises(ParameterError, match=words):
        modal_data(table1, family, n)


@settings(max_examples=8, deadline=None, derandomize=True)
@given(log_hub=st.floats(-6.0, 1.0), length=st.floats(0.3, 2.0), width=st.floats(1e-3, 1e-2))
def test_hub_exact_matches_the_determinant_for_other_beams(log_hub, length, width):
    """Across hub inertias of seven decades and other beams: the 2-mode hub-exact model's
    linearised frequencies equal the roots of the boundary-condition determinant."""
    p = dataclasses.replace(load_arm().links[0], hub_inertia=10.0**log_hub, length=length, width=width,
                            second_moment=0.019 * width**3 / 12)
    eta = p.hub_inertia / (p.rho_a * p.length**3)
    u = np.array(determinant_roots(eta, 2))
    hz = u**2 * np.sqrt(p.ei / p.rho_a) / p.length**2 / (2 * np.pi)
    assert np.allclose(_linear_frequencies(modal_data(p, "hub-exact", 2)), hz, rtol=1e-8)
