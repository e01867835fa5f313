/*
 * fastloop.c -- the sampled SDRE (+ SDRE Kalman filter) closed loop in C, a
 * thin driver around a generated model's embedded steps: it contains no
 * controller or filter arithmetic of its own.
 *
 * Compile with -DFL_PREFIX=NAME (and FL_UPREFIX, FL_MODEL_H, FL_SDRE_H) and -DFL_NU=NU (the model's
 * inputs) together with the model's NAME.c and NAME_sdre.c (the include path pointing at the model
 * folder). The model's f and filter steps take the torques as u[NU]. Per sample
 * k = 0..n_steps (same order as flmgen.sim.loops.run_sampled):
 *   y_k = x_k[idx] + sensor noise;
 *   u_k = NAME_sdre_control(xhat_k) every gain_every samples, else
 *         NAME_sdre_control_held (saturated to +-u_max if set);
 *   record; stop at k = n_steps after the gains were computed;
 *   plant: `substeps` RK4 steps of NAME_f with the torque u_k + w_k held (a stage
 *         where NAME_f reports NAME_MODEL_MASS_NOT_PD stops the run: stop 5);
 *   filter: NAME_kf_step(xhat_k, u_k, y_k, h) for the first substep when the
 *         gain is due (one filter CARE at xhat_k), NAME_kf_propagate (held
 *         gain) for the others.
 * Noise is supplied pre-drawn and scaled by the caller. The workspaces are
 * the caller's (initialised, optionally with a retry hook), so the counters
 * are read from them afterwards. C99, no malloc.
 *
 * The torque, its saturation, the torque noise (NU values per step, after the sensor values) and the
 * records (n_rec*NU) are per joint; the envelope checks every joint angle (cfg->joints) and every
 * modal displacement (cfg->modes).
 */
#include <math.h>
#include <stddef.h>

#if !defined(FL_PREFIX) || !defined(FL_UPREFIX) || !defined(FL_MODEL_H) || !defined(FL_SDRE_H) || !defined(FL_NU)
#error "compile with -DFL_PREFIX=name -DFL_UPREFIX=NAME -DFL_MODEL_H='\"name.h\"' -DFL_SDRE_H='\"name_sdre.h\"' -DFL_NU=NU"
#endif
#define FL_CAT_(a, b) a##b
#define FL_CAT(a, b) FL_CAT_(a, b)
#define FL(x) FL_CAT(FL_PREFIX, x)
#define FLU(x) FL_CAT(FL_UPREFIX, x)

#include FL_MODEL_H
#include FL_SDRE_H

#define NS FL(_SDRE_NS)

/* A parametric model (-DFL_PARAMETRIC): the plant runs on the constants the controller step built
 * from its config's parameters (sws->consts, rebuilt whenever sc->params change). */
#ifdef FL_PARAMETRIC
typedef const FL(_consts) *fl_mc;
#define FL_MC(sws) (&(sws)->consts)
#define FL_F(mc, x, u, o) (FL(_f))((mc), (x), (u), (o))
#else
typedef const void *fl_mc;
#define FL_MC(sws) NULL
#define FL_F(mc, x, u, o) ((void)(mc), (FL(_f))((x), (u), (o)))
#endif

typedef struct fl_config {
    int n_steps, substeps, rec_every, gain_every;
    double dt;
    const double *x_ref, *x0, *xhat0;
    int has_umax;
    double u_max;
    int has_filter, p;
    const int *idx;        /* measured state indices (p), matching the kf config's H */
    /* pre-scaled noise: per step k < n_steps: p sensor values (if filter), then
     * one torque value (if has_torque_noise); at k = n_steps: p sensor values */
    const double *noise;
    int has_torque_noise;
    double max_angle_error, max_delta; /* divergence envelope */
    int n_joints, n_modes;                /* envelope: joint-angle and modal-displacement state indices */
    const int *joints, *modes;
} fl_config;

typedef struct fl_output {
    double *t, *u, *x, *xhat, *y; /* records: n_rec, n_rec*NU, n_rec*ns, n_rec*ns, n_rec*p */
    double *stop_x;  /* NS: the state of the stop (stop 5: the RK4 stage where NAME_f failed; 3: the state
                      * the controller was given; 4: the estimate; 1, 2: the state, estimate after the sample) */
    double *step_x;  /* NS: stop 5: the plant state at the start of the failing RK4 step */
    int stop;        /* 0 finished; 1 plant diverged, 2 estimate diverged, 3 controller step, 4 filter step,
                      * 5 the plant's NAME_f reported MODEL_MASS_NOT_PD (the state left the model's validity region) */
    int step_status; /* the step status that stopped the loop (stop 3, 4), the model status (stop 5) */
    double stop_at;  /* s (stop 5: the time of the failing RK4 stage) */
    int n_recorded;  /* rows written to the records (the run up to the stop) */
} fl_output;

int fl_ns(void) { return NS; }
int fl_nu(void) { return FL_NU; }

static int fl_outside(const fl_config *c, const double *x)
{
    int i;
    for (i = 0; i < NS; ++i)
        if (!isfinite(x[i])) return 1;
    for (i = 0; i < c->n_joints; ++i)
        if (fabs(x[c->joints[i]] - c->x_ref[c->joints[i]]) > c->max_angle_error) return 1;
    for (i = 0; i < c->n_modes; ++i)
        if (fabs(x[c->modes[i]]) > c->max_delta) return 1;
    return 0;
}

/* One classical RK4 step of the plant; returns the model's status (x unchanged unless OK). On a
 * failure, bad gets the stage state and *at its time offset in the step (0, h/2, h/2 or h). */
