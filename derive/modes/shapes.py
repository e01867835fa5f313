"""Assumed-mode shape families of one link, their frequency equations and modal integrals.

Three families of admissible functions phi_k(s), 0 <= s <= L, for a link's deflection
v(s, t) = sum_k phi_k(s) delta_k(t), measured in the frame that turns with the link's joint
(so phi_k(0) = phi_k'(0) = 0):

``clamped-free``
    Cantilever eigenfunctions, beta_k L the roots of 1 + cos(u) cosh(u) = 0 (every link).
``hub-exact``
    Elastic parts of the eigenfunctions Y_k of the linearised hub-link system (hub inertia J_h at
    the root, free tip, or the tip load of :mod:`flmgen.derive.modes.bvp`):
    phi_k(s) = Y_k(s) - s Y_k'(0), with beta_k L the roots of the frequency equation

        sin u cosh u - cos u sinh u + eta u^3 (1 + cos u cosh u) = 0,
        eta = J_h / (rho A L^3)

    without a tip load. Since span{s, phi_1..phi_N} contains Y_1..Y_N, an N-mode model of that one
    link reproduces its first N exact frequencies (:func:`exact_frequencies_hz`). With a hub radius r0
    the beam's root moves on the circle of radius r0 (:mod:`flmgen.derive.modes.bvp`):
    phi_k(s) = Y_k(s) - (r0 + s) Y_k'(0), and span{r0 + s, phi_1..phi_N} contains Y_1..Y_N. A locked
    link's root does not turn: its hub-exact shapes are its clamped-loaded ones
    (:meth:`flmgen.derive.spec.arm.ArmSpec.link_shapes`).
``clamped-loaded``
    Eigenfunctions of the link clamped at its joint and carrying its tip load
    (:func:`flmgen.derive.modes.bvp.clamped_equation`): for a single link the cantilever with the
    payload at its tip, in a chain the outboard arm as a rigid body
    (:func:`flmgen.derive.modes.loads.outboard_loads`).

The tip load is a :class:`~flmgen.derive.modes.loads.TipLoad` (mass, first moment and inertia
about the tip); clamped-free shapes do not depend on it.

Shapes are in the stable form of :mod:`flmgen.derive.modes.form`. Roots, shape coefficients and
integrals are computed in mpmath at 50 digits and rounded once to double, so the numbers are the
same on every platform.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mpmath

from flmgen.derive.modes.bvp import clamped_raw_coeffs, clamped_roots, payload_raw_coeffs, payload_roots, ratios
from flmgen.derive.modes.form import DPS, GL_DEGREE, ModeShape, gl_nodes, shape_mp, shape_values
from flmgen.derive.modes.loads import TipLoad
from flmgen.derive.modes.roots import first_roots
from flmgen.derive.spec.arm import LinkSpec
from flmgen.derive.spec.limits import MAX_LINK_MODES, SHAPE_FAMILIES, check_value
from flmgen.errors import ParameterError

__all__ = ["FAMILIES", "MAX_LINK_MODES", "ModalData", "ModeShape", "TipLoad", "exact_frequencies_hz", "modal_data",
           "shape_values", "validate_family"]

FAMILIES = SHAPE_FAMILIES


@dataclass(frozen=True)
class ModalData:
    """Modal constants of one link (its shapes and the integrals the energies need).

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
        J_h + rho A L^3 / 3 (kg m^2), the rigid inertia about the joint axis.
    s : tuple of float, (N,)
        rho A integral s phi_k ds (kg m).
    m : tuple of tuple, (N, N)
        rho A integral phi_j phi_k ds (kg).
    k : tuple of tuple, (N, N)
        EI integral phi_j'' phi_k'' ds (N/m).
    tip : tuple of float, (N,)
        phi_k(L) (dimensionless).
    beta : tuple of float, (N,)
        Wave numbers (1/m).
    shapes : tuple of ModeShape
    slope : tuple of float, (N,)
        phi_k'(L) (1/m).
    s0 : tuple of float, (N,)
        rho A integral phi_k ds (kg).
    fs : tuple of tuple, (N, N)
        integral phi_j' phi_k' ds (1/m).
    g_cent : tuple of tuple, (N, N)
        rho A integral (L^2 - s^2)/2 phi_j' phi_k' ds = rho A integral s P_jk(s) ds (kg), centrifugal
        stiffening.
    tg : tuple of tuple, (N, N)
        rho A integral (L - s) phi_j' phi_k' ds (kg/m), gravitational tension.
    fv : dict of (j, k, l) -> float
        rho A integral P_jk(s) phi_l(s) ds (kg/m), j <= k (0-based), with
        P_jk(s) = integral_0^s phi_j' phi_k' dxi (empty unless asked for: *foreshortening*).
    ff : dict of (j, k, l, m) -> float
        rho A integral P_jk(s) P_lm(s) ds (kg/m^2), j <= k, l <= m, (j, k) <= (l, m) (0-based;
        empty unless asked for).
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
    slope: tuple[float, ...]
    s0: tuple[float, ...]
    fs: tuple[tuple[float, ...], ...]
    g_cent: tuple[tuple[float, ...], ...]
    tg: tuple[tuple[float, ...], ...]
    fv: dict[tuple[int, int, int], float] = field(default_factory=dict)
    ff: dict[tuple[int, int, int, int], float] = field(default_factory=dict)


