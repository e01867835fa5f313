"""The Schur-based Lyapunov solver inside care.c and the CARE solver up to NMAX = 64, against scipy.

Each Newton-Kleinman step of care.c solves Acl^T X + X Acl = S through the real
Schur form of the (balanced) closed loop, computed in C (Householder Hessenberg
reduction, Francis double-shift QR). Its residual is compared with that of
scipy's ``solve_continuous_lyapunov`` (LAPACK's Schur form and ``dtrsyl``) at
seeded random stable matrices of every size 2..64, near-defective ones (a
Jordan block, perturbed) and badly scaled ones (a diagonal similarity over
eight decades); the CARE solutions against ``solve_continuous_are``; and the C
contract of ``care_solve`` (a known status, P finite and written only with OK or
INACCURATE) under hypothesis.
"""

from __future__ import annotations

import ctypes
import hashlib
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
from bounds import EPS, care_relative_floor
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flmgen.control.riccati import (
    CSRC,
    NMAX,
    CareMethod,
    CareSolver,
    CareStatus,
    _InfoC,
    _library,
    relative_residual,
    solve_care,
)
from flmgen.model.cbuild import build_shared

pytestmark = pytest.mark.numerics

SHIM = Path(__file__).resolve().parents[2] / "csrc" / "lyap_shim.c"
VP = ctypes.c_void_p


@pytest.fixture(scope="module")
def lyap():
    """``lyap(Acl, S) -> (status, X)`` through care.c's Schur-based solver."""
    # care.c is #included, not a source: its content enters the cache key through a flag
    care_c = hashlib.sha256((CSRC / "care.c").read_bytes()).hexdigest()[:16]
    lib = ctypes.CDLL(str(build_shared([SHIM], "lyap_shim", include_dirs=[CSRC],
                                       flags=("-std=c99", "-O2", f"-DCARE_NMAX={NMAX}",
                                              f"-DFLMGEN_CARE_C={care_c}"),
                                       symbols=("lyap_shim",))))
    lib.lyap_shim.argtypes = [ctypes.c_int, VP, VP, VP, VP]
    ws = ctypes.create_string_buffer(lib.care_workspace_bytes())

    def solve(Acl, S):
        Acl, S = (np.ascontiguousarray(M, dtype=float) for M in (Acl, S))
        X = np.zeros_like(S)
        status = lib.lyap_shim(len(Acl), VP(Acl.ctypes.data), VP(S.ctypes.data), VP(X.ctypes.data), ws)
        return status, X

    return solve


def lyap_residual(Acl, S, X):
    """Backward error ||Acl^T X + X Acl - S||_F / (2 ||Acl||_F ||X||_F + ||S||_F) of a solve."""
    res = np.linalg.norm(Acl.T @ X + X @ Acl - S)
    return res / (2 * np.linalg.norm(Acl) * np.linalg.norm(X) + np.linalg.norm(S))


def stable(rng, n):
    """A random Hurwitz matrix with spread eigenvalues (spectral abscissa -0.1)."""
    A = rng.standard_normal((n, n)) / math.sqrt(n)
    return A - (np.linalg.eigvals(A).real.max() + 0.1) * np.eye(n)


def near_defective(rng, n):
    """A Jordan block at -1 perturbed by 1e-10: eigenvalues on a circle of radius ~1e-10^(1/n)."""
    return -np.eye(n) + np.eye(n, k=1) + 1e-10 * rng.standard_normal((n, n))


def badly_scaled(rng, n):
    """D A D^-1 with D over eight decades: entries from 1e-8 to 1e8 times those of a stable A."""
    d = np.logspace(-4, 4, n)
    return d[:, None] * stable(rng, n) / d[None, :]


def spd(rng, n):
    C = rng.standard_normal((n, n))
    return C @ C.T / n + 0.1 * np.eye(n)


KINDS = {"random": stable, "near-defective": near_defective, "badly-scaled": badly_scaled}


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_lyapunov_residual_as_small_as_scipy(lyap, kind):
    # A backward-stable solver leaves a residual of a few n eps against the norms (Bartels-Stewart);
    # scipy's (LAPACK) is the measured floor of the same problem. Ours must be within 10x of it or
    # of 4 n eps, whichever is larger, for n = 2..64 (every size care.c accepts).
    rng = np.random.default_rng(sorted(KINDS).index(kind))
    for n in range(2, NMAX + 1):
        Acl = KINDS[kind](rng, n)
        S = -spd(rng, n)
        status, X = lyap(Acl, S)
        assert status == CareStatus.OK, (kind, n)
        assert np.all(np.isfinite(X)) and np.array_equal(X, X.T), (kind, n)
        Xs = scipy.linalg.solve_continuous_lyapunov(Acl.T, S)
        ours, ref = lyap_residual(Acl, S, X), lyap_residual(Acl, S, Xs)
        assert ours <= 10 * max(ref, 4 * n * EPS), (kind, n, ours, ref)
        if kind != "near-defective":  # the Jordan case is too ill-conditioned to compare X
            # forward agreement within what sep allows: |X - Xs| <= (res_ours + res_ref) / sep,
            # sep >= 2 |max Re lambda| ... bounded here by the smallest |lambda_i + lambda_j|
            lam = np.linalg.eigvals(Acl)
            sep = np.abs(lam[:, None] + lam[None, :]).min()
            scale = 2 * np.linalg.norm(Acl) * np.linalg.norm(X) + np.linalg.norm(S)
            cond_v = np.linalg.cond(np.linalg.eig(Acl)[1]) ** 2  # non-normality of the Kronecker sum
            bound = (ours + ref) * scale * cond_v / sep
            assert np.linalg.norm(X - Xs) <= bound, (kind, n)


