"""flmgen.derive.modes.bvp: eigenfunctions of hub + beam + tip payload against independent results.

The references are the boundary-condition determinant and the classical
tip-mass equation of tests/physics_refs.py, plus properties every exact
eigenfunction has whatever its derivation: the boundary conditions hold, the
Rayleigh quotient equals omega^2, and the modes are orthogonal in the system's
kinetic-energy inner product (beam, hub, payload) and to the rigid rotation.
"""

from __future__ import annotations

import mpmath
import numpy as np
import pytest
from physics_refs import bracket_roots, cantilever_tip_mass_eq, determinant_roots

from flmgen.derive.modes import bvp
from flmgen.derive.modes import shapes as modes
from flmgen.derive.modes.shapes import shape_values
from flmgen.derive.spec.parse import load_arm

pytestmark = pytest.mark.numerics  # run under other BLAS kernels by make test-kernels


@pytest.fixture(scope="module")
def t1():
    return load_arm().links[0]


def test_without_payload_it_is_modes_hub_exact(t1):
    roots, shapes, hz = bvp.hub_payload_shapes(t1.length, t1.rho_a, t1.ei, t1.hub_inertia, 0.0, 0.0, 12)
    md = modes.modal_data(t1, "hub-exact", 12)
    assert np.allclose(np.array([float(u) for u in roots]), np.array(md.beta) * t1.length, rtol=1e-14)
    assert np.allclose([s.coeffs for s in shapes], [s.coeffs for s in md.shapes], rtol=1e-12, atol=1e-14)
    assert np.allclose(hz, modes.exact_frequencies_hz(t1, 12), rtol=1e-14)


@pytest.mark.parametrize("m_p,j_p,hub", [(0.1, 1e-4, 5.8598e-4), (0.0, 5e-3, 1e-9), (5.0, 1e-2, 10.0)])
def test_roots_match_the_boundary_condition_determinant(t1, m_p, j_p, hub):
    roots, _, hz = bvp.hub_payload_shapes(t1.length, t1.rho_a, t1.ei, hub, m_p, j_p, 5)
    ra, L = t1.rho_a, t1.length
    ref = determinant_roots(hub / (ra * L**3), m_p / (ra * L), j_p / (ra * L**3), 5)
    assert np.allclose([float(u) for u in roots], ref, rtol=1e-12)
    assert np.allclose(hz, ref**2 * np.sqrt(t1.ei / ra) / L**2 / (2 * np.pi), rtol=1e-12)


def test_locked_bracket_is_the_classical_tip_mass_equation():
    mu, jay = 0.7, 0.03
    with mpmath.workdps(30):
        g = bvp.payload_equation(1e10, mu, jay)
        # divided by eta u^3 the frequency function tends to the cantilever equation
        ref = bracket_roots(lambda u: cantilever_tip_mass_eq(u, mu, jay), 4)
        ours = bracket_roots(lambda u: g(u) / (1e10 * u**3), 4)
    assert np.allclose(ours, ref, rtol=1e-9)


def _y(shape, L, s, deriv):
    """Total displacement Y = phi - e s / L and its derivatives (up to 3) in double precision."""
    a, b, c, d, e = shape.coeffs
    beta = shape.beta
    if deriv < 3:
        out = shape_values(shape, L, s, deriv)
        return out - (e * s / L if deriv == 0 else e / L if deriv == 1 else 0.0)
    ep, em = np.exp(beta * (s - L)), np.exp(-beta * s)
    return beta**3 * (a * ep - b * em + c * np.sin(beta * s) - d * np.cos(beta * s))


@pytest.mark.parametrize("m_p,j_p", [(0.1, 1e-4), (3.0, 2e-2)])
def test_exact_eigenfunctions_up_to_12_modes(t1, m_p, j_p):
    L, ra, ei, ih = t1.length, t1.rho_a, t1.ei, t1.hub_inertia
    _, shapes, hz = bvp.hub_payload_shapes(L, ra, ei, ih, m_p, j_p, 12)
    x, w = np.polynomial.legendre.leggauss(200)
    s, w = (x + 1) * L / 2, w * L / 2
    Y = np.array([_y(sh, L, s, 0) for sh in shapes])
    Y2 = np.array([_y(sh, L, s, 2) for sh in shapes])
    d0 = np.array([_y(sh, L, np.array(0.0), 1) for sh in shapes])
    yL = np.array([_y(sh, L, np.array(L), 0) for sh in shapes])
    dL = np.array([_y(sh, L, np.array(L), 1) for sh in shapes])
    y2L = np.array([_y(sh, L, np.array(L), 2) for sh in shapes])
    y3L = np.array([_y(sh, L, np.array(L), 3) for sh in shapes])
    y2_0 = np.array([_y(sh, L, np.array(0.0), 2) for sh in shapes])
    omega2 = (2 * np.pi * np.array(hz)) ** 2
    mass = (ra * (Y * w) @ Y.T + ih * np.outer(d0, d0) + m_p * np.outer(yL, yL) + j_p * np.outer(dL, dL))
    stiff = ei * (Y2 * w) @ Y2.T
    diag = np.sqrt(np.diag(mass))
    # orthogonal in the kinetic-energy inner product, and the Rayleigh quotient is omega^2
    assert np.max(abs(mass / np.outer(diag, diag) - np.eye(12))) < 1e-9
    assert np.allclose(np.diag(stiff) / np.diag(mass), omega2, rtol=1e-9)
    # zero angular momentum about the hub: orthogonal to the rigid rotation Y = s
    ang = ra * (Y * w) @ s + ih * d0 + m_p * L * yL + j_p * dL
    assert np.max(abs(ang) / (diag * np.sqrt(ra * L**3 / 3 + ih + m_p * L**2 + j_p))) < 1e-9
    # boundary conditions (relative to the size of each term)
    scale = ei * np.max(abs(Y2), axis=1)
    assert np.max(abs(ih * omega2 * d0 + ei * y2_0) / scale) < 1e-9
    assert np.max(abs(ei * y2L - j_p * omega2 * dL) / scale) < 1e-9
    assert np.max(abs(ei * y3L + m_p * omega2 * yL) / (scale * np.array([sh.beta for sh in shapes]))) < 1e-9
    # the stable form stays O(1) and the normalisation holds
    phi = np.array([shape_values(sh, L, s) for sh in shapes])
    assert np.allclose((phi**2) @ w, L, rtol=1e-12)
    assert np.all(np.array([shape_values(sh, L, np.array(L)) for sh in shapes]) > 0)
    assert np.max(abs(np.array([sh.coeffs for sh in shapes]))) < 10 * (1 + max(abs(sh.coeffs[4]) for sh in shapes))


def test_payload_lowers_every_frequency(t1):
    _, _, bare = bvp.hub_payload_shapes(t1.length, t1.rho_a, t1.ei, t1.hub_inertia, 0.0, 0.0, 6)
    _, _, loaded = bvp.hub_payload_shapes(t1.length, t1.rho_a, t1.ei, t1.hub_inertia, 0.1, 1e-4, 6)
    assert np.all(np.array(loaded) < np.array(bare))


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf")])
def test_rejects_bad_payload(t1, bad):
    with pytest.raises(ValueError):
        bvp.hub_payload_shapes(t1.length, t1.rho_a, t1.ei, t1.hub_inertia, bad, 0.0, 2)
    with pytest.raises(ValueError):
        bvp.hub_payload_shapes(t1.length, t1.rho_a, t1.ei, t1.hub_inertia, 0.0, 0.0, 0)
