"""Independent references for planar flexible chains.

Nothing here uses flmgen's derivation (numpy, scipy, sympy and mpmath only),
so tests/test_chain_physics.py can hold the derived chain models to it. The
kinematics are those of CHAIN_SPEC.md: link i (1-based) has the relative joint
angle theta_i, the absolute frame angle

    alpha_1 = theta_1,   alpha_i = alpha_{i-1} + v'_{i-1}(L_{i-1}) + theta_i,

its root at P_1 = 0, P_{i+1} = P_i + Rot(alpha_i) [L_i, v_i(L_i)], a point at
arclength s at P_i + Rot(alpha_i) [s, v_i(s)], v_i(s, t) = sum_k phi_ik(s)
delta_ik(t) with clamped-free shapes, no axial stretching, bending energy
V = sum_i 1/2 EI_i int (v_i'')^2 ds. Joint i >= 2 carries a point mass m_hi at
P_i; the hub inertia J_hi turns with alpha_i; the payload (m_p, J_p) sits at
P_{n+1} and turns with alpha_n + v_n'(L_n).

References
----------
* :func:`fe_chain` (reference 1): a finite-element frame model of the chain
  linearised about rest at given joint angles, joints free.
* :class:`KaneChain` (reference 2): the exact nonlinear equations of motion by
  a second route, Kane's equations (d'Alembert with partial velocities) from
  sympy.physics.mechanics frames and points, the distributed mass integrated
  numerically by Gauss-Legendre quadrature at every evaluation.
* :func:`rigid_two_link_coefficients` (reference 3): the rigid two-link mass
  matrix written out by hand.

``python tests/chain_refs.py`` prints the reference frequencies.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.linalg as sl
import sympy as sp
import sympy.physics.mechanics as me
from scipy.optimize import brentq

# --------------------------------------------------------------------------- parameters


@dataclass(frozen=True)
class Link:
    """One link of the chain (SI units).

    Attributes
    ----------
    length : float
        L_i (m).
    rho_a : float
        Mass per length rho_i A_i (kg/m).
    ei : float
        Bending stiffness E_i I_i (N m^2).
    hub_inertia : float
        J_hi (kg m^2), turning with alpha_i.
    joint_mass : float
        m_hi (kg) at P_i; must be 0 for link 1 (joint 1 is fixed to the ground).
    modes : int
        Number of clamped-free assumed modes (0 = rigid link); used by :class:`KaneChain` only.
    """

    length: float
    rho_a: float
    ei: float
    hub_inertia: float
    joint_mass: float = 0.0
    modes: int = 1

    @property
    def mass(self) -> float:
        """rho A L (kg)."""
        return self.rho_a * self.length

    @property
    def first_moment(self) -> float:
        """int_0^L rho A s ds = rho A L^2 / 2 (kg m)."""
        return self.rho_a * self.length**2 / 2

    @property
    def second_moment_of_mass(self) -> float:
        """int_0^L rho A s^2 ds = rho A L^3 / 3 (kg m^2)."""
        return self.rho_a * self.length**3 / 3


#: The Table 1 beam of the paper as one link (second moment as printed in Table 1).
TABLE1 = dict(length=0.9, width=0.0032, height=0.019, youngs_modulus=71e9, density=2710.0,
              second_moment=5.253e-11, hub_inertia=5.8598e-4)


def table1_link(joint_mass: float = 0.0, modes: int = 1, **overrides: float) -> Link:
    """A Table 1 aluminium link; *overrides* replace entries of :data:`TABLE1`.

    rho A = density * width * height, EI = youngs_modulus * second_moment.
    """
    p = {**TABLE1, **overrides}
    return Link(length=p["length"], rho_a=p["density"] * p["width"] * p["height"],
                ei=p["youngs_modulus"] * p["second_moment"], hub_inertia=p["hub_inertia"],
                joint_mass=joint_mass, modes=modes)


def table1_arm(modes: int = 1, joint_mass: float = 0.5) -> list[Link]:
    """Two Table 1 links, joint mass *joint_mass* at the elbow, *modes* modes each."""
    return [table1_link(modes=modes), table1_link(joint_mass=joint_mass, modes=modes)]


# --------------------------------------------------------------------------- clamped-free shapes


def cantilever_roots(n: int) -> np.ndarray:
    """First *n* roots u_k = beta_k L of 1 + cos u cosh u = 0, shape (n,).

    Solved as cos u + 1/cosh u = 0 (the same roots, bounded) by Brent's method:
    root k is the one sign change in ((k - 1) pi, k pi), where cos goes from
    +/-1 to -/+1 and 1/cosh u <= 1/cosh((k - 1) pi) is small (k = 1: from 2 to
    -1 + 1/cosh pi).
    """
    fun = lambda u: np.cos(u) + 1.0 / np.cosh(u)  # noqa: E731
    return np.array([brentq(fun, (k - 1) * np.pi, k * np.pi, xtol=1e-15, rtol=1e-15)
                     for k in range(1, n + 1)])


@dataclass(frozen=True)
class ClampedFreeShape:
    """Clamped-free mode k of a beam of length L, normalised int_0^L phi^2 ds = L, phi(L) > 0.

    With z = beta s, u = beta L, sigma = (cosh u + cos u) / (sinh u + sin u):

        phi(z) = cosh z - cos z - sigma (sinh z - sin z)
               = (1 - sigma)/2 e^z + (1 + sigma)/2 e^-z - cos z + sigma sin z,

    evaluated in the second form with 1 - sigma = (sin u - cos u - e^-u) / (sinh u + sin u),
    which has no cancellation. The scale (+/-1 up to rounding for this form) is fixed
    by Gauss-Legendre quadrature of phi^2 and the sign of phi(L).
    """

    beta: float
    length: float
    scale: float

    @classmethod
    def make(cls, k: int, length: float) -> ClampedFreeShape:
        """Mode *k* (1-based) of a beam of length *length*."""
        u = float(cantilever_roots(k)[-1])
        raw = cls(u / length, length, 1.0)
        s, w = gauss_nodes(length, 64)
        norm = np.sqrt(length / np.sum(w * raw(s) ** 2))
        return cls(u / length, length, float(norm * np.sign(raw(length))))

    def _coeffs(self):
        u = self.beta * self.length
        den = np.sinh(u) + np.sin(u)
        one_minus = (np.sin(u) - np.cos(u) - np.exp(-u)) / den
        sigma = 1.0 - one_minus
        return one_minus, sigma

    def __call__(self, s, deriv: int = 0):
        """phi (deriv 0, 1), phi' (1/m) or phi'' (1/m^2) at *s* (array-like, m)."""
        s = np.asarray(s, dtype=float)
        b = self.beta
        om, sigma = self._coeffs()
        z = b * s
        # e^z (1 - sigma) = e^(z - u) * (1 - sigma) e^u: keep the product bounded
        u = b * self.length
        ep = 0.5 * om * np.exp(u) * np.exp(z - u)
        em = 0.5 * (1 + sigma) * np.exp(-z)
        c, sn = np.cos(z), np.sin(z)
        if deriv == 0:
            val = ep + em - c + sigma * sn
        elif deriv == 1:
            val = b * (ep - em + sn + sigma * c)
        elif deriv == 2:
            val = b * b * (ep + em + c - sigma * sn)
        else:
            raise ValueError("deriv must be 0, 1 or 2")
        return self.scale * val


