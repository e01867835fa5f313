"""Assumed-mode shape families, their frequency equations and modal integrals.

Two families of admissible functions phi_i(s), 0 <= s <= L, for the deflection
v(s, t) = sum_i phi_i(s) delta_i(t) of paper eq. (1), measured in the hub's
rotating frame (so phi_i(0) = phi_i'(0) = 0):

``clamped-free``
    Cantilever eigenfunctions, beta_i L the roots of 1 + cos(u) cosh(u) = 0.
``hub-exact``
    Elastic parts of the eigenfunctions Y_i of the linearised hub-beam system
    (hub inertia I_H at the root, free tip): phi_i(s) = Y_i(s) - s Y_i'(0), with
    beta_i L the roots of the frequency equation

        sin u cosh u - cos u sinh u + eta u^3 (1 + cos u cosh u) = 0,
        eta = I_H / (rho A L^3).

    Since span{s, phi_1..phi_N} contains Y_1..Y_N, an N-mode model reproduces
    the first N exact frequencies.

Every shape is stored in the numerically stable form

    phi(s) = a e^{beta (s - L)} + b e^{-beta s} + c cos(beta s) + d sin(beta s) + e s/L

(no term grows beyond O(1) on [0, L], unlike cosh - sigma sinh, which cancels
e^{beta L}-sized terms and has lost all double-precision digits by mode 6 or
so), normalised to integral_0^L phi^2 ds = L with phi(L) > 0. Roots, shape
coefficients and integrals are computed in mpmath at 50 digits and rounded once
to double, so the numbers are the same on every platform.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import mpmath
import numpy as np

from flmgen.derive.modes.bvp import payload_raw_coeffs, payload_roots, ratios
from flmgen.derive.modes.roots import first_roots
from flmgen.derive.spec.params import BeamParams
from flmgen.errors import ParameterError

FAMILIES = ("clamped-free", "hub-exact")
MAX_MODES = 12
_DPS = 50
_GL_DEGREE = 7  # 3 * 2**6 = 192 Gauss-Legendre nodes on [0, L]


@dataclass(frozen=True)
class ModeShape:
    """One mode shape in the stable form (see module docstring).

    Attributes
    ----------
    beta : float
        Wave number beta_i (1/m).
    coeffs : tuple of float
        (a, b, c, d, e), dimensionless.
    """

    beta: float
    coeffs: tuple[float, float, float, float, float]


@dataclass(frozen=True)
class ModalData:
    """Modal constants that enter the Lagrangian (paper eq. 2-4).

    Attributes
    ----------
    family : str
    n_modes : int
    length : float
        L (m).
    rho_a : float
        Mass per length (kg/m).
    ei : float
        Flexural rigidity (N m^2).
    j_rigid : float
        I_H + rho A L^3 / 3 (kg m^2), the rigid inertia about the hub axis.
    s : tuple of float, (N,)
        rho A integral s phi_i ds (kg m).
    m : tuple of tuple, (N, N)
        rho A integral phi_i phi_j ds (kg).
    k : tuple of tuple, (N, N)
        EI integral phi_i'' phi_j'' ds (N/m).
    tip : tuple of float, (N,)
        phi_i(L) (dimensionless).
    beta : tuple of float, (N,)
        Wave numbers (1/m).
    shapes : tuple of ModeShape
    exact_hz : tuple of float
        First N nonzero exact hub-beam natural frequencies (Hz), from the
        frequency equation above (independent of the family).
    slope : tuple of float, (N,)
        phi_i'(L) (1/m).
    s0 : tuple of float, (N,)
        rho A integral phi_i ds (kg).
    fs : tuple of tuple, (N, N)
        integral phi_i' phi_j' ds (1/m).
    g_cent : tuple of tuple, (N, N)
        rho A integral (L^2 - s^2)/2 phi_i' phi_j' ds (kg m), centrifugal stiffening.
    tg : tuple of tuple, (N, N)
        rho A integral (L - s) phi_i' phi_j' ds (kg), gravitational tension.
    """

    family: str
    n_modes: int
    length: float
    rho_a: float
    ei: float
    j_rigid: float
    s: tuple[float, ...]
    m: tuple[tuple[float, ...], ...]
    k: tuple[tuple[float, ...], ...]
    tip: tuple[float, ...]
    beta: tuple[float, ...]
    shapes: tuple[ModeShape, ...]
    exact_hz: tuple[float, ...]
    slope: tuple[float, ...] = ()
    s0: tuple[float, ...] = ()
    fs: tuple[tuple[float, ...], ...] = ()
    g_cent: tuple[tuple[float, ...], ...] = ()
    tg: tuple[tuple[float, ...], ...] = ()


def validate_modes(n_modes: object, family: object = "clamped-free") -> tuple[int, str]:
    """Check a mode count and family name; return them normalised.

    Raises
    ------
    ParameterError
        If ``n_modes`` is not an integer in 1..MAX_MODES or the family is unknown.
    """
    if isinstance(n_modes, bool) or not isinstance(n_modes, (int, np.integer)):
        raise ParameterError(f"number of modes must be an integer, got {n_modes!r}")
    if not 1 <= int(n_modes) <= MAX_MODES:
        raise ParameterError(f"number of modes must be between 1 and {MAX_MODES}, got {n_modes}")
    if family not in FAMILIES:
        raise ParameterError(f"unknown mode-shape family {family!r} (choose from {', '.join(FAMILIES)})")
    return int(n_modes), str(family)


def _clamped_free_eq(u):
    return mpmath.cos(u) + mpmath.sech(u)


def _hub_eq(eta):
    def g(u):
        return (mpmath.sin(u) - mpmath.tanh(u) * mpmath.cos(u)
                + eta * u**3 * (mpmath.sech(u) + mpmath.cos(u)))
    return g


def _raw_coeffs(family: str, u, eta):
    """Unnormalised (a, b, c, d, e) for root u (all mp numbers)."""
    C, S, c, s, E = mpmath.cosh(u), mpmath.sinh(u), mpmath.cos(u), mpmath.sin(u), mpmath.exp(u)
    if family == "clamped-free":
        sigma = (C + c) / (S + s)
        return (0.5 * (1 - sigma) * E, 0.5 * (1 + sigma), -1, sigma, 0)
    r = eta * u**3
    # Tip conditions Y''(L) = Y'''(L) = 0 with A1 = -r (A2 + A3) / 2; take the
    # null vector from the better conditioned of the two rows.
    rows = [(S - r * (C + c) / 2, -s - r * (C + c) / 2), (C - r * (S - s) / 2, -c - r * (S - s) / 2)]
    p, q = max(rows, key=lambda row: abs(row[0]) + abs(row[1]))
    a2, a3 = -q, p
    a1 = -r * (a2 + a3) / 2
    # phi = A1 (cosh - cos) + A2 sinh + A3 sin - s beta (A2 + A3)
    return (0.5 * (a1 + a2) * E, 0.5 * (a1 - a2), -a1, a3, -u * (a2 + a3))


def _shape_mp(coeffs, beta, L, x, deriv: int):
    a, b, c, d, e = coeffs
    z = beta * x
    ep, em = mpmath.exp(beta * (x - L)), mpmath.exp(-z)
    cz, sz = mpmath.cos(z), mpmath.sin(z)
    if deriv == 0:
        return a * ep + b * em + c * cz + d * sz + e * x / L
    if deriv == 1:
        return beta * (a * ep - b * em - c * sz + d * cz) + e / L
    if deriv == 2:
        return beta**2 * (a * ep + b * em - c * cz - d * sz)
    raise ValueError(deriv)


@lru_cache(maxsize=4)
def _gl_nodes(degree: int):
    with mpmath.workdps(_DPS):
        return mpmath.calculus.quadrature.GaussLegendre(mpmath.mp).calc_nodes(degree, mpmath.mp.prec)


def exactfirst_roots(params: BeamParams, n: int) -> list:
    """First *n* roots u = beta L of the hub-beam frequency equation (mp numbers)."""
    with mpmath.workdps(_DPS):
        eta = mpmath.mpf(params.hub_inertia) / (mpmath.mpf(params.rho_a) * mpmath.mpf(params.length) ** 3)
        return first_roots(_hub_eq(eta), n)


def exact_frequencies_hz(params: BeamParams, n: int) -> tuple[float, ...]:
    """First *n* nonzero natural frequencies (Hz) of the linearised hub-beam system."""
    with mpmath.workdps(_DPS):
        scale = mpmath.sqrt(mpmath.mpf(params.ei) / mpmath.mpf(params.rho_a)) / mpmath.mpf(params.length) ** 2
        return tuple(float(u**2 * scale / (2 * mpmath.pi)) for u in exactfirst_roots(params, n))


def modal_data(params: BeamParams, family: str = "clamped-free", n_modes: int = 2) -> ModalData:
    """Mode shapes and the modal integrals of paper eq. (2)-(4) for *n_modes* modes.

    Parameters
    ----------
    params : BeamParams
    family : {"clamped-free", "hub-exact"}
    n_modes : int
        1 <= n_modes <= MAX_MODES.

    Returns
    -------
    ModalData
    """
    n_modes, family = validate_modes(n_modes, family)
    if params.damping_ratios is not None and len(params.damping_ratios) != n_modes:
        raise ParameterError(f"parameter 'damping.modal_ratios' has {len(params.damping_ratios)} entries, "
                             f"the model has {n_modes} mode(s): give exactly one ratio per mode")
    payload = bool(params.payload_mass or params.payload_inertia)
    with mpmath.workdps(_DPS):
        L = mpmath.mpf(params.length)
        rho_a = mpmath.mpf(params.density) * mpmath.mpf(params.width) * mpmath.mpf(params.height)
        ei = mpmath.mpf(params.youngs_modulus) * mpmath.mpf(params.second_moment)
        eta = mpmath.mpf(params.hub_inertia) / (rho_a * L**3)
        if payload:
            # the exact frequencies and, for hub-exact shapes, the shapes are those of the
            # hub-beam-payload boundary value problem (flmgen.derive.modes.bvp)
            _, mu, jay = ratios(params.length, rho_a, params.hub_inertia, params.payload_mass or 0.0,
                                params.payload_inertia or 0.0)
            exact_roots = payload_roots(eta, mu, jay, n_modes)
        else:
            exact_roots = None
        if family == "clamped-free":
            us = first_roots(_clamped_free_eq, n_modes)
        elif payload:
            us = exact_roots
        else:
            us = first_roots(_hub_eq(eta), n_modes)
        nodes = [((x + 1) * L / 2, w * L / 2) for x, w in _gl_nodes(_GL_DEGREE)]
        xs = [x for x, _ in nodes]
        ws = [w for _, w in nodes]
        coeffs, betas, phi, phi2, phi1 = [], [], [], [], []
        for u in us:
            beta = u / L
            raw = payload_raw_coeffs(u, eta, mu, jay) if (payload and family == "hub-exact") \
                else _raw_coeffs(family, u, eta)
            v0 = [_shape_mp(raw, beta, L, x, 0) for x in xs]
            norm = mpmath.sqrt(mpmath.fsum(w * v * v for w, v in zip(ws, v0)) / L)
            tip = _shape_mp(raw, beta, L, L, 0)
            scale = (1 if tip > 0 else -1) / norm
            cf = tuple(scale * c for c in raw)
            coeffs.append(cf)
            betas.append(beta)
            phi.append([scale * v for v in v0])
            phi2.append([_shape_mp(cf, beta, L, x, 2) for x in xs])
            phi1.append([_shape_mp(cf, beta, L, x, 1) for x in xs])

        def integral(f, g):
            return mpmath.fsum(w * a * b for w, a, b in zip(ws, f, g))

        s_int = [rho_a * mpmath.fsum(w * x * p for w, x, p in zip(ws, xs, ph)) for ph in phi]
        m_int = [[rho_a * integral(phi[i], phi[j]) for j in range(n_modes)] for i in range(n_modes)]
        k_int = [[ei * integral(phi2[i], phi2[j]) for j in range(n_modes)] for i in range(n_modes)]
        tips = [_shape_mp(coeffs[i], betas[i], L, L, 0) for i in range(n_modes)]
        j_rigid = mpmath.mpf(params.hub_inertia) + rho_a * L**3 / 3
        slope = [_shape_mp(coeffs[i], betas[i], L, L, 1) for i in range(n_modes)]
        s0 = [rho_a * mpmath.fsum(w * p for w, p in zip(ws, ph)) for ph in phi]

        def weighted(weight):
            wv = [w * weight(x) for w, x in zip(ws, xs)]
            return [[mpmath.fsum(a * b * c for a, b, c in zip(wv, phi1[i], phi1[j])) for j in range(n_modes)]
                    for i in range(n_modes)]

        fs = weighted(lambda x: 1)
        g_cent = weighted(lambda x: rho_a * (L**2 - x**2) / 2)
        tg = weighted(lambda x: rho_a * (L - x))

        scale_hz = mpmath.sqrt(ei / rho_a) / L**2 / (2 * mpmath.pi)
        exact = tuple(float(u**2 * scale_hz) for u in (exact_roots if payload else first_roots(_hub_eq(eta), n_modes)))

        return ModalData(
            family=family,
            n_modes=n_modes,
            length=params.length,
            rho_a=float(rho_a),
            ei=float(ei),
            j_rigid=float(j_rigid),
            s=tuple(float(v) for v in s_int),
            m=_chop(m_int),
            k=_chop(k_int),
            tip=tuple(float(v) for v in tips),
            beta=tuple(float(b) for b in betas),
            shapes=tuple(ModeShape(float(b), tuple(float(c) for c in cf)) for b, cf in zip(betas, coeffs)),
            exact_hz=exact,
            slope=tuple(float(v) for v in slope),
            s0=tuple(float(v) for v in s0),
            fs=_chop(fs),
            g_cent=_chop(g_cent),
            tg=_chop(tg),
        )


def _chop(matrix) -> tuple[tuple[float, ...], ...]:
    """Round an mp matrix to floats, zeroing entries below 1e-30 of its largest one.

    Those entries are exact zeros (orthogonality) up to the 50-digit arithmetic;
    keeping them would add meaningless terms to the generated code.
    """
    big = max(abs(v) for row in matrix for v in row)
    return tuple(tuple(0.0 if abs(v) < big * mpmath.mpf(10) ** -30 else float(v) for v in row) for row in matrix)


def shape_values(shape: ModeShape, length: float, s: np.ndarray, deriv: int = 0) -> np.ndarray:
    """Evaluate a mode shape (or its first two derivatives) in double precision.

    Uses the stable exponential form, accurate to a few ulps for every mode.

    Parameters
    ----------
    shape : ModeShape
    length : float
        L (m).
    s : array_like
        Positions along the beam, 0 <= s <= L (m).
    deriv : {0, 1, 2}

    Returns
    -------
    ndarray, same shape as *s* (units 1, 1/m, 1/m^2).
    """
    a, b, c, d, e = shape.coeffs
    beta = shape.beta
    s = np.asarray(s, dtype=float)
    ep, em = np.exp(beta * (s - length)), np.exp(-beta * s)
    cz, sz = np.cos(beta * s), np.sin(beta * s)
    if deriv == 0:
        return a * ep + b * em + c * cz + d * sz + e * s / length
    if deriv == 1:
        return beta * (a * ep - b * em - c * sz + d * cz) + e / length
    if deriv == 2:
        return beta**2 * (a * ep + b * em - c * cz - d * sz)
    raise ValueError(f"deriv must be 0, 1 or 2, got {deriv}")
