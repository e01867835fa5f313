"""The chain references of tests/chain_refs.py checked on their own.

Each is held to a closed-form result or to another of them: the finite-element
frame model to the exact pinned-free boundary-value problem (written here) and
to its own mesh and penalty limits; Kane's equations to the hand-written rigid
two-link arm, to energy conservation, to the committed single-link model and,
linearised, to the finite elements (a Ritz bound from above).
"""

from __future__ import annotations

import mpmath
import numpy as np
import pytest
from bounds import sym_eig_error
from chain_refs import (
    TABLE1,
    ClampedFreeShape,
    KaneChain,
    cantilever_roots,
    fe_chain,
    fe_chain_eigenvalues,
    fe_chain_frequencies_hz,
    gauss_nodes,
    rigid_two_link_coefficients,
    rigid_two_link_mass_matrix,
    table1_arm,
    table1_link,
)

pytestmark = pytest.mark.numerics  # run under other BLAS kernels by make test-kernels

PAYLOAD = dict(payload_mass=0.1, payload_inertia=1e-4)
LINK = table1_link()
L, RHO_A, EI = LINK.length, LINK.rho_a, LINK.ei


def to_hz(u, length=L):
    """omega = (beta L)^2 sqrt(EI / rho A) / L^2, in Hz."""
    return np.asarray(u) ** 2 * np.sqrt(EI / RHO_A) / length**2 / (2 * np.pi)


def fe_rounding(links, thetas, count, **kwargs):
    """Relative rounding bound on the first *count* flexible frequencies of fe_chain_frequencies_hz.

    f = sqrt(lambda) / 2 pi, so df / f = d lambda / (2 lambda), with d lambda from
    bounds.sym_eig_error (the rounding of the assembled K, M and of the eigensolver).
    """
    M, K = fe_chain(links, thetas, **kwargs)
    lam, err = sym_eig_error(K, M, fe_chain_eigenvalues(links, thetas, **kwargs))
    k = slice(len(links), len(links) + count)
    return err[k] / (2 * lam[k])


# --------------------------------------------------------------------------- exact single link


def pinned_free_determinant(u, eta, mu=0.0, jay=0.0):
    """Frequency determinant of a beam pinned at s = 0 with root inertia and a tip mass/inertia (u = beta L).

    Y(z) = A (cosh z - cos z) + B sinh z + C sin z, z = beta s, satisfies Y(0) = 0. Rows:
    root moment  EI Y''(0) = -J_h omega^2 Y'(0)      ->  Y_zz(0) + eta u^3 Y_z(0) = 0,
    tip moment   EI Y''(L) =  J_p omega^2 Y'(L)      ->  Y_zz(u) - jay u^3 Y_z(u) = 0,
    tip shear    EI Y'''(L) = -m_p omega^2 Y(L)      ->  Y_zzz(u) + mu u Y(u) = 0,
    with omega^2 = EI beta^4 / rho A, eta = J_h / (rho A L^3), jay = J_p / (rho A L^3),
    mu = m_p / (rho A L); the tip rows are scaled by e^-u.
    """
    u = mpmath.mpf(u)
    ch, sh, c, s, e = mpmath.cosh(u), mpmath.sinh(u), mpmath.cos(u), mpmath.sin(u), mpmath.exp(-u)
    y = [ch - c, sh, s]
    yz = [sh + s, ch, c]
    yzz = [ch + c, sh, -s]
    yzzz = [sh - s, ch, -c]
    r3, j3, mk = eta * u**3, jay * u**3, mu * u
    rows = [[2, r3, r3],
            [e * (yzz[k] - j3 * yz[k]) for k in range(3)],
            [e * (yzzz[k] + mk * y[k]) for k in range(3)]]
    return mpmath.det(mpmath.matrix(rows))


def first_roots(func, n, step=0.05):
    """First *n* sign changes of *func* on (0, oo), refined to 25 digits."""
    with mpmath.workdps(30):
        roots, a, fa = [], step, func(step)
        while len(roots) < n:
            b = a + step
            fb = func(b)
            if fa * fb < 0:
                roots.append(float(mpmath.findroot(func, (a, b), solver="anderson")))
            a, fa = b, fb
        return np.array(roots)


