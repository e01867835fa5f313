/*
 * step_harness.c -- drives a generated model's embedded steps with records read
 * from stdin and checks the contract of NAME_sdre.h on every call (built by
 * tests/test_sanitizers.py with -fsanitize=address,undefined).
 *
 * Compile with -DH_PREFIX=name -DH_UPREFIX=NAME -DH_SDRE_H='"name_sdre.h"' -DH_MODEL_H='"name.h"'
 * (NU = NAME_N_INPUTS of the model: r and u are NU values each).
 * Each record starts with an op code:
 *   0 sdre_control, 1 sdre_control_held:
 *       r[NU] alpha weights_on_error fallback eps[3] q0[NS] q2[NS] x[NS] x_ref[NS]
 *   2 kf_derivative, 3 kf_step, 4 kf_propagate:
 *       p alpha noise_on_input w fallback eps[3] H[NS*NS] V[NS*NS] KWKt[NS*NS] xhat[NS] u[NU] y[NS] dt
 *   5 re-initialise both workspaces
 *   6 NAME_f: x[NS] u[NU]          7 NAME_sdc: x[NS] alpha
 *       (the model's own contract: a NAME_MODEL_* status, finite outputs, all 0.0 on a failure)
 *   8 expect: s -- the status of the previous call must be s (a step or model status by its op)
 * y is copied into a heap buffer of exactly p values (1 if p is out of
 * range), so any read past p is caught by AddressSanitizer.
 * Checks: the status is a known code; every output is finite; no status
 * with an applied gain (OK, HELD, INITIAL) when an input is non-finite; u = 0 on
 * MASS_NOT_PD (the state left the model's validity region) as on every failure.
 * Prints "ok <calls>" and exits 0, or prints the violation and exits 1.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define H_CAT_(a, b) a##b
#define H_CAT(a, b) H_CAT_(a, b)
#define P(x) H_CAT(H_PREFIX, x)
#define U(x) H_CAT(H_UPREFIX, x)

#include H_MODEL_H
#include H_SDRE_H

#define NS P(_SDRE_NS)
#define H_NU P(_N_INPUTS)

static int read_d(double *v)
{
    char tok[64];
    if (scanf("%63s", tok) != 1) return 0;
    *v = strtod(tok, NULL);
    return 1;
}

static int read_n(int n, double *v)
{
    int i;
    for (i = 0; i < n; ++i)
        if (!read_d(&v[i])) return 0;
    return 1;
}

/* an integer field: values outside int range (or non-finite) become -12345 */
static int read_i(int *v)
{
    double d;
    if (!read_d(&d)) return 0;
    *v = (isfinite(d) && d > -1e9 && d < 1e9) ? (int)d : -12345;
    return 1;
}

static int finite_n(int n, const double *v)
{
    int i;
    for (i = 0; i < n; ++i)
        if (!isfinite(v[i])) return 0;
    return 1;
}

static long calls;
static int last_status = -1;

static void fail(const char *what, int op, int status)
{
    printf("VIOLATION after %ld calls: op %d status %d: %s\n", calls, op, status, what);
    exit(1);
}

static void check(int op, int status, int inputs_finite, int n_out, const double *out)
{
    const int applied = status == U(_STEP_OK) || status == U(_STEP_HELD) || status == U(_STEP_INITIAL);
    ++calls;
    last_status = status;
    if (status < 0 || status >= U(_STEP_N_STATUS)) fail("unknown status", op, status);
    if (!finite_n(n_out, out)) fail("non-finite output", op, status);
    if (applied && !inputs_finite) fail("gain applied to a non-finite input", op, status);
}

