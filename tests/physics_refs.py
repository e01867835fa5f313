"""Independent physics references for payload, stiffening, gravity and damping.

Nothing here uses flmgen's derivation: only numpy, scipy, mpmath and the
formulas written out below, so the tests can hold the generated models to them.

Conventions: the beam (rho A, EI, length L) is clamped to a hub of inertia I_H
turning about its axis at s = 0; a payload of mass m_p and rotary inertia J_p
(about the tip, turning with the tip slope) sits at s = L. Y(s, t) = s theta + v
is the total small transverse displacement, v the deflection in the hub frame.

* :func:`bc_determinant`: the 4 x 4 boundary-condition determinant in the
  textbook basis cosh, sinh, cos, sin of beta s.
* :func:`cantilever_tip_mass_eq`: the classical frequency equation of a
  cantilever with a tip mass and tip inertia (hub locked).
* :func:`fe_model`: a Hermite-cubic finite-element model (consistent mass) of
  the same system with an axial-tension geometric stiffness: centrifugal (spin
  Omega, hub free or locked, in-plane or flapwise) and gravitational (hanging
  or inverted).
* :func:`southwell`: Southwell coefficients of a uniform rotating cantilever by
  Rayleigh-Ritz with a monomial basis, exact rational matrices, 40 digits.
* :func:`quadratic_eigenvalues`: roots of det(lambda^2 M + lambda D + K) = 0
  from the 2n-dimensional first-order pencil.
"""

from __future__ import annotations

from fractions import Fraction

import mpmath
import numpy as np
import scipy.linalg as sl
from scipy.integrate import solve_ivp

#: Table 1 of the reference paper (SI)
TABLE1 = dict(length=0.9, width=0.0032, height=0.019, youngs_modulus=71e9, density=2710.0,
              second_moment=5.253e-11, hub_inertia=5.8598e-4)
RHO_A = TABLE1["density"] * TABLE1["width"] * TABLE1["height"]
EI = TABLE1["youngs_modulus"] * TABLE1["second_moment"]
CANTILEVER_ROOTS = (1.8751040687119611, 4.6940911329741745, 7.8547574382376126, 10.995540734875467)


def freq_scale(length: float = TABLE1["length"], rho_a: float = RHO_A, ei: float = EI) -> float:
    """sqrt(EI / rho A) / L^2 (1/s): omega = u^2 * freq_scale for u = beta L."""
    return float(np.sqrt(ei / rho_a) / length**2)


# --------------------------------------------------------------------------- determinant


def bc_determinant(u, eta, mu=0, jay=0, locked=False):
    """Boundary-condition determinant of hub + beam + tip payload at u = beta L (mp number).

    Y(z) = A1 cosh z + A2 sinh z + A3 cos z + A4 sin z, z = beta s. Rows:
    Y(0) = 0; hub I_H w^2 Y'(0) + EI Y''(0) = 0, i.e. Y_zz(0) + eta u^3 Y_z(0) = 0
    (``locked``: Y_z(0) = 0); tip EI Y''(L) = J_p w^2 Y'(L), i.e.
    Y_zz(u) - jay u^3 Y_z(u) = 0; tip EI Y'''(L) = -m_p w^2 Y(L), i.e.
    Y_zzz(u) + mu u Y(u) = 0. The tip rows are scaled by e^{-u} and the hub
    row by 1 / (1 + eta u^3) (positive factors: the roots do not move).
    eta = I_H / (rho A L^3), mu = m_p / (rho A L), jay = J_p / (rho A L^3).
    """
    u = mpmath.mpf(u)
    r, ju3, mk = mpmath.mpf(eta) * u**3, mpmath.mpf(jay) * u**3, mpmath.mpf(mu) * u
    C, S, c, s = mpmath.cosh(u), mpmath.sinh(u), mpmath.cos(u), mpmath.sin(u)
    e = mpmath.exp(-u)
    hub = [0, 1, 0, 1] if locked else [x / (1 + r) for x in (1, r, -1, r)]
    moment = [e * x for x in (C - ju3 * S, S - ju3 * C, -c + ju3 * s, -s - ju3 * c)]
    shear = [e * x for x in (S + mk * C, C + mk * S, s + mk * c, -c + mk * s)]
    return mpmath.det(mpmath.matrix([[1, 0, 1, 0], hub, moment, shear]))


