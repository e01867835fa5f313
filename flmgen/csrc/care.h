/*
 * care.h -- certified, warm-started solver for the continuous-time algebraic
 * Riccati equation (CARE) of the SDRE controller and the SDRE Kalman filter
 * (paper, Sections 3-4):
 *
 *     A^T P + P A - P B R^{-1} B^T P + Q = 0,      P = P^T >= 0,
 *
 * returning the stabilising solution (A - B R^{-1} B^T P Hurwitz).
 *
 * C99, no malloc, no mutable globals, only <math.h> and <string.h>.
 * All matrices are row-major: A (n x n), B (n x m), Q (n x n), R (m x m),
 * P (n x n).  1 <= m <= n <= CARE_NMAX.
 *
 * Algorithm (see care.c for details):
 *   0. balancing: the problem is solved in the coordinates of a symplectic
 *      diagonal scaling of the Hamiltonian (Benner's variant of Parlett-Reinsch,
 *      as scipy's solve_continuous_are): A' = D A D^-1, B' = D B, Q' = D^-1 Q D^-1,
 *      P = D P' D with d_i powers of two, so the scaling is exact.  This is what
 *      makes stiff models (modal stiffnesses 1e8 against unit kinematic rows)
 *      solvable.  A warm start reuses the previous call's D (and factorisation);
 *      if it fails, D is recomputed for this problem and the warm start retried
 *      once before the cold start;
 *   1. warm start (P0 != NULL): Newton-Kleinman steps, written as corrections
 *      L_P(Pn - P) = -Ric(P) with the Lyapunov operator L_P(X) = Acl^T X + X Acl
 *      solved by Bartels-Stewart on the real Schur form of the (diagonally
 *      balanced) closed loop: Hessenberg reduction and Francis double-shift QR
 *      in C, O(n^3) flops (up to n = CARE_KRON_NMAX, 6 by default, the dense
 *      operator in the packed n(n+1)/2 basis by LU instead: cheaper there); a
 *      fresh Newton step is refined once.  The factorisation
 *      is kept in the workspace and reused (chord steps) across iterations and
 *      calls while each step still cuts the residual CARE_CHORD_RATE-fold;
 *      along a slowly varying SDRE trajectory most solves need no
 *      factorisation.  When P0 is bit-identical to the last solution this
 *      workspace returned and the one before it is known (two consecutive
 *      CARE_OK calls), the iteration starts from the better (smaller residual)
 *      of P0 and 2 P0 - P_prev;
 *   2. at a fresh Newton step from P, Acl(P) must be Hurwitz (read off the
 *      Schur form) or the new iterate Pn >= 0, otherwise A - B K(P) is not
 *      Hurwitz and the warm start is rejected;
 *   3. the result is CERTIFIED, however it was found: P > 0 and
 *      W = -(Acl^T P + P Acl) > 0 (Cholesky) prove Acl = A - B R^-1 B^T P
 *      Hurwitz by Lyapunov's theorem, so P is the unique stabilising solution
 *      (when W is singular, e.g. Q singular, a second Lyapunov solve with
 *      right-hand side I certifies instead); congruence by D preserves both;
 *   4. if the warm start is rejected (not stabilising, no convergence, failed
 *      certificate) or P0 == NULL: cold start by the matrix sign function of
 *      the balanced Hamiltonian with determinant scaling, then Newton polishing
 *      from a fresh factorisation (so a cold solve depends on its inputs only)
 *      and the same certificate.
 *   The relative residual is
 *   ||Ric(P)||_F / (||Q||_F + 2 ||A^T P||_F + ||P G P||_F), G = B R^-1 B^T
 *   (flmgen.control.riccati.relative_residual).  Iteration stops when it is <= CARE_TOL
 *   (1e-12) both in the original and in the balanced coordinates, or when a
 *   Newton step no longer halves it (rounding floor); CARE_OK needs both
 *   <= CARE_ACCEPT_TOL (1e-10).  info.residual is the original-coordinate one.
 *
 * Cost (double, x86-64, bench/bench_riccati.py on a loaded 2-core machine):
 * a Schur factorisation is about 25 n^3 flops (0.2 ms at n = 26, 2 ms at
 * n = 64), a chord step (a Lyapunov solve, 7 n^3, and the residual) about a
 * third of it.  Warm per SDRE step along a trajectory: about 8 us at n = 6,
 * 0.1 ms at n = 18, 0.25-0.35 ms at n = 26, 3-4 ms at n = 64; a cold start
 * (2n x 2n sign function) several times that.
 *
 * Configuration macros, to be defined BEFORE including this header (and
 * identically for care.c):
 *   CARE_NMAX   largest state dimension (default 64: a chain of up to 32
 *               coordinates); sizeof(care_workspace) is 41 NMAX^2 doubles and a
 *               few vectors: about 12 kB for CARE_NMAX 6, 220 kB for 26 and
 *               1.35 MB for 64 (a generated model's copy is sized by its own
 *               state count).
 *   CARE_API    storage class of the public functions (default empty, i.e.
 *               extern); a single translation unit may `#define CARE_API
 *               static` and `#include "care.c"` to embed a private copy
 *               (then also define CARE_MINIMAL to drop the extras below,
 *               otherwise -Wunused-function may trigger).
 *   CARE_MINIMAL  omit care_solve_sequence, care_solve_packed, care_nmax,
 *               care_workspace_bytes, care_info_bytes and care_status_name.
 *   CARE_TOL, CARE_ACCEPT_TOL, CARE_MAXIT, CARE_SIGN_MAXIT, CARE_CHORD_RATE,
 *   CARE_EXTRAPOLATE: see care.c.
 *
 * Do not compile with -ffast-math: the NaN/inf checks rely on IEEE semantics.
 *
 * The workspace should be initialised once with care_workspace_init(); it may
 * then be reused for any sequence of problems (of any n <= CARE_NMAX).  Use
 * one workspace per Riccati equation that is solved repeatedly (e.g. one for
 * the SDRE controller, one for the filter) so that each keeps its own
 * factorisation.  Sharing one workspace between threads is not safe.
 */
