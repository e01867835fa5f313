/* Two generated models with their embedded SDRE controller and SDRE Kalman
 * filter in one C program (each model carries its own private, prefixed copy
 * of the CARE solver, so nothing clashes).
 *
 *   cc -std=c99 -O2 -Wall -Wextra -pedantic -I generated/flm2 -I generated/flm2_hub \
 *      examples/two_models.c generated/flm2/flm2.c generated/flm2/flm2_sdre.c \
 *      generated/flm2_hub/flm2_hub.c generated/flm2_hub/flm2_hub_sdre.c -lm -o two_models
 *   ./two_models [duration_s]
 *
 * For each model: the paper's scenario (hub to 1.57 rad, the paper's weights,
 * kf-full filter, no noise) as a 10 kHz sampled loop: per sample
 * u = NAME_sdre_control(xhat) (u[NAME_SDRE_NU], the joint torques), the plant integrated by
 * one RK4 step with u held, the estimate advanced by NAME_kf_step (one filter CARE per sample).
 * Prints, per model: the final time, the true state and the estimate (%.17g),
 * and the CARE counters. A step status beyond INITIAL (e.g. MASS_NOT_PD, the state
 * left the model's validity region) or a failing P_f (a P_MODEL_* status) stops it.
 */
#include <stdio.h>
#include <stdlib.h>

#include "flm2.h"
#include "flm2_sdre.h"
#include "flm2_hub.h"
#include "flm2_hub_sdre.h"

/* One closed loop per model; P is the model prefix, UP its upper-case form. */
#define DEFINE_LOOP(P, UP)                                                                         \
    static int loop_##P(double duration, double dt)                                                \
    {                                                                                              \
        enum { N = P##_SDRE_NS, NU = P##_SDRE_NU };                                                \
        static P##_sdre_workspace sws;                                                             \
        static P##_kf_workspace kws;                                                               \
        const P##_sdre_config sc = P##_sdre_config_paper();                                       \
        static P##_kf_config kc;                                                                   \
        double x[N] = {0.0}, xh[N] = {0.0}, xn[N], xr[N] = {0.0}, y[N], u[NU] = {0.0};             \
        double k1[N], k2[N], k3[N], k4[N], t[N];                                                   \
        P##_step_stats ss, ks;                                                                     \
        const long steps = (long)(duration / dt + 0.5);                                            \
        long k;                                                                                    \
        int i, j, st;                                                                              \
        P##_kf_config_paper(1, &kc);                                                               \
        xr[0] = 1.57;                                                                              \
        P##_sdre_init(&sws);                                                                       \
        P##_kf_init(&kws);                                                                         \
        for (k = 0; k < steps; ++k) {                                                              \
            for (i = 0; i < kc.p; ++i) { /* y = H x (noise-free) */                               \
                y[i] = 0.0;                                                                        \
                for (j = 0; j < N; ++j) y[i] += kc.H[i * N + j] * x[j];                            \
            }                                                                                      \
            st = P##_sdre_control(&sc, xh, xr, &sws, u);                                           \
            if (st > UP##_STEP_INITIAL) {                                                          \
                printf(#P ": controller stopped: %s\n", P##_step_status_name(st));                 \
                return 1;                                                                          \
            }                                                                                      \
            st = P##_kf_step(&kc, xh, u, y, dt, &kws, xn);                                         \
            if (st > UP##_STEP_INITIAL) {                                                          \
                printf(#P ": filter stopped: %s\n", P##_step_status_name(st));                     \
                return 1;                                                                          \
            }                                                                                      \
            st = P##_f(x, u, k1); /* plant: classical RK4, torque held */                          \
            for (i = 0; i < N; ++i) t[i] = x[i] + 0.5 * dt * k1[i];                                \
            if (st == UP##_MODEL_OK) st = P##_f(t, u, k2);                                         \
            for (i = 0; i < N; ++i) t[i] = x[i] + 0.5 * dt * k2[i];                                \
            if (st == UP##_MODEL_OK) st = P##_f(t, u, k3);                                         \
            for (i = 0; i < N; ++i) t[i] = x[i] + dt * k3[i];                                      \
            if (st == UP##_MODEL_OK) st = P##_f(t, u, k4);                                         \
            if (st != UP##_MODEL_OK) {                                                             \
                printf(#P ": plant stopped: %s\n", P##_model_status_name(st));                     \
                return 1;                                                                          \
            }                                                                                      \
            for (i = 0; i < N; ++i) {                                                              \
                x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);                    \
                xh[i] = xn[i];                                                                     \
            }                                                                                      \
        }                                                                                          \
        P##_sdre_stats(&sws, &ss);                                                                 \
        P##_kf_stats(&kws, &ks);                                                                   \
        printf(#P " t %.17g\n" #P " x", steps * dt);                                               \
        for (i = 0; i < N; ++i) printf(" %.17g", x[i]);                                            \
        printf("\n" #P " xhat");                                                                   \
        for (i = 0; i < N; ++i) printf(" %.17g", xh[i]);                                           \
        printf("\n" #P " counters sdre %ld/%ld filter %ld/%ld (solves/failures)\n", ss.solves,      \
               ss.failures, ks.solves, ks.failures);                                               \
        return 0;                                                                                  \
    }

DEFINE_LOOP(flm2, FLM2)
DEFINE_LOOP(flm2_hub, FLM2_HUB)

int main(int argc, char **argv)
{
    const double duration = argc > 1 ? atof(argv[1]) : 0.5;
    const int bad = loop_flm2(duration, 1e-4) | loop_flm2_hub(duration, 1e-4);
    return bad;
}
