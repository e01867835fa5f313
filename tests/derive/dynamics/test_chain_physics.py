"""The derived chain models against the independent references of tests/chain_refs.py.

(a) the rigid limit: the joint block of M at zero deflection is the hand-written
    rigid two-link matrix (reference 3);
(b) the frequencies linearised about rest: the assumed-modes model is the same
    Ritz problem as Kane's equations with the same shapes (reference 2, exact
    agreement) and converges from above to the finite-element chain (reference 1);
    none depends on theta_1, theta_2 only through cos^2;
(c) a nonlinear free motion against Kane's equations, and energy conservation;
(d) one [[link]] is the committed single-link model flm2.

Two Table 1 aluminium links, a 0.5 kg elbow, a 0.1 kg / 1e-4 kg m^2 payload, each
TOML written in a temporary folder and derived once per module.
"""

from __future__ import annotations

import numpy as np
import pytest
from arms import TABLE1_LINK
from bounds import solve_agreement
from chain_refs import KaneChain, fe_chain_frequencies_hz, rigid_two_link_mass_matrix, table1_arm, table1_link
from conftest import import_generated
from derive_cache import derived_text
from scipy.integrate import solve_ivp

pytestmark = pytest.mark.numerics  # run under other BLAS kernels by make test-kernels

PAYLOAD = dict(payload_mass=0.1, payload_inertia=1e-4)
#: modes per link of the convergence model: a cost choice (deriving 2 modes per link takes ~40 s,
#: 4 modes ~12 min); the convergence to 4 modes per link (6 in `python tests/chain_refs.py`) is tested on Kane's model
N_FINE = 2
#: relative tolerance against the FE chain of the first two and of the third flexible frequency,
#: per N_FINE: about 1.4 x the Ritz error of the clamped-free basis over the elbows 0, pi/4, pi/2
#: (its free-tip shapes fit link 1's loaded tip slowly). The errors, measured on Kane's model
#: (`python tests/chain_refs.py`): N=2 1.1 %/12 %, 3 0.44 %/0.96 %, 4 0.18 %/0.74 %, 5 0.11 %/0.40 %,
#: 6 0.067 %/0.31 %. The derived model itself must equal Kane's to 1e-8 at every N.
FE_TOL = {2: (1.5e-2, 0.15), 3: (6e-3, 1.3e-2), 4: (2.5e-3, 1e-2), 5: (1.5e-3, 6e-3), 6: (1e-3, 5e-3)}
ELBOWS = (0.0, np.pi / 4, np.pi / 2)

LINK_TOML = TABLE1_LINK


def chain_toml(n_links: int, payload: bool) -> str:
    """A chain of Table 1 links, a 0.5 kg joint mass at every joint i >= 2, optional payload."""
    text = "\n".join(LINK_TOML + ("joint_mass = 0.5\n" if i else "") for i in range(n_links))
    if payload:
        text += "\n[payload]\nmass = 0.1\ninertia = 1e-4\n"
    return text


def derive(tmp_path_factory, name: str, n_modes: int, n_links: int = 2, payload: bool = True):
    return import_generated(derived_text(chain_toml(n_links, payload), name, n_modes))


@pytest.fixture(scope="module")
def arm1(tmp_path_factory):
    return derive(tmp_path_factory, "arm1", 1)


@pytest.fixture(scope="module")
def arm_fine(tmp_path_factory):
    return derive(tmp_path_factory, "armfine", N_FINE)


@pytest.fixture(scope="module")
def kane1():
    return KaneChain(table1_arm(modes=1), **PAYLOAD)


@pytest.fixture(scope="module")
def kane_fine():
    return KaneChain(table1_arm(modes=N_FINE), **PAYLOAD)


def rest_state(mod, theta1: float, theta2: float) -> np.ndarray:
    x = np.zeros(mod.N_STATES)
    x[0], x[2] = theta1, theta2
    return x


def rest_frequencies_hz(mod, theta1: float, theta2: float) -> np.ndarray:
    """Flexible frequencies (Hz) of the module linearised about rest, from its jacobian.

    At rest (no damping, no gravity) the acceleration rows are q'' = -M^-1 K q, so
    omega^2 are the eigenvalues of -d(q'')/dq; the n joint (zero) modes are dropped.
    """
    x0 = rest_state(mod, theta1, theta2)
    A, B = mod.jacobian(x0, np.zeros(mod.N_INPUTS))
    assert np.allclose(A[0::2, 1::2], np.eye(mod.N_COORDS)) and np.allclose(A[0::2, 0::2], 0)
    assert np.allclose(A[1::2, 1::2], 0, atol=1e-9 * np.max(abs(A)))  # no velocity terms at rest
    w2 = np.sort(np.linalg.eigvals(-A[1::2, 0::2]).real)
    assert np.all(abs(w2[:mod.N_LINKS]) < 1e-8 * w2[mod.N_LINKS])
    return np.sqrt(w2[mod.N_LINKS:]) / (2 * np.pi)


