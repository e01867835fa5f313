/*
 * care.c -- certified, warm-started CARE solver; see care.h for the contract.
 *
 * Notation: G = B R^-1 B^T, Ric(P) = A^T P + P A - P G P + Q,
 * Acl(P) = A - G P, K^T = P B R^-1 (stored as Kt, n x m).
 *
 * Newton-Kleinman step from P:   Acl^T Pn + Pn Acl = -(Q + P G P),
 * written as a correction:        L_P(Pn - P) = -Ric(P),  L_P(X) = Acl^T X + X Acl.
 * L_P is solved by Bartels-Stewart: the closed loop, balanced by a diagonal
 * similarity E^-1 Acl E (powers of two), is brought to real Schur form U T U^T
 * (Householder Hessenberg reduction, Francis double-shift QR with Schur
 * vectors), T^T Y + Y T = U^T E S E U is solved by forward substitution over
 * T's 1 x 1 and 2 x 2 diagonal blocks, and X = E^-1 U Y U^T E^-1: O(n^3) flops,
 * O(n^2) workspace.  A fresh Newton step is refined once (newton_refine).  The
 * Schur form is kept in the workspace and used as a (chord) preconditioner for
 * later steps -- also in later calls: a step that reduces the relative residual
 * by less than CARE_CHORD_RATE triggers a refactorisation at the new iterate (a
 * true Newton step next), one that does not halve it is discarded and redone as
 * a Newton step.
 *
 * Warm-start check: after a Newton step with a fresh factorisation, Acl(P) must
 * be Hurwitz (its eigenvalues are read off T) or Pn positive semidefinite (if
 * Acl(P) is Hurwitz, Pn = int e^{Acl^T t}(Q+PGP)e^{Acl t} dt >= 0); if neither
 * holds the warm start does not stabilise and is rejected.  The polish after
 * a cold start skips the check (the certificate decides).
 *
 * Certificate of the returned P (independent of how it was found):
 *   Acl^T P + P Acl = -W,  W = 2 P G P - A^T P - P A  (= Q + PGP - Ric(P)),
 * and P > 0, W > 0 (Cholesky) imply Acl Hurwitz (Lyapunov).  If W is not
 * definite (singular Q) the Lyapunov equation Acl^T Y + Y Acl = -I is solved
 * instead and Y > 0 certifies.  A certified P with a small residual is the
 * unique stabilising solution.
 *
 * Balancing: everything below runs on the balanced problem A' = D A D^-1,
 * B' = D B, Q' = D^-1 Q D^-1 (G' = D G D, P' = D^-1 P D^-1), D = diag(d) with
 * powers of two from balance(); floating-point products commute exactly with
 * such a scaling, so Ric(P) = D Ric'(P') D is obtained from the balanced
 * quantities without rounding (original_residual()).
 *
 * Cold start: matrix sign function of the Hamiltonian H = [A, -G; -Q, -A^T]
 * with determinant scaling, Z <- (mu Z + (mu Z)^-1)/2; the stable invariant
 * subspace [I; P] spans ker(sign(H) + I), so P solves the 2n x n least-squares
 * problem [W12; W22 + I] P = -[W11 + I; W21] (Householder QR).  A rank
 * deficient system means the stable subspace is not a graph: not stabilisable.
 */
#include <math.h>
#include <string.h>
#ifdef CARE_DEBUG
#include <stdio.h>
#endif

#include "care.h"

/* relative residual at which the iteration stops */
#ifndef CARE_TOL
#define CARE_TOL 1e-12
#endif
/* largest relative residual accepted as CARE_OK (else CARE_INACCURATE) */
#ifndef CARE_ACCEPT_TOL
#define CARE_ACCEPT_TOL 1e-10
#endif
/* Newton / chord steps per phase (warm, polish) */
#ifndef CARE_MAXIT
#define CARE_MAXIT 60
#endif
/* matrix-sign iterations */
#ifndef CARE_SIGN_MAXIT
#define CARE_SIGN_MAXIT 100
#endif

/* care_solve_sequence: warm start from the linear extrapolation 2 P_{k-1} - P_{k-2} */
#ifndef CARE_EXTRAPOLATE
#define CARE_EXTRAPOLATE 1
#endif

#define CARE_EPS 2.220446049250313e-16
/* required residual reduction of a chord step, else refactorise */
#ifndef CARE_CHORD_RATE
#define CARE_CHORD_RATE 0.03
#endif
#define CARE_CERT_RTOL 1e-12 /* Cholesky pivot / diagonal entry, for "> 0" */
#define CARE_PSD_SHIFT 1e-10 /* relative shift for ">= 0" tests */
#define CARE_SIGN_TOL 1e-12
/* iterative-refinement steps of each Newton / chord correction (newton_refine) */
#ifndef CARE_REFINE
#define CARE_REFINE 1
#endif

/* ------------------------------------------------------------------------ */
/* small dense kernels                                                      */

static int all_finite(int len, const double *a)
{
    int i;
    for (i = 0; i < len; i++)
        if (!isfinite(a[i]))
            return 0;
    return 1;
}

/*
 * Cholesky factorisation a = L L^T of the symmetric n x n matrix a + shift*I
 * (lower triangle of a is read).  Returns 1 if every pivot d_j satisfies
 * d_j > rtol * (a_jj + shift) and a_jj + shift > 0, else 0.
 */
static int chol(int n, const double *a, double shift, double rtol, double *L)
{
    int i, j, k;
    for (j = 0; j < n; j++) {
        double ajj = a[j * n + j] + shift;
        double d = ajj;
        for (k = 0; k < j; k++)
            d -= L[j * n + k] * L[j * n + k];
        if (!(ajj > 0.0) || !(d > rtol * ajj))
            return 0;
        d = sqrt(d);
        L[j * n + j] = d;
        for (i = j + 1; i < n; i++) {
            double s = a[i * n + j];
            for (k = 0; k < j; k++)
                s -= L[i * n + k] * L[j * n + k];
            L[i * n + j] = s / d;
        }
    }
    return 1;
}

/* positive semidefinite up to a relative shift CARE_PSD_SHIFT * max diag */
static int is_psd(int n, const double *a, double *L)
{
    double dmax = 0.0;
    int i;
    for (i = 0; i < n; i++)
        if (fabs(a[i * n + i]) > dmax)
            dmax = fabs(a[i * n + i]);
    return chol(n, a, CARE_PSD_SHIFT * dmax + 1e-300, 0.0, L);
}

/*
 * In-place LU factorisation with partial pivoting of the row-major N x N
 * matrix a.  On return a holds the factors COLUMN-major with the diagonal of
 * U inverted (the layout lu_solve wants).  Returns 0 if a pivot is below
 * 1e-20 * max|a| (or not finite).
 */
static int lu_factor(int N, double *a, int *piv)
{
    int i, j, k;
    double amax = 0.0, thr;
    for (i = 0; i < N * N; i++) {
        double v = fabs(a[i]);
        if (!(v <= amax))
            amax = v; /* also propagates NaN */
    }
    if (!(amax > 0.0) || !isfinite(amax))
        return 0;
    thr = 1e-20 * amax; /* only hopeless pivots; near-singular solves are caught
                            by the residual and definiteness checks downstream */
    for (k = 0; k < N; k++) {
        int p = k;
        double best = fabs(a[k * N + k]), inv;
        for (i = k + 1; i < N; i++) {
            double v = fabs(a[i * N + k]);
            if (v > best) {
                best = v;
                p = i;
            }
        }
        piv[k] = p;
        if (!(best > thr))
            return 0;
        if (p != k) {
            for (j = 0; j < N; j++) {
                double t = a[k * N + j];
                a[k * N + j] = a[p * N + j];
                a[p * N + j] = t;
            }
        }
        inv = 1.0 / a[k * N + k];
        for (i = k + 1; i < N; i++) {
            double l = a[i * N + k] * inv;
            a[i * N + k] = l;
            if (l != 0.0) {
                const double *restrict rk = a + k * N;
                double *restrict ri = a + i * N;
                for (j = k + 1; j < N; j++)
                    ri[j] -= l * rk[j];
            }
        }
    }
    /* store column-major (contiguous columns for lu_solve), diagonal inverted */
    for (i = 0; i < N; i++) {
        for (j = i + 1; j < N; j++) {
            double t = a[i * N + j];
            a[i * N + j] = a[j * N + i];
            a[j * N + i] = t;
        }
        a[i * N + i] = 1.0 / a[i * N + i];
    }
    return 1;
}

/* solve a x = b in place with the factors of lu_factor; column (axpy) order on
   contiguous columns, free of the latency-bound chains of dot products */
static void lu_solve(int N, const double *restrict a, const int *piv, double *restrict b)
{
    int i, k;
    for (k = 0; k < N; k++) {
        if (piv[k] != k) {
            double t = b[k];
            b[k] = b[piv[k]];
            b[piv[k]] = t;
        }
    }
    for (k = 0; k < N - 1; k++) {
        const double bk = b[k];
        const double *col = a + k * N;
        if (bk != 0.0)
            for (i = k + 1; i < N; i++)
                b[i] -= col[i] * bk;
    }
    for (k = N - 1; k >= 0; k--) {
        const double *col = a + k * N;
        const double bk = (b[k] *= col[k]);
        if (bk != 0.0)
            for (i = 0; i < k; i++)
                b[i] -= col[i] * bk;
    }
}

