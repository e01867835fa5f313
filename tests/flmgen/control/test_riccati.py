"""The fast certified CARE solver (flmgen/csrc/care.c via flmgen.control.riccati) against scipy."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from bounds import care_agreement, care_relative_floor
from hypothesis import example, given, settings
from hypothesis import strategies as st

from flmgen.control.riccati import (
    NMAX,
    CareMethod,
    CareSolver,
    CareStatus,
    relative_residual,
    solve_care,
    solve_care_sequence,
    solve_filter_are,
)
from flmgen.errors import ParameterError

pytestmark = pytest.mark.numerics  # run under other BLAS kernels by make test-kernels


def random_system(rng, n, m, q_rank=None):
    """A random stabilisable (almost surely controllable) system with Q >= 0, R > 0."""
    A = rng.standard_normal((n, n)) + rng.uniform(-1.0, 1.0) * np.eye(n)
    B = rng.standard_normal((n, m))
    C = rng.standard_normal((q_rank or n, n))
    Q = C.T @ C + (0.0 if q_rank else 0.1) * np.eye(n)
    S = rng.standard_normal((m, m))
    R = S @ S.T + 0.5 * np.eye(m)
    return A, B, Q, R


def flexible_manipulator():
    """6 states: double-integrator hub coupled to modes at 20 and 130 rad/s, zeta = 0.01."""
    w1, w2, z = 20.0, 130.0, 0.01
    A = np.zeros((6, 6))
    A[0, 1] = A[2, 3] = A[4, 5] = 1.0
    A[1, 2], A[1, 4] = 150.0, -900.0  # reaction of the modes on the hub
    A[3, 2], A[3, 3] = -w1**2, -2 * z * w1
    A[5, 4], A[5, 5] = -w2**2, -2 * z * w2
    B = np.array([0.0, 1700.0, 0.0, -1200.0, 0.0, 550.0])  # torque on the hub only
    Q = np.diag([1.0, 0.1, 1e4, 1.0, 1e4, 1.0])
    R = 2.0
    return A, B, Q, R


def anti_stabilising(A, B, Q, R):
    """The CARE solution whose closed loop is anti-Hurwitz: -care(-A, B, Q, R)."""
    return -scipy.linalg.solve_continuous_are(-A, np.reshape(B, (len(A), -1)), Q, np.atleast_2d(R))


def ok_residual_bound(A, B, Q, R, P):
    """Largest NumPy-evaluated relative residual of a CareStatus.OK solution.

    OK means care.c's relative residual is <= 1e-10 (CARE_ACCEPT_TOL); NumPy's
    evaluation of the same quantity differs from care.c's by at most the
    rounding floor of the two evaluations.
    """
    return 1e-10 + 2 * care_relative_floor(A, B, Q, R, P)


def check_against_scipy(A, B, Q, R, P, status):
    assert status == CareStatus.OK
    assert P is not None and np.all(np.isfinite(P))
    Ps = scipy.linalg.solve_continuous_are(A, np.reshape(B, (len(A), -1)), Q, np.atleast_2d(R))
    assert relative_residual(A, B, Q, R, P) <= ok_residual_bound(A, B, Q, R, P)
    # both are solutions to within their residuals: they agree to what the CARE's sensitivity 1/sep allows
    assert np.linalg.norm(P - Ps) <= care_agreement(A, B, Q, R, P, Ps)
    assert np.allclose(P, P.T, rtol=0, atol=1e-12 * np.abs(P).max())


@pytest.mark.parametrize("seed", range(40))
def test_random_cold_and_warm(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 9))
    m = int(rng.integers(1, n + 1))
    A, B, Q, R = random_system(rng, n, m)
    P, status, info = solve_care(A, B, Q, R, return_info=True)
    check_against_scipy(A, B, Q, R, P, status)
    assert info.method is CareMethod.COLD and info.sign_iterations > 0
    # warm start from a perturbed solution of a perturbed problem
    A2 = A + 1e-3 * rng.standard_normal((n, n))
    P2, status2, info2 = solve_care(A2, B, Q, R, P0=P, return_info=True)
    check_against_scipy(A2, B, Q, R, P2, status2)
    assert info2.method is CareMethod.WARM and info2.sign_iterations == 0
    assert 0 <= info2.residual <= 1e-10


@settings(max_examples=40, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, NMAX), q_rank=st.sampled_from([None, 1, 2]))
@example(seed=57, n=10, q_rank=None)  # cond(P) = 6e7: the residual-evaluation floor case
def test_property_matches_scipy(seed, n, q_rank):
    rng = np.random.default_rng(seed)
    m = int(rng.integers(1, min(n, 3) + 1))
    A, B, Q, R = random_system(rng, n, m, q_rank=q_rank if q_rank and q_rank < n else None)
    P, status = solve_care(A, B, Q, R)
    try:
        Ps = scipy.linalg.solve_continuous_are(A, B, Q, R)
    except np.linalg.LinAlgError:  # scipy's own failure on a hopeless problem (cond(P) ~ 1e18), kernel-dependent
        Ps = None
    # A P is returned exactly when it is certified stabilising (OK, or INACCURATE above 1e-10).
    assert (P is None) == (status not in (CareStatus.OK, CareStatus.INACCURATE))
    # Up to cond(P) = 1e6 the solver must succeed and agree with scipy to within the
    # sensitivity of the CARE; beyond, scipy itself may be inaccurate (the residual
    # evaluation alone has a floor of about eps * cond(P)) or fail.
    if Ps is not None and np.linalg.cond(Ps) < 1e6:
        check_against_scipy(A, B, Q, R, P, status)
    elif status == CareStatus.OK:  # ill-conditioned but certified: OK is never a wrong answer
        assert relative_residual(A, B, Q, R, P) <= ok_residual_bound(A, B, Q, R, P)
    elif status == CareStatus.INACCURATE:  # certified, honestly flagged: at least as good as scipy's, if any
        assert np.all(np.isfinite(P))
        if Ps is not None:
            assert relative_residual(A, B, Q, R, P) <= max(1e-8, 3 * relative_residual(A, B, Q, R, Ps))
    else:
        # or fail cleanly when the result cannot be certified. Which honest failure is
        # reported depends on the last bits of the input (Q = C^T C is a BLAS product):
        # the certificate fails after the polish reached 1e-10 (NOT_STABILISABLE) or
        # before (NO_CONVERGENCE); see care.c, iterate().
        assert status in (CareStatus.NOT_STABILISABLE, CareStatus.NO_CONVERGENCE)


def test_full_size_and_scalar_forms():
    rng = np.random.default_rng(7)
    A, B, Q, _ = random_system(rng, NMAX, 1)
    A = rng.standard_normal((NMAX, NMAX)) / np.sqrt(NMAX) - 0.5 * np.eye(NMAX)  # cond(P) modest
    P, status = solve_care(A, B[:, 0], Q, 3.0)
    check_against_scipy(A, B, Q, 3.0, P, status)
    P2, _ = solve_care(A, B, Q, np.array([[3.0]]))
    assert np.array_equal(P, P2)


def test_flexible_manipulator_cold_warm_and_bad_warm_start():
    A, B, Q, R = flexible_manipulator()
    P, status, info = solve_care(A, B, Q, R, return_info=True)
    check_against_scipy(A, B, Q, R, P, status)
    # warm start along a small parameter change
    A2 = A.copy()
    A2[3, 2] *= 1.001
    P2, status2, info2 = solve_care(A2, B, Q, R, P0=P, return_info=True)
    check_against_scipy(A2, B, Q, R, P2, status2)
    assert info2.method is CareMethod.WARM
    # zero gain is not stabilising (double pole at 0): whatever path it takes,
    # the answer must be the stabilising solution
    P3, status3 = solve_care(A, B, Q, R, P0=np.zeros((6, 6)))
    check_against_scipy(A, B, Q, R, P3, status3)
    # the anti-stabilising solution as warm start is rejected by the certificate
    P4, status4, info4 = solve_care(A, B, Q, R, P0=anti_stabilising(A, B, Q, R), return_info=True)
    check_against_scipy(A, B, Q, R, P4, status4)
    assert info4.fallback and info4.method is CareMethod.FALLBACK


@pytest.mark.parametrize("seed", range(8))
def test_warm_start_at_anti_stabilising_solution_is_rejected(seed):
    # Newton-Kleinman started at another exact solution would "converge" at once
    # to the wrong P; the certificate must reject it and fall back.
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(2, 7))
    A, B, Q, R = random_system(rng, n, 1)
    Pbad = anti_stabilising(A, B, Q, R)
    assert relative_residual(A, B, Q, R, Pbad) < 1e-8  # it IS a solution
    P, status, info = solve_care(A, B, Q, R, P0=Pbad, return_info=True)
    check_against_scipy(A, B, Q, R, P, status)
    assert info.fallback
    assert info.warm_status == CareStatus.NOT_STABILISABLE


def test_warm_start_negative_definite_is_rejected():
    A, B, Q, R = flexible_manipulator()
    P, status, info = solve_care(A, B, Q, R, P0=-50.0 * np.eye(6), return_info=True)
    check_against_scipy(A, B, Q, R, P, status)
    assert info.fallback


@pytest.mark.parametrize("use_p0", [False, True])
def test_unstabilisable_pair_gives_failure_status(use_p0):
    A = np.diag([1.0, 2.0])
    B = np.array([[1.0], [0.0]])  # the mode at +2 is uncontrollable
    P0 = np.eye(2) if use_p0 else None
    P, status, info = solve_care(A, B, np.eye(2), 1.0, P0=P0, return_info=True)
    assert P is None
    assert status == CareStatus.NOT_STABILISABLE
    assert info.status == status


def test_imaginary_axis_hamiltonian_fails_cleanly():
    # undamped oscillator with no input authority: Hamiltonian eigenvalues +-i
    A = np.array([[0.0, 1.0], [-1.0, 0.0]])
    B = np.zeros((2, 1))
    P, status = solve_care(A, B, np.eye(2), 1.0)
    assert P is None
    assert status in (CareStatus.NOT_STABILISABLE, CareStatus.SINGULAR, CareStatus.NO_CONVERGENCE)


def test_singular_q_cases_match_scipy():
    rng = np.random.default_rng(3)
    # stable A, Q = 0: P = 0 (certified through the second Lyapunov solve)
    A = -np.eye(3) + 0.3 * rng.standard_normal((3, 3))
    assert np.linalg.eigvals(A).real.max() < 0
    P, status = solve_care(A, rng.standard_normal((3, 1)), np.zeros((3, 3)), 1.0)
    assert status == CareStatus.OK and np.abs(P).max() < 1e-12
    # unstable A, Q = 0: the minimum-energy stabilising solution, P != 0
    A = np.array([[1.0, 1.0], [0.0, -2.0]])
    B = np.array([[0.0], [1.0]])
    P, status = solve_care(A, B, np.zeros((2, 2)), 1.0)
    check_against_scipy(A, B, np.zeros((2, 2)), 1.0, P, status)


def test_filter_dual():
    rng = np.random.default_rng(11)
    A, _, _, _ = flexible_manipulator()
    H = np.array([[1.0, 0.0, 2.0, 0.0, -1.0, 0.0], [0.0, 0.0, 1.0, 0.0, 1.0, 0.0]])
    W = rng.standard_normal((6, 6))
    Qf = W @ W.T + np.eye(6)
    Rf = np.diag([1e-4, 1e-3])
    P, status = solve_filter_are(A, H, Qf, Rf)
    assert status == CareStatus.OK
    Ps = scipy.linalg.solve_continuous_are(A.T, H.T, Qf, Rf)
    assert np.linalg.norm(P - Ps) <= care_agreement(A.T, H.T, Qf, Rf, P, Ps)
    # the filter equation is the CARE of (A^T, H^T): the same residual measure and bound
    assert relative_residual(A.T, H.T, Qf, Rf, P) <= ok_residual_bound(A.T, H.T, Qf, Rf, P)
    # single measurement given as a vector
    P1, status1 = solve_filter_are(A, H[0], Qf, 1e-4)
    assert status1 == CareStatus.OK
    P1s = scipy.linalg.solve_continuous_are(A.T, H[:1].T, Qf, [[1e-4]])
    assert np.linalg.norm(P1 - P1s) <= care_agreement(A.T, H[:1].T, Qf, 1e-4, P1, P1s)


def test_sequence_matches_scipy_and_warm_starts():
    A0, B, Q, R = flexible_manipulator()
    K = 30
    A = np.array([A0 + np.diag(np.full(5, 0.02 * np.sin(0.3 * k)), 1) for k in range(K)])
    P, info = solve_care_sequence(A, B, Q, R)
    assert np.all(info["status"] == CareStatus.OK)
    assert info["method"][0] == CareMethod.COLD and np.all(info["method"][1:] == CareMethod.WARM)
    for k in (0, 7, K - 1):
        Ps = scipy.linalg.solve_continuous_are(A[k], B[:, None], Q, [[R]])
        assert np.linalg.norm(P[k] - Ps) <= care_agreement(A[k], B, Q, R, P[k], Ps)
        Pk, _ = solve_care(A[k], B, Q, R)  # cold instead of warm: another rounding of the same solution
        assert np.linalg.norm(Pk - P[k]) <= care_agreement(A[k], B, Q, R, Pk, P[k])
    # per-problem Q and B, and a failing problem in the middle does not poison the rest
    Qs = np.array([Q] * K)
    Bs = np.array([B[:, None]] * K)
    Bs[5] = 0.0
    P2, info2 = solve_care_sequence(A, Bs, Qs, np.full((K, 1, 1), R))
    assert info2["status"][5] != CareStatus.OK and not np.any(P2[5])
    ok = np.delete(np.arange(K), 5)
    assert np.all(info2["status"][ok] == CareStatus.OK)
    for k in ok:
        assert np.linalg.norm(P2[k] - P[k]) <= care_agreement(A[k], B, Q, R, P2[k], P[k])


@pytest.mark.parametrize("bad", ["A", "B", "Q", "R", "inf"])
def test_nan_input_rejected(bad):
    A, B, Q, R = flexible_manipulator()
    A, B, Q, R = A.copy(), B.copy(), Q.copy(), np.array([[R]])
    target = {"A": A, "B": B, "Q": Q, "R": R, "inf": A}[bad]
    target.flat[0] = np.inf if bad == "inf" else np.nan
    with pytest.raises(ParameterError, match="finite"):
        solve_care(A, B, Q, R)
    with pytest.raises(ParameterError, match="finite"):
        solve_care_sequence(A[None], B, Q, R)


def test_invalid_inputs_rejected():
    rng = np.random.default_rng(0)
    A, B, Q, R = random_system(rng, 4, 2)
    with pytest.raises(ParameterError, match=f"outside 1..{NMAX}"):
        solve_care(np.eye(NMAX + 1), np.ones(NMAX + 1), np.eye(NMAX + 1), 1.0)
    with pytest.raises(ParameterError, match="m=5"):
        solve_care(A, np.ones((4, 5)), Q, np.eye(5))
    with pytest.raises(ParameterError, match="square"):
        solve_care(A[:3], B, Q, R)
    with pytest.raises(ParameterError, match="B must"):
        solve_care(A, B[:3], Q, R)
    with pytest.raises(ParameterError, match="R must"):
        solve_care(A, B, Q, 1.0)  # scalar R needs m == 1
    with pytest.raises(ParameterError, match="P0"):
        solve_care(A, B, Q, R, P0=np.eye(3))
    Qns = Q.copy()
    Qns[0, 1] += 1.0
    with pytest.raises(ParameterError, match="Q must be symmetric"):
        solve_care(A, B, Qns, R)
    with pytest.raises(ParameterError, match="Q must be symmetric positive semidefinite"):
        solve_care(A, B, -np.eye(4), R)
    with pytest.raises(ParameterError, match="R must be symmetric positive definite"):
        solve_care(A, B, Q, np.diag([1.0, -1.0]))
    with pytest.raises(ParameterError, match="numeric"):
        solve_care(A, B, Q, "one")


def test_non_finite_warm_start_is_ignored():
    A, B, Q, R = flexible_manipulator()
    P0 = np.full((6, 6), np.nan)
    P, status, info = solve_care(A, B, Q, R, P0=P0, return_info=True)
    check_against_scipy(A, B, Q, R, P, status)
    assert info.method is CareMethod.COLD


def test_status_names_agree_with_c():
    from flmgen.control.riccati import _library

    lib = _library().lib
    for s in CareStatus:
        assert lib.care_status_name(int(s)).decode() == s.name
    assert lib.care_status_name(len(CareStatus)).decode() == "UNKNOWN"


def test_separate_solvers_keep_their_factorisations():
    # controller and filter alternate; each solver reuses its own Lyapunov LU
    A0, B, Q, R = flexible_manipulator()
    H = np.array([1.0, 0.0, 0.5, 0.0, 0.2, 0.0])
    ctrl, filt = CareSolver(), CareSolver()
    Pc = Pf = None
    counts = []
    for k in range(20):
        A = A0 + np.diag(np.full(5, 1e-3 * k), 1)
        Pc, sc, ic = ctrl.solve(A, B, Q, R, Pc, return_info=True)
        Pf, sf, if_ = filt.solve_filter(A, H, np.eye(6), 1e-3, Pf, return_info=True)
        assert sc == sf == CareStatus.OK
        counts.append(ic.factorizations + if_.factorizations)
        if k == 19:
            check_against_scipy(A, B, Q, R, Pc, sc)
            Pfs = scipy.linalg.solve_continuous_are(A.T, H[:, None], np.eye(6), [[1e-3]])
            assert np.linalg.norm(Pf - Pfs) <= care_agreement(A.T, H, np.eye(6), 1e-3, Pf, Pfs)
    assert sum(counts[1:]) < 19  # most warm solves need no factorisation at all


def test_inaccurate_status_from_a_strict_build(tmp_path):
    # With an unreachable accuracy target the solver must say INACCURATE (P is
    # certified stabilising and written), never pretend OK.
    import ctypes

    from flmgen.control.riccati import CSRC, _InfoC
    from flmgen.model.cbuild import build_shared

    path = build_shared([CSRC / "care.c"], "care_inaccurate", directory=tmp_path,
                        flags=("-std=c99", "-O2", "-DCARE_TOL=0", "-DCARE_ACCEPT_TOL=1e-300",
                               "-DCARE_MAXIT=4"))
    lib = ctypes.CDLL(str(path))
    ws = ctypes.create_string_buffer(lib.care_workspace_bytes())
    info = _InfoC()
    A, B, Q, R = flexible_manipulator()
    A, B, Q, R = (np.ascontiguousarray(x, dtype=float) for x in (A, B, Q, np.array([[R]])))
    P = np.full((6, 6), np.nan)
    vp = ctypes.c_void_p
    st = lib.care_solve(6, 1, vp(A.ctypes.data), vp(B.ctypes.data), vp(Q.ctypes.data),
                        vp(R.ctypes.data), None, vp(P.ctypes.data), ws, ctypes.byref(info))
    assert st == CareStatus.INACCURATE == info.status
    Ps = scipy.linalg.solve_continuous_are(A, B[:, None], Q, R)
    assert np.all(np.isfinite(P)) and np.linalg.norm(P - Ps) <= care_agreement(A, B, Q, R, P, Ps)
