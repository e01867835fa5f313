"""Eigenfunctions of a beam carrying a rigid tip body, on a free hub or clamped (50-digit mpmath).

The system: a rigid hub of inertia I_H turning freely (no stiffness) about its
axis at s = 0, a uniform Euler-Bernoulli beam (rho A, EI, length L) clamped to
it, and at the tip s = L a rigid body (a payload, or everything a link carries
outboard) of mass m_p, first moment S_p = int x dm about the tip (x along the
beam beyond the tip) and rotary inertia J_p about the tip; it turns with the tip
slope. With Y(s, t) = s theta(t) + v(s, t) the total small transverse
displacement, Hamilton's principle for

    T = 1/2 I_H Y_t'(0)^2 + 1/2 int rho A Y_t^2 ds
        + 1/2 m_p Y_t(L)^2 + S_p Y_t(L) Y_t'(L) + 1/2 J_p Y_t'(L)^2,
    V = 1/2 int EI Y''^2 ds

gives the field equation rho A Y_tt + EI Y'''' = 0 and the boundary conditions

    s = 0:  Y = 0,      I_H Y_tt'(0) = EI Y''(0)      (hub moment balance)
    s = L:  EI Y''(L) = -(S_p Y_tt(L) + J_p Y_tt'(L)),  EI Y'''(L) = m_p Y_tt(L) + S_p Y_tt'(L).

(Signs: the boundary terms of delta V are [EI Y'' dY']_0^L - [EI Y''' dY]_0^L;
with no tip body and I_H -> 0 the hub condition becomes Y''(0) = 0, a pin;
with I_H -> infinity it becomes Y'(0) = 0, a clamp.)
With Y = Y(s) cos(omega t), beta^4 = rho A omega^2 / EI, u = beta L and the
dimensionless ratios

    eta = I_H / (rho A L^3),  mu = m_p / (rho A L),  sigma = S_p / (rho A L^2),  jay = J_p / (rho A L^3),

writing Y = A1 cosh(beta s) + A2 sinh(beta s) + A3 cos(beta s) + A4 sin(beta s),
the conditions Y(0) = 0 (A3 = -A1) and the hub equation (A1 = -r (A2 + A4) / 2,
r = eta u^3) leave the two tip rows; their determinant divided by cosh u is the
frequency function (q = sigma u^2)

    G(u) = sin u - tanh u cos u + 2 mu u tanh u sin u + 2 jay u^3 cos u
           + jay mu u^4 (tanh u cos u - sin u) + q^2 (sin u - tanh u cos u) + 2 q (sin u + tanh u cos u)
           + r [sech u + cos u + mu u (tanh u cos u - sin u)
                - jay u^3 (sin u + tanh u cos u) + jay mu u^4 (sech u - cos u)
                + q^2 (cos u - sech u) - 2 q tanh u sin u].

With mu = sigma = jay = 0 it is the hub-beam equation of :mod:`flmgen.derive.modes.shapes`.
The bracket multiplying r alone is the frequency function of the beam clamped at s = 0 with the
tip body (:func:`clamped_equation`, the limit I_H -> infinity); times cosh u and with sigma = 0
it is the classical cantilever with tip mass and tip inertia,
1 + cos u cosh u + mu u (cos u sinh u - sin u cosh u) - jay u^3 (cosh u sin u + sinh u cos u)
+ jay mu u^4 (1 - cos u cosh u) = 0.

The assumed modes are the elastic parts phi_i(s) = Y_i(s) - s Y_i'(0) in the
stable form of :mod:`flmgen.derive.modes.form`

    phi(s) = a e^{beta (s - L)} + b e^{-beta s} + c cos(beta s) + d sin(beta s) + e s/L,

normalised to int_0^L phi^2 ds = L with phi(L) > 0. Since span{s, phi_1..phi_N}
contains Y_1..Y_N, an N-mode model built on them reproduces the first N
frequencies of the linearised hub-beam-payload system exactly. Note
Y_i(s) = phi_i(s) - e s / L (Y_i'(0) = -e / L). The clamped modes have Y'(0) = 0, so
phi = Y and e = 0 (:func:`clamped_raw_coeffs`).

Hub radius. With the beam clamped at r0 from the hub axis, its root moves on the circle of radius
r0: linearised, Y(s, t) = (r0 + s) theta(t) + v(s, t) across the beam point at r0 + s from the axis, so
Y(0) = r0 theta and Y'(0) = theta, and T is the one above with theta = Y'(0) in the hub term. The root
terms of delta V, -EI Y''(0) dY'(0) + EI Y'''(0) dY(0), become (-EI Y''(0) + r0 EI Y'''(0)) d theta, so the
hub's moment balance about its axis (the shear force EI Y'''(0) acting at the arm r0) reads

    s = 0:  Y(0) = r0 Y'(0),      I_H Y_tt'(0) = EI Y''(0) - r0 EI Y'''(0).

With rho = r0 / L the two root conditions give A1 = rho u A2 - r (A2 + A4) / 2 and
A3 = rho u A4 + r (A2 + A4) / 2, and the frequency function is the determinant of the two tip rows in
(A2, A4) divided by cosh u (:func:`payload_equation`; rho = 0 gives the closed form above). The elastic
part is phi = Y - (r0 + s) Y'(0), with the constant term f = -rho u (A2 + A4) (the six-coefficient stable
form of :mod:`flmgen.derive.modes.form`).

An offset tip body (centre of mass at a along the tip tangent and b along its normal, mass m, rotary
inertia J_c about its centre of mass) moves, linearised, by Y(L) + a Y'(L) across and -b Y'(L) along
the beam: its kinetic energy is 1/2 m Y_t(L)^2 + m a Y_t(L) Y_t'(L) + 1/2 (J_c + m (a^2 + b^2)) Y_t'(L)^2,
the tip body above with S_p = m a and J_p = J_c + m (a^2 + b^2) (:mod:`flmgen.derive.modes.loads`).
"""