/* ------------------------------------------------------------------------ */
/* real Schur form: Householder Hessenberg reduction, then the Francis       */
/* double-shift QR algorithm with Schur vectors (the scheme of LAPACK's      */
/* dlahqr), 2 x 2 blocks with real eigenvalues split by a rotation.          */

#define CARE_SAFMIN 2.2250738585072014e-308

/* Householder reflector (dlarfg): on return *alpha = beta and x (len - 1
   entries) holds v(2:), v(1) = 1, with (I - tau v v^T) [alpha; x] = [beta; 0];
   returns tau (0 when x is already zero) */
static double house(int len, double *alpha, double *x, int stride)
{
    double xmax = 0.0, s = 0.0, beta, tau, scal;
    int i;
    for (i = 0; i < len - 1; i++)
        if (fabs(x[i * stride]) > xmax)
            xmax = fabs(x[i * stride]);
    if (xmax == 0.0)
        return 0.0;
    for (i = 0; i < len - 1; i++) {
        const double t = x[i * stride] / xmax;
        s += t * t;
    }
    beta = -copysign(hypot(*alpha, xmax * sqrt(s)), *alpha);
    tau = (beta - *alpha) / beta;
    scal = 1.0 / (*alpha - beta);
    for (i = 0; i < len - 1; i++)
        x[i * stride] *= scal;
    *alpha = beta;
    return tau;
}

/* H := Q^T H Q upper Hessenberg, U := Q (n x n, row-major); w: 2n scratch */
static void hessenberg(int n, double *restrict H, double *restrict U, double *restrict w)
{
    double *restrict v = w, *restrict y = w + n;
    int i, j, k;
    for (i = 0; i < n * n; i++)
        U[i] = 0.0;
    for (i = 0; i < n; i++)
        U[i * n + i] = 1.0;
    for (k = 0; k + 2 < n; k++) {
        const double tau = house(n - k - 1, &H[(k + 1) * n + k], &H[(k + 2) * n + k], n);
        if (tau == 0.0)
            continue;
        v[k + 1] = 1.0;
        for (i = k + 2; i < n; i++) {
            v[i] = H[i * n + k];
            H[i * n + k] = 0.0;
        }
        /* left: rows k+1.., columns k+1.. : H -= tau v (v^T H) */
        for (j = k + 1; j < n; j++)
            y[j] = 0.0;
        for (i = k + 1; i < n; i++) {
            const double vi = v[i];
            const double *restrict h = H + i * n;
            for (j = k + 1; j < n; j++)
                y[j] += vi * h[j];
        }
        for (i = k + 1; i < n; i++) {
            const double f = tau * v[i];
            double *restrict h = H + i * n;
            for (j = k + 1; j < n; j++)
                h[j] -= f * y[j];
        }
        /* right: every row, columns k+1.. : H -= tau (H v) v^T, and U likewise */
        for (i = 0; i < n; i++) {
            double s = 0.0, t = 0.0;
            double *restrict h = H + i * n, *restrict u = U + i * n;
            for (j = k + 1; j < n; j++) {
                s += h[j] * v[j];
                t += u[j] * v[j];
            }
            s *= tau;
            t *= tau;
            for (j = k + 1; j < n; j++) {
                h[j] -= s * v[j];
                u[j] -= t * v[j];
            }
        }
    }
}

/* apply the rotation [c -s; s c] to rows/columns p, p+1 of the quasi-triangular
   H (columns p.. of the rows, rows ..p+1 of the columns) and to columns of U */
static void rotate_block(int n, double *H, double *U, int p, double c, double s)
{
    int j;
    for (j = p; j < n; j++) {
        const double x = H[p * n + j], y = H[(p + 1) * n + j];
        H[p * n + j] = c * x + s * y;
        H[(p + 1) * n + j] = c * y - s * x;
    }
    for (j = 0; j <= p + 1; j++) {
        const double x = H[j * n + p], y = H[j * n + p + 1];
        H[j * n + p] = c * x + s * y;
        H[j * n + p + 1] = c * y - s * x;
    }
    for (j = 0; j < n; j++) {
        const double x = U[j * n + p], y = U[j * n + p + 1];
        U[j * n + p] = c * x + s * y;
        U[j * n + p + 1] = c * y - s * x;
    }
}

/* 2 x 2 diagonal block at p with real eigenvalues: make it upper triangular
   when the rotation leaves a negligible (2, 1) entry (not so for a nearly
   defective block, which is kept whole; the Lyapunov solver takes either) */
static void split_block(int n, double *H, double *U, int p)
{
    const double a = H[p * n + p], b = H[p * n + p + 1], c = H[(p + 1) * n + p];
    const double d = H[(p + 1) * n + p + 1], h = 0.5 * (a - d), disc = h * h + b * c;
    double z, r, cs, sn, e21;
    if (c == 0.0 || !(disc >= 0.0))
        return;
    /* eigenvalue d + z without cancellation; (z, c) is its eigenvector */
    z = h + copysign(sqrt(disc), h);
    r = hypot(z, c);
    cs = z / r;
    sn = c / r;
    e21 = cs * (cs * c - sn * a) + sn * (cs * d - sn * b); /* (2, 1) of G^T B G */
    if (!(fabs(e21) <= CARE_EPS * (fabs(a) + fabs(b) + fabs(c) + fabs(d))))
        return;
    rotate_block(n, H, U, p, cs, sn);
    H[(p + 1) * n + p] = 0.0;
}

/*
 * Real Schur form of the upper Hessenberg H (n x n): H := Z^T H Z quasi upper
 * triangular (1 x 1 blocks and 2 x 2 blocks of complex pairs), U := U Z.
 * Returns 0 if the QR iteration did not converge.
 */
