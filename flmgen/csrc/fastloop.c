/*
 * fastloop.c -- the whole sampled SDRE (+ SDRE Kalman filter) closed loop in C.
 *
 * Same algorithm as flmgen.loops.run_sampled (see there): at each control
 * instant t_k the measurement y_k = x_k[idx] + sensor noise is taken, the SDRE
 * gain K(xhat) (eq. 15-16) and the filter gain k_f(xhat) = Gamma H^T V^-1
 * (eq. 20-21) are computed every `gain_every` samples, the torque
 * u = -K (xhat - x_ref) is held over [t_k, t_k+1), and the plant (with the
 * torque disturbance w_k) and the filter ODE xhat' = f(xhat, u) + k_f (y - H xhat)
 * are integrated by `substeps` RK4 steps. Both Riccati equations are solved by
 * care.c, warm-started from the previous sample; a failure holds the last
 * gain (counted). Noise is supplied by the caller (pre-drawn, already scaled),
 * so a run is reproducible and identical to the Python loop with the same
 * generator.
 *
 * The model enters through two function pointers (NAME_f, NAME_sdc of a
 * generated model). C99, no malloc; the caller owns every buffer.
 */
#include <math.h>
#include <string.h>

#include "care.h"

#define FL_NMAX CARE_NMAX

typedef void (*fl_f_fn)(const double *x, double u, double *xdot);
typedef void (*fl_sdc_fn)(const double *x, double alpha, double *A, double *B);

typedef struct fl_config {
    int ns, n_steps, substeps, rec_every, gain_every;
    double dt;
    /* regulator */
    double r, alpha;
    const double *q0, *q2; /* Q(z) = diag(q0 + q2 z^2) */
    int weights_on_error;
    const double *x_ref, *x0;
    int has_umax;
    double u_max;
    /* filter (has_filter = 0: full-state feedback from the true state) */
    int has_filter, p;
    const int *idx;        /* measured state indices (p) */
    const double *vdiag;   /* V = diag(vdiag) */
    double w;              /* process noise intensity */
    int noise_identity;    /* 1: K W K^T = w I, 0: w g(xhat) g(xhat)^T */
    const double *xhat0;
    /* noise, pre-scaled: per step k < n_steps: p sensor values (if filter), then
     * one torque value (if has_torque_noise); at k = n_steps: p sensor values */
    const double *noise;
    int has_torque_noise;
    /* divergence envelope */
    double max_angle_error, max_delta;
} fl_config;

typedef struct fl_output {
    double *t, *u, *x, *xhat, *y; /* records: n_rec, n_rec*ns, n_rec*ns, n_rec*p */
    long sdre_solves, sdre_failures, filter_solves, filter_failures;
    int sdre_fallback_methods, filter_fallback_methods; /* warm starts rejected (cold start used) */
    double worst_residual;
    int diverged;          /* 0 ok, 1 plant, 2 estimate, 3 no gain at the first sample */
    double diverged_at;
} fl_output;

typedef struct fl_workspace {
    care_workspace reg, filt;
    double A[FL_NMAX * FL_NMAX], B[FL_NMAX], Q[FL_NMAX * FL_NMAX], P[FL_NMAX * FL_NMAX];
    double Gam[FL_NMAX * FL_NMAX], H[FL_NMAX * FL_NMAX], V[FL_NMAX * FL_NMAX], W[FL_NMAX * FL_NMAX];
    double K[FL_NMAX], L[FL_NMAX * FL_NMAX];
    double z[2 * FL_NMAX], k1[2 * FL_NMAX], k2[2 * FL_NMAX], k3[2 * FL_NMAX], k4[2 * FL_NMAX], tmp[2 * FL_NMAX];
} fl_workspace;

unsigned long fl_workspace_bytes(void) { return (unsigned long)sizeof(fl_workspace); }

static void rhs(const fl_config *c, fl_f_fn f, const fl_workspace *ws, const double *z, double u, double w,
                const double *y, double *out)
{
    const int ns = c->ns;
    int i, j;
    f(z, u + w, out);
    if (!c->has_filter) return;
    f(z + ns, u, out + ns);
    for (j = 0; j < c->p; ++j) {
        const double innov = y[j] - z[ns + c->idx[j]];
        for (i = 0; i < ns; ++i) out[ns + i] += ws->L[i * c->p + j] * innov;
    }
}

static int outside(const fl_config *c, const double *x)
{
    int i;
    for (i = 0; i < c->ns; ++i)
        if (!isfinite(x[i])) return 1;
    if (fabs(x[0] - c->x_ref[0]) > c->max_angle_error) return 1;
    for (i = 2; i < c->ns; i += 2)
        if (fabs(x[i]) > c->max_delta) return 1;
    return 0;
}

static void track(fl_output *o, const care_info *info)
{
    if (info->residual > o->worst_residual) o->worst_residual = info->residual;
}