#ifndef FLMGEN_CARE_H
#define FLMGEN_CARE_H

#include <stddef.h>

#ifndef CARE_NMAX
#define CARE_NMAX 64
#endif
#if CARE_NMAX < 1 || CARE_NMAX > 64
#error "CARE_NMAX must be between 1 and 64"
#endif

#ifndef CARE_API
#define CARE_API
#endif

/* Up to this order the Lyapunov steps use the dense operator in the packed n(n+1)/2 basis, LU-factorised
   ((n(n+1)/2)^3 / 3 flops: fewer than a Schur factorisation's overhead for small n); above it
   Bartels-Stewart on the closed loop's real Schur form. 0 disables the dense path. */
#ifndef CARE_KRON_NMAX
#define CARE_KRON_NMAX 6
#endif
#if CARE_KRON_NMAX < 0 || CARE_KRON_NMAX > 12
#error "CARE_KRON_NMAX must be between 0 and 12"
#endif
#define CARE_KRON_N (CARE_KRON_NMAX < CARE_NMAX ? CARE_KRON_NMAX : CARE_NMAX)
#define CARE_KRON_NS (CARE_KRON_N * (CARE_KRON_N + 1) / 2)

/* Status codes (returned, and stored in care_info.status). */
enum care_status {
    CARE_OK = 0,               /* converged, certified, residual (original and balanced)
                                  <= CARE_ACCEPT_TOL */
    CARE_BAD_SIZE = 1,         /* n, m outside 1 <= m <= n <= CARE_NMAX, or a NULL pointer */
    CARE_NAN_INPUT = 2,        /* a non-finite entry in A, B, Q or R */
    CARE_BAD_Q = 3,            /* Q not symmetric positive semidefinite */
    CARE_BAD_R = 4,            /* R not symmetric positive definite */
    CARE_NOT_STABILISABLE = 5, /* no stabilising solution could be certified: (A, B) not
                                  stabilisable, (Q, A) has unobservable modes on the
                                  imaginary axis, or the problem is too ill-conditioned
                                  (cond(P) ~ 1e12 and more) to certify in double precision */
    CARE_NO_CONVERGENCE = 6,   /* iteration cap reached (sign function, Newton, or the QR
                                  algorithm of a closed loop's Schur form) */
    CARE_SINGULAR = 7,         /* a linear system of the cold start was singular (Hamiltonian
                                  eigenvalue on or near the imaginary axis); a singular
                                  Lyapunov operator inside the iteration (closed-loop
                                  eigenvalues lambda, -lambda) is NOT_STABILISABLE */
    CARE_INACCURATE = 8        /* certified stabilising, but a residual > CARE_ACCEPT_TOL
                                  (rounding floor); P is written */
};
#define CARE_N_STATUS 9