static int francis_qr(int n, double *restrict H, double *restrict U)
{
    const double ulp = CARE_EPS, smlnum = CARE_SAFMIN * ((double)n / CARE_EPS);
    const int itmax = 30 * (n > 10 ? n : 10);
    int i, j, k, l, m, its;
    double v[3];
    for (j = 0; j + 3 < n; j++) {
        H[(j + 2) * n + j] = 0.0;
        H[(j + 3) * n + j] = 0.0;
    }
    if (n >= 3)
        H[(n - 1) * n + n - 3] = 0.0;
    i = n - 1;
    while (i >= 0) {
        l = 0;
        for (its = 0; its <= itmax; its++) {
            double h11, h12, h21, h22, s, rt1r, rt1i, rt2r, rt2i;
            /* a negligible subdiagonal entry (Ahues-Kressner criterion) */
            for (k = i; k > l; k--) {
                const double hk = fabs(H[k * n + k - 1]);
                double tst;
                if (hk <= smlnum)
                    break;
                tst = fabs(H[(k - 1) * n + k - 1]) + fabs(H[k * n + k]);
                if (tst == 0.0) {
                    if (k - 2 >= 0)
                        tst += fabs(H[(k - 1) * n + k - 2]);
                    if (k + 1 < n)
                        tst += fabs(H[(k + 1) * n + k]);
                }
                if (hk <= ulp * tst) {
                    const double hu = fabs(H[(k - 1) * n + k]);
                    const double ab = hk > hu ? hk : hu, ba = hk > hu ? hu : hk;
                    const double e1 = fabs(H[k * n + k]);
                    const double e2 = fabs(H[(k - 1) * n + k - 1] - H[k * n + k]);
                    const double aa = e1 > e2 ? e1 : e2, bb = e1 > e2 ? e2 : e1;
                    const double t = ulp * (bb * (aa / (aa + ab)));
                    if (ba * (ab / (aa + ab)) <= (smlnum > t ? smlnum : t))
                        break;
                }
            }
            l = k;
            if (l > 0)
                H[l * n + l - 1] = 0.0;
            if (l >= i - 1)
                break; /* a 1 x 1 or 2 x 2 block has split off */
            /* shifts: the trailing 2 x 2 block's eigenvalues, exceptional ones
               at iterations 10 and 20 */
            if (its == 10) {
                s = fabs(H[(l + 1) * n + l]) + fabs(H[(l + 2) * n + l + 1]);
                h11 = 0.75 * s + H[l * n + l];
                h12 = -0.4375 * s;
                h21 = s;
                h22 = h11;
            } else if (its == 20) {
                s = fabs(H[i * n + i - 1]) + fabs(H[(i - 1) * n + i - 2]);
                h11 = 0.75 * s + H[i * n + i];
                h12 = -0.4375 * s;
                h21 = s;
                h22 = h11;
            } else {
                h11 = H[(i - 1) * n + i - 1];
                h21 = H[i * n + i - 1];
                h12 = H[(i - 1) * n + i];
                h22 = H[i * n + i];
            }
            s = fabs(h11) + fabs(h12) + fabs(h21) + fabs(h22);
            if (s == 0.0) {
                rt1r = rt1i = rt2r = rt2i = 0.0;
            } else {
                double tr, det, rtdisc;
                h11 /= s;
                h21 /= s;
                h12 /= s;
                h22 /= s;
                tr = 0.5 * (h11 + h22);
                det = (h11 - tr) * (h22 - tr) - h12 * h21;
                rtdisc = sqrt(fabs(det));
                if (det >= 0.0) {
                    rt1r = rt2r = tr * s;
                    rt1i = rtdisc * s;
                    rt2i = -rt1i;
                } else {
                    rt1r = tr + rtdisc;
                    rt2r = tr - rtdisc;
                    if (fabs(rt1r - h22) <= fabs(rt2r - h22))
                        rt2r = rt1r = rt1r * s;
                    else
                        rt1r = rt2r = rt2r * s;
                    rt1i = rt2i = 0.0;
                }
            }
            /* start of the double-shift sweep: two consecutive small subdiagonals */
            for (m = i - 2; m >= l; m--) {
                double h21s = H[(m + 1) * n + m], h00, h11a;
                s = fabs(H[m * n + m] - rt2r) + fabs(rt2i) + fabs(h21s);
                h21s /= s;
                v[0] = h21s * H[m * n + m + 1] + (H[m * n + m] - rt1r) * ((H[m * n + m] - rt2r) / s) -
                       rt1i * (rt2i / s);
                v[1] = h21s * (H[m * n + m] + H[(m + 1) * n + m + 1] - rt1r - rt2r);
                v[2] = h21s * H[(m + 2) * n + m + 1];
                s = fabs(v[0]) + fabs(v[1]) + fabs(v[2]);
                v[0] /= s;
                v[1] /= s;
                v[2] /= s;
                if (m == l)
                    break;
                h00 = fabs(H[m * n + m - 1]) * (fabs(v[1]) + fabs(v[2]));
                h11a = fabs(v[0]) * (fabs(H[(m - 1) * n + m - 1]) + fabs(H[m * n + m]) +
                                     fabs(H[(m + 1) * n + m + 1]));
                if (h00 <= ulp * h11a)
                    break;
            }
            /* bulge chase */
            for (k = m; k <= i - 1; k++) {
                const int nr = (i - k + 1 < 3) ? i - k + 1 : 3;
                double t1, t2, t3, v2, v3, sum;
                int jmax;
                if (k > m) {
                    v[0] = H[k * n + k - 1];
                    v[1] = H[(k + 1) * n + k - 1];
                    if (nr == 3)
                        v[2] = H[(k + 2) * n + k - 1];
                }
                t1 = house(nr, &v[0], &v[1], 1);
                if (k > m) {
                    H[k * n + k - 1] = v[0];
                    H[(k + 1) * n + k - 1] = 0.0;
                    if (k < i - 1)
                        H[(k + 2) * n + k - 1] = 0.0;
                } else if (m > l) {
                    H[k * n + k - 1] *= 1.0 - t1;
                }
                v2 = v[1];
                t2 = t1 * v2;
                if (nr == 3) {
                    v3 = v[2];
                    t3 = t1 * v3;
                    for (j = k; j < n; j++) {
                        sum = H[k * n + j] + v2 * H[(k + 1) * n + j] + v3 * H[(k + 2) * n + j];
                        H[k * n + j] -= sum * t1;
                        H[(k + 1) * n + j] -= sum * t2;
                        H[(k + 2) * n + j] -= sum * t3;
                    }
                    jmax = (k + 3 < i) ? k + 3 : i;
                    for (j = 0; j <= jmax; j++) {
                        double *h = H + j * n + k;
                        sum = h[0] + v2 * h[1] + v3 * h[2];
                        h[0] -= sum * t1;
                        h[1] -= sum * t2;
                        h[2] -= sum * t3;
                    }
                    for (j = 0; j < n; j++) {
                        double *u = U + j * n + k;
                        sum = u[0] + v2 * u[1] + v3 * u[2];
                        u[0] -= sum * t1;
                        u[1] -= sum * t2;
                        u[2] -= sum * t3;
                    }
                } else if (nr == 2) {
                    for (j = k; j < n; j++) {
                        sum = H[k * n + j] + v2 * H[(k + 1) * n + j];
                        H[k * n + j] -= sum * t1;
                        H[(k + 1) * n + j] -= sum * t2;
                    }
                    for (j = 0; j <= i; j++) {
                        double *h = H + j * n + k;
                        sum = h[0] + v2 * h[1];
                        h[0] -= sum * t1;
                        h[1] -= sum * t2;
                    }
                    for (j = 0; j < n; j++) {
                        double *u = U + j * n + k;
                        sum = u[0] + v2 * u[1];
                        u[0] -= sum * t1;
                        u[1] -= sum * t2;
                    }
                }
            }
        }
        if (its > itmax)
            return 0;
        if (l == i - 1)
            split_block(n, H, U, l);
        i = l - 1;
    }
    return 1;
}

/* ------------------------------------------------------------------------ */
/* Lyapunov operator L(X) = Acl^T X + X Acl by Bartels-Stewart              */
/*                                                                          */
/* With Acl = U T U^T (real Schur form, kept in the workspace), L(X) = S is */
/* T^T Y + Y T = U^T S U for Y = U^T X U, solved block by block (forward    */
/* substitution over the 1 x 1 and 2 x 2 diagonal blocks of T).  The Schur  */
/* form is reused for later (chord) steps as long as they contract.         */

/*
 * Diagonal similarity T := E^-1 T E by powers of two that balances the row and
 * column 1-norms of T, diagonal included (Parlett-Reinsch as in LAPACK's dgebal
 * without permutations; counting the diagonal keeps nearly triangular matrices
 * from being scaled to their harm, James, Langou and Lowery 2014); writes e (n).
 * Exact: it changes no rounding.
 */
static void balance_closed_loop(int n, double *T, double *e)
{
    int i, j, sweep, changed = 1;
    for (i = 0; i < n; i++)
        e[i] = 1.0;
    for (sweep = 0; sweep < 40 && changed; sweep++) {
        changed = 0;
        for (i = 0; i < n; i++) {
            double c = 0.0, r = 0.0, g, f = 1.0, s;
            for (j = 0; j < n; j++) {
                c += fabs(T[j * n + i]);
                r += fabs(T[i * n + j]);
            }
            if (!(c > 0.0) || !(r > 0.0) || !isfinite(c) || !isfinite(r))
                continue;
            s = c + r;
            g = r / 2.0;
            while (c < g && f < 1e150) {
                f *= 2.0;
                c *= 2.0;
                r /= 2.0;
                g /= 2.0;
            }
            g = c / 2.0;
            while (g >= r && f > 1e-150) {
                f /= 2.0;
                c /= 2.0;
                g /= 2.0;
                r *= 2.0;
            }
            if (c + r < 0.95 * s) {
                changed = 1;
                e[i] *= f;
                for (j = 0; j < n; j++) {
                    T[i * n + j] /= f;
                    T[j * n + i] *= f;
                }
            }
        }
    }
}

/* inv (N x N, N <= 4) := M^-1 for M with row stride 4, by Gauss-Jordan elimination
   with partial pivoting; pivots below smin are replaced by smin (finite result) */
static void small_inverse(int N, double *M, double *inv, double smin)
{
    double W[4][8];
    int i, j, k;
    for (i = 0; i < N; i++)
        for (j = 0; j < N; j++) {
            W[i][j] = M[i * 4 + j];
            W[i][N + j] = (i == j) ? 1.0 : 0.0;
        }
    for (k = 0; k < N; k++) {
        int pr = k;
        double piv;
        for (i = k + 1; i < N; i++)
            if (fabs(W[i][k]) > fabs(W[pr][k]))
                pr = i;
        if (pr != k)
            for (j = 0; j < 2 * N; j++) {
                const double t = W[k][j];
                W[k][j] = W[pr][j];
                W[pr][j] = t;
            }
        piv = W[k][k];
        if (!(fabs(piv) >= smin))
            piv = (piv < 0.0) ? -smin : smin;
        for (j = 0; j < 2 * N; j++)
            W[k][j] /= piv;
        for (i = 0; i < N; i++)
            if (i != k && W[i][k] != 0.0) {
                const double f = W[i][k];
                for (j = 0; j < 2 * N; j++)
                    W[i][j] -= f * W[k][j];
            }
    }
    for (i = 0; i < N; i++)
        for (j = 0; j < N; j++)
            inv[i * N + j] = W[i][N + j];
}

/*
 * For every pair of diagonal blocks (rows rk, a; columns cl >= rk, b) of T, in
 * the order lyap_apply_inverse visits them, the inverse of the operator
 * Y -> T_kk^T Y + Y T_ll on a x b blocks (a b <= 4 unknowns), into ws->Minv:
 * computed once per factorisation, so that a solve only multiplies.
 */