def test_lyapunov_singular_operator_is_a_status(lyap):
    # eigenvalues +1 and -1: Acl^T X + X Acl is singular; a status, nothing written
    Acl = np.diag([1.0, -1.0, -2.0])
    status, X = lyap(Acl, -np.eye(3))
    assert status == CareStatus.SINGULAR and not X.any()
    # a non-finite closed loop cannot be factorised either
    status, X = lyap(np.array([[np.nan]]), -np.eye(1))
    assert status == CareStatus.SINGULAR and not X.any()


def random_care(rng, n, kind):
    A = rng.standard_normal((n, n)) / math.sqrt(n) + rng.uniform(-1.0, 0.5) * np.eye(n)
    if kind == "badly-scaled":
        d = np.logspace(-3, 3, n)
        A = d[:, None] * A / d[None, :]
    m = min(n, 2 + n // 8)  # enough inputs for a well-conditioned P at every n
    B = rng.standard_normal((n, m))
    if kind == "badly-scaled":
        B = d[:, None] * B
    Q = spd(rng, n)
    R = spd(rng, m)
    return A, B, Q, R


@pytest.mark.parametrize("kind", ["random", "badly-scaled"])
def test_care_to_nmax_against_scipy(kind):
    # cold and warm solves at every fourth n up to 64 (and 64 itself): relative residual
    # <= 1e-11 (above the evaluation floor), closed loop Hurwitz, no fallback for the warm start
    rng = np.random.default_rng(11 if kind == "random" else 12)
    solver = CareSolver()
    for n in [*range(2, NMAX, 4), NMAX]:
        A, B, Q, R = random_care(rng, n, kind)
        Ps = scipy.linalg.solve_continuous_are(A, B, Q, R)
        ref = relative_residual(A, B, Q, R, Ps)
        P, status, info = solver.solve(A, B, Q, R, return_info=True)
        assert status == CareStatus.OK, (kind, n, status)
        res = relative_residual(A, B, Q, R, P)
        assert res <= max(1e-11, 10 * ref) + 2 * care_relative_floor(A, B, Q, R, P), (kind, n, res, ref)
        Acl = A - B @ np.linalg.solve(R, B.T @ P)
        assert np.linalg.eigvals(Acl).real.max() < 0, (kind, n)
        # the next problem along a slowly varying path: warm, one or two Newton/chord steps
        A2 = A * (1.0 + 1e-4 * rng.standard_normal((n, n)))
        P2, status2, info2 = solver.solve(A2, B, Q, R, P0=P, return_info=True)
        assert status2 == CareStatus.OK and info2.method is CareMethod.WARM, (kind, n, info2)
        assert relative_residual(A2, B, Q, R, P2) <= 1e-11 + 2 * care_relative_floor(A2, B, Q, R, P2)


FLOATS = st.one_of(st.floats(-1e3, 1e3), st.sampled_from([0.0, 1e-300, 1e300, -1e300, np.nan, np.inf,
                                                           -np.inf, 5e-324]))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n=st.integers(1, 8), m=st.integers(1, 3), data=st.data(), warm=st.booleans())
def test_care_contract(n, m, data, warm):
    # Whatever the (possibly non-finite, indefinite, unstabilisable) input: a known status;
    # P written, finite and symmetric only with OK / INACCURATE; untouched otherwise.
    m = min(m, n)
    lib = _library().lib
    ws = ctypes.create_string_buffer(_library().ws_bytes)
    mats = [np.array(data.draw(st.lists(FLOATS, min_size=k, max_size=k)), dtype=float)
            for k in (n * n, n * m, n * n, m * m, n * n)]
    A, B, Q, R, P0 = mats
    if data.draw(st.booleans()):  # often a valid Q, R so the solver gets past the input checks
        with np.errstate(over="ignore", invalid="ignore"):  # huge entries overflow to inf: inputs too
            Q = (Q.reshape(n, n) @ Q.reshape(n, n).T).ravel() if np.all(np.isfinite(Q)) else Q
            R = (np.eye(m) + (R.reshape(m, m) @ R.reshape(m, m).T) if np.all(np.isfinite(R)) else R).ravel()
    P = np.full(n * n, -7.0)
    info = _InfoC()
    args = [np.ascontiguousarray(M) for M in (A, B, Q, R, P0)]
    status = lib.care_solve(n, m, *(VP(M.ctypes.data) for M in args[:4]),
                            VP(args[4].ctypes.data) if warm else None, VP(P.ctypes.data), ws,
                            ctypes.byref(info))
    assert status in set(CareStatus) and info.status == status
    if status in (CareStatus.OK, CareStatus.INACCURATE):
        Pm = P.reshape(n, n)
        assert np.all(np.isfinite(P)) and np.allclose(Pm, Pm.T, rtol=0, atol=1e-9 * np.abs(Pm).max())
    else:
        assert np.all(P == -7.0)


def test_workspace_is_quadratic_in_nmax():
    # no (n(n+1)/2)^2 operator any more: a few dozen n x n arrays
    ws = _library().ws_bytes
    assert ws <= 48 * NMAX * NMAX * 8, ws
    P, status = solve_care(-np.eye(NMAX), np.ones((NMAX, 1)), np.eye(NMAX), 1.0)
    assert status == CareStatus.OK and np.all(np.isfinite(P))