def cantilever_tip_mass_eq(u, mu, jay=0):
    """Classical cantilever with tip mass (and tip inertia), hub locked, divided by cosh u.

    1 + cos u cosh u + mu u (cos u sinh u - sin u cosh u)
      - jay u^3 (cosh u sin u + sinh u cos u) + mu jay u^4 (1 - cos u cosh u) = 0.
    """
    u = mpmath.mpf(u)
    h, t, c, s = mpmath.sech(u), mpmath.tanh(u), mpmath.cos(u), mpmath.sin(u)
    return (h + c + mu * u * (c * t - s) - jay * u**3 * (s + t * c) + mu * jay * u**4 * (h - c))


def bracket_roots(func, n: int, start: float = 0.02, step: float = 0.02, dps: int = 30) -> list[float]:
    """First *n* sign changes of *func* on a grid, refined by the Illinois method."""
    with mpmath.workdps(dps):
        roots, u0 = [], start
        f0 = func(u0)
        while len(roots) < n:
            u1 = u0 + step
            f1 = func(u1)
            if f0 * f1 < 0:
                roots.append(float(mpmath.findroot(func, (u0, u1), solver="illinois")))
            u0, f0 = u1, f1
        return roots


def determinant_roots(eta, mu=0.0, jay=0.0, n=4, locked=False) -> np.ndarray:
    """First *n* roots u = beta L of :func:`bc_determinant`."""
    return np.array(bracket_roots(lambda u: bc_determinant(u, eta, mu, jay, locked), n))


def payload_ratios(hub_inertia=TABLE1["hub_inertia"], tip_mass=0.0, tip_inertia=0.0,
                   length=TABLE1["length"], rho_a=RHO_A):
    """(eta, mu, jay) = (I_H / (rho A L^3), m_p / (rho A L), J_p / (rho A L^3))."""
    return hub_inertia / (rho_a * length**3), tip_mass / (rho_a * length), tip_inertia / (rho_a * length**3)


# --------------------------------------------------------------------------- finite elements


def _element(h: float, rho_a: float, ei: float):
    """Hermite-cubic beam element of length h: consistent mass and bending stiffness (dofs w1, w1', w2, w2')."""
    m = rho_a * h / 420 * np.array([[156, 22 * h, 54, -13 * h], [22 * h, 4 * h * h, 13 * h, -3 * h * h],
                                    [54, 13 * h, 156, -22 * h], [-13 * h, -3 * h * h, -22 * h, 4 * h * h]])
    k = ei / h**3 * np.array([[12, 6 * h, -12, 6 * h], [6 * h, 4 * h * h, -6 * h, 2 * h * h],
                              [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h * h, -6 * h, 4 * h * h]])
    return m, k


def _hermite_slopes(xi: float, h: float) -> np.ndarray:
    """d/ds of the Hermite shape functions at xi in [0, 1] on an element of length h."""
    return np.array([(-6 * xi + 6 * xi**2) / h, 1 - 4 * xi + 3 * xi**2, (6 * xi - 6 * xi**2) / h, -2 * xi + 3 * xi**2])


def fe_matrices(n_el: int, length: float, rho_a: float, ei: float, tension=None):
    """Assembled beam matrices on a uniform mesh, dofs (Y_0, Y_0', ..., Y_n, Y_n').

    Returns M (consistent mass), K (bending) and G = int T(s) N' N'^T ds for
    the axial tension T(s) (callable, N; None gives G = 0), 4-point Gauss per
    element (exact for T of degree <= 3).
    """
    h = length / n_el
    size = 2 * (n_el + 1)
    M, K, G = np.zeros((size, size)), np.zeros((size, size)), np.zeros((size, size))
    xg, wg = np.polynomial.legendre.leggauss(4)
    me, ke = _element(h, rho_a, ei)
    for e in range(n_el):
        idx = slice(2 * e, 2 * e + 4)
        M[idx, idx] += me
        K[idx, idx] += ke
        if tension is not None:
            for x, w in zip(xg, wg):
                xi = (x + 1) / 2
                d = _hermite_slopes(xi, h)
                G[idx, idx] += w * h / 2 * tension(e * h + xi * h) * np.outer(d, d)
    return M, K, G