static void block_inverses(care_workspace *ws, int n, double smin)
{
    const double *Tt = ws->Tt;
    double *inv = ws->Minv;
    int i, j;
    for (i = 0; i < n;) {
        const int rk = i, a = (i + 1 < n && Tt[i * n + i + 1] != 0.0) ? 2 : 1;
        for (j = rk; j < n;) {
            const int cl = j, b = (j + 1 < n && Tt[j * n + j + 1] != 0.0) ? 2 : 1, N = a * b;
            int p, q, t;
            if (N == 1) {
                double den = Tt[rk * n + rk] + Tt[cl * n + cl];
                if (!(fabs(den) >= smin))
                    den = (den < 0.0) ? -smin : smin;
                inv[0] = 1.0 / den;
            } else {
                /* unknown (p, q) -> p b + q: sum_t T[rk+t][rk+p] Y[t][q] + sum_t Y[p][t] T[cl+t][cl+q] */
                double M[16] = {0.0};
                for (p = 0; p < a; p++)
                    for (q = 0; q < b; q++) {
                        for (t = 0; t < a; t++)
                            M[(p * b + q) * 4 + t * b + q] += Tt[(rk + p) * n + rk + t];
                        for (t = 0; t < b; t++)
                            M[(p * b + q) * 4 + p * b + t] += Tt[(cl + q) * n + cl + t];
                    }
                small_inverse(N, M, inv, smin);
            }
            inv += N * N;
            j += b;
        }
        i += a;
    }
}

/*
 * Real Schur form of the balanced closed loop E^-1 Acl E = U T U^T into ws
 * (e, U, Ut = U^T, Tt = T^T); ws->sch_n = n on success.  Returns CARE_OK, CARE_NO_CONVERGENCE (QR iteration cap) or
 * CARE_SINGULAR (two eigenvalues of Acl sum to zero up to 1e-20 ||Acl||: L
 * singular).  ws->sch_hurwitz tells whether every eigenvalue has a negative
 * real part.
 */
#if CARE_KRON_N > 0
/* n <= CARE_KRON_NMAX: L(X) = Acl^T X + X Acl in the packed upper triangle, LU with partial pivoting into
   ws->klu (sch_hurwitz 0: not known, the warm-start check falls back to Pn >= 0); CARE_OK or CARE_SINGULAR */
static int kron_factor(care_workspace *ws, int n, const double *Acl)
{
    const int ns = n * (n + 1) / 2;
    int *idx = ws->kidx;
    double *M = ws->klu;
    int i, j, k, r = 0;
    for (i = 0; i < n; i++)
        for (j = i; j < n; j++) {
            idx[i * n + j] = idx[j * n + i] = r;
            r++;
        }
    if (!all_finite(n * n, Acl))
        return CARE_SINGULAR;
    memset(M, 0, (size_t)ns * (size_t)ns * sizeof(double));
    for (i = 0; i < n; i++)
        for (j = i; j < n; j++) {
            double *row = M + idx[i * n + j] * ns;
            for (k = 0; k < n; k++) {
                row[idx[k * n + j]] += Acl[k * n + i];
                row[idx[i * n + k]] += Acl[k * n + j];
            }
        }
    if (!lu_factor(ns, M, ws->kpiv))
        return CARE_SINGULAR;
    ws->sch_hurwitz = 0;
    ws->sch_n = n;
    return CARE_OK;
}

/* X := L^{-1}(S) with the dense factorisation of kron_factor (S, X symmetric, may alias) */
static void kron_apply_inverse(care_workspace *ws, int n, const double *S, double *X)
{
    const int ns = n * (n + 1) / 2;
    int i, j;
    for (i = 0; i < n; i++)
        for (j = i; j < n; j++)
            ws->kvec[ws->kidx[i * n + j]] = S[i * n + j];
    lu_solve(ns, ws->klu, ws->kpiv, ws->kvec);
    for (i = 0; i < n; i++)
        for (j = i; j < n; j++)
            X[i * n + j] = X[j * n + i] = ws->kvec[ws->kidx[i * n + j]];
}
#endif

static int lyap_factor(care_workspace *ws, int n, const double *Acl)
{
    double *T = ws->Y1, *wr = ws->vec, *wi = ws->vec + n, tmax = 0.0;
    int i, j;
    ws->sch_n = 0;
#if CARE_KRON_N > 0
    if (n <= CARE_KRON_N)
        return kron_factor(ws, n, Acl);
#endif
    memcpy(T, Acl, (size_t)n * (size_t)n * sizeof(double));
    for (i = 0; i < n * n; i++) {
        const double a = fabs(T[i]);
        if (!(a <= tmax))
            tmax = a; /* also propagates NaN */
    }
    if (!isfinite(tmax))
        return CARE_SINGULAR;
    balance_closed_loop(n, T, ws->e);
    hessenberg(n, T, ws->U, ws->vec);
    if (!francis_qr(n, T, ws->U))
        return CARE_NO_CONVERGENCE;
    for (i = 0; i < n; i++) {
        if (i + 1 < n && T[(i + 1) * n + i] != 0.0) {
            const double a = T[i * n + i], b = T[i * n + i + 1], c = T[(i + 1) * n + i];
            const double d = T[(i + 1) * n + i + 1], h = 0.5 * (a - d), disc = h * h + b * c;
            const double root = sqrt(fabs(disc));
            wr[i] = wr[i + 1] = 0.5 * (a + d);
            wi[i] = wi[i + 1] = 0.0;
            if (disc < 0.0) { /* a complex pair */
                wi[i] = root;
                wi[i + 1] = -root;
            } else { /* a nearly defective real pair kept as a block */
                wr[i] += root;
                wr[i + 1] -= root;
            }
            i++;
        } else {
            wr[i] = T[i * n + i];
            wi[i] = 0.0;
        }
    }
    ws->sch_hurwitz = 1;
    for (i = 0; i < n; i++) {
        if (!(wr[i] < 0.0))
            ws->sch_hurwitz = 0;
        for (j = i; j < n; j++)
            if (!(hypot(wr[i] + wr[j], wi[i] + wi[j]) > 1e-20 * tmax))
                return CARE_SINGULAR;
    }
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++) {
            ws->Tt[i * n + j] = T[j * n + i];
            ws->Ut[i * n + j] = ws->U[j * n + i];
        }
    block_inverses(ws, n, 1e-20 * tmax + CARE_SAFMIN);
    ws->sch_n = n;
    return CARE_OK;
}

/* Out (upper triangle) := L M R for n x n L, M, R; Z (n x n) receives L M.  M is read in full before Out is
   written, so Out may be M. */
static void upper_congruence(int n, const double *restrict L, const double *M, const double *restrict R,
                             double *restrict Z, double *Out)
{
    int i, j, k;
    for (i = 0; i < n * n; i++)
        Z[i] = 0.0;
    for (i = 0; i < n; i++)
        for (k = 0; k < n; k++) {
            const double f = L[i * n + k];
            const double *m = M + k * n;
            double *restrict z = Z + i * n;
            for (j = 0; j < n; j++)
                z[j] += f * m[j];
        }
    for (i = 0; i < n; i++) {
        double *out = Out + i * n;
        for (j = i; j < n; j++)
            out[j] = 0.0;
        for (k = 0; k < n; k++) {
            const double f = Z[i * n + k];
            const double *restrict r = R + k * n;
            for (j = i; j < n; j++)
                out[j] += f * r[j];
        }
    }
}

/* X := L^{-1}(S) for symmetric S, both n x n full storage (may alias); uses
   the Schur form of the last lyap_factor */
static void lyap_apply_inverse(care_workspace *ws, int n, const double *S, double *X)
{
    double *restrict Z = ws->Y1, *restrict C = ws->Y2;
    const double *restrict U = ws->U, *restrict Ut = ws->Ut, *restrict Tt = ws->Tt, *restrict e = ws->e;
    const double *inv = ws->Minv;
    int i, j;
#if CARE_KRON_N > 0
    if (n <= CARE_KRON_N) {
        kron_apply_inverse(ws, n, S, X);
        return;
    }
#endif
    /* balanced: Ab^T Xb + Xb Ab = E S E for Ab = E^-1 Acl E, Xb = E X E;
       C = U^T (E S E) U (upper triangle) */
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++)
            C[i * n + j] = e[i] * S[i * n + j] * e[j];
    upper_congruence(n, Ut, C, U, Z, C);

    /* T^T Y + Y T = C, Y symmetric, into C (both triangles); block rows rk,
       block columns cl >= rk; Tt[p][q] = T[q][p] */
    for (i = 0; i < n;) {
        const int rk = i, a = (i + 1 < n && Tt[i * n + i + 1] != 0.0) ? 2 : 1;
        for (j = rk; j < n;) {
            const int cl = j, b = (j + 1 < n && Tt[j * n + j + 1] != 0.0) ? 2 : 1;
            double r[4], y[4];
            int p, q, t;
            for (p = 0; p < a; p++)
                for (q = 0; q < b; q++) {
                    /* C - sum_{t<rk} T[t][rk+p] Y[t][cl+q] - sum_{t<cl} Y[rk+p][t] T[t][cl+q] */
                    const double *restrict x1 = Tt + (rk + p) * n, *restrict y1 = C + (cl + q) * n;
                    const double *restrict y2 = C + (rk + p) * n, *restrict x2 = Tt + (cl + q) * n;
                    double s = (rk + p <= cl + q) ? C[(rk + p) * n + cl + q] : C[(cl + q) * n + rk + p];
                    for (t = 0; t < rk; t++)
                        s -= x1[t] * y1[t];
                    for (t = 0; t < cl; t++)
                        s -= y2[t] * x2[t];
                    r[p * b + q] = s;
                }
            /* y = M^-1 r with the inverse of the block pair's operator (lyap_factor) */
            for (p = 0; p < a * b; p++) {
                double acc = 0.0;
                for (q = 0; q < a * b; q++)
                    acc += inv[p * a * b + q] * r[q];
                y[p] = acc;
            }
            inv += a * b * a * b;
            for (p = 0; p < a; p++)
                for (q = 0; q < b; q++) {
                    C[(rk + p) * n + cl + q] = y[p * b + q];
                    C[(cl + q) * n + rk + p] = y[p * b + q];
                }
            if (a == 2 && cl == rk) {
                const double s = 0.5 * (C[rk * n + rk + 1] + C[(rk + 1) * n + rk]);
                C[rk * n + rk + 1] = C[(rk + 1) * n + rk] = s;
            }
            j += b;
        }
        i += a;
    }
    /* X = U Y U^T (upper triangle, then unbalanced and mirrored) */
    upper_congruence(n, U, C, Ut, Z, X);
    for (i = 0; i < n; i++) {
        for (j = i; j < n; j++)
            X[i * n + j] /= e[i] * e[j];
        for (j = 0; j < i; j++)
            X[i * n + j] = X[j * n + i];
    }
}