int main(void)
{
    static P(_sdre_workspace) sws;
    static P(_kf_workspace) kws;
    int op;
    P(_sdre_init)(&sws);
    P(_kf_init)(&kws);
    while (read_i(&op)) {
        if (op == 0 || op == 1) {
            P(_sdre_config) c;
            double x[NS], xr[NS], u[H_NU];
            int st, j;
            for (j = 0; j < H_NU; ++j) u[j] = 12345.0;
            memset(&c, 0, sizeof c);
            if (!read_n(H_NU, c.r) || !read_d(&c.alpha) || !read_i(&c.weights_on_error) || !read_i(&c.fallback)
                || !read_n(U(_N_REGULARIZE), c.regularize_eps) || !read_n(NS, c.q0) || !read_n(NS, c.q2)
                || !read_n(NS, x) || !read_n(NS, xr))
                fail("truncated record", op, -1);
            st = op == 0 ? P(_sdre_control)(&c, x, xr, &sws, u) : P(_sdre_control_held)(&c, x, xr, &sws, u);
            check(op, st, finite_n(NS, x) && finite_n(NS, xr), H_NU, u);
            for (j = 0; j < H_NU; ++j)
                if (st != U(_STEP_OK) && st != U(_STEP_HELD) && st != U(_STEP_INITIAL) && u[j] != 0.0)
                    fail("u != 0 on a failure status", op, st);
        } else if (op >= 2 && op <= 4) {
            P(_kf_config) c;
            double xh[NS], yfull[NS], out[NS], u[H_NU], dt, *y;
            int st, ny, i;
            memset(&c, 0, sizeof c);
            if (!read_i(&c.p) || !read_d(&c.alpha) || !read_i(&c.noise_on_input) || !read_d(&c.w)
                || !read_i(&c.fallback) || !read_n(U(_N_REGULARIZE), c.regularize_eps)
                || !read_n(NS * NS, c.H) || !read_n(NS * NS, c.V) || !read_n(NS * NS, c.KWKt)
                || !read_n(NS, xh) || !read_n(H_NU, u) || !read_n(NS, yfull) || !read_d(&dt))
                fail("truncated record", op, -1);
            ny = (c.p >= 1 && c.p <= NS) ? c.p : 1;
            y = (double *)malloc(sizeof(double) * (size_t)ny);
            if (!y) fail("out of memory", op, -1);
            for (i = 0; i < ny; ++i) y[i] = yfull[i];
            for (i = 0; i < NS; ++i) out[i] = 12345.0;
            if (op == 2) st = P(_kf_derivative)(&c, xh, u, y, &kws, out);
            else if (op == 3) st = P(_kf_step)(&c, xh, u, y, dt, &kws, out);
            else st = P(_kf_propagate)(&c, xh, u, y, dt, &kws, out);
            check(op, st, finite_n(NS, xh) && finite_n(H_NU, u) && finite_n(ny, y), NS, out);
            if (op == 2 && st != U(_STEP_OK) && st != U(_STEP_HELD) && st != U(_STEP_INITIAL))
                for (i = 0; i < NS; ++i)
                    if (out[i] != 0.0) fail("xhat_dot != 0 on a failure status", op, st);
            free(y);
        } else if (op == 5) {
            P(_sdre_init)(&sws);
            P(_kf_init)(&kws);
        } else if (op == 6 || op == 7) {
            double x[NS], u[H_NU], alpha, out[NS * NS + NS * H_NU];
            int st, i, n = op == 6 ? NS : NS * NS + NS * H_NU;
            if (!read_n(NS, x) || (op == 6 ? !read_n(H_NU, u) : !read_d(&alpha))) fail("truncated record", op, -1);
            for (i = 0; i < NS * NS + NS * H_NU; ++i) out[i] = 12345.0;
            st = op == 6 ? P(_f)(x, u, out) : P(_sdc)(x, alpha, out, out + NS * NS);
            ++calls;
            last_status = st;
            if (st < U(_MODEL_OK) || st > U(_MODEL_NONFINITE_RESULT)) fail("unknown model status", op, st);
            if (!finite_n(n, out)) fail("non-finite model output", op, st);
            if (st != U(_MODEL_OK))
                for (i = 0; i < n; ++i)
                    if (out[i] != 0.0) fail("model output != 0 on a failure status", op, st);
            if (st == U(_MODEL_OK) && !(finite_n(NS, x) && (op == 7 ? isfinite(alpha) : finite_n(H_NU, u))))
                fail("model OK for a non-finite input", op, st);
        } else if (op == 8) {
            int want;
            if (!read_i(&want)) fail("truncated record", op, -1);
            if (last_status != want) fail("unexpected status", op, last_status);
        } else {
            fail("unknown op", op, -1);
        }
    }
    printf("ok %ld\n", calls);
    return 0;
}