/* How the returned solution was obtained (care_info.method). */
enum care_method {
    CARE_METHOD_WARM = 0,      /* warm start from P0 accepted */
    CARE_METHOD_COLD = 1,      /* P0 == NULL (or non-finite): sign-function cold start */
    CARE_METHOD_FALLBACK = 2   /* P0 given but rejected, sign-function cold start used */
};

typedef struct care_info {
    int status;          /* enum care_status */
    int method;          /* enum care_method */
    int warm_status;     /* why the warm start was rejected (enum care_status), 0 if not */
    int iterations;      /* Newton / chord steps, all phases */
    int factorizations;  /* real Schur factorisations of a closed loop (Lyapunov operator) */
    int sign_iterations; /* matrix-sign iterations (0 unless a cold start ran) */
    double residual;     /* ||Ric(P)||_F / (||Q||_F + 2||A^T P||_F + ||P G P||_F) */
    double balanced_residual; /* the same measure in the solver's balanced coordinates
                                 (appended; flmgen >= this version) */
} care_info;

typedef struct care_workspace {
    unsigned int magic;                         /* CARE_WS_MAGIC once initialised */
    /* persistent between calls: real Schur form E^-1 Acl E = U T U^T of the
       last closed loop factorised (stored as e, U, U^T and T^T) */
    int sch_n;                                  /* order it was built for, 0 = none */
    int sch_hurwitz;                            /* 1 if that closed loop is Hurwitz */
#if CARE_KRON_N > 0
    /* n <= CARE_KRON_NMAX: the Lyapunov operator in the packed n(n+1)/2 basis, LU-factorised */
    int kidx[CARE_KRON_N * CARE_KRON_N], kpiv[CARE_KRON_NS];
    double klu[CARE_KRON_NS * CARE_KRON_NS], kvec[CARE_KRON_NS];
#endif
    double U[CARE_NMAX * CARE_NMAX], Ut[CARE_NMAX * CARE_NMAX], Tt[CARE_NMAX * CARE_NMAX];
    double e[CARE_NMAX];                        /* its balancing E^-1 Acl E, powers of two */
    double Minv[2 * CARE_NMAX * CARE_NMAX + 4 * CARE_NMAX]; /* inverses of T's block-pair operators */
    /* scratch */
    double Y1[CARE_NMAX * CARE_NMAX], Y2[CARE_NMAX * CARE_NMAX], Xr[CARE_NMAX * CARE_NMAX];
    double vec[2 * CARE_NMAX];
    double Q[CARE_NMAX * CARE_NMAX], G[CARE_NMAX * CARE_NMAX];
    double P[CARE_NMAX * CARE_NMAX], Pn[CARE_NMAX * CARE_NMAX];
    double AtP[CARE_NMAX * CARE_NMAX], PGP[CARE_NMAX * CARE_NMAX];
    double Ric[CARE_NMAX * CARE_NMAX], Acl[CARE_NMAX * CARE_NMAX];
    double W[CARE_NMAX * CARE_NMAX], L[CARE_NMAX * CARE_NMAX];
    double BRi[CARE_NMAX * CARE_NMAX], PB[CARE_NMAX * CARE_NMAX];
    double Kt[CARE_NMAX * CARE_NMAX], Rc[CARE_NMAX * CARE_NMAX];
    double At[CARE_NMAX * CARE_NMAX], Bt[CARE_NMAX * CARE_NMAX], Px[CARE_NMAX * CARE_NMAX];
    /* balancing: the solver works on A' = D A D^-1, B' = D B, Q' = D^-1 Q D^-1,
       P' = D^-1 P D^-1 with D = diag(d), d_i powers of two (exact scaling) */
    int bal_n;                                  /* n the stored d was computed for, 0 = none */
    double d[CARE_NMAX], d2[CARE_NMAX];
    double As[CARE_NMAX * CARE_NMAX], Bs[CARE_NMAX * CARE_NMAX];
    /* the last two solutions returned (consecutive CARE_OK calls), for the
       warm-start predictor 2 P1 - P2 when P0 is exactly P1 */
    int hist_n, hist_count;
    double Ph1[CARE_NMAX * CARE_NMAX], Ph2[CARE_NMAX * CARE_NMAX];
    /* cold start (2n x 2n Hamiltonian) */
    double Z[4 * CARE_NMAX * CARE_NMAX], Zi[4 * CARE_NMAX * CARE_NMAX];
    double Zlu[4 * CARE_NMAX * CARE_NMAX];
    int zpiv[2 * CARE_NMAX];
} care_workspace;