/* ------------------------------------------------------------------------ */
/* Riccati quantities                                                       */

/*
 * At the symmetric P: PB, Kt = P B R^-1, PGP, Acl, AtP, Ric (all in ws).
 * Returns the relative residual (+inf if not finite).
 */
static double evaluate(care_workspace *ws, int n, int m, const double *restrict A,
                       const double *restrict B, const double *restrict P)
{
    int i, j, k, l;
    double nr = 0.0, na = 0.0, ng = 0.0, nq = 0.0, scale, r;
    double *restrict PB = ws->PB, *restrict Kt = ws->Kt, *restrict PGP = ws->PGP;
    double *restrict Acl = ws->Acl, *restrict AtP = ws->AtP, *restrict Ric = ws->Ric;
    const double *restrict BRi = ws->BRi, *restrict Q = ws->Q;
    for (i = 0; i < n; i++)
        for (l = 0; l < m; l++) {
            double s1 = 0.0, s2 = 0.0;
            for (k = 0; k < n; k++) {
                s1 += P[i * n + k] * B[k * m + l];
                s2 += P[i * n + k] * BRi[k * m + l];
            }
            PB[i * m + l] = s1;
            Kt[i * m + l] = s2;
        }
    if (m == 1) {
        for (i = 0; i < n; i++)
            for (j = 0; j < n; j++) {
                PGP[i * n + j] = Kt[i] * PB[j];
                Acl[i * n + j] = A[i * n + j] - B[i] * Kt[j];
            }
    } else {
        for (i = 0; i < n; i++)
            for (j = 0; j < n; j++) {
                double s = 0.0, t = 0.0;
                for (l = 0; l < m; l++) {
                    s += Kt[i * m + l] * PB[j * m + l];
                    t += B[i * m + l] * Kt[j * m + l];
                }
                PGP[i * n + j] = s;
                Acl[i * n + j] = A[i * n + j] - t;
            }
    }
    /* AtP = A^T P by rows of A and P (contiguous inner loops) */
    for (i = 0; i < n * n; i++)
        AtP[i] = 0.0;
    for (k = 0; k < n; k++) {
        const double *restrict a = A + k * n, *restrict p = P + k * n;
        for (i = 0; i < n; i++) {
            const double f = a[i];
            double *restrict o = AtP + i * n;
            for (j = 0; j < n; j++)
                o[j] += f * p[j];
        }
    }
    for (i = 0; i < n * n; i++)
        na += AtP[i] * AtP[i];
    for (i = 0; i < n; i++)
        for (j = i; j < n; j++) {
            const double g = 0.5 * (PGP[i * n + j] + PGP[j * n + i]);
            const double rr = AtP[i * n + j] + AtP[j * n + i] - g + Q[i * n + j];
            const double w = (i == j) ? 1.0 : 2.0;
            PGP[i * n + j] = PGP[j * n + i] = g;
            Ric[i * n + j] = Ric[j * n + i] = rr;
            nr += w * rr * rr;
            ng += w * g * g;
            nq += w * Q[i * n + j] * Q[i * n + j];
        }
    scale = sqrt(nq) + 2.0 * sqrt(na) + sqrt(ng);
    if (!isfinite(nr) || !isfinite(scale))
        return HUGE_VAL;
    if (scale > 0.0)
        r = sqrt(nr) / scale;
    else
        r = nr > 0.0 ? HUGE_VAL : 0.0;
    return r;
}

/*
 * Certify that ws->P (with evaluate() current) is the stabilising solution.
 * Returns 1 if certified.
 */
static int certify(care_workspace *ws, int n, care_info *info)
{
    int i, j, k, it, attempt;
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++)
            ws->W[i * n + j] = 2.0 * ws->PGP[i * n + j] - ws->AtP[i * n + j] - ws->AtP[j * n + i];
    if (chol(n, ws->W, 0.0, CARE_CERT_RTOL, ws->L) && chol(n, ws->P, 0.0, CARE_CERT_RTOL, ws->L))
        return 1;
    /* singular W (e.g. Q singular): Acl^T Y + Y Acl = -I, Y > 0 iff Hurwitz.
       Any Y with ||Acl^T Y + Y Acl + I||_F < 1/4 and Y > 0 proves it, so the
       stored (chord) factorisation is tried first, with iterative refinement;
       a fresh one only if that does not converge. */
    if (!is_psd(n, ws->P, ws->L))
        return 0;
    for (attempt = (ws->sch_n == n) ? 0 : 1; attempt < 2; attempt++) {
        double eprev = HUGE_VAL;
        if (attempt == 1) {
            info->factorizations++;
            if (lyap_factor(ws, n, ws->Acl) != CARE_OK)
                return 0;
        }
        for (i = 0; i < n * n; i++)
            ws->Pn[i] = 0.0;
        for (i = 0; i < n; i++)
            ws->Pn[i * n + i] = -1.0;
        lyap_apply_inverse(ws, n, ws->Pn, ws->Pn);
        /* E = Acl^T Y + Y Acl + I must be small against I; refine if needed */
        for (it = 0; it < (attempt ? 4 : 10); it++) {
            double e = 0.0;
            if (!all_finite(n * n, ws->Pn))
                break;
            for (i = 0; i < n; i++)
                for (j = 0; j < n; j++) {
                    double s = (i == j) ? 1.0 : 0.0;
                    for (k = 0; k < n; k++)
                        s += ws->Acl[k * n + i] * ws->Pn[k * n + j] + ws->Pn[i * n + k] * ws->Acl[k * n + j];
                    ws->W[i * n + j] = -s;
                    e += s * s;
                }
            e = sqrt(e);
            if (e < 0.25)
                return chol(n, ws->Pn, 0.0, CARE_CERT_RTOL, ws->L);
            if (!(e < 0.9 * eprev))
                break; /* refinement not contracting */
            eprev = e;
            lyap_apply_inverse(ws, n, ws->W, ws->W);
            for (i = 0; i < n * n; i++)
                ws->Pn[i] += ws->W[i];
        }
    }
    return 0;
}

/*
 * Newton / chord iteration from ws->P (symmetric).  On CARE_OK, ws->P is the
 * certified solution and info->residual its relative residual (above
 * CARE_ACCEPT_TOL only if allow_inaccurate).  Failure codes:
 * CARE_NOT_STABILISABLE (not stabilising / certificate failed),
 * CARE_SINGULAR, CARE_NO_CONVERGENCE.
 */
static double original_residual(const care_workspace *ws, int n);

/* the larger of the balanced residual r (evaluate()'s) and the original one */
static double control_residual(const care_workspace *ws, int n, double r)
{
    const double ro = original_residual(ws, n);
    return (ro > r || ro != ro) ? ro : r;
}

/*
 * Iterative refinement of a Newton correction X ~ L^{-1}(S), L(X) = Acl^T X +
 * X Acl with the closed loop ws->Acl of evaluate() and its Schur form just
 * computed: X += L^{-1}(S - L(X)), CARE_REFINE times.  It recovers the accuracy
 * the orthogonal transformations lose on stiff, nearly marginal closed loops
 * (where L is ill-conditioned and the Newton step otherwise stalls far above
 * the rounding floor).  Costs 2 n^3 flops plus a solve.
 */