# --------------------------------------------------------------------------- layout


def test_chain_module_layout(arm1):
    assert arm1.N_LINKS == 2 and arm1.N_INPUTS == 2 and arm1.N_COORDS == 4 and arm1.N_STATES == 8
    assert tuple(arm1.MODES_PER_LINK) == (1, 1)
    assert tuple(arm1.STATE_NAMES) == ("theta1", "theta1_dot", "theta2", "theta2_dot",
                                       "delta1_1", "delta1_1_dot", "delta2_1", "delta2_1_dot")
    assert tuple(arm1.JOINT_STATES) == (0, 2)
    assert tuple(tuple(s) for s in arm1.LINK_MODE_STATES) == ((4,), (6,))
    # the input matrix of the second-order system is [I_n; 0]: g(x) = [0; M^-1 [I; 0]] interleaved
    x = np.array([0.3, 1.0, -0.7, 0.5, 0.01, -0.2, 0.004, 0.1])
    G = arm1.g(x)
    Minv = np.linalg.inv(arm1.mass_matrix(x[0::2]))
    assert np.allclose(G[0::2], 0) and np.allclose(G[1::2], Minv[:, :2], rtol=1e-11, atol=1e-14)


# --------------------------------------------------------------------------- (a) rigid limit


@pytest.mark.parametrize("which", ["arm1", "arm_fine"])
@pytest.mark.parametrize("theta2", [0.0, 0.7, np.pi / 2, 2.4, -1.9])
def test_rigid_block_is_the_two_link_arm(request, which, theta2):
    mod = request.getfixturevalue(which)
    q = np.zeros(mod.N_COORDS)
    q[:2] = [0.9, theta2]
    M = mod.mass_matrix(q)
    ref = rigid_two_link_mass_matrix(table1_arm(), theta2, **PAYLOAD)
    assert np.allclose(M[:2, :2], ref, rtol=1e-12, atol=0)


# --------------------------------------------------------------------------- (b) frequencies about rest


def test_rest_frequencies_are_the_ritz_problem_of_kanes_model(arm1, arm_fine, kane1, kane_fine):
    for mod, kane in ((arm1, kane1), (arm_fine, kane_fine)):
        assert np.allclose(mod.NATURAL_FREQUENCIES_HZ, kane.rest_frequencies_hz([0.0, 0.0]), rtol=1e-9)
        for th2 in ELBOWS:
            assert np.allclose(rest_frequencies_hz(mod, 0.0, th2), kane.rest_frequencies_hz([0.0, th2]), rtol=1e-8)


@pytest.mark.parametrize("theta2", ELBOWS)
def test_rest_frequencies_converge_from_above_to_the_finite_elements(arm1, arm_fine, theta2):
    """The first three flexible frequencies against the FE chain (32 elements per link, error < 3e-6).

    Both are Ritz approximations of the same inextensible continuum, so both lie above it, and
    the one-mode model above the N_FINE one (its subspace is contained); the tolerance is
    :data:`FE_TOL`.
    """
    fe = fe_chain_frequencies_hz(table1_arm(), [0.0, theta2], 3, n_el=32, **PAYLOAD)
    coarse = rest_frequencies_hz(arm1, 0.0, theta2)[:2]
    fine = rest_frequencies_hz(arm_fine, 0.0, theta2)[:3]
    assert np.all(coarse > fine[:2]) and np.all(fine > fe * (1 - 1e-7))
    tol12, tol3 = FE_TOL[N_FINE]
    assert np.allclose(fine[:2], fe[:2], rtol=tol12)
    assert fine[2] == pytest.approx(fe[2], rel=tol3)


def test_rest_frequencies_ignore_theta1_and_see_theta2_through_cos_squared(arm_fine):
    for th2 in (0.4, 1.2):
        base = rest_frequencies_hz(arm_fine, 0.0, th2)
        for th in ((1.3, th2), (-2.0, -th2), (0.5, np.pi - th2), (0.0, np.pi + th2)):
            assert np.allclose(rest_frequencies_hz(arm_fine, *th), base, rtol=1e-9)
        assert np.max(abs(rest_frequencies_hz(arm_fine, 0.0, 0.0) / base - 1)) > 1e-3


# --------------------------------------------------------------------------- (c) nonlinear free motion