def fe_model(n_el=24, length=TABLE1["length"], rho_a=RHO_A, ei=EI, hub_inertia=TABLE1["hub_inertia"],
             tip_mass=0.0, tip_inertia=0.0, spin=0.0, inplane=True, gravity=0.0, foreshortening=True,
             locked=False):
    """Reduced (M, K) of the finite-element hub-beam-payload model.

    Dofs: Y and Y' at the nodes with Y_0 = 0 removed (``locked`` also removes
    Y_0' = theta). The hub inertia sits on Y_0', the payload's m_p on Y_L and
    J_p on Y_L'.

    Parameters
    ----------
    spin : float
        Steady hub rate Omega (rad/s); the model is linearised about it in the
        hub frame. The centrifugal potential is
        Omega^2 [1/2 int T_c v'^2 - 1/2 int rho A v^2 - 1/2 m_p v(L)^2] with
        T_c(s) = rho A (L^2 - s^2)/2 + m_p L and v = Y - s theta the deflection
        relative to the hub (the v^2 terms only ``inplane``; the T_c term only
        with ``foreshortening``).
    gravity : float
        g (m/s^2) along the link (the hub axis horizontal, theta from the
        downward vertical): positive hangs, negative is the inverted link.
        Its potential is 1/2 int T_g Y'^2 with T_g(s) = g (rho A (L - s) + m_p);
        without ``foreshortening`` the part 1/2 int T_g v'^2 is left out (it
        comes from the axial shortening), keeping the pendulum term and the
        theta-v coupling.

    Returns
    -------
    M, K : ndarray, (n, n)
    """
    L = length
    M, K, _ = fe_matrices(n_el, L, rho_a, ei)
    size = M.shape[0]
    M[1, 1] += hub_inertia
    M[-2, -2] += tip_mass
    M[-1, -1] += tip_inertia
    # v = Y - s theta (theta = Y_0'): slope dofs lose theta, displacement dofs lose s_k theta
    T = np.eye(size)
    nodes = np.linspace(0.0, L, n_el + 1)
    T[0::2, 1] -= nodes
    T[1::2, 1] -= 1.0
    if spin:
        soft = M.copy()
        soft[1, 1] -= hub_inertia
        soft[-1, -1] -= tip_inertia  # rho A on v plus m_p at the tip: the in-plane softening
        if foreshortening:
            _, _, Gc = fe_matrices(n_el, L, rho_a, ei, lambda s: rho_a * (L * L - s * s) / 2 + tip_mass * L)
            K = K + spin**2 * (T.T @ Gc @ T)
        if inplane:
            K = K - spin**2 * (T.T @ soft @ T)
    if gravity:
        _, _, Gg = fe_matrices(n_el, L, rho_a, ei, lambda s: gravity * (rho_a * (L - s) + tip_mass))
        K = K + (Gg if foreshortening else Gg - T.T @ Gg @ T)
    keep = np.arange(2 if locked else 1, size)
    return M[np.ix_(keep, keep)], K[np.ix_(keep, keep)]


def fe_eigenvalues(**kwargs) -> np.ndarray:
    """Ascending omega^2 (1/s^2) of :func:`fe_model` (negative: unstable)."""
    M, K = fe_model(**kwargs)
    return np.sort(sl.eigh(K, M, eigvals_only=True))


