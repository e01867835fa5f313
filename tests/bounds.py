"""Rounding-error bounds that the numerical tests derive their tolerances from.

A tolerance on a computed result must follow from the conditioning of what is
compared, never from the rounding one machine (one BLAS kernel) happens to
produce: numpy and scipy call OpenBLAS, whose kernel (picked for the CPU, or
by ``OPENBLAS_CORETYPE``) changes the order of the floating-point operations
and so the last bits of every matrix product, factorisation and eigensolve.

The bounds below are the textbook first-order ones (N. J. Higham, *Accuracy
and Stability of Numerical Algorithms*, 2nd ed., SIAM 2002), with the
worst-case constant ``gamma_k = k u / (1 - k u) <= k eps`` (u = eps / 2 the
unit roundoff) of a k-term accumulation:

* :func:`solve_error`: componentwise (Skeel) forward error of a linear solve
  by Gaussian elimination, ``|x^ - x| <= gamma_3n |K^-1| (|K| |x| + |b|)``
  (Thm 9.4 with ``|L^||U^| ~ |K|``, the growth of partial pivoting on the
  positive definite matrices solved here; the ``|b|`` term covers the rounding
  of the right-hand side and of K's entries when they are assembled);
* :func:`solve_rel_error`: the normwise version, ``gamma_3n cond(K)``, and
  :func:`solve_agreement`, twice it: two evaluations of M(q)^-1 Z (NumPy's
  LAPACK solve, the generated C's Cholesky, a reference's own formulas);
* :func:`sym_eig_error`: absolute error of the eigenvalues of a symmetric
  definite pencil K v = lambda M v: the first-order shift by the rounding of
  the entries of K and M, ``gamma_n (|v|^T |K| |v| + |lambda| |v|^T |M| |v|)``,
  plus the eigensolver's error bounded a posteriori by the residual of the
  computed pair (quadratically, Kato-Temple, where lambda is separated);
* :func:`care_residual_floor` / :func:`care_forward_error` /
  :func:`care_agreement`: the rounding floor of evaluating the CARE residual,
  the forward error of a CARE solution, ``||P - P*||_F <= ||Ric(P)||_F / sep``
  to first order, with ``sep`` the smallest singular value of the closed
  loop's Lyapunov operator ``X -> Acl^T X + X Acl`` on symmetric X, and the
  resulting bound on the difference of two solutions (ours and scipy's).
"""

from __future__ import annotations

import numpy as np

#: machine epsilon of float64 (twice the unit roundoff)
EPS = float(np.finfo(float).eps)


def gamma(k: int) -> float:
    """Upper bound ``k eps`` of Higham's ``gamma_k`` (a k-term accumulation), dimensionless."""
    return k * EPS


def solve_error(K, x, b=None) -> np.ndarray:
    """Componentwise bound on the forward error of x = K^-1 b from a backward-stable solve.

    Parameters
    ----------
    K : array_like, (n, n)
        The matrix solved with.
    x : array_like, (n,)
        The solution (computed or exact; the bound is first order).
    b : array_like, (n,), optional
        The right-hand side; default ``K x``.

    Returns
    -------
    ndarray, (n,)
        ``gamma_3n |K^-1| (|K| |x| + |b|)``, in the units of x.
    """
    K = np.asarray(K, dtype=float)
    x = np.asarray(x, dtype=float)
    b = K @ x if b is None else np.asarray(b, dtype=float)
    n = K.shape[0]
    return gamma(3 * n) * (np.abs(np.linalg.inv(K)) @ (np.abs(K) @ np.abs(x) + np.abs(b)))


def solve_rel_error(K) -> float:
    """Normwise relative bound ``gamma_3n cond_2(K)`` on the error of a solve with K (n, n), dimensionless."""
    K = np.asarray(K, dtype=float)
    return gamma(3 * K.shape[0]) * float(np.linalg.cond(K))