from __future__ import annotations

import mpmath

from flmgen.derive.modes.form import DPS, GL_DEGREE, ModeShape, gl_nodes, shape_mp
from flmgen.derive.modes.roots import first_roots
from flmgen.derive.spec.limits import MAX_LINK_MODES

__all__ = ["clamped_equation", "clamped_raw_coeffs", "clamped_roots", "hub_payload_shapes", "payload_equation",
           "payload_raw_coeffs", "payload_roots", "ratios"]


def _mpf(value, what: str):
    x = mpmath.mpf(value)
    if not mpmath.isfinite(x) or x < 0:
        raise ValueError(f"{what} must be finite and non-negative, got {value!r}")
    return x


def ratios(length, rho_a, hub_inertia, tip_mass, tip_inertia):
    """Dimensionless (eta, mu, jay) = (I_H / (rho A L^3), m_p / (rho A L), J_p / (rho A L^3)) as mp numbers.

    Call inside ``mpmath.workdps(...)`` for the precision wanted.
    """
    L, ra = _mpf(length, "length"), _mpf(rho_a, "rho_a")
    return (_mpf(hub_inertia, "hub_inertia") / (ra * L**3), _mpf(tip_mass, "tip_mass") / (ra * L),
            _mpf(tip_inertia, "tip_inertia") / (ra * L**3))


def payload_equation(eta, mu, jay, sigma=0, rho=0):
    """The frequency function G(u) of the module docstring (an mp function of u = beta L).

    Parameters
    ----------
    eta, mu, jay : mp numbers or floats
        I_H / (rho A L^3), m_p / (rho A L), J_p / (rho A L^3) (dimensionless, >= 0).
    sigma : mp number or float
        S_p / (rho A L^2), the first moment of the tip body (dimensionless; 0 for a point payload).
    rho : mp number or float
        r0 / L, the hub radius (dimensionless, >= 0; 0: the closed form).

    Returns
    -------
    callable
        u -> G(u); its positive roots are beta_i L of the flexible modes.
    """
    eta, mu, jay, sigma, rho = (mpmath.mpf(v) for v in (eta, mu, jay, sigma, rho))
    if rho:
        def det(u):
            (p1, q1), (p2, q2) = _tip_rows(u, eta, mu, jay, sigma, rho)
            return (p1 * q2 - q1 * p2) / mpmath.cosh(u)
        return det

    def g(u):
        r = eta * u**3
        free, locked = _brackets(u, mu, jay, sigma)
        return free + r * locked
    return g


def clamped_equation(mu, jay, sigma=0):
    """The frequency function C(u) of the beam clamped at s = 0 and carrying the tip body (module docstring).

    The bracket of :func:`payload_equation` that multiplies r (the limit I_H -> infinity).

    Parameters
    ----------
    mu, jay, sigma : mp numbers or floats
        m_p / (rho A L), J_p / (rho A L^3), S_p / (rho A L^2) (dimensionless).

    Returns
    -------
    callable
        u -> C(u); its positive roots are beta_i L.
    """
    mu, jay, sigma = mpmath.mpf(mu), mpmath.mpf(jay), mpmath.mpf(sigma)

    def g(u):
        return _brackets(u, mu, jay, sigma)[1]
    return g