def fe_frequencies_hz(n: int, **kwargs) -> np.ndarray:
    """First *n* natural frequencies (Hz) of :func:`fe_model`.

    With the hub free and no gravity the first eigenvalue is the rigid
    rotation (omega = 0, also under steady spin): the eigenvalue nearest zero
    is skipped. An unstable mode (omega^2 < 0) gives NaN.
    """
    w2 = fe_eigenvalues(**kwargs)
    if not kwargs.get("locked", False) and not kwargs.get("gravity", 0.0):
        w2 = np.delete(w2, np.argmin(abs(w2)))
    with np.errstate(invalid="ignore"):
        return np.sqrt(w2[:n]) / (2 * np.pi)


def pendulum_frequency(length=TABLE1["length"], rho_a=RHO_A, hub_inertia=TABLE1["hub_inertia"],
                       tip_mass=0.0, tip_inertia=0.0, g=9.81) -> float:
    """Rigid compound pendulum about the hub axis: sqrt(m g l_c / J_O) (rad/s)."""
    mgl = g * (rho_a * length**2 / 2 + tip_mass * length)
    jo = hub_inertia + rho_a * length**3 / 3 + tip_mass * length**2 + tip_inertia
    return float(np.sqrt(mgl / jo))


# --------------------------------------------------------------------------- Southwell


def southwell(n_terms: int = 12, n_modes: int = 3, dps: int = 40):
    """Southwell coefficients of a uniform cantilever rotating about its root (no hub radius).

    Rayleigh-Ritz on v = sum_k c_k (s/L)^(k+1), k = 1..n_terms, with the exact
    rational matrices (L = rho A = EI = 1; the coefficients are dimensionless):
    M_ij = int x^(i+j), K_ij = int (x^i)'' (x^j)'', G_ij = int (1 - x^2)/2 (x^i)' (x^j)'.
    For flapwise (out-of-plane) bending omega^2 = omega_0^2 + kappa Omega^2 + O(Omega^4)
    with kappa_i = x_i^T G x_i / x_i^T M x_i for the non-rotating Ritz modes x_i
    (first-order perturbation: the exact slope at Omega = 0). In-plane
    (chordwise) bending has the extra -rho A Omega^2 v term, so its coefficient
    is kappa_i - 1.

    Returns
    -------
    u0 : ndarray, (n_modes,)
        beta_i L of the non-rotating cantilever (check against 1.8751, 4.6941, ...).
    kappa : ndarray, (n_modes,)
        Flapwise Southwell coefficients (in-plane: kappa - 1).
    """
    powers = range(2, n_terms + 2)
    M = [[Fraction(1, i + j + 1) for j in powers] for i in powers]
    K = [[Fraction(i * (i - 1) * j * (j - 1), i + j - 3) for j in powers] for i in powers]
    G = [[Fraction(i * j, 2) * (Fraction(1, i + j - 1) - Fraction(1, i + j + 1)) for j in powers] for i in powers]
    with mpmath.workdps(dps):
        Mm, Km, Gm = (mpmath.matrix([[mpmath.mpf(x.numerator) / x.denominator for x in row] for row in A])
                      for A in (M, K, G))
        Lc = mpmath.cholesky(Mm)
        Li = mpmath.inverse(Lc)
        A = Li * Km * Li.T
        A = (A + A.T) / 2
        w2, Q = mpmath.eigsy(A)
        order = sorted(range(len(w2)), key=lambda k: w2[k])[:n_modes]
        u0, kappa = [], []
        for k in order:
            x = Li.T * Q[:, k]
            u0.append(float(mpmath.sqrt(mpmath.sqrt(w2[k]))))
            kappa.append(float((x.T * Gm * x)[0] / (x.T * Mm * x)[0]))
    return np.array(u0), np.array(kappa)


# --------------------------------------------------------------------------- damping


