/* Open-loop simulation of a generated flmgen model from plain C.
 *
 * This is how another project imports the dynamics: include the generated
 * header, compile and link the generated source, call the functions.
 *
 *   cc -std=c99 -O2 -I generated/flm2 examples/open_loop.c generated/flm2/flm2.c -lm -o open_loop
 *   ./open_loop [duration_s] [step_s]
 *
 * A torque pulse of 0.05 N m for 0.1 s is applied at the hub (u[0], the model's only input,
 * flm2_N_INPUTS = 1), then the arm coasts; classical RK4 with a fixed step. It prints one line every 0.05 s:
 * t, theta (rad), tip deflection (m), energy (J), and finally the whole state.
 * flm2_f returns a status (FLM2_MODEL_*, see flm2.h): a state where the mass matrix
 * is not positive definite (outside the model's validity region) stops the run (exit 1).
 */
#include <stdio.h>
#include <stdlib.h>

#include "flm2.h"

#define NS flm2_N_STATES
#define NU flm2_N_INPUTS
#define NL flm2_N_LINKS

/* the joint torques at time t: a pulse on the hub */
static const double *torque(double t, double u[NU])
{
    u[0] = t < 0.1 ? 0.05 : 0.0;
    return u;
}

/* One RK4 step; returns FLM2_MODEL_OK or the first failing status of flm2_f (x unchanged then). */
static int rk4_step(double t, double h, double x[NS])
{
    double k1[NS], k2[NS], k3[NS], k4[NS], tmp[NS], u[NU];
    int i, st;
    if ((st = flm2_f(x, torque(t, u), k1)) != FLM2_MODEL_OK) return st;
    for (i = 0; i < NS; ++i) tmp[i] = x[i] + 0.5 * h * k1[i];
    if ((st = flm2_f(tmp, torque(t + 0.5 * h, u), k2)) != FLM2_MODEL_OK) return st;
    for (i = 0; i < NS; ++i) tmp[i] = x[i] + 0.5 * h * k2[i];
    if ((st = flm2_f(tmp, torque(t + 0.5 * h, u), k3)) != FLM2_MODEL_OK) return st;
    for (i = 0; i < NS; ++i) tmp[i] = x[i] + h * k3[i];
    if ((st = flm2_f(tmp, torque(t + h, u), k4)) != FLM2_MODEL_OK) return st;
    for (i = 0; i < NS; ++i) x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    return FLM2_MODEL_OK;
}

int main(int argc, char **argv)
{
    double duration = argc > 1 ? atof(argv[1]) : 0.5;
    double h = argc > 2 ? atof(argv[2]) : 1e-4;
    long steps = (long)(duration / h + 0.5), every = (long)(0.05 / h + 0.5), k;
    double x[NS] = {0.0}, tip[NL];
    int i;
    for (k = 0; k < steps; ++k) {
        const int st = rk4_step(k * h, h, x);
        if (st != FLM2_MODEL_OK) {
            printf("stopped at t = %.6f: flm2_f returned %s\n", k * h, flm2_model_status_name(st));
            return 1;
        }
        if ((k + 1) % every == 0) {
            flm2_tip_deflection(x, tip);
            printf("%.6f %.17g %.17g %.17g\n", (k + 1) * h, x[0], tip[0], flm2_energy(x));
        }
    }
    printf("state");
    for (i = 0; i < NS; ++i) printf(" %.17g", x[i]);
    printf("\n");
    return 0;
}