def test_pinned_free_determinant_has_the_textbook_limits():
    # no root inertia, no payload: the pinned-free beam, tan u = tanh u
    assert np.allclose(first_roots(lambda u: pinned_free_determinant(u, 0.0), 2), [3.9266023, 7.0685827],
                       atol=1e-6)
    # a huge root inertia clamps: 1 + cos u cosh u = 0
    assert np.allclose(first_roots(lambda u: pinned_free_determinant(u, 1e8), 3), cantilever_roots(3), rtol=1e-7)


def test_cantilever_roots_and_shapes():
    u = cantilever_roots(4)
    assert np.allclose(u, [1.8751040687, 4.6940911330, 7.8547574382, 10.9955407349], atol=1e-10)
    assert np.allclose(1 + np.cos(u) * np.cosh(u), 0, atol=1e-10)
    shapes = [ClampedFreeShape.make(k, L) for k in range(1, 5)]
    s, w = gauss_nodes(L, 64)
    gram = np.array([[np.sum(w * a(s) * b(s)) for b in shapes] for a in shapes])
    assert np.allclose(gram, L * np.eye(4), atol=1e-13)
    for sh in shapes:
        assert sh(L) == pytest.approx(2.0, rel=1e-13)  # clamped-free: phi(L) = +/-2 for this normalisation
        assert abs(sh(0.0)) < 1e-14 and abs(sh(0.0, 1)) < 1e-13  # clamped root
        assert abs(sh(L, 2)) < 1e-12 * sh.beta**2  # free tip: no moment
        hh = 1e-5
        third = (3 * sh(L, 2) - 4 * sh(L - hh, 2) + sh(L - 2 * hh, 2)) / (2 * hh)  # one-sided, O(h^2)
        assert abs(third) < 1e-7 * sh.beta**3  # ... and no shear
        # the trapezoid rule on a fine grid agrees with the Gauss normalisation, and EI int phi''^2 = EI beta^4 L
        grid = np.linspace(0, L, 20001)
        assert np.trapezoid(sh(grid) ** 2, grid) == pytest.approx(L, rel=1e-7)
        assert np.sum(w * sh(s, 2) ** 2) == pytest.approx(sh.beta**4 * L, rel=1e-12)
        # phi' is the derivative of phi
        assert (sh(0.5 + 1e-6) - sh(0.5 - 1e-6)) / 2e-6 == pytest.approx(sh(0.5, 1), rel=1e-8)


# --------------------------------------------------------------------------- reference 1: finite elements


@pytest.mark.parametrize("payload", [{}, PAYLOAD])
def test_fe_single_link_is_the_exact_pinned_free_beam(payload):
    mp, jp = payload.get("payload_mass", 0.0), payload.get("payload_inertia", 0.0)
    eta, mu, jay = LINK.hub_inertia / (RHO_A * L**3), mp / (RHO_A * L), jp / (RHO_A * L**3)
    exact = to_hz(first_roots(lambda u: pinned_free_determinant(u, eta, mu, jay), 3))
    if not payload:  # the exact hub-beam frequencies of docs/guide/modes.md of Table 1
        assert np.allclose(exact[:2], [13.3909, 35.3159], atol=1e-4)
    errors = []
    for n_el in (4, 8, 16):
        fe = fe_chain_frequencies_hz([LINK], [0.7], 3, n_el=n_el, **payload)
        errors.append(np.max(abs(fe / exact - 1)))
        assert np.all(fe > exact * (1 - 1e-12))  # conforming elements bound from above
    assert errors[2] < 5e-5 and fe[0] / exact[0] - 1 < 2e-6
    assert errors[0] / errors[1] > 10 and errors[1] / errors[2] > 10  # ~h^4
    # the direction of the link does not matter: equal in exact arithmetic, here to the rounding of both
    tol = fe_rounding([LINK], [-2.0], 3, n_el=16, **payload) + fe_rounding([LINK], [0.7], 3, n_el=16, **payload)
    assert np.allclose(fe_chain_frequencies_hz([LINK], [-2.0], 3, n_el=16, **payload),
                       fe_chain_frequencies_hz([LINK], [0.7], 3, n_el=16, **payload), rtol=tol, atol=0)