def sym_eig_error(K, M=None, lam=None) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues of K v = lambda M v (K, M symmetric, M > 0) with a bound on their rounding error.

    Per eigenvalue, with v the computed M-normalised eigenvector and theta its
    Rayleigh quotient:

    * the rounding of the entries of K and M when they were assembled
      (relative, ``|dK| <= gamma_n |K|``, ``|dM| <= gamma_n |M|``) moves the
      exact eigenvalue to first order by at most
      ``gamma_n (|v|^T |K| |v| + |lambda| |v|^T |M| |v|)``; the same bound
      covers the rounding of evaluating theta;
    * an exact eigenvalue of the stored pencil lies within
      ``rho = ||K v - theta M v||_(M^-1)`` (plus the rounding floor of
      evaluating it) of theta, and within ``rho^2 / (gap - rho)`` when the
      others are at least ``gap`` away (Kato-Temple);
    * a value *lam* computed otherwise (e.g. ``eigvals_only=True``, another
      LAPACK path) is ``|lam - theta|`` further away.

    Parameters
    ----------
    K : array_like, (n, n)
    M : array_like, (n, n), optional
        Positive definite; default the identity.
    lam : array_like, (n,), optional
        The computed eigenvalues (ascending) the bound is wanted for; default
        those of ``scipy.linalg.eigh(K, M)``.

    Returns
    -------
    lam : ndarray, (n,)
        The eigenvalues, ascending, units of K / M.
    err : ndarray, (n,)
        Absolute bound on the distance of each to the exact eigenvalue, same units.
    """
    import scipy.linalg as sl

    K = np.asarray(K, dtype=float)
    n = K.shape[0]
    M = np.eye(n) if M is None else np.asarray(M, dtype=float)
    values, V = sl.eigh(K, M)
    lam = values if lam is None else np.asarray(lam, dtype=float)
    aK, aM, aV = np.abs(K), np.abs(M), np.abs(V)
    theta = np.einsum("ik,ij,jk->k", V, K, V) / np.einsum("ik,ij,jk->k", V, M, V)
    assembly = gamma(n) * (np.einsum("ik,ij,jk->k", aV, aK, aV) + np.abs(theta) * np.einsum("ik,ij,jk->k", aV, aM, aV))
    R = K @ V - (M @ V) * theta
    F = gamma(n + 2) * (aK @ aV + (aM @ aV) * np.abs(theta))  # floor of evaluating R
    Mi = np.linalg.inv(M)
    rho = (np.sqrt(np.abs(np.einsum("ik,ij,jk->k", R, Mi, R)))
           + np.sqrt(np.einsum("ik,ij,jk->k", F, np.abs(Mi), F)))
    solver = rho
    if n > 1:  # distance to the nearest other exact eigenvalue, each known to within its rho
        gap = np.array([np.min(np.abs(np.delete(theta, k) - theta[k]) - np.delete(rho, k)) for k in range(n)]) - rho
        separated = gap > 0
        solver = np.where(separated, np.minimum(rho, rho**2 / np.where(separated, gap, 1.0)), rho)
    return lam, 2 * assembly + solver + np.abs(lam - theta)


def _care_parts(A, B, Q, R):
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    B = np.asarray(B, dtype=float).reshape(n, -1)
    R = np.atleast_2d(np.asarray(R, dtype=float))
    return A, B, np.asarray(Q, dtype=float), R, np.linalg.inv(R)


def care_residual_floor(A, B, Q, R, P) -> float:
    """Rounding floor of evaluating ||A^T P + P A - P B R^-1 B^T P + Q||_F at P (absolute, units of Q).

    ``gamma_(n+m+4) ||F||_F + gamma_3m cond(R) || |P B| |R^-1| |B^T P| ||_F`` with
    ``F = |Q| + |A^T| |P| + |P| |A| + |P B| |R^-1| |B^T P|``: the products and
    sums, and the inversion of R. Any evaluation (care.c's,
    :func:`flmgen.control.riccati.relative_residual`'s) lies within it of the exact
    residual of the stored P.
    """
    A, B, Q, R, Ri = _care_parts(A, B, Q, R)
    n, m = B.shape
    P = np.asarray(P, dtype=float)
    at_p = np.abs(A.T) @ np.abs(P)
    pb = np.abs(P @ B)
    pgp = pb @ np.abs(Ri) @ pb.T
    F = np.abs(Q) + at_p + at_p.T + pgp
    return gamma(n + m + 4) * float(np.linalg.norm(F)) + gamma(3 * m) * float(np.linalg.cond(R) * np.linalg.norm(pgp))


def care_residual_scale(A, B, Q, R, P) -> float:
    """The denominator ``||Q||_F + 2 ||A^T P||_F + ||P G P||_F`` of the relative residual (units of Q)."""
    A, B, Q, R, Ri = _care_parts(A, B, Q, R)
    P = np.asarray(P, dtype=float)
    pb = P @ B
    return float(np.linalg.norm(Q) + 2 * np.linalg.norm(A.T @ P) + np.linalg.norm(pb @ Ri @ pb.T))


def care_relative_floor(A, B, Q, R, P) -> float:
    """:func:`care_residual_floor` relative to :func:`care_residual_scale`: the floor of the relative residual."""
    return care_residual_floor(A, B, Q, R, P) / care_residual_scale(A, B, Q, R, P)


def care_sep(A, B, R, P) -> float:
    """sep(Acl) = min ||Acl^T X + X Acl||_F over symmetric X with ||X||_F = 1, Acl = A - B R^-1 B^T P (units of A).

    The CARE's sensitivity is 1/sep. The Lyapunov operator maps symmetric
    matrices to symmetric ones; its smallest singular value on them (an
    orthonormal basis of n(n+1)/2 matrices) is at least that of the full
    n^2 x n^2 Kronecker form.
    """
    A, B, _, R, Ri = _care_parts(A, B, np.zeros_like(A), R)
    n = A.shape[0]
    acl = A - B @ Ri @ B.T @ np.asarray(P, dtype=float)
    eye = np.eye(n)
    op = np.kron(eye, acl.T) + np.kron(acl.T, eye)  # row-major vec(X) -> vec(Acl^T X + X Acl)
    i, j = np.triu_indices(n)
    basis = np.zeros((n * n, i.size))
    k = np.arange(i.size)
    w = np.where(i == j, 1.0, np.sqrt(0.5))
    basis[i * n + j, k] = w
    basis[j * n + i, k] = w
    return float(np.linalg.svd(basis.T @ op @ basis, compute_uv=False)[-1])


def _ric_norm(A, B, Q, Ri, P) -> float:
    pb = P @ B
    return float(np.linalg.norm(A.T @ P + P @ A - pb @ Ri @ pb.T + Q))


def care_forward_error(A, B, Q, R, P, sep=None) -> float:
    """First-order bound on ||sym(P) - P*||_F, P* the exact stabilising solution (units of P).

    ``(||fl(Ric(P))||_F + floor) / sep``: the residual as evaluated here plus
    its rounding floor, over the separation of the closed loop (default at P).
    """
    A, B, Q, R, Ri = _care_parts(A, B, Q, R)
    P = np.asarray(P, dtype=float)
    P = (P + P.T) / 2
    sep = care_sep(A, B, R, P) if sep is None else sep
    return (_ric_norm(A, B, Q, Ri, P) + care_residual_floor(A, B, Q, R, P)) / sep


def care_agreement(A, B, Q, R, P1, P2) -> float:
    """Bound on ||P1 - P2||_F for two computed solutions of the same CARE (units of P).

    Twice the sum of their :func:`care_forward_error`, with sep at the closed
    loop of P1 (the factor 2 covers the neglected second-order terms: the
    quadratic term of the residual and sep taken at P1 rather than at P*),
    plus the antisymmetric parts of P1 and P2.
    """
    P1, P2 = np.asarray(P1, dtype=float), np.asarray(P2, dtype=float)
    sep = care_sep(A, B, R, (P1 + P1.T) / 2)
    asym = (np.linalg.norm(P1 - P1.T) + np.linalg.norm(P2 - P2.T)) / 2
    return 2.0 * (care_forward_error(A, B, Q, R, P1, sep) + care_forward_error(A, B, Q, R, P2, sep)) + float(asym)


def solve_agreement(M) -> float:
    """Normwise relative bound on the difference of two evaluations of M^-1 Z (dimensionless).

    ``2 gamma_3n cond_2(M)``: each evaluation (NumPy through LAPACK, the
    generated C through its own Cholesky, a reference through its own
    formulas) rounds M, Z and the solve; the condition number of the mass
    matrix amplifies that (for the chains cond(M) ~ 1e4-1e5, from the
    different scales of joint and modal coordinates).
    """
    return 2 * solve_rel_error(M)