def quadratic_eigenvalues(M, D, K) -> np.ndarray:
    """All 2n roots lambda of det(lambda^2 M + lambda D + K) = 0, sorted by (imag, real).

    The pencil [[0, I], [-K, -D]] z = lambda [[I, 0], [0, M]] z with z = (q, lambda q).
    """
    M, D, K = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (M, D, K))
    n = M.shape[0]
    eye, zero = np.eye(n), np.zeros((n, n))
    A = np.block([[zero, eye], [-K, -D]])
    B = np.block([[eye, zero], [zero, M]])
    lam = sl.eig(A, B, right=False)
    return lam[np.lexsort((lam.real, lam.imag))]


def fe_ritz_eigenvalues(n_modes: int, family: str = "hub-exact", **kwargs) -> np.ndarray:
    """omega^2 of :func:`fe_model` projected onto what an N-mode assumed-modes model spans.

    The basis is the rigid rotation Y = s plus, for ``hub-exact``, the first
    *n_modes* flexible eigenvectors of the same hub-beam-payload model without
    spin and gravity, or, for ``clamped-free``, the first *n_modes* eigenvectors
    of the bare cantilever (hub locked, no payload). This is the Rayleigh-Ritz
    model the assumed-modes derivation builds, up to the finite-element
    discretisation of the basis, so it isolates the modal truncation error.
    Hub free only (``locked`` is not accepted).
    """
    n_el = kwargs.get("n_el", 24)
    base = {k: v for k, v in kwargs.items() if k not in ("spin", "inplane", "gravity", "foreshortening")}
    M, K = fe_model(**kwargs)
    size = M.shape[0] + 1
    nodes = np.linspace(0.0, kwargs.get("length", TABLE1["length"]), n_el + 1)
    rigid = np.empty(size)
    rigid[0::2], rigid[1::2] = nodes, 1.0
    if family == "hub-exact":
        M0, K0 = fe_model(**base)
        _, V = sl.eigh(K0, M0)
        flex = V[:, 1:n_modes + 1]
    elif family == "clamped-free":
        cant = {k: v for k, v in base.items() if k not in ("tip_mass", "tip_inertia")}
        Mc, Kc = fe_model(locked=True, **cant)
        _, V = sl.eigh(Kc, Mc)
        flex = np.vstack([np.zeros((1, n_modes)), V[:, :n_modes]])  # theta = Y_0' = 0
    else:
        raise ValueError(family)
    B = np.column_stack([rigid[1:], flex])  # reduced dofs drop Y_0
    return np.sort(sl.eigh(B.T @ K @ B, B.T @ M @ B, eigvals_only=True))


def fe_static(theta: float, g: float = 9.81, foreshortening: bool = True, n_el: int = 24, length=TABLE1["length"],
              rho_a=RHO_A, ei=EI, tip_mass=0.0, basis=None):
    """Static sag and holding torque of the link held at hub angle *theta* in the vertical plane.

    theta from the downward vertical, v along the direction of increasing
    theta (so the sag is negative for 0 < theta < pi). With the axial
    shortening u_f(s) = 1/2 int_0^s v'^2 in the kinematics the gravity
    potential is
    V_g = -g [int rho A ((s - u_f) cos theta - v sin theta) ds + m_p ((L - u_f(L)) cos theta - v(L) sin theta)],
    so the deflection solves (K + g cos theta G~) v = -g sin theta F with
    G~ = int (rho A (L - s) + m_p) N' N'^T, F = int rho A N + m_p N(L)
    (without ``foreshortening``: G~ = 0, u_f = 0), and the holding torque is
    tau = dV_g/dtheta = g [sin theta (rho A L^2/2 + m_p L - 1/2 v^T G~ v)
    + cos theta (int rho A v + m_p v(L))]. Hermite cubics, hub clamped.

    Parameters
    ----------
    basis : ndarray, (2 n_el, k), optional
        Restrict v to these vectors of clamped-root dofs (a Ritz solution, see
        :func:`hub_exact_basis`), as a k-mode model does.

    Returns
    -------
    v_tip : float
        v(L) (m).
    tau : float
        Hub torque holding the link (N m).
    """
    L = length
    M, K, Gt = fe_matrices(n_el, L, rho_a, ei, lambda s: rho_a * (L - s) + tip_mass)
    # consistent load of rho A on the Hermite shape functions, plus the payload weight at the tip
    h = L / n_el
    F = np.zeros(M.shape[0])
    for e in range(n_el):
        F[2 * e:2 * e + 4] += rho_a * np.array([h / 2, h * h / 12, h / 2, -h * h / 12])
    F[-2] += tip_mass
    keep = slice(2, None)  # v(0) = v'(0) = 0
    K, Gt, F = K[keep, keep], Gt[keep, keep], F[keep]
    if not foreshortening:
        Gt = np.zeros_like(Gt)
    A = K + g * np.cos(theta) * Gt
    b = -g * np.sin(theta) * F
    if basis is None:
        v = np.linalg.solve(A, b)
    else:
        v = basis @ np.linalg.solve(basis.T @ A @ basis, basis.T @ b)
    tau = g * (np.sin(theta) * (rho_a * L * L / 2 + tip_mass * L - 0.5 * v @ Gt @ v) + np.cos(theta) * (F @ v))
    return float(v[-2]), float(tau)