def _brackets(u, mu, jay, sigma):
    """The free and the locked bracket of G(u) (module docstring) at u, mp numbers."""
    t, h = mpmath.tanh(u), mpmath.sech(u)
    c, s = mpmath.cos(u), mpmath.sin(u)
    u3, u4 = u**3, u**4
    free = s - t * c + 2 * mu * u * t * s + 2 * jay * u3 * c + jay * mu * u4 * (t * c - s)
    locked = h + c + mu * u * (t * c - s) - jay * u3 * (s + t * c) + jay * mu * u4 * (h - c)
    if sigma:
        q = sigma * u**2
        free += q * q * (s - t * c) + 2 * q * (s + t * c)
        locked += q * q * (c - h) - 2 * q * t * s
    return free, locked


def _load_rows(u, mu, jay, sigma, y, y1, y2, y3):
    """The moment and the force row at the tip, from Y, Y_z, Y_zz, Y_zzz at z = u (tuples of coefficients)."""
    ju3, mk = jay * u**3, mu * u
    row_m = [y2[k] - ju3 * y1[k] for k in range(len(y))]   # EI Y''(L) = w^2 (J_p Y'(L) + S_p Y(L))
    row_f = [y3[k] + mk * y[k] for k in range(len(y))]     # EI Y'''(L) = -w^2 (m_p Y(L) + S_p Y'(L))
    if sigma:
        q = sigma * u**2
        row_m = [row_m[k] - q * y[k] for k in range(len(y))]
        row_f = [row_f[k] + q * y1[k] for k in range(len(y))]
    return row_m, row_f


def _tip_rows(u, eta, mu, jay, sigma=0, rho=0):
    """The two tip-condition rows in (A2, A4), after the two root conditions (module docstring)."""
    C, S, c, s = mpmath.cosh(u), mpmath.sinh(u), mpmath.cos(u), mpmath.sin(u)
    r = eta * u**3
    if not rho:
        # Y, Y_z, Y_zz, Y_zzz at z = u as (coefficient of A1, of A2, of A4)
        rows = _load_rows(u, mu, jay, sigma, (C - c, S, s), (S + s, C, c), (C + c, S, -s), (S - s, C, -c))
        # eliminate A1 = -r (A2 + A4) / 2
        return [(row[1] - r * row[0] / 2, row[2] - r * row[0] / 2) for row in rows]
    # Y, Y_z, Y_zz, Y_zzz at z = u as (coefficient of A1, A2, A3, A4)
    rows = _load_rows(u, mu, jay, sigma, (C, S, c, s), (S, C, -s, c), (C, S, -c, -s), (S, C, s, -c))
    # eliminate A1 = rho u A2 - r (A2 + A4) / 2 and A3 = rho u A4 + r (A2 + A4) / 2
    ru = rho * u
    return [(k2 + k1 * (ru - r / 2) + k3 * r / 2, k4 - k1 * r / 2 + k3 * (ru + r / 2)) for k1, k2, k3, k4 in rows]


def payload_raw_coeffs(u, eta, mu, jay, sigma=0, rho=0):
    """Unnormalised stable-form coefficients of phi for a root u (mp numbers): (a, b, c, d, e), and
    (a, b, c, d, e, f) with a hub radius (*rho* = r0 / L > 0).

    The null vector (A2, A4) of the 2 x 2 tip system is taken from the better
    conditioned (larger) row, as :mod:`flmgen.derive.modes.shapes` does. Call inside
    ``mpmath.workdps(...)``.
    """
    eta, mu, jay, sigma, rho = (mpmath.mpf(v) for v in (eta, mu, jay, sigma, rho))
    r = eta * u**3
    p, q = max(_tip_rows(u, eta, mu, jay, sigma, rho), key=lambda row: abs(row[0]) + abs(row[1]))
    a2, a4 = -q, p
    E = mpmath.exp(u)
    if not rho:
        a1 = -r * (a2 + a4) / 2
        # Y = A1 (cosh - cos) + A2 sinh + A4 sin;  phi = Y - s Y'(0) = Y - (s/L) u (A2 + A4)
        return (0.5 * (a1 + a2) * E, 0.5 * (a1 - a2), -a1, a4, -u * (a2 + a4))
    a1 = rho * u * a2 - r * (a2 + a4) / 2
    a3 = rho * u * a4 + r * (a2 + a4) / 2
    # Y = A1 cosh + A2 sinh + A3 cos + A4 sin;  phi = Y - (r0 + s) Y'(0) = Y - (rho + s/L) u (A2 + A4)
    return (0.5 * (a1 + a2) * E, 0.5 * (a1 - a2), a3, a4, -u * (a2 + a4), -rho * u * (a2 + a4))