def validate_family(family: object) -> str:
    """The mode family, checked.

    Raises
    ------
    ParameterError
        If *family* is not one of :data:`FAMILIES` (named ``--shapes``).
    """
    return check_value("--shapes", family, "shapes")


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


def _count(link: LinkSpec, n_modes: int | None) -> int:
    n = link.modes if n_modes is None else n_modes
    if isinstance(n, bool) or not isinstance(n, int) or not 0 <= n <= MAX_LINK_MODES:
        raise ParameterError(f"number of modes must be an integer between 0 and {MAX_LINK_MODES}, got {n!r}")
    return n


def _payload(payload_mass: float | None, payload_inertia: float | None) -> bool:
    return bool(payload_mass or payload_inertia)


def _exact_roots(link: LinkSpec, n: int, payload_mass: float | None, payload_inertia: float | None,
                 tip_load: TipLoad | None = None) -> list:
    """beta_k L of the linearised hub-link(-payload) system (mp numbers; call inside workdps)."""
    rho_a = mpmath.mpf(link.density) * mpmath.mpf(link.width) * mpmath.mpf(link.height)
    if tip_load is not None:
        eta = mpmath.mpf(link.hub_inertia) / (rho_a * mpmath.mpf(link.length) ** 3)
        return _family_roots("clamped-loaded" if link.locked else "hub-exact", link, n, tip_load, rho_a, eta)[0]
    if _payload(payload_mass, payload_inertia):
        eta, mu, jay = ratios(link.length, rho_a, link.hub_inertia, payload_mass or 0.0, payload_inertia or 0.0)
        return payload_roots(eta, mu, jay, n)
    eta = mpmath.mpf(link.hub_inertia) / (rho_a * mpmath.mpf(link.length) ** 3)
    return first_roots(_hub_eq(eta), n)


def _family_roots(family: str, link: LinkSpec, n: int, load: TipLoad, rho_a, eta):
    """beta_k L of *family* and u -> the unnormalised (a, b, c, d, e) (mp numbers; call inside workdps)."""
    if family == "clamped-free":
        return (first_roots(_clamped_free_eq, n) if n else []), lambda u: _raw_coeffs(family, u, eta)
    L = mpmath.mpf(link.length)
    _, mu, jay = ratios(L, rho_a, link.hub_inertia, load.mass, load.inertia)
    sigma = mpmath.mpf(load.first_moment) / (rho_a * L**2)
    if family == "clamped-loaded":
        return (clamped_roots(mu, jay, n, sigma) if n else []), lambda u: clamped_raw_coeffs(u, mu, jay, sigma)
    rho = mpmath.mpf(link.hub_radius or 0) / L
    if load.empty and not rho:
        return (first_roots(_hub_eq(eta), n) if n else []), lambda u: _raw_coeffs(family, u, eta)
    return ((payload_roots(eta, mu, jay, n, sigma, rho) if n else []),
            lambda u: payload_raw_coeffs(u, eta, mu, jay, sigma, rho))