def hub_exact_basis(n_modes: int, n_el: int = 24, **kwargs) -> np.ndarray:
    """Elastic parts v_i = Y_i - s Y_i'(0) of the first flexible FE eigenvectors, clamped-root dofs (2 n_el, n).

    *kwargs* go to :func:`fe_model` (hub inertia, payload); no spin, no gravity.
    """
    M0, K0 = fe_model(n_el=n_el, **kwargs)
    _, V = sl.eigh(K0, M0)
    Y = np.vstack([np.zeros((1, V.shape[1])), V])[:, 1:n_modes + 1]  # restore Y_0 = 0
    nodes = np.linspace(0.0, kwargs.get("length", TABLE1["length"]), n_el + 1)
    v = Y.copy()
    v[0::2] -= np.outer(nodes, Y[1])
    v[1::2] -= Y[1]
    return v[2:]


def two_mass_state_matrix(j_rotor: float, j_link: float, c_joint: float, b_rotor: float, k: float) -> np.ndarray:
    """The state matrix of a rotor (inertia j_rotor, damping b_rotor to ground) joined to a rigid link (j_link)
    by a spring k and damper c_joint, by hand: [[J_r, 0], [0, J_l]] s^2 + [[c + b, -c], [-c, c]] s +
    k [[1, -1], [-1, 1]], in the interleaved state order (theta_m, theta_m', theta, theta'), (4, 4)."""
    Mh = np.diag([j_rotor, j_link])
    Dh = np.array([[c_joint + b_rotor, -c_joint], [-c_joint, c_joint]])
    Kh = k * np.array([[1.0, -1.0], [-1.0, 1.0]])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.linalg.solve(Mh, Kh), -np.linalg.solve(Mh, Dh)]])
    perm = [0, 2, 1, 3]     # (theta_m, theta, rates) -> interleaved
    return A[np.ix_(perm, perm)]


def driven_run(f, n_states: int, t_end: float = 1.0, samples: int = 20001):
    """The model x' = f(x, v(t)) from rest under the input v(t) = 4 sin(7 t), DOP853 (rtol 1e-12), sampled
    densely: (t, v(t), q, q') with q, q' of shape (NQ, samples), the state interleaved as (q_k, q_k')."""
    def volts(t):
        return 4.0 * np.sin(7.0 * t)

    sol = solve_ivp(lambda t, x: f(x, volts(t)), (0.0, t_end), np.zeros(n_states), method="DOP853", rtol=1e-12,
                    atol=1e-14, dense_output=True)
    t = np.linspace(0.0, t_end, samples)
    X = sol.sol(t)
    return t, volts(t), X[0::2], X[1::2]


def cumulative_work(t: np.ndarray, power: np.ndarray) -> np.ndarray:
    """int_0^t power, by the trapezoid rule at every sample (J), shape of *t*."""
    return np.concatenate([[0.0], np.cumsum((power[1:] + power[:-1]) / 2 * np.diff(t))])