static int fl_plant_rk4(fl_mc mc, double *x, const double *u, double h, double *bad, double *at)
{
    double k1[NS], k2[NS], k3[NS], k4[NS], t[NS];
    int i, st;
    st = FL_F(mc, x, u, k1);
    if (st != FLU(_MODEL_OK)) {
        for (i = 0; i < NS; ++i) bad[i] = x[i];
        *at = 0.0;
        return st;
    }
    for (i = 0; i < NS; ++i) t[i] = x[i] + 0.5 * h * k1[i];
    st = FL_F(mc, t, u, k2);
    *at = 0.5 * h;
    if (st == FLU(_MODEL_OK)) {
        for (i = 0; i < NS; ++i) t[i] = x[i] + 0.5 * h * k2[i];
        st = FL_F(mc, t, u, k3);
    }
    if (st == FLU(_MODEL_OK)) {
        for (i = 0; i < NS; ++i) t[i] = x[i] + h * k3[i];
        st = FL_F(mc, t, u, k4);
        *at = h;
    }
    if (st != FLU(_MODEL_OK)) {
        for (i = 0; i < NS; ++i) bad[i] = t[i];
        return st;
    }
    for (i = 0; i < NS; ++i) x[i] += (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    return st;
}

static int fl_gain_applied(int s)
{
    return s == FLU(_STEP_OK) || s == FLU(_STEP_HELD) || s == FLU(_STEP_INITIAL);
}

static int fl_stop(fl_output *o, int stop, int status, double t, const double *state)
{
    int i;
    o->stop = stop;
    o->step_status = status;
    o->stop_at = t;
    for (i = 0; i < NS; ++i) o->stop_x[i] = state[i];
    return stop;
}

/* Returns 0, or the stop code also stored in out->stop. */
int fl_run(const fl_config *c, const FL(_sdre_config) *sc, const FL(_kf_config) *kc,
           FL(_sdre_workspace) *sws, FL(_kf_workspace) *kws, fl_output *out)
{
    const int p = c->has_filter ? c->p : 0;
    const double h = c->dt / c->substeps;
    const double *noise = c->noise;
    double x[NS], xh[NS], xn[NS], y[NS], bad[NS], at;
    int k, i, j, s, status;

    out->stop = out->step_status = out->n_recorded = 0;
    out->stop_at = 0.0;
    for (i = 0; i < NS; ++i) {
        x[i] = c->x0[i];
        xh[i] = c->has_filter ? c->xhat0[i] : c->x0[i];
    }
    for (k = 0; k <= c->n_steps; ++k) {
        const int due = k % c->gain_every == 0;
        double u[FL_NU], w[FL_NU], uw[FL_NU];
        const double *est = c->has_filter ? xh : x;
        for (j = 0; j < FL_NU; ++j) u[j] = w[j] = 0.0;
        for (j = 0; j < p; ++j) y[j] = x[c->idx[j]] + *noise++;
        status = due ? FL(_sdre_control)(sc, est, c->x_ref, sws, u) : FL(_sdre_control_held)(sc, est, c->x_ref, sws, u);
        if (!fl_gain_applied(status)) return fl_stop(out, 3, status, k * c->dt, est);
        if (c->has_umax)
            for (j = 0; j < FL_NU; ++j) u[j] = u[j] > c->u_max ? c->u_max : (u[j] < -c->u_max ? -c->u_max : u[j]);
        /* the filter gain of this sample (also at the last sample, as the Python loop computes it) */
        if (c->has_filter) {
            status = due ? (FL(_kf_step))(kc, xh, u, y, h, kws, xn)
                         : (FL(_kf_propagate))(kc, xh, u, y, h, kws, xn);
            if (!fl_gain_applied(status)) return fl_stop(out, 4, status, k * c->dt, xh);
        }
        if (k % c->rec_every == 0) {
            const int r = k / c->rec_every;
            out->t[r] = k * c->dt;
            for (j = 0; j < FL_NU; ++j) out->u[r * FL_NU + j] = u[j];
            for (i = 0; i < NS; ++i) out->x[r * NS + i] = x[i];
            if (c->has_filter) {
                for (i = 0; i < NS; ++i) out->xhat[r * NS + i] = xh[i];
                for (j = 0; j < p; ++j) out->y[r * p + j] = y[j];
            }
            out->n_recorded = r + 1;
        }
        if (k == c->n_steps) break;
        if (c->has_torque_noise)
            for (j = 0; j < FL_NU; ++j) w[j] = *noise++;
        for (j = 0; j < FL_NU; ++j) uw[j] = u[j] + w[j];
        for (s = 0; s < c->substeps; ++s) {
            const double t0 = (k + (double)s / c->substeps) * c->dt;
            status = fl_plant_rk4(FL_MC(sws), x, uw, h, bad, &at);
            if (status == FLU(_MODEL_MASS_NOT_PD)) {
                for (i = 0; i < NS; ++i) out->step_x[i] = x[i];
                return fl_stop(out, 5, status, t0 + at, bad);
            }
            if (status != FLU(_MODEL_OK)) return fl_stop(out, 1, 0, (k + 1) * c->dt, bad); /* a non-finite stage */
            if (c->has_filter && s > 0) {
                status = (FL(_kf_propagate))(kc, xh, u, y, h, kws, xn);
                if (!fl_gain_applied(status)) return fl_stop(out, 4, status, t0, xh);
            }
            if (c->has_filter)
                for (i = 0; i < NS; ++i) xh[i] = xn[i];
        }
        if (fl_outside(c, x)) return fl_stop(out, 1, 0, (k + 1) * c->dt, x);
        if (c->has_filter && fl_outside(c, xh)) return fl_stop(out, 2, 0, (k + 1) * c->dt, xh);
    }
    return 0;
}