#define CARE_WS_MAGIC 0x43415245u

/* Prepare a workspace (forget any stored factorisation).  Call once before
   use; a workspace whose magic field is not CARE_WS_MAGIC is initialised on
   first use anyway. */
CARE_API void care_workspace_init(care_workspace *ws);

/*
 * Solve A^T P + P A - P B R^-1 B^T P + Q = 0 for the stabilising P.
 * P0 (may be NULL) is a warm start, typically the previous solution; P0 may
 * alias P.  P is written only when the status is CARE_OK or CARE_INACCURATE
 * (so on failure a P0 aliased with P still holds the previous solution).
 * info may be NULL.  Returns the status.
 */
CARE_API int care_solve(int n, int m, const double *A, const double *B,
                        const double *Q, const double *R, const double *P0,
                        double *P, care_workspace *ws, care_info *info);

/*
 * Filter (dual) Riccati equation of the Kalman filter:
 *     A P + P A^T - P H^T R^-1 H P + Q = 0,
 * with H (p x n), R (p x p), i.e. care_solve on (A^T, H^T).  Same contract.
 */
CARE_API int care_solve_filter(int n, int p, const double *A, const double *H,
                               const double *Q, const double *R, const double *P0,
                               double *P, care_workspace *ws, care_info *info);

#ifndef CARE_MINIMAL
/*
 * Solve `count` CAREs in sequence, problem k using A + k*sA, B + k*sB,
 * Q + k*sQ, R + k*sR (element strides; 0 repeats a matrix) and writing
 * P + k*n*n; each problem is warm-started from the previous successful
 * solution (the first from P0, may be NULL) -- from the linear extrapolation
 * 2 P_{k-1} - P_{k-2} once two consecutive solutions exist (CARE_EXTRAPOLATE).
 * The P of a failed problem is set to zero.  info (may be NULL) receives
 * `count` records.  Returns the number of problems whose status is not
 * CARE_OK.
 */
CARE_API int care_solve_sequence(int n, int m, int count,
                                 const double *A, int sA, const double *B, int sB,
                                 const double *Q, int sQ, const double *R, int sR,
                                 const double *P0, double *P,
                                 care_workspace *ws, care_info *info);

/* care_solve with all operands in one array (fewer arguments for FFI callers):
   buf = [A (n*n) | B (n*m) | Q (n*n) | R (m*m) | P0 (n*n) | P (n*n)] */
CARE_API int care_solve_packed(int n, int m, int has_p0, double *buf,
                               care_workspace *ws, care_info *info);

CARE_API int care_nmax(void);                   /* CARE_NMAX */
CARE_API size_t care_workspace_bytes(void);     /* sizeof(care_workspace) */
CARE_API size_t care_info_bytes(void);          /* sizeof(care_info) */
CARE_API const char *care_status_name(int status);
#endif

#endif /* FLMGEN_CARE_H */