def free_state() -> np.ndarray:
    """Joint rates and deflections of both links (interleaved, SI)."""
    return np.array([0.2, 1.5, 0.6, -2.0, 0.01, 0.05, -0.008, 0.1])


def test_equations_of_motion_are_kanes(arm1, kane1):
    """f, M, the energy, the tip and the outputs of the derived model at random states."""
    rng = np.random.default_rng(21)
    shapes = kane1.shapes
    for _ in range(5):
        x = rng.normal(size=8) * [1.5, 2.0, 1.5, 2.0, 0.02, 0.3, 0.02, 0.3]
        tau = rng.normal(size=2)
        ref = kane1.f(x, tau)
        scale = np.max(abs(ref))
        tol = solve_agreement(kane1.mass_matrix(x[0::2]))  # both solve with M(q)
        assert np.allclose(arm1.f(x, tau), ref, rtol=tol, atol=tol * scale)
        assert np.allclose(arm1.f(x, np.zeros(2)), kane1.f(x), rtol=tol, atol=tol * scale)
        assert np.allclose(arm1.mass_matrix(x[0::2]), kane1.mass_matrix(x[0::2]), rtol=1e-12, atol=1e-13)
        assert arm1.energy(x) == pytest.approx(kane1.energy(x), rel=1e-12)
        assert np.allclose(arm1.tip_position(x), kane1.tip_position(x), rtol=1e-12, atol=1e-14)
        d1, d2 = x[4], x[6]
        tips = np.array([shapes[0][0](0.9) * d1, shapes[1][0](0.9) * d2])
        alpha = np.array([x[0], x[0] + shapes[0][0](0.9, 1) * d1 + x[2]])
        assert np.allclose(arm1.tip_deflection(x), tips, rtol=1e-12, atol=1e-16)
        assert np.allclose(arm1.output(x), alpha + tips / 0.9, rtol=1e-12, atol=1e-14)
    # batches (NS, K)
    X = rng.normal(size=(8, 3)) * 0.1
    U = rng.normal(size=(2, 3))
    assert np.allclose(arm1.f(X, U), np.stack([arm1.f(X[:, k], U[:, k]) for k in range(3)], axis=1), rtol=1e-13)


def test_free_motion_follows_kanes_equations_and_conserves_energy(arm1, kane1):
    x0, t_end = free_state(), 0.5
    t_eval = np.linspace(0.0, t_end, 26)
    sol = solve_ivp(lambda t, x: arm1.f(x, np.zeros(2)), (0.0, t_end), x0, method="DOP853",
                    rtol=1e-11, atol=1e-13, t_eval=t_eval)
    ref = kane1.simulate(x0, t_end, t_eval=t_eval)
    assert sol.success and ref.success
    scale = np.max(abs(ref.y), axis=1, keepdims=True)
    assert np.max(abs(sol.y - ref.y) / scale) < 1e-8
    e = np.array([arm1.energy(x) for x in sol.y.T])
    assert np.max(abs(e / e[0] - 1)) < 1e-9
    assert np.ptp(sol.y[4]) > 5e-3 and np.ptp(sol.y[2]) > 0.2  # it moves and bends


# --------------------------------------------------------------------------- (d) one link


@pytest.fixture(scope="module")
def one_link(tmp_path_factory):
    return derive(tmp_path_factory, "onelink", 2, n_links=1, payload=False)


def test_one_link_chain_is_flm2(one_link, flm2):
    """One [[link]] of Table 1 (no joint mass, no payload) is the committed single-link model."""
    assert one_link.N_STATES == flm2.N_STATES == 6
    rng = np.random.default_rng(8)
    for _ in range(5):
        x = rng.normal(size=6) * [1.0, 3.0, 0.02, 0.3, 0.005, 0.2]
        tau = float(rng.normal())
        ref = flm2.f(x, tau)
        assert np.allclose(one_link.f(x, np.array([tau])), ref, rtol=1e-10, atol=1e-10 * np.max(abs(ref)))
        assert np.allclose(one_link.mass_matrix(x[0::2]), flm2.mass_matrix(x[0::2]), rtol=1e-12, atol=1e-13)
        assert one_link.energy(x) == pytest.approx(flm2.energy(x), rel=1e-12)
    # and Kane's equations with n = 1 agree with both (the route test_chain_refs checks against flm2)
    kc = KaneChain([table1_link(modes=2)])
    x = np.array([0.4, 2.0, 0.01, -0.1, -0.002, 0.05])
    assert np.allclose(one_link.f(x, np.zeros(1)), kc.f(x), rtol=1e-10, atol=1e-12)
    assert np.allclose(one_link.NATURAL_FREQUENCIES_HZ, flm2.NATURAL_FREQUENCIES_HZ, rtol=1e-10)