static void newton_refine(care_workspace *ws, int n, const double *S, double *X)
{
    double *restrict M = ws->Xr;
    const double *restrict Acl = ws->Acl;
    int r, i, j, k;
    for (r = 0; r < CARE_REFINE; r++) {
        /* M = X Acl; L(X) = M + M^T for symmetric X */
        for (i = 0; i < n * n; i++)
            M[i] = 0.0;
        for (i = 0; i < n; i++)
            for (k = 0; k < n; k++) {
                const double f = X[i * n + k];
                const double *restrict a = Acl + k * n;
                double *restrict mi = M + i * n;
                for (j = 0; j < n; j++)
                    mi[j] += f * a[j];
            }
        for (i = 0; i < n; i++)
            for (j = i; j < n; j++) {
                const double t = S[i * n + j] - M[i * n + j] - M[j * n + i];
                M[i * n + j] = M[j * n + i] = t;
            }
        lyap_apply_inverse(ws, n, M, M);
        for (i = 0; i < n * n; i++)
            X[i] += M[i];
    }
}

/*
 * Newton / chord iteration from ws->P (symmetric, balanced coordinates).  The
 * iteration runs until both the balanced and the original relative residual
 * are <= CARE_TOL, or their rounding floor is reached.  On CARE_OK, ws->P is
 * the certified solution and info->residual its BALANCED relative residual
 * (above CARE_ACCEPT_TOL only if allow_inaccurate).  Failure codes:
 * CARE_NOT_STABILISABLE (not stabilising / certificate failed),
 * CARE_SINGULAR, CARE_NO_CONVERGENCE.
 */
static int iterate(care_workspace *ws, int n, int m, const double *A, const double *B,
                   int force_fresh, int polish, double r_current, care_info *info)
{
    int it, fresh, i, fs, stall = 0;
    const size_t nn = (size_t)n * (size_t)n;
    /* r_current >= 0: evaluate() is already current at ws->P with that residual */
    double r = (r_current >= 0.0) ? r_current : evaluate(ws, n, m, A, B, ws->P), rn, rc, rcn;
    if (force_fresh)
        ws->sch_n = 0;
    if (!(r < HUGE_VAL))
        return CARE_NOT_STABILISABLE;
    rc = control_residual(ws, n, r);
    for (it = 0; it < CARE_MAXIT && rc > CARE_TOL; it++) {
        fresh = 0;
        if (ws->sch_n != n) {
            info->factorizations++;
            fs = lyap_factor(ws, n, ws->Acl);
            if (fs != CARE_OK) /* a singular L_P: Acl(P) has eigenvalues lambda, -lambda */
                return fs == CARE_SINGULAR ? CARE_NOT_STABILISABLE : fs;
            fresh = 1;
        }
        info->iterations++;
        for (i = 0; i < n * n; i++)
            ws->W[i] = -ws->Ric[i];
        lyap_apply_inverse(ws, n, ws->W, ws->Pn);
        if (fresh) /* a chord step is refined by the next step anyway */
            newton_refine(ws, n, ws->W, ws->Pn);
        for (i = 0; i < n * n; i++)
            ws->Pn[i] += ws->P[i];
        rn = evaluate(ws, n, m, A, B, ws->Pn);
        rcn = (rn < HUGE_VAL) ? control_residual(ws, n, rn) : HUGE_VAL;
#ifdef CARE_DEBUG
        fprintf(stderr, "it %d fresh %d r %.2e rc %.2e -> rn %.2e rcn %.2e\n", it, fresh, r, rc, rn, rcn);
#endif
        if (!fresh) {
            if (!(rcn <= 0.5 * rc) && !(rcn <= CARE_TOL)) {
                /* stale factorisation useless: rebuild at P, redo as a Newton step */
                ws->sch_n = 0;
                r = evaluate(ws, n, m, A, B, ws->P);
                continue;
            }
            if (!(rcn <= CARE_CHORD_RATE * rc) && rcn > CARE_TOL)
                ws->sch_n = 0; /* keep the step, refactorise at the new iterate */
        } else {
            /* Newton step of a warm start: Acl(P) Hurwitz (read off the Schur form
               just computed) and its consequence Pn >= 0 are each necessary for a
               stabilising P0; rounding blurs both near the imaginary axis and for
               cond(P) ~ 1/eps, so the warm start is rejected only when neither
               holds.  The polish of a cold start has nothing to fall back to: there
               the certificate decides. */
            if (!(rn < HUGE_VAL))
                return CARE_NOT_STABILISABLE;
            if (!polish && !ws->sch_hurwitz && !is_psd(n, ws->Pn, ws->L))
                return CARE_NOT_STABILISABLE;
        }
        memcpy(ws->P, ws->Pn, nn * sizeof(double));
        if (fresh && rcn > 0.5 * rc) {
            /* a Newton step that does not halve the residual: rounding floor */
            if (rcn <= CARE_ACCEPT_TOL || (rcn < 1e-6 && ++stall >= 3)) {
                r = rn;
                rc = rcn;
                break;
            }
        } else {
            stall = 0;
        }
        r = rn;
        rc = rcn;
    }
    info->balanced_residual = r;
    info->residual = original_residual(ws, n); /* evaluate() is current at ws->P */
    if (rc > CARE_ACCEPT_TOL && !polish)
        return CARE_NO_CONVERGENCE;
    if (!certify(ws, n, info))
        return rc > CARE_ACCEPT_TOL ? CARE_NO_CONVERGENCE : CARE_NOT_STABILISABLE;
    return CARE_OK; /* care_solve reports CARE_INACCURATE if rc > CARE_ACCEPT_TOL */
}

/* ------------------------------------------------------------------------ */
/* cold start: matrix sign function of the Hamiltonian                      */

static int sign_start(care_workspace *ws, int n, const double *A, care_info *info)
{
    const int N = 2 * n;
    double *Z = ws->Z, *Zi = ws->Zi, prev = HUGE_VAL;
    int i, j, k, it, done = 0;

    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++) {
            Z[i * N + j] = A[i * n + j];
            Z[i * N + n + j] = -ws->G[i * n + j];
            Z[(n + i) * N + j] = -ws->Q[i * n + j];
            Z[(n + i) * N + n + j] = -A[j * n + i];
        }
    for (it = 0; it < CARE_SIGN_MAXIT && !done; it++) {
        double logdet = 0.0, mu, diff = 0.0, nz = 0.0;
        info->sign_iterations++;
        memcpy(ws->Zlu, Z, (size_t)N * (size_t)N * sizeof(double));
        if (!lu_factor(N, ws->Zlu, ws->zpiv))
            return CARE_SINGULAR;
        for (j = 0; j < N; j++) {
            for (i = 0; i < N; i++)
                ws->vec[i] = (i == j) ? 1.0 : 0.0;
            lu_solve(N, ws->Zlu, ws->zpiv, ws->vec);
            for (i = 0; i < N; i++)
                Zi[i * N + j] = ws->vec[i];
        }
        for (k = 0; k < N; k++)
            logdet -= log(fabs(ws->Zlu[k * N + k])); /* diagonal stored inverted */
        mu = (prev > 1e-2) ? exp(-logdet / N) : 1.0;
        if (!isfinite(mu) || !(mu > 0.0))
            mu = 1.0;
        /* 1-norm of the update and of the new iterate */
        for (j = 0; j < N; j++) {
            double cd = 0.0, cz = 0.0;
            for (i = 0; i < N; i++) {
                const double znew = 0.5 * (mu * Z[i * N + j] + Zi[i * N + j] / mu);
                cd += fabs(znew - Z[i * N + j]);
                cz += fabs(znew);
                Zi[i * N + j] = znew;
            }
            if (cd > diff)
                diff = cd;
            if (cz > nz)
                nz = cz;
        }
        memcpy(Z, Zi, (size_t)N * (size_t)N * sizeof(double));
        if (!isfinite(diff) || !isfinite(nz))
            return CARE_NO_CONVERGENCE;
        diff /= nz;
        if (diff <= CARE_SIGN_TOL || (diff < 1e-8 && diff > 0.5 * prev))
            done = 1;
        prev = diff;
    }
    if (!done)
        return CARE_NO_CONVERGENCE;

    /* least squares [W12; W22 + I] P = -[W11 + I; W21]: M in Zlu, rhs in Zi */
    {
        double *M = ws->Zlu, *Y = ws->Zi, *v = ws->vec;
        double *cn = ws->W; /* column norms */
        int c;
        for (i = 0; i < N; i++)
            for (j = 0; j < n; j++) {
                const double d = (i % n == j) ? 1.0 : 0.0;
                if (i < n) {
                    M[i * n + j] = Z[i * N + n + j];
                    Y[i * n + j] = -(Z[i * N + j] + d);
                } else {
                    M[i * n + j] = Z[i * N + n + j] + d;
                    Y[i * n + j] = -Z[i * N + j];
                }
            }
        for (j = 0; j < n; j++) {
            double s = 0.0;
            for (i = 0; i < N; i++)
                s += M[i * n + j] * M[i * n + j];
            cn[j] = sqrt(s);
        }
        for (j = 0; j < n; j++) {
            double norm = 0.0, alpha, beta = 0.0;
            for (i = j; i < N; i++)
                norm += M[i * n + j] * M[i * n + j];
            norm = sqrt(norm);
            if (!(norm > 1e-12 * cn[j]))
                return CARE_NOT_STABILISABLE; /* stable subspace not a graph */
            alpha = M[j * n + j] > 0.0 ? -norm : norm;
            for (i = j; i < N; i++)
                v[i] = M[i * n + j];
            v[j] -= alpha;
            for (i = j; i < N; i++)
                beta += v[i] * v[i];
            for (c = j + 1; c < n; c++) {
                double s = 0.0;
                for (i = j; i < N; i++)
                    s += v[i] * M[i * n + c];
                s *= 2.0 / beta;
                for (i = j; i < N; i++)
                    M[i * n + c] -= s * v[i];
            }
            for (c = 0; c < n; c++) {
                double s = 0.0;
                for (i = j; i < N; i++)
                    s += v[i] * Y[i * n + c];
                s *= 2.0 / beta;
                for (i = j; i < N; i++)
                    Y[i * n + c] -= s * v[i];
            }
            M[j * n + j] = alpha;
        }
        for (c = 0; c < n; c++)
            for (i = n - 1; i >= 0; i--) {
                double s = Y[i * n + c];
                for (k = i + 1; k < n; k++)
                    s -= M[i * n + k] * ws->P[k * n + c];
                ws->P[i * n + c] = s / M[i * n + i];
            }
    }
    for (i = 0; i < n; i++)
        for (j = i + 1; j < n; j++)
            ws->P[i * n + j] = ws->P[j * n + i] = 0.5 * (ws->P[i * n + j] + ws->P[j * n + i]);
    if (!all_finite(n * n, ws->P))
        return CARE_NOT_STABILISABLE;
    return CARE_OK;
}