/* Returns 0, or the divergence code also stored in out->diverged. */
int fl_run_sampled(const fl_config *c, fl_f_fn f, fl_sdc_fn sdc, fl_workspace *ws, fl_output *out)
{
    const int ns = c->ns, p = c->has_filter ? c->p : 0, nz = c->has_filter ? 2 * ns : ns;
    const double h = c->dt / c->substeps;
    const double *noise = c->noise;
    double y[FL_NMAX] = {0.0}, e[FL_NMAX];
    const double R = c->r;
    int have_K = 0, have_L = 0, k, i, j, s, status;
    care_info info;

    memset(ws, 0, sizeof *ws);
    care_workspace_init(&ws->reg);
    care_workspace_init(&ws->filt);
    out->sdre_solves = out->sdre_failures = out->filter_solves = out->filter_failures = 0;
    out->sdre_fallback_methods = out->filter_fallback_methods = 0;
    out->worst_residual = 0.0;
    out->diverged = 0;
    out->diverged_at = 0.0;
    for (i = 0; i < ns; ++i) {
        ws->z[i] = c->x0[i];
        if (c->has_filter) ws->z[ns + i] = c->xhat0[i];
    }
    for (j = 0; j < p; ++j) {
        ws->H[j * ns + c->idx[j]] = 1.0;
        ws->V[j * p + j] = c->vdiag[j];
    }

    for (k = 0; k <= c->n_steps; ++k) {
        const double *x = ws->z, *xh = c->has_filter ? ws->z + ns : ws->z;
        double u = 0.0, w = 0.0;
        for (j = 0; j < p; ++j) y[j] = x[c->idx[j]] + *noise++;
        if (k % c->gain_every == 0) {
            /* regulator, eq. 15-16 */
            sdc(xh, c->alpha, ws->A, ws->B);
            memset(ws->Q, 0, sizeof ws->Q);
            for (i = 0; i < ns; ++i) {
                const double zz = c->weights_on_error ? xh[i] - c->x_ref[i] : xh[i];
                ws->Q[i * ns + i] = c->q0[i] + c->q2[i] * zz * zz;
            }
            out->sdre_solves++;
            status = care_solve(ns, 1, ws->A, ws->B, ws->Q, &R, have_K ? ws->P : NULL, ws->P, &ws->reg, &info);
            if (status == CARE_OK) {
                track(out, &info);
                if (info.method == CARE_METHOD_FALLBACK) out->sdre_fallback_methods++;
                for (i = 0; i < ns; ++i) {
                    double acc = 0.0;
                    for (j = 0; j < ns; ++j) acc += ws->B[j] * ws->P[j * ns + i];
                    ws->K[i] = acc / R;
                }
                have_K = 1;
            } else {
                out->sdre_failures++;
            }
            /* filter gain, eq. 20-21 */
            if (c->has_filter) {
                for (i = 0; i < ns * ns; ++i)
                    ws->W[i] = c->noise_identity ? (i / ns == i % ns ? c->w : 0.0)
                                                 : c->w * ws->B[i / ns] * ws->B[i % ns];
                out->filter_solves++;
                status = care_solve_filter(ns, p, ws->A, ws->H, ws->W, ws->V, have_L ? ws->Gam : NULL, ws->Gam,
                                           &ws->filt, &info);
                if (status == CARE_OK) {
                    track(out, &info);
                    if (info.method == CARE_METHOD_FALLBACK) out->filter_fallback_methods++;
                    for (i = 0; i < ns; ++i)
                        for (j = 0; j < p; ++j) ws->L[i * p + j] = ws->Gam[i * ns + c->idx[j]] / c->vdiag[j];
                    have_L = 1;
                } else {
                    out->filter_failures++;
                }
            }
            if (!have_K || (c->has_filter && !have_L)) {
                out->diverged = 3;
                out->diverged_at = k * c->dt;
                return 3;
            }
        }
        for (i = 0; i < ns; ++i) e[i] = xh[i] - c->x_ref[i];
        for (i = 0; i < ns; ++i) u -= ws->K[i] * e[i];
        if (c->has_umax) u = u > c->u_max ? c->u_max : (u < -c->u_max ? -c->u_max : u);
        if (k % c->rec_every == 0) {
            const int r = k / c->rec_every;
            out->t[r] = k * c->dt;
            out->u[r] = u;
            for (i = 0; i < ns; ++i) out->x[r * ns + i] = x[i];
            if (c->has_filter) {
                for (i = 0; i < ns; ++i) out->xhat[r * ns + i] = xh[i];
                for (j = 0; j < p; ++j) out->y[r * p + j] = y[j];
            }
        }
        if (k == c->n_steps) break;
        if (c->has_torque_noise) w = *noise++;
        for (s = 0; s < c->substeps; ++s) {
            rhs(c, f, ws, ws->z, u, w, y, ws->k1);
            for (i = 0; i < nz; ++i) ws->tmp[i] = ws->z[i] + 0.5 * h * ws->k1[i];
            rhs(c, f, ws, ws->tmp, u, w, y, ws->k2);
            for (i = 0; i < nz; ++i) ws->tmp[i] = ws->z[i] + 0.5 * h * ws->k2[i];
            rhs(c, f, ws, ws->tmp, u, w, y, ws->k3);
            for (i = 0; i < nz; ++i) ws->tmp[i] = ws->z[i] + h * ws->k3[i];
            rhs(c, f, ws, ws->tmp, u, w, y, ws->k4);
            for (i = 0; i < nz; ++i)
                ws->z[i] += (h / 6.0) * (ws->k1[i] + 2.0 * ws->k2[i] + 2.0 * ws->k3[i] + ws->k4[i]);
        }
        if (outside(c, ws->z) || (c->has_filter && outside(c, ws->z + ns))) {
            out->diverged = outside(c, ws->z) ? 1 : 2;
            out->diverged_at = (k + 1) * c->dt;
            return out->diverged;
        }
    }
    return 0;
}
