/*
 * embedded_step.c -- bench driver (bench/bench_embedded.py): the paper's closed loop on a
 * generated model, timing only the embedded control + filter step of each sample.
 *
 * Compile with -DFL_PREFIX=NAME -DFL_UPREFIX=NAME_UPPER -DFL_MODEL_H='"NAME.h"'
 * -DFL_SDRE_H='"NAME_sdre.h"' together with NAME.c and NAME_sdre.c (fixed models only).
 * Per sample (dt): u = NAME_sdre_control(xhat), xhat = NAME_kf_step(xhat, u, y = H x, dt)
 * (timed, the paper's configs, kf-full), then one RK4 step of the plant NAME_f (not timed).
 */
#define _POSIX_C_SOURCE 199309L /* clock_gettime under -std=c99 */
#include <string.h>
#include <time.h>

#define FL_CAT_(a, b) a##b
#define FL_CAT(a, b) FL_CAT_(a, b)
#define FL(x) FL_CAT(FL_PREFIX, x)
#define FLU(x) FL_CAT(FL_UPREFIX, x)

#include FL_MODEL_H
#include FL_SDRE_H

#define NS FL(_SDRE_NS)
#define NU FL(_SDRE_NU)

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static FL(_sdre_workspace) sws;
static FL(_kf_workspace) kws;
static FL(_kf_config) kc;

/* Run `steps` samples of length dt of the hub step to x_ref[0] = angle; write the seconds spent
 * in the control + filter steps of each sample into t (steps values). Returns the number of
 * samples run (fewer if a step or the plant failed). */
int eb_run(int steps, double dt, double angle, double *t)
{
    const FL(_sdre_config) sc = FL(_sdre_config_paper)();
    double x[NS] = {0.0}, xh[NS] = {0.0}, xr[NS] = {0.0}, xn[NS], y[NS], u[NU] = {0.0};
    double k1[NS], k2[NS], k3[NS], k4[NS], s[NS];
    int k, i, j, st;
    FL(_kf_config_paper)(1, &kc);
    FL(_sdre_init)(&sws);
    FL(_kf_init)(&kws);
    xr[0] = angle;
    for (k = 0; k < steps; ++k) {
        const double t0 = now();
        for (i = 0; i < kc.p; ++i) {
            y[i] = 0.0;
            for (j = 0; j < NS; ++j) y[i] += kc.H[i * NS + j] * x[j];
        }
        st = FL(_sdre_control)(&sc, xh, xr, &sws, u);
        if (st > 2) return k;
        st = FL(_kf_step)(&kc, xh, u, y, dt, &kws, xn);
        if (st > 2) return k;
        t[k] = now() - t0;
        memcpy(xh, xn, sizeof xh);
        if (FL(_f)(x, u, k1) != 0) return k;
        for (i = 0; i < NS; ++i) s[i] = x[i] + 0.5 * dt * k1[i];
        if (FL(_f)(s, u, k2) != 0) return k;
        for (i = 0; i < NS; ++i) s[i] = x[i] + 0.5 * dt * k2[i];
        if (FL(_f)(s, u, k3) != 0) return k;
        for (i = 0; i < NS; ++i) s[i] = x[i] + dt * k3[i];
        if (FL(_f)(s, u, k4) != 0) return k;
        for (i = 0; i < NS; ++i) x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    return steps;
}

/* bytes of the controller and filter workspaces */
unsigned long eb_workspace_bytes(void) { return sizeof sws + sizeof kws; }

/* counters after eb_run: controller solves, held, cold restarts, failures, then the filter's */
void eb_counts(long out[8])
{
    FL(_step_stats) a, b;
    FL(_sdre_stats)(&sws, &a);
    FL(_kf_stats)(&kws, &b);
    out[0] = a.solves, out[1] = a.held, out[2] = a.cold_restarts, out[3] = a.failures;
    out[4] = b.solves, out[5] = b.held, out[6] = b.cold_restarts, out[7] = b.failures;
}