def exact_frequencies_hz(link: LinkSpec, n: int, payload_mass: float | None = None,
                         payload_inertia: float | None = None, tip_load: TipLoad | None = None) -> tuple[float, ...]:
    """First *n* nonzero natural frequencies (Hz) of the linearised hub-link system of one link.

    With a payload at the tip (*payload_mass* kg, *payload_inertia* kg m^2 about the tip), those of
    the hub-link-payload boundary value problem (:mod:`flmgen.derive.modes.bvp`); with *tip_load* (it
    replaces the payload) the tip body of :func:`flmgen.derive.modes.loads.outboard_loads`, and the
    link's hub radius, as the hub-exact shapes do (a locked link: the beam clamped at its root with
    that tip body, as the clamped-loaded shapes do).
    """
    if n == 0:
        return ()
    with mpmath.workdps(DPS):
        rho_a = mpmath.mpf(link.density) * mpmath.mpf(link.width) * mpmath.mpf(link.height)
        ei = mpmath.mpf(link.youngs_modulus) * mpmath.mpf(link.second_moment)
        scale = mpmath.sqrt(ei / rho_a) / mpmath.mpf(link.length) ** 2 / (2 * mpmath.pi)
        return tuple(float(u**2 * scale) for u in _exact_roots(link, n, payload_mass, payload_inertia, tip_load))


def modal_data(link: LinkSpec, family: str = "clamped-free", n_modes: int | None = None,
               payload_mass: float | None = None, payload_inertia: float | None = None,
               foreshortening: bool = False, tip_load: TipLoad | None = None) -> ModalData:
    """Mode shapes and modal integrals of one link.

    Parameters
    ----------
    link : LinkSpec
    family : {"clamped-free", "hub-exact", "clamped-loaded"}
    n_modes : int, optional
        0..12; default ``link.modes``.
    payload_mass, payload_inertia : float, optional
        A point payload at the tip (kg, kg m^2 about the tip), the tip load unless *tip_load* is given.
    foreshortening : bool
        Also compute the integrals of the exact foreshortened kinetic energy (``fv``, ``ff``).
    tip_load : TipLoad, optional
        The rigid body at the tip (:func:`flmgen.derive.modes.loads.outboard_loads`) that the
        hub-exact and clamped-loaded shapes carry. Clamped-free shapes do not depend on it.

    Returns
    -------
    ModalData

    Raises
    ------
    ParameterError
        Unknown family, or a mode count outside 0..12.
    """
    family = validate_family(family)
    n = _count(link, n_modes)
    if tip_load is None:
        tip_load = TipLoad(payload_mass or 0.0, 0, payload_inertia or 0.0)
    with mpmath.workdps(DPS):
        L = mpmath.mpf(link.length)
        rho_a = mpmath.mpf(link.density) * mpmath.mpf(link.width) * mpmath.mpf(link.height)
        ei = mpmath.mpf(link.youngs_modulus) * mpmath.mpf(link.second_moment)
        eta = mpmath.mpf(link.hub_inertia) / (rho_a * L**3)
        us, raw_coeffs = _family_roots(family, link, n, tip_load, rho_a, eta)
        nodes = [((x + 1) * L / 2, w * L / 2) for x, w in gl_nodes(GL_DEGREE)]
        xs = [x for x, _ in nodes]
        ws = [w for _, w in nodes]
        coeffs, betas, phi, phi2, phi1 = [], [], [], [], []
        for u in us:
            beta = u / L
            raw = raw_coeffs(u)
            v0 = [shape_mp(raw, beta, L, x, 0) for x in xs]
            norm = mpmath.sqrt(mpmath.fsum(w * v * v for w, v in zip(ws, v0)) / L)
            scale = (1 if shape_mp(raw, beta, L, L, 0) > 0 else -1) / norm
            cf = tuple(scale * c for c in raw)
            coeffs.append(cf)
            betas.append(beta)
            phi.append([scale * v for v in v0])
            phi2.append([shape_mp(cf, beta, L, x, 2) for x in xs])
            phi1.append([shape_mp(cf, beta, L, x, 1) for x in xs])

        def integral(f, g):
            return mpmath.fsum(w * a * b for w, a, b in zip(ws, f, g))

        def weighted(weight):
            wv = [w * weight(x) for w, x in zip(ws, xs)]
            return [[mpmath.fsum(a * b * c for a, b, c in zip(wv, phi1[i], phi1[j])) for j in range(n)]
                    for i in range(n)]

        return ModalData(
            family=family,
            n_modes=n,
            length=link.length,
            rho_a=float(rho_a),
            ei=float(ei),
            j_rigid=float(mpmath.mpf(link.hub_inertia) + rho_a * L**3 / 3),
            s=tuple(float(rho_a * mpmath.fsum(w * x * p for w, x, p in zip(ws, xs, ph))) for ph in phi),
            m=_chop([[rho_a * integral(phi[i], phi[j]) for j in range(n)] for i in range(n)]),
            k=_chop([[ei * integral(phi2[i], phi2[j]) for j in range(n)] for i in range(n)]),
            tip=tuple(float(shape_mp(coeffs[i], betas[i], L, L, 0)) for i in range(n)),
            beta=tuple(float(b) for b in betas),
            shapes=tuple(ModeShape(float(b), tuple(float(c) for c in cf)) for b, cf in zip(betas, coeffs)),
            slope=tuple(float(shape_mp(coeffs[i], betas[i], L, L, 1)) for i in range(n)),
            s0=tuple(float(rho_a * mpmath.fsum(w * p for w, p in zip(ws, ph))) for ph in phi),
            fs=_chop(weighted(lambda x: 1)),
            g_cent=_chop(weighted(lambda x: rho_a * (L**2 - x**2) / 2)),
            tg=_chop(weighted(lambda x: rho_a * (L - x))),
            **(_foreshortening_integrals(coeffs, betas, L, rho_a, nodes, phi) if foreshortening else {}),
        )