@pytest.mark.parametrize("payload", [{}, PAYLOAD])
def test_fe_perpendicular_elbow_is_two_exact_beams(payload):
    """At theta_2 = pi/2 the linearised arm splits into two single beams with exact frequency equations.

    Link 2's transverse direction is link 1's axis, along which the inextensible, pinned link 1
    cannot move: link 2 bends as a pinned beam with root inertia J_h2 and the payload. Link 1's tip
    moves along link 2's axis, so link 2 (rigid in that direction), the joint mass and the payload
    ride on it as a point mass; the pin passes no moment, so its tip carries no rotary inertia.
    """
    mp, jp = payload.get("payload_mass", 0.0), payload.get("payload_inertia", 0.0)
    eta = LINK.hub_inertia / (RHO_A * L**3)
    link2 = first_roots(lambda u: pinned_free_determinant(u, eta, mp / (RHO_A * L), jp / (RHO_A * L**3)), 3)
    link1 = first_roots(lambda u: pinned_free_determinant(u, eta, (0.5 + RHO_A * L + mp) / (RHO_A * L)), 3)
    exact = np.sort(to_hz(np.concatenate([link1, link2])))[:4]
    fe = fe_chain_frequencies_hz(table1_arm(), [0.3, np.pi / 2], 4, n_el=24, **payload)
    assert np.allclose(fe, exact, rtol=2e-5) and np.all(fe > exact)


def test_kane_perpendicular_elbow_contains_the_single_link_model(flm2):
    """The same split in the assumed-modes model: link 2's block is flm2's (no payload, same shapes)."""
    f = KaneChain(table1_arm(modes=2)).rest_frequencies_hz([0.0, np.pi / 2])
    for ref in flm2.NATURAL_FREQUENCIES_HZ:
        assert np.min(abs(f / ref - 1)) < 1e-10


@pytest.mark.parametrize("n_links", [1, 2, 3])
@pytest.mark.parametrize("axial", [None, 4e6])
def test_fe_chain_has_one_rigid_mode_per_free_joint(n_links, axial):
    links = [table1_link(joint_mass=0.0 if i == 0 else 0.5) for i in range(n_links)]
    thetas = [0.4, 0.9, -1.3][:n_links]
    w2 = fe_chain_eigenvalues(links, thetas, n_el=6, axial_stiffness=axial, **PAYLOAD)
    scale = w2[n_links]
    # zero in exact arithmetic: at most their rounding
    M, K = fe_chain(links, thetas, n_el=6, axial_stiffness=axial, **PAYLOAD)
    assert np.all(abs(w2[:n_links]) <= sym_eig_error(K, M, w2)[1][:n_links])
    assert scale > 100.0  # the first flexible mode is a real vibration (several Hz)
    # the rigid modes are the joint rotations: the mass-orthogonal complement of the stiffness range
    assert np.linalg.matrix_rank(K, tol=1e-9 * np.linalg.norm(K, 2)) == K.shape[0] - n_links


def test_fe_chain_mesh_convergence():
    arm = table1_arm()
    ref = fe_chain_frequencies_hz(arm, [0.0, np.pi / 4], 4, n_el=32, **PAYLOAD)
    errors = [np.max(abs(fe_chain_frequencies_hz(arm, [0.0, np.pi / 4], 4, n_el=n, **PAYLOAD) / ref - 1))
              for n in (4, 8, 16)]
    assert errors[0] / errors[1] > 10 and errors[1] / errors[2] > 10
    assert errors[2] < 2e-5


@pytest.mark.parametrize("theta2", [0.3, np.pi / 4, 1.2, np.pi / 2])
def test_fe_chain_depends_on_the_elbow_through_cos_squared_only(theta2):
    arm = table1_arm()
    base = fe_chain_frequencies_hz(arm, [0.0, theta2], 4, n_el=8, **PAYLOAD)
    base_tol = fe_rounding(arm, [0.0, theta2], 4, n_el=8, **PAYLOAD)
    for th in ([1.1, theta2], [-0.6, -theta2], [0.2, np.pi - theta2], [2.5, np.pi + theta2]):
        tol = base_tol + fe_rounding(arm, th, 4, n_el=8, **PAYLOAD)  # equal but for the rounding of both
        assert np.allclose(fe_chain_frequencies_hz(arm, th, 4, n_el=8, **PAYLOAD), base, rtol=tol, atol=0)
    # and the dependence is real: the straight arm differs
    straight = fe_chain_frequencies_hz(arm, [0.0, 0.0], 4, n_el=8, **PAYLOAD)
    assert np.max(abs(base / straight - 1)) > 1e-3