def _report() -> None:  # pragma: no cover - ``python tests/physics_refs.py`` prints the reference numbers
    pay = dict(tip_mass=0.1, tip_inertia=1e-4)
    to_hz = freq_scale() / (2 * np.pi)
    eta, mu, jay = payload_ratios(**pay)
    print(f"Table 1 beam, payload 0.1 kg / 1e-4 kg m^2: eta={eta:.6g} mu={mu:.6g} jay={jay:.6g}")
    print("hub-beam, no payload (Hz):       ", np.round(determinant_roots(eta, n=4) ** 2 * to_hz, 4))
    print("hub-beam-payload (Hz):           ", np.round(determinant_roots(eta, mu, jay, 4) ** 2 * to_hz, 4))
    print("hub locked, no payload (Hz):     ", np.round(np.array(CANTILEVER_ROOTS) ** 2 * to_hz, 4))
    print("hub locked, payload (Hz):        ",
          np.round(np.array(bracket_roots(lambda u: cantilever_tip_mass_eq(u, mu, jay), 4)) ** 2 * to_hz, 4))
    print("FE (24 el) hub-beam-payload (Hz):", np.round(fe_frequencies_hz(4, n_el=24, **pay), 4))
    for fam in ("hub-exact", "clamped-free"):
        for n in (2, 4, 8):
            w = np.sqrt(fe_ritz_eigenvalues(n, fam, n_el=32, **pay)[1:5]) / (2 * np.pi)
            print(f"  {fam} N={n} Ritz (Hz):", np.round(w[:min(n, 4)], 4))
    u0, kappa = southwell(12, 4)
    print("Southwell flapwise kappa:        ", np.round(kappa, 4), " in-plane kappa-1:", np.round(kappa - 1, 4))
    print(f"cantilever omega_1 (no-foreshortening critical spin): {CANTILEVER_ROOTS[0] ** 2 * freq_scale():.4f} rad/s")
    for spin in (5.0, 10.0, 20.0):
        for fs in (True, False):
            for p, label in ((pay, "payload"), ({}, "bare")):
                print(f"spin {spin:4.1f} rad/s hub free, foreshortening={fs!s:5}, {label:7} (Hz):",
                      np.round(fe_frequencies_hz(3, n_el=24, spin=spin, foreshortening=fs, **p), 4))
            print(f"spin {spin:4.1f} rad/s hub locked, foreshortening={fs!s:5}, bare    (Hz):",
                  np.round(fe_frequencies_hz(3, n_el=24, spin=spin, foreshortening=fs, locked=True), 4))
    for fs in (True, False):
        for p, label in ((pay, "payload"), ({}, "bare")):
            hang = [fe_frequencies_hz(4, n_el=n, gravity=9.81, foreshortening=fs, **p) for n in (12, 24)]
            inv = fe_eigenvalues(n_el=24, gravity=-9.81, foreshortening=fs, **p)[0]
            print(f"hanging g=9.81 foreshortening={fs!s:5} {label:7} FE12/FE24 (Hz):", np.round(hang[0], 5),
                  np.round(hang[1], 5), f" inverted lambda={np.sqrt(-inv):.5f} 1/s")
    for fs in (True, False):
        for theta in (np.pi / 3, np.pi / 2):
            tip, tau = fe_static(theta, foreshortening=fs, tip_mass=0.1)
            tip4, tau4 = fe_static(theta, foreshortening=fs, tip_mass=0.1, basis=hub_exact_basis(4, **pay))
            print(f"static theta={theta:.4f} foreshortening={fs!s:5} payload: v(L)={tip:.6f} m tau={tau:.6f} N m;"
                  f" 4 hub-exact modes: v(L)={tip4:.6f} tau={tau4:.6f}")
    print(f"rigid pendulum payload: {pendulum_frequency(**pay) / (2 * np.pi):.5f} Hz, "
              f"bare: {pendulum_frequency() / (2 * np.pi):.5f} Hz")


if __name__ == "__main__":  # pragma: no cover
    _report()