def gauss_nodes(length: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights on [0, length], shapes (n,), (n,)."""
    x, w = np.polynomial.legendre.leggauss(n)
    return (x + 1) * length / 2, w * length / 2


# --------------------------------------------------------------------------- reference 3


def rigid_two_link_coefficients(links: list[Link], payload_mass: float = 0.0,
                                payload_inertia: float = 0.0) -> tuple[float, float, float]:
    """(a, b, c) of the rigid two-link mass matrix [[a + 2b cos th2, c + b cos th2], [c + b cos th2, c]].

    With m_i = rho_i A_i L_i, s_i = int rho_i A_i s ds = m_i L_i / 2 and
    j_i = int rho_i A_i s^2 ds = m_i L_i^2 / 3 (about the link's root), the kinetic energy

        T = 1/2 (J_h1 + j_1 + (m_h2 + m_2 + m_p) L_1^2) th1'^2
          + 1/2 (J_h2 + j_2 + m_p L_2^2 + J_p) (th1' + th2')^2
          + (s_2 + m_p L_2) L_1 cos th2 th1' (th1' + th2')

    gives

        c = J_h2 + j_2 + m_p L_2^2 + J_p,
        b = L_1 (s_2 + m_p L_2),
        a = J_h1 + j_1 + (m_h2 + m_2 + m_p) L_1^2 + c.

    Parameters
    ----------
    links : list of two Link
        links[1].joint_mass is m_h2.
    payload_mass, payload_inertia : float
        m_p (kg) and J_p (kg m^2) at the tip of link 2.

    Returns
    -------
    a, b, c : float
        kg m^2.
    """
    l1, l2 = links
    c = l2.hub_inertia + l2.second_moment_of_mass + payload_mass * l2.length**2 + payload_inertia
    b = l1.length * (l2.first_moment + payload_mass * l2.length)
    a = l1.hub_inertia + l1.second_moment_of_mass + (l2.joint_mass + l2.mass + payload_mass) * l1.length**2 + c
    return a, b, c


def rigid_two_link_mass_matrix(links: list[Link], theta2: float, payload_mass: float = 0.0,
                               payload_inertia: float = 0.0) -> np.ndarray:
    """The rigid two-link mass matrix at elbow angle *theta2* (rad), (2, 2), kg m^2."""
    a, b, c = rigid_two_link_coefficients(links, payload_mass, payload_inertia)
    cs = np.cos(theta2)
    return np.array([[a + 2 * b * cs, c + b * cs], [c + b * cs, c]])


# --------------------------------------------------------------------------- reference 1


def _frame_element(h: float, rho_a: float, ei: float, ea: float) -> tuple[np.ndarray, np.ndarray]:
    """Local (m, k) of a plane frame element, dofs (u1, w1, r1, u2, w2, r2), (6, 6) each.

    Axial: consistent mass rho A h / 6 [[2, 1], [1, 2]], stiffness EA / h [[1, -1], [-1, 1]].
    Bending: Hermite cubics, consistent mass rho A h / 420 [...], stiffness EI / h^3 [...].
    """
    m = np.zeros((6, 6))
    k = np.zeros((6, 6))
    ax, bd = [0, 3], [1, 2, 4, 5]
    m[np.ix_(ax, ax)] = rho_a * h / 6 * np.array([[2.0, 1.0], [1.0, 2.0]])
    k[np.ix_(ax, ax)] = ea / h * np.array([[1.0, -1.0], [-1.0, 1.0]])
    m[np.ix_(bd, bd)] = rho_a * h / 420 * np.array(
        [[156, 22 * h, 54, -13 * h], [22 * h, 4 * h * h, 13 * h, -3 * h * h],
         [54, 13 * h, 156, -22 * h], [-13 * h, -3 * h * h, -22 * h, 4 * h * h]])
    k[np.ix_(bd, bd)] = ei / h**3 * np.array(
        [[12, 6 * h, -12, 6 * h], [6 * h, 4 * h * h, -6 * h, 2 * h * h],
         [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h * h, -6 * h, 4 * h * h]])
    return m, k


def fe_chain(links: list[Link], thetas, payload_mass: float = 0.0, payload_inertia: float = 0.0,
             n_el: int = 16, axial_stiffness: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Reduced (M, K) of the finite-element frame model of the chain, linearised about rest.

    Every link is meshed with *n_el* Euler-Bernoulli frame elements along its
    rest direction alpha_i = theta_1 + ... + theta_i; every node has the global
    dofs (X, Y, psi). Joint 1: link 1's root translations are fixed, its
    rotation is free and carries J_h1. Joint i >= 2: link i's root node shares
    its translations with link i-1's tip node (the joint mass m_hi on them),
    its rotation is separate (the pin) and carries J_hi. The payload's m_p sits
    on the last tip node's translations, J_p on its rotation.

    Inextensibility (the assumed-modes chain has no axial strain): with
    ``axial_stiffness=None`` it is imposed exactly, every node's axial
    displacement c X + s Y equal to its link root's (the linearisation of the
    rigid axial motion); a float is instead a penalty EA (N) on every
    element, for the sensitivity check. Constraints C d = 0 are eliminated
    with an orthonormal null-space basis Z: M_r = Z^T M Z, K_r = Z^T K Z.

    Parameters
    ----------
    links : list of Link
    thetas : array-like, (n,)
        Rest joint angles theta_i (rad).
    payload_mass, payload_inertia : float
        kg, kg m^2.
    n_el : int
        Elements per link.
    axial_stiffness : float or None
        None: exact inextensibility; else EA (N).

    Returns
    -------
    M, K : ndarray, (m, m)
        With n zero eigenvalues of (K, M) (the free joints).
    """
    n = len(links)
    per = 3 * (n_el + 1)
    size = per * n
    M, K = np.zeros((size, size)), np.zeros((size, size))
    constraints = []

    def dof(i, node, c):
        return per * i + 3 * node + c

    def row(pairs):
        r = np.zeros(size)
        for idx, val in pairs:
            r[idx] += val
        return r

    angle = 0.0
    for i, link in enumerate(links):
        angle += float(thetas[i])
        c, s = np.cos(angle), np.sin(angle)
        R = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # global -> local
        T6 = sl.block_diag(R, R)
        h = link.length / n_el
        m_loc, k_loc = _frame_element(h, link.rho_a, link.ei, axial_stiffness or 0.0)
        me_, ke_ = T6.T @ m_loc @ T6, T6.T @ k_loc @ T6
        for e in range(n_el):
            idx = np.arange(dof(i, e, 0), dof(i, e, 0) + 6)
            M[np.ix_(idx, idx)] += me_
            K[np.ix_(idx, idx)] += ke_
        M[dof(i, 0, 2), dof(i, 0, 2)] += link.hub_inertia
        if i == 0:
            constraints += [row([(dof(0, 0, 0), 1.0)]), row([(dof(0, 0, 1), 1.0)])]
        else:
            for cc in (0, 1):
                M[dof(i, 0, cc), dof(i, 0, cc)] += link.joint_mass
                constraints.append(row([(dof(i, 0, cc), 1.0), (dof(i - 1, n_el, cc), -1.0)]))
        if axial_stiffness is None:
            for node in range(1, n_el + 1):
                constraints.append(row([(dof(i, node, 0), c), (dof(i, node, 1), s),
                                        (dof(i, 0, 0), -c), (dof(i, 0, 1), -s)]))
    for cc in (0, 1):
        M[dof(n - 1, n_el, cc), dof(n - 1, n_el, cc)] += payload_mass
    M[dof(n - 1, n_el, 2), dof(n - 1, n_el, 2)] += payload_inertia
    Z = sl.null_space(np.array(constraints))
    return Z.T @ M @ Z, Z.T @ K @ Z


def fe_chain_eigenvalues(links: list[Link], thetas, **kwargs) -> np.ndarray:
    """All omega^2 (1/s^2) of :func:`fe_chain`, ascending, including the n zero modes."""
    M, K = fe_chain(links, thetas, **kwargs)
    return sl.eigh(K, M, eigvals_only=True)


def fe_chain_frequencies_hz(links: list[Link], thetas, count: int = 3, **kwargs) -> np.ndarray:
    """First *count* flexible natural frequencies (Hz) of :func:`fe_chain`, the n rigid modes dropped."""
    w2 = fe_chain_eigenvalues(links, thetas, **kwargs)
    return np.sqrt(w2[len(links):len(links) + count]) / (2 * np.pi)


# --------------------------------------------------------------------------- reference 2


def _entries(fun, args, shape) -> np.ndarray:
    """Evaluate a lambdified list of expressions, broadcasting constant entries to *shape*."""
    return np.array([np.broadcast_to(np.asarray(v, dtype=float), shape) for v in fun(*args)])


class KaneChain:
    """Exact nonlinear equations of motion of the chain by Kane's method (reference 2).

    Coordinates q = [theta_1..theta_n, delta_11..delta_1N1, delta_21, ...], generalised
    speeds u = q'. sympy.physics.mechanics builds frames A_i (angle alpha_i about z),
    the roots P_i, a generic point Q_i(s) = P_i + s A_i.x + v_i(s) A_i.y of every link
    (with the shape values phi_ik(s) as symbols p_k) and the payload frame B (angle
    alpha_n + v_n'(L_n)). For every point r its velocity r' = J(q) u (the columns of J
    are the partial velocities dr'/du_r) and its acceleration with u' = 0,
    b(q, u) = J' u, are lambdified. Kane's equations sum_bodies (F*_r) + F_r = 0 are

        M(q) u' = B tau - K q - sum_i rho_i A_i int J_i^T b_i ds - m_hi J_Pi^T b_Pi - m_p J_P^T b_P,
        M(q) = sum_i rho_i A_i int J_i^T J_i ds + sum m J_P^T J_P + sum J g g^T,

    with g the constant rows d(alpha)/du of the rotary inertias (their angular
    accelerations are g u', no velocity terms), K = blockdiag(EI_i int phi_ik'' phi_il'' ds)
    and B = [I_n; 0]. The integrals over s are Gauss-Legendre sums on *n_quad* nodes per
    link, done at every evaluation (no modal constants are formed symbolically).

    Parameters
    ----------
    links : list of Link
        Link.modes clamped-free modes per link.
    payload_mass, payload_inertia : float
        m_p (kg), J_p (kg m^2).
    n_quad : int
        Gauss-Legendre nodes per link.
    """

    def __init__(self, links: list[Link], payload_mass: float = 0.0, payload_inertia: float = 0.0,
                 n_quad: int = 48) -> None:
        self.links = list(links)
        self.n_links = n = len(links)
        self.modes = tuple(link.modes for link in links)
        self.n_coords = nc = n + sum(self.modes)
        self.n_states = 2 * nc
        self.payload_mass, self.payload_inertia = float(payload_mass), float(payload_inertia)
        self.shapes = [[ClampedFreeShape.make(k, link.length) for k in range(1, link.modes + 1)]
                       for link in links]

        q = me.dynamicsymbols(f"q0:{nc}")
        u = [qi.diff(me.dynamicsymbols._t) for qi in q]
        qs, us = sp.symbols(f"x0:{nc}"), sp.symbols(f"y0:{nc}")
        s = sp.Symbol("s")
        nmax = max(self.modes + (1,))
        p = sp.symbols(f"p0:{nmax}")
        plain = lambda e: e.xreplace(dict(zip(u, us))).xreplace(dict(zip(q, qs)))  # noqa: E731
        acc0 = {ui.diff(me.dynamicsymbols._t): 0 for ui in u}

        N = me.ReferenceFrame("N")
        origin = me.Point("O")
        origin.set_vel(N, 0)
        offsets = np.cumsum((n,) + self.modes)
        deltas = [q[offsets[i]:offsets[i] + self.modes[i]] for i in range(n)]

        def kinematics(vec):
            """(J entries, b entries) of the N components x, y of a velocity vector."""
            J = [vec.diff(uk, N).to_matrix(N)[:2, 0] for uk in u]
            b = vec.dt(N).to_matrix(N)[:2, 0].subs(acc0)
            return ([plain(J[k][c]) for c in range(2) for k in range(nc)], [plain(b[c]) for c in range(2)])

        self._link_fun, self._point_fun, self._rot_rows = [], [], []
        P, alpha = origin, q[0]
        for i, link in enumerate(links):
            A = N.orientnew(f"A{i}", "Axis", (alpha, N.z))
            d = deltas[i]
            shapes = self.shapes[i]
            Q = P.locatenew(f"Q{i}", s * A.x + sum(p[k] * d[k] for k in range(len(d))) * A.y)
            Jq, bq = kinematics(Q.pos_from(origin).dt(N))
            args = (s, *p, *qs, *us)
            self._link_fun.append((sp.lambdify(args, Jq, "numpy", cse=True),
                                   sp.lambdify(args, bq, "numpy", cse=True)))
            w = A.ang_vel_in(N).dot(N.z)
            self._rot_rows.append((link.hub_inertia, [float(plain(w).diff(uk)) for uk in us]))
            if i >= 1:
                self._point_fun.append((link.joint_mass,) + self._lambdify_point(kinematics(P.pos_from(origin).dt(N)),
                                                                                  qs, us))
            tip = sum(float(sh(link.length)) * dk for sh, dk in zip(shapes, d))
            slope = sum(float(sh(link.length, 1)) * dk for sh, dk in zip(shapes, d))
            P = P.locatenew(f"P{i + 2}", link.length * A.x + tip * A.y)
            if i + 1 < n:
                alpha = alpha + slope + q[i + 1]
            else:
                B = A.orientnew("B", "Axis", (slope, A.z))
                wb = B.ang_vel_in(N).dot(N.z)
                self._rot_rows.append((self.payload_inertia, [float(plain(wb).diff(uk)) for uk in us]))
                self._point_fun.append((self.payload_mass,)
                                       + self._lambdify_point(kinematics(P.pos_from(origin).dt(N)), qs, us))
        self._tip_fun = sp.lambdify(qs, [plain(c) for c in P.pos_from(origin).to_matrix(N)[:2, 0]], "numpy")

        self._quad = []
        Kmat = np.zeros((nc, nc))
        for i, link in enumerate(links):
            sq, wq = gauss_nodes(link.length, n_quad)
            phis = [sh(sq) for sh in self.shapes[i]] + [np.zeros_like(sq)] * (nmax - self.modes[i])
            self._quad.append((sq, wq, phis))
            o = offsets[i]
            for k, sk in enumerate(self.shapes[i]):
                for m_, sm in enumerate(self.shapes[i]):
                    Kmat[o + k, o + m_] = link.ei * np.sum(wq * sk(sq, 2) * sm(sq, 2))
        self.K = Kmat
        self.B = np.vstack([np.eye(n), np.zeros((nc - n, n))])

    @staticmethod
    def _lambdify_point(jb, qs, us):
        J, b = jb
        return (sp.lambdify((*qs, *us), J, "numpy", cse=True), sp.lambdify((*qs, *us), b, "numpy", cse=True))

    def _terms(self, q, u):
        """M(q) (nc, nc) and the velocity terms sum m J^T b (nc,)."""
        nc = self.n_coords
        M = np.zeros((nc, nc))
        h = np.zeros(nc)
        for (Jf, bf), (sq, wq, phis), link in zip(self._link_fun, self._quad, self.links):
            args = (sq, *phis, *q, *u)
            J = _entries(Jf, args, sq.shape).reshape(2, nc, sq.size)
            b = _entries(bf, args, sq.shape)
            M += link.rho_a * np.einsum("ikj,ilj,j->kl", J, J, wq)
            h += link.rho_a * np.einsum("ikj,ij,j->k", J, b, wq)
        for mass, Jf, bf in self._point_fun:
            J = np.array(Jf(*q, *u), dtype=float).reshape(2, nc)
            M += mass * J.T @ J
            h += mass * J.T @ np.array(bf(*q, *u), dtype=float)
        for inertia, g in self._rot_rows:
            M += inertia * np.outer(g, g)
        return M, h

    def mass_matrix(self, q) -> np.ndarray:
        """M(q), (nc, nc), SI."""
        return self._terms(np.asarray(q, float), np.zeros(self.n_coords))[0]

    def velocity_terms(self, q, u) -> np.ndarray:
        """h(q, q') with M q'' + h + K q = B tau, (nc,)."""
        return self._terms(np.asarray(q, float), np.asarray(u, float))[1]

    def f(self, x, tau=None) -> np.ndarray:
        """x' for the interleaved state x = [q_0, q_0', q_1, q_1', ...], (2 nc,); tau (n,) or None."""
        x = np.asarray(x, float)
        q, u = x[0::2], x[1::2]
        M, h = self._terms(q, u)
        rhs = -h - self.K @ q
        if tau is not None:
            rhs = rhs + self.B @ np.asarray(tau, float)
        out = np.empty_like(x)
        out[0::2] = u
        out[1::2] = np.linalg.solve(M, rhs)
        return out

    def energy(self, x) -> float:
        """T + V = 1/2 q'^T M(q) q' + 1/2 q^T K q (J)."""
        x = np.asarray(x, float)
        q, u = x[0::2], x[1::2]
        return float(0.5 * u @ self.mass_matrix(q) @ u + 0.5 * q @ self.K @ q)

    def tip_position(self, x) -> np.ndarray:
        """P_{n+1} in the inertial frame (m), (2,)."""
        return np.array(self._tip_fun(*np.asarray(x, float)[0::2]), dtype=float)

    def rest_frequencies_hz(self, thetas) -> np.ndarray:
        """Flexible natural frequencies (Hz) linearised about rest at joint angles *thetas*, joints free.

        omega^2 = eig(K, M(q0)), q0 = [thetas, 0]; the n rigid (zero) modes are dropped.
        """
        q0 = np.zeros(self.n_coords)
        q0[:self.n_links] = thetas
        w2 = sl.eigh(self.K, self.mass_matrix(q0), eigvals_only=True)
        return np.sqrt(np.abs(w2[self.n_links:])) / (2 * np.pi)

    def simulate(self, x0, t_end: float, t_eval=None, rtol: float = 1e-11, atol: float = 1e-13):
        """Free motion (tau = 0) by scipy's DOP853; returns the solve_ivp result."""
        from scipy.integrate import solve_ivp

        return solve_ivp(lambda t, x: self.f(x), (0.0, t_end), np.asarray(x0, float), method="DOP853",
                         rtol=rtol, atol=atol, t_eval=t_eval)


def stiffened(links: list[Link], factor: float) -> list[Link]:
    """The same links with EI multiplied by *factor*."""
    return [replace(link, ei=link.ei * factor) for link in links]


def _report() -> None:  # pragma: no cover - ``python tests/chain_refs.py`` prints the reference numbers
    np.set_printoptions(linewidth=140)
    arm = table1_arm()
    for pay in ((0.0, 0.0), (0.1, 1e-4)):
        print(f"two Table 1 links, joint mass 0.5 kg, payload {pay[0]} kg / {pay[1]} kg m^2:"
              " FE (32 el/link, inextensible) first 4 flexible frequencies (Hz)")
        for th2 in (0.0, np.pi / 4, np.pi / 2):
            f = fe_chain_frequencies_hz(arm, [0.0, th2], 4, payload_mass=pay[0], payload_inertia=pay[1], n_el=32)
            print(f"  theta2 = {th2:.4f}:", np.round(f, 4))
        for nm in (1, 2, 4, 6):
            kc = KaneChain(table1_arm(modes=nm), *pay)
            print(f"  assumed modes N={nm}/link (Kane, rest), theta2 = 0, pi/4, pi/2:",
                  [np.round(kc.rest_frequencies_hz([0.0, th2])[:3], 4).tolist()
                   for th2 in (0.0, np.pi / 4, np.pi / 2)])


if __name__ == "__main__":  # pragma: no cover
    _report()