def test_fe_inextensibility_constraint_is_the_stiff_axial_limit():
    """The constraint is the limit EA -> oo of the axial penalty, and physical EA barely moves it.

    The assumed-modes chain is inextensible, so the constraint is the matching
    reference. With the real aluminium EA (4.3e6 N) the elbow frequencies move by
    ~6e-6 relative (the first axial frequency of a link is ~1.4 kHz, far above);
    the penalty error falls as 1/EA, but a penalty large enough to be negligible
    ruins the conditioning of K (EA/h against EI/h^3): at 1e6 x EA the low
    frequencies are already off by 5e-4. Hence the exact constraint.
    """
    arm = table1_arm()
    th = [0.0, np.pi / 4]
    exact = fe_chain_frequencies_hz(arm, th, 3, n_el=8, **PAYLOAD)
    ea = TABLE1["youngs_modulus"] * TABLE1["width"] * TABLE1["height"]
    errs = [np.max(abs(fe_chain_frequencies_hz(arm, th, 3, n_el=8, axial_stiffness=ea * k, **PAYLOAD) / exact - 1))
            for k in (1.0, 10.0, 1e6)]
    assert 1e-6 < errs[0] < 2e-5
    assert errs[0] / errs[1] == pytest.approx(10, rel=0.02)
    assert errs[2] > 100 * errs[1]  # a stiff penalty is worse than the physical EA: conditioning
    # axial stretching only softens (it adds a degree of freedom)
    assert np.all(fe_chain_frequencies_hz(arm, th, 3, n_el=8, axial_stiffness=ea, **PAYLOAD) < exact)
    # the straight arm is unaffected at first order: its links move axially only as rigid bodies
    # (the axial dofs decouple: equal in exact arithmetic, here to the rounding of both; the stiff
    # axial entries make that ~1e-8, still far below the 6e-6 of the bent arm above)
    straight = fe_chain_frequencies_hz(arm, [0.0, 0.0], 3, n_el=8, **PAYLOAD)
    tol = (fe_rounding(arm, [0.0, 0.0], 3, n_el=8, axial_stiffness=ea, **PAYLOAD)
           + fe_rounding(arm, [0.0, 0.0], 3, n_el=8, **PAYLOAD))
    assert np.allclose(fe_chain_frequencies_hz(arm, [0.0, 0.0], 3, n_el=8, axial_stiffness=ea, **PAYLOAD),
                       straight, rtol=tol, atol=0)


# --------------------------------------------------------------------------- reference 3 and the rigid limit


def test_rigid_two_link_coefficients_by_hand():
    arm = table1_arm(joint_mass=0.5)
    m, j, l_ = RHO_A * L, LINK.hub_inertia, L
    a, b, c = rigid_two_link_coefficients(arm, 0.1, 1e-4)
    assert c == pytest.approx(j + m * l_**2 / 3 + 0.1 * l_**2 + 1e-4, rel=1e-15)
    assert b == pytest.approx(l_ * (m * l_ / 2 + 0.1 * l_), rel=1e-15)
    assert a == pytest.approx(j + m * l_**2 / 3 + (0.5 + m + 0.1) * l_**2 + c, rel=1e-15)
    # point masses only (massless links, no inertias): the textbook m2 l1 l2 cos th2 coupling
    pts = [table1_link(density=1e-30, hub_inertia=0.0), table1_link(density=1e-30, hub_inertia=0.0, joint_mass=2.0)]
    M = rigid_two_link_mass_matrix(pts, 0.8, payload_mass=3.0)
    m1, m2 = 2.0, 3.0
    ref = [[(m1 + m2) * L * L + m2 * L * L + 2 * m2 * L * L * np.cos(0.8), m2 * L * L * (1 + np.cos(0.8))],
           [m2 * L * L * (1 + np.cos(0.8)), m2 * L * L]]
    assert np.allclose(M, ref, rtol=1e-12)


@pytest.fixture(scope="module")
def rigid_kane():
    return KaneChain(table1_arm(modes=0), **PAYLOAD)


def test_kane_rigid_arm_is_the_classic_two_link_arm(rigid_kane):
    """With zero modes Kane's equations are M(th2) th'' + h = tau, h = b sin th2 [-(2 th1' + th2') th2', th1'^2]."""
    arm = table1_arm(modes=0)
    _, b, _ = rigid_two_link_coefficients(arm, **PAYLOAD)
    rng = np.random.default_rng(11)
    for _ in range(4):
        q, u = rng.uniform(-3, 3, 2), rng.uniform(-4, 4, 2)
        M = rigid_kane.mass_matrix(q)
        assert np.allclose(M, rigid_two_link_mass_matrix(arm, q[1], **PAYLOAD), rtol=1e-13, atol=0)
        h = b * np.sin(q[1]) * np.array([-(2 * u[0] + u[1]) * u[1], u[0] ** 2])
        assert np.allclose(rigid_kane.velocity_terms(q, u), h, rtol=1e-12, atol=1e-14 * abs(b))