/* ------------------------------------------------------------------------ */
/* public API                                                               */

CARE_API void care_workspace_init(care_workspace *ws)
{
    if (ws) {
        ws->magic = CARE_WS_MAGIC;
        ws->sch_n = 0;
        ws->bal_n = 0;
        ws->hist_n = ws->hist_count = 0;
    }
}

/* validate, store Q (symmetrised), Cholesky of R, BRi = B R^-1, G */
static int prepare(care_workspace *ws, int n, int m, const double *A, const double *B,
                   const double *Q, const double *R)
{
    int i, j, k, l;
    double qmax = 0.0, rmax = 0.0;
    if (!all_finite(n * n, A) || !all_finite(n * m, B) || !all_finite(n * n, Q) ||
        !all_finite(m * m, R))
        return CARE_NAN_INPUT;
    for (i = 0; i < n * n; i++)
        if (fabs(Q[i]) > qmax)
            qmax = fabs(Q[i]);
    for (i = 0; i < n; i++)
        for (j = i; j < n; j++) {
            if (fabs(Q[i * n + j] - Q[j * n + i]) > 1e-10 * qmax)
                return CARE_BAD_Q;
            ws->Q[i * n + j] = ws->Q[j * n + i] = 0.5 * (Q[i * n + j] + Q[j * n + i]);
        }
    if (!is_psd(n, ws->Q, ws->L))
        return CARE_BAD_Q;
    for (i = 0; i < m * m; i++)
        if (fabs(R[i]) > rmax)
            rmax = fabs(R[i]);
    for (i = 0; i < m; i++)
        for (j = i + 1; j < m; j++)
            if (fabs(R[i * m + j] - R[j * m + i]) > 1e-10 * rmax)
                return CARE_BAD_R;
    if (!chol(m, R, 0.0, CARE_EPS, ws->Rc))
        return CARE_BAD_R;
    /* row b of B: solve R x = b (R = Rc Rc^T) */
    for (i = 0; i < n; i++) {
        double *x = ws->BRi + i * m;
        for (l = 0; l < m; l++) {
            double s = B[i * m + l];
            for (k = 0; k < l; k++)
                s -= ws->Rc[l * m + k] * x[k];
            x[l] = s / ws->Rc[l * m + l];
        }
        for (l = m - 1; l >= 0; l--) {
            double s = x[l];
            for (k = l + 1; k < m; k++)
                s -= ws->Rc[k * m + l] * x[k];
            x[l] = s / ws->Rc[l * m + l];
        }
    }
    for (i = 0; i < n; i++)
        for (j = i; j < n; j++) {
            double s = 0.0;
            for (l = 0; l < m; l++)
                s += ws->BRi[i * m + l] * B[j * m + l];
            ws->G[i * n + j] = s;
        }
    for (i = 0; i < n; i++)
        for (j = 0; j < i; j++)
            ws->G[i * n + j] = ws->G[j * n + i];
    return CARE_OK;
}

/*
 * Symplectic balancing of the Hamiltonian H = [A, -G; -Q, -A^T] (Benner's
 * variant of Parlett-Reinsch, as scipy's solve_continuous_are does): balance
 * |H| with its diagonal removed by powers of two, t (2n), then impose the
 * symplectic form diag(D, D^-1), d_i = 2^round((log2 t_{n+i} - log2 t_i) / 2).
 * Reads the ORIGINAL A and the original G, Q, obtained from ws->G, ws->Q
 * (which are scaled by `cur`, NULL = unscaled; exact, powers of two).
 * Writes d (n).
 */
static void balance(care_workspace *ws, int n, const double *A, const double *cur, double *d)
{
    const int N = 2 * n;
    double *M = ws->Z, *t = ws->vec;
    int i, j, sweep, changed = 1;
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++) {
            const double s = cur ? cur[i] * cur[j] : 1.0;
            M[i * N + j] = (i == j) ? 0.0 : fabs(A[i * n + j]);
            M[i * N + n + j] = fabs(ws->G[i * n + j]) / s;
            M[(n + i) * N + j] = fabs(ws->Q[i * n + j]) * s;
            M[(n + i) * N + n + j] = (i == j) ? 0.0 : fabs(A[j * n + i]);
        }
    for (i = 0; i < N; i++)
        t[i] = 1.0;
    for (sweep = 0; sweep < 40 && changed; sweep++) {
        changed = 0;
        for (i = 0; i < N; i++) {
            double c = 0.0, r = 0.0, g, f = 1.0, s;
            for (j = 0; j < N; j++) {
                c += M[j * N + i];
                r += M[i * N + j];
            }
            if (!(c > 0.0) || !(r > 0.0) || !isfinite(c) || !isfinite(r))
                continue;
            s = c + r;
            g = r / 2.0;
            while (c < g && f < 1e150) {
                f *= 2.0;
                c *= 4.0;
            }
            g = r * 2.0;
            while (c >= g && f > 1e-150) {
                f /= 2.0;
                c /= 4.0;
            }
            if ((c + r) / f < 0.95 * s) {
                changed = 1;
                t[i] *= f;
                for (j = 0; j < N; j++) {
                    M[i * N + j] /= f;
                    M[j * N + i] *= f;
                }
            }
        }
    }
    for (i = 0; i < n; i++) {
        int ei, en, k;
        (void)frexp(t[i], &ei);
        (void)frexp(t[n + i], &en);
        k = en - ei; /* log2 of t_{n+i}/t_i */
        k = (k >= 0) ? (k + 1) / 2 : -((1 - k) / 2);
        if (k > 300)
            k = 300;
        if (k < -300)
            k = -300;
        /* H' = S H S^-1, S = diag(1/t): the state block is scaled by d = sqrt(t_{n+i}/t_i) */
        d[i] = ldexp(1.0, k);
    }
}

/*
 * Move ws->Q, ws->G, ws->BRi from the scaling dold (NULL = unscaled) to dnew
 * and write As = D A D^-1, Bs = D B (all exact: powers of two).
 */
static void set_scaling(care_workspace *ws, int n, int m, const double *A, const double *B,
                        const double *dold, const double *dnew)
{
    int i, j;
    double *ratio = ws->vec, *rinv = ws->vec + n; /* vec has >= 2n entries (free here) */
    for (i = 0; i < n; i++) {
        ratio[i] = dold ? dnew[i] / dold[i] : dnew[i];
        rinv[i] = 1.0 / ratio[i]; /* all exact: powers of two */
    }
    for (i = 0; i < n; i++) {
        const double ri = ratio[i], qi = rinv[i], di = dnew[i];
        double *restrict q = ws->Q + i * n, *restrict g = ws->G + i * n, *restrict as = ws->As + i * n;
        const double *restrict a = A + i * n;
        for (j = 0; j < n; j++) {
            q[j] *= qi * rinv[j];
            g[j] *= ri * ratio[j];
            as[j] = dold ? a[j] * (di / dnew[j]) : a[j] * (di * rinv[j]);
        }
        for (j = 0; j < m; j++) {
            ws->BRi[i * m + j] *= ri;
            ws->Bs[i * m + j] = B[i * m + j] * di;
        }
    }
}

/* relative residual in the ORIGINAL coordinates from the scaled Ric, AtP, PGP,
   Q of evaluate() (Ric = D Ric' D etc., exact) */
static double original_residual(const care_workspace *ws, int n)
{
    int i, j;
    double nr = 0.0, na = 0.0, ng = 0.0, nq = 0.0, scale;
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++) {
            const double s = ws->d[i] * ws->d[j];
            const double a = ws->AtP[i * n + j] * s, r = ws->Ric[i * n + j] * s;
            const double g = ws->PGP[i * n + j] * s, q = ws->Q[i * n + j] * s;
            na += a * a;
            nr += r * r;
            ng += g * g;
            nq += q * q;
        }
    scale = sqrt(nq) + 2.0 * sqrt(na) + sqrt(ng);
    if (!isfinite(nr) || !isfinite(scale))
        return HUGE_VAL;
    if (scale > 0.0)
        return sqrt(nr) / scale;
    return nr > 0.0 ? HUGE_VAL : 0.0;
}