#: Gauss-Legendre degree of the panels of P_jk(s) = int_0^s phi_j' phi_k': 3 * 2**2 = 12 nodes on each
#: gap between consecutive nodes of the outer rule (beta h <= 0.3 for every mode up to 12: error far
#: below 1e-40 relative)
PANEL_DEGREE = 3


def _foreshortening_integrals(coeffs, betas, L, rho_a, nodes, phi) -> dict:
    """``fv`` and ``ff`` of :class:`ModalData` (mp numbers in; call inside workdps).

    P_jk(s) = int_0^s phi_j' phi_k' dxi at every outer node s_n, accumulated panel by panel over
    [s_{n-1}, s_n] (s_0 = 0) with a Gauss-Legendre rule of :data:`PANEL_DEGREE`; then the outer
    rule integrates P_jk phi_l and P_jk P_lm over [0, L].
    """
    n = len(coeffs)
    pairs = [(j, k) for j in range(n) for k in range(j, n)]
    panel = gl_nodes(PANEL_DEGREE)
    acc = {jk: mpmath.mpf(0) for jk in pairs}
    P = {jk: [mpmath.mpf(0)] * len(nodes) for jk in pairs}
    left = mpmath.mpf(0)
    for i_node in sorted(range(len(nodes)), key=lambda i: nodes[i][0]):   # left to right
        x = nodes[i_node][0]
        half = (x - left) / 2
        for t, w in panel:
            y = left + (t + 1) * half
            d1 = [shape_mp(coeffs[i], betas[i], L, y, 1) for i in range(n)]
            for j, k in pairs:
                acc[(j, k)] += w * half * d1[j] * d1[k]
        for jk in pairs:
            P[jk][i_node] = acc[jk]
        left = x
    ws = [w for _, w in nodes]
    fv = {(j, k, m): rho_a * mpmath.fsum(w * a * b for w, a, b in zip(ws, P[(j, k)], phi[m]))
          for j, k in pairs for m in range(n)}
    ff = {jk + lm: rho_a * mpmath.fsum(w * a * b for w, a, b in zip(ws, P[jk], P[lm]))
          for a_, jk in enumerate(pairs) for lm in pairs[a_:]}
    return {"fv": _chop_dict(fv), "ff": _chop_dict(ff)}


def _chop_dict(values: dict) -> dict:
    """:func:`_chop` for a dict of mp numbers (zero below 1e-30 of the largest)."""
    if not values:
        return {}
    big = max(abs(v) for v in values.values())
    return {k: 0.0 if abs(v) < big * mpmath.mpf(10) ** -30 else float(v) for k, v in values.items()}


def _chop(matrix) -> tuple[tuple[float, ...], ...]:
    """Round an mp matrix to floats, zeroing entries below 1e-30 of its largest one.

    Those entries are exact zeros (orthogonality) up to the 50-digit arithmetic;
    keeping them would add meaningless terms to the generated code.
    """
    if not matrix:
        return ()
    big = max(abs(v) for row in matrix for v in row)
    return tuple(tuple(0.0 if abs(v) < big * mpmath.mpf(10) ** -30 else float(v) for v in row) for row in matrix)