def test_kane_joint_block_at_zero_deflection_is_the_rigid_matrix():
    kc = KaneChain(table1_arm(modes=2), **PAYLOAD)
    for th in (0.0, 0.4, np.pi / 2, 2.9):
        q = np.zeros(kc.n_coords)
        q[:2] = [1.3, th]
        M = kc.mass_matrix(q)
        assert np.allclose(M[:2, :2], rigid_two_link_mass_matrix(kc.links, th, **PAYLOAD), rtol=1e-13, atol=0)
        assert np.all(np.linalg.eigvalsh(M) > 0)
    # the stiffness is block diagonal with EI beta^4 L on the diagonal
    betas = cantilever_roots(2) / L
    assert np.allclose(np.diag(kc.K)[2:], EI * np.tile(betas**4, 2) * L, rtol=1e-12)
    assert np.allclose(kc.K - np.diag(np.diag(kc.K)), 0, atol=1e-9 * kc.K.max())


# --------------------------------------------------------------------------- reference 2: Kane


@pytest.fixture(scope="module")
def kane11():
    return KaneChain(table1_arm(modes=1), **PAYLOAD)


def free_motion_state():
    """Two links, one mode each: joint rates and deflections (interleaved state, SI)."""
    return np.array([0.2, 1.5, 0.6, -2.0, 0.01, 0.05, -0.008, 0.1])


def test_kane_free_motion_conserves_energy(kane11):
    x0 = free_motion_state()
    sol = kane11.simulate(x0, 0.5, t_eval=np.linspace(0, 0.5, 11))
    assert sol.success
    e = np.array([kane11.energy(x) for x in sol.y.T])
    assert np.max(abs(e / e[0] - 1)) < 1e-9
    assert np.max(abs(sol.y[4])) > 1e-3  # the link really vibrates


def test_kane_single_link_is_the_committed_flm2(flm2):
    """n = 1, two modes: Kane's equations against the committed Lagrange model (same state ordering)."""
    kc = KaneChain([table1_link(modes=2)])
    rng = np.random.default_rng(5)
    for _ in range(6):
        x = rng.normal(size=6) * [1.0, 3.0, 0.02, 0.3, 0.005, 0.2]
        ref = flm2.f(x, 0.0)
        assert np.allclose(kc.f(x), ref, rtol=1e-10, atol=1e-10 * np.max(abs(ref)))
        tau = 0.3
        assert np.allclose(kc.f(x, [tau]), flm2.f(x, tau), rtol=1e-10, atol=1e-10 * np.max(abs(ref)))
        assert kc.energy(x) == pytest.approx(flm2.energy(x), rel=1e-12)
        assert np.allclose(kc.mass_matrix(x[0::2]), flm2.mass_matrix(x[0::2]), rtol=1e-12, atol=1e-13)


def test_kane_rest_frequencies_converge_from_above_to_the_finite_elements():
    """The assumed-modes chain is a Ritz subspace of the inextensible continuum, so its frequencies bound from above."""
    th = [0.0, np.pi / 4]
    fe = fe_chain_frequencies_hz(table1_arm(), th, 3, n_el=24, **PAYLOAD)
    runs = [KaneChain(table1_arm(modes=nm), **PAYLOAD).rest_frequencies_hz(th)[:3] for nm in (1, 2, 4)]
    assert np.all(runs[0][:2] > runs[1][:2]) and np.all(runs[1] > runs[2])
    assert np.all(runs[2] > fe * (1 - 1e-7))
    assert np.allclose(runs[2], fe, rtol=1e-2)
    assert np.allclose(runs[2][:2], fe[:2], rtol=2e-3)


def test_kane_rest_frequencies_depend_on_the_elbow_through_cos_squared(kane11):
    base = kane11.rest_frequencies_hz([0.0, 1.0])
    for th in ([2.0, 1.0], [0.0, -1.0], [-0.5, np.pi - 1.0]):
        assert np.allclose(kane11.rest_frequencies_hz(th), base, rtol=1e-11)
    assert np.max(abs(kane11.rest_frequencies_hz([0.0, 0.0]) / base - 1)) > 1e-3