CARE_API int care_solve(int n, int m, const double *A, const double *B,
                        const double *Q, const double *R, const double *P0,
                        double *P, care_workspace *ws, care_info *info)
{
    care_info local;
    int st, i, j, same, hc;
    double r_cur = -1.0;
    size_t nn;
    if (!info)
        info = &local;
    memset(info, 0, sizeof(*info));
    info->method = CARE_METHOD_COLD;
    info->residual = info->balanced_residual = HUGE_VAL;
    if (n < 1 || n > CARE_NMAX || m < 1 || m > n || !A || !B || !Q || !R || !P || !ws)
        return info->status = CARE_BAD_SIZE;
    if (ws->magic != CARE_WS_MAGIC)
        care_workspace_init(ws);
    hc = ws->hist_count; /* history survives only a successful call */
    ws->hist_count = 0;
    nn = (size_t)n * (size_t)n;
    st = prepare(ws, n, m, A, B, Q, R);
    if (st != CARE_OK)
        return info->status = st;

    if (P0 && all_finite(n * n, P0)) {
        /* warm start in the scaling of the previous call (its factorisation is kept) */
        if (ws->bal_n != n) {
            balance(ws, n, A, NULL, ws->d);
            ws->bal_n = n;
            ws->sch_n = 0;
        }
        set_scaling(ws, n, m, A, B, NULL, ws->d);
        for (i = 0; i < n; i++)
            for (j = 0; j < n; j++)
                ws->P[i * n + j] = 0.5 * (P0[i * n + j] + P0[j * n + i]) / (ws->d[i] * ws->d[j]);
        if (hc >= 2 && ws->hist_n == n && memcmp(P0, ws->Ph1, nn * sizeof(double)) == 0) {
            /* P0 is the last solution of this workspace, the one before it is known:
               start from the better of P0 and the extrapolation 2 P1 - P2 */
            double r0 = evaluate(ws, n, m, ws->As, ws->Bs, ws->P), rx, rxb;
            r0 = (r0 < HUGE_VAL) ? control_residual(ws, n, r0) : HUGE_VAL;
            for (i = 0; i < n; i++)
                for (j = 0; j < n; j++)
                    ws->Pn[i * n + j] = (2.0 * ws->Ph1[i * n + j] - ws->Ph2[i * n + j]) /
                                        (ws->d[i] * ws->d[j]);
            rxb = evaluate(ws, n, m, ws->As, ws->Bs, ws->Pn);
            rx = (rxb < HUGE_VAL) ? control_residual(ws, n, rxb) : HUGE_VAL;
            if (rx < r0) {
                memcpy(ws->P, ws->Pn, nn * sizeof(double));
                r_cur = rxb; /* evaluate() is current at the new ws->P */
            }
        }
        st = iterate(ws, n, m, ws->As, ws->Bs, 0, 0, r_cur, info);
        if (st == CARE_OK) {
            info->method = CARE_METHOD_WARM;
            goto done;
        }
        /* the stored scaling may not suit this problem: balance it afresh and,
           if that changes the scaling, retry the warm start once */
        balance(ws, n, A, ws->d, ws->d2);
        for (i = 0, same = 1; i < n; i++)
            same &= ws->d2[i] == ws->d[i];
        if (!same) {
            set_scaling(ws, n, m, A, B, ws->d, ws->d2);
            memcpy(ws->d, ws->d2, (size_t)n * sizeof(double));
            ws->sch_n = 0;
            for (i = 0; i < n; i++)
                for (j = 0; j < n; j++)
                    ws->P[i * n + j] = 0.5 * (P0[i * n + j] + P0[j * n + i]) / (ws->d[i] * ws->d[j]);
            st = iterate(ws, n, m, ws->As, ws->Bs, 1, 0, -1.0, info);
            if (st == CARE_OK) {
                info->method = CARE_METHOD_WARM;
                goto done;
            }
        }
        info->method = CARE_METHOD_FALLBACK;
        info->warm_status = st;
        ws->sch_n = 0;
    } else {
        /* cold start: the polish factorises afresh (a Schur form costs about
           two chord steps), so a cold solve depends on its inputs only */
        balance(ws, n, A, NULL, ws->d2);
        ws->sch_n = 0;
        memcpy(ws->d, ws->d2, (size_t)n * sizeof(double));
        ws->bal_n = n;
        set_scaling(ws, n, m, A, B, NULL, ws->d);
    }
    st = sign_start(ws, n, ws->As, info);
    if (st != CARE_OK)
        return info->status = st;
    st = iterate(ws, n, m, ws->As, ws->Bs, 0, 1, -1.0, info);
    if (st != CARE_OK)
        return info->status = st;
done:
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++)
            P[i * n + j] = ws->P[i * n + j] * (ws->d[i] * ws->d[j]);
    st = (info->residual <= CARE_ACCEPT_TOL && info->balanced_residual <= CARE_ACCEPT_TOL)
             ? CARE_OK : CARE_INACCURATE;
    if (st == CARE_OK) {
        if (hc >= 1 && ws->hist_n == n) {
            memcpy(ws->Ph2, ws->Ph1, nn * sizeof(double));
            ws->hist_count = 2;
        } else {
            ws->hist_count = 1;
        }
        memcpy(ws->Ph1, P, nn * sizeof(double));
        ws->hist_n = n;
    }
    return info->status = st;
}

CARE_API int care_solve_filter(int n, int p, const double *A, const double *H,
                               const double *Q, const double *R, const double *P0,
                               double *P, care_workspace *ws, care_info *info)
{
    int i, j;
    if (n < 1 || n > CARE_NMAX || p < 1 || p > n || !A || !H || !ws)
        return care_solve(0, 0, A, H, Q, R, P0, P, ws, info); /* reports BAD_SIZE */
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++)
            ws->At[i * n + j] = A[j * n + i];
    for (i = 0; i < n; i++)
        for (j = 0; j < p; j++)
            ws->Bt[i * p + j] = H[j * n + i];
    return care_solve(n, p, ws->At, ws->Bt, Q, R, P0, P, ws, info);
}

#ifndef CARE_MINIMAL
CARE_API int care_solve_sequence(int n, int m, int count,
                                 const double *A, int sA, const double *B, int sB,
                                 const double *Q, int sQ, const double *R, int sR,
                                 const double *P0, double *P,
                                 care_workspace *ws, care_info *info)
{
    int k, i, nfail = 0;
    const size_t nn = (size_t)n * (size_t)n;
    const double *p1 = P0;   /* last good solution (or P0) */
    const double *p2 = NULL; /* the good solution before it, if consecutive */
    care_info local;
    if (n < 1 || n > CARE_NMAX || !P)
        return count;
    for (k = 0; k < count; k++) {
        double *Pk = P + (size_t)k * nn;
        const double *warm = p1;
        int st;
        if (CARE_EXTRAPOLATE && p1 && p2) {
            /* linear predictor from the last two consecutive solutions */
            for (i = 0; i < (int)nn; i++)
                ws->Px[i] = 2.0 * p1[i] - p2[i];
            warm = ws->Px;
        }
        st = care_solve(n, m, A + (size_t)k * (size_t)sA, B + (size_t)k * (size_t)sB,
                        Q + (size_t)k * (size_t)sQ, R + (size_t)k * (size_t)sR, warm, Pk, ws,
                        info ? info + k : &local);
        if (st == CARE_OK) {
            p2 = (k > 0 && p1 == Pk - nn) ? p1 : NULL;
            p1 = Pk;
        } else {
            nfail++;
            p2 = NULL;
            for (i = 0; i < (int)nn; i++)
                Pk[i] = 0.0;
        }
    }
    return nfail;
}

CARE_API int care_solve_packed(int n, int m, int has_p0, double *buf,
                              care_workspace *ws, care_info *info)
{
    const size_t nn = (size_t)n * (size_t)n, nm = (size_t)n * (size_t)m;
    double *A = buf, *B = A + nn, *Q = B + nm, *R = Q + nn, *P0 = R + (size_t)m * (size_t)m;
    return care_solve(n, m, A, B, Q, R, has_p0 ? P0 : NULL, P0 + nn, ws, info);
}

CARE_API int care_nmax(void) { return CARE_NMAX; }

CARE_API size_t care_workspace_bytes(void) { return sizeof(care_workspace); }

CARE_API size_t care_info_bytes(void) { return sizeof(care_info); }

CARE_API const char *care_status_name(int status)
{
    static const char *const names[CARE_N_STATUS] = {
        "OK", "BAD_SIZE", "NAN_INPUT", "BAD_Q", "BAD_R", "NOT_STABILISABLE",
        "NO_CONVERGENCE", "SINGULAR", "INACCURATE"};
    return (status >= 0 && status < CARE_N_STATUS) ? names[status] : "UNKNOWN";
}
#endif