def clamped_raw_coeffs(u, mu, jay, sigma=0):
    """Unnormalised stable-form coefficients (a, b, c, d, 0) of the clamped beam's mode for a root u.

    Y = A1 (cosh z - cos z) + A2 (sinh z - sin z) satisfies Y(0) = Y'(0) = 0, so phi = Y; the
    null vector (A1, A2) of the 2 x 2 tip system is taken from its larger row. Call inside
    ``mpmath.workdps(...)``.
    """
    mu, jay, sigma = mpmath.mpf(mu), mpmath.mpf(jay), mpmath.mpf(sigma)
    C, S, c, s = mpmath.cosh(u), mpmath.sinh(u), mpmath.cos(u), mpmath.sin(u)
    rows = _load_rows(u, mu, jay, sigma, (C - c, S - s), (S + s, C - c), (C + c, S + s), (S - s, C + c))
    p, q = max(rows, key=lambda row: abs(row[0]) + abs(row[1]))
    a1, a2 = -q, p
    return (0.5 * (a1 + a2) * mpmath.exp(u), 0.5 * (a1 - a2), -a1, -a2, mpmath.mpf(0))


def clamped_roots(mu, jay, n: int, sigma=0) -> list:
    """First *n* positive roots u_i = beta_i L of :func:`clamped_equation` (the grid and method of
    :func:`payload_roots`)."""
    return first_roots(clamped_equation(mu, jay, sigma), n, step=0.05)


def payload_roots(eta, mu, jay, n: int, sigma=0, rho=0) -> list:
    """First *n* positive roots u_i = beta_i L of G (mp numbers, at the caller's precision).

    Bracketing on a 0.05 grid in u, then the Illinois method to 1e-45, like
    :mod:`flmgen.derive.modes.shapes` (whose grid is 0.01; the roots are the same,
    the grid only has to be finer than their spacing, which is above 1 in u
    for every payload: consecutive roots interlace with those of the clamped
    and the pinned problem).
    """
    return first_roots(payload_equation(eta, mu, jay, sigma, rho), n, step=0.05)


def hub_payload_shapes(length, rho_a, ei, hub_inertia, tip_mass, tip_inertia, n: int):
    """Roots, elastic mode shapes and exact frequencies of the hub-beam-payload system.

    Parameters
    ----------
    length : float or mp number
        L (m).
    rho_a : float or mp number
        Mass per length (kg/m).
    ei : float or mp number
        Flexural rigidity (N m^2).
    hub_inertia : float or mp number
        I_H (kg m^2).
    tip_mass : float or mp number
        m_p (kg), >= 0.
    tip_inertia : float or mp number
        J_p about the tip (kg m^2), >= 0.
    n : int
        Number of flexible modes, 1..12.

    Returns
    -------
    roots : tuple of mp numbers, (n,)
        u_i = beta_i L (50 digits).
    shapes : tuple of flmgen.derive.modes.form.ModeShape, (n,)
        phi_i = Y_i - s Y_i'(0), stable form, int phi^2 = L, phi(L) > 0.
    hz : tuple of float, (n,)
        Exact natural frequencies u_i^2 sqrt(EI / rho A) / L^2 / (2 pi) (Hz).
    """
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_LINK_MODES:
        raise ValueError(f"n must be an integer in 1..{MAX_LINK_MODES}, got {n!r}")
    with mpmath.workdps(DPS):
        L = _mpf(length, "length")
        ra, eim = _mpf(rho_a, "rho_a"), _mpf(ei, "ei")
        eta, mu, jay = ratios(L, ra, hub_inertia, tip_mass, tip_inertia)
        us = payload_roots(eta, mu, jay, n)
        nodes = [((x + 1) * L / 2, w * L / 2) for x, w in gl_nodes(GL_DEGREE)]
        shapes = []
        for u in us:
            beta = u / L
            raw = payload_raw_coeffs(u, eta, mu, jay)
            norm = mpmath.sqrt(mpmath.fsum(w * shape_mp(raw, beta, L, x, 0) ** 2 for x, w in nodes) / L)
            scale = (1 if shape_mp(raw, beta, L, L, 0) > 0 else -1) / norm
            shapes.append(ModeShape(float(beta), tuple(float(scale * c) for c in raw)))
        scale_hz = mpmath.sqrt(eim / ra) / L**2 / (2 * mpmath.pi)
        return tuple(us), tuple(shapes), tuple(float(u**2 * scale_hz) for u in us)
