/* The embedded SDRE step as a microcontroller firmware would call it (generated/flm2).
 *
 * Everything is static and caller-owned: the generated C allocates nothing, keeps no mutable
 * globals and needs only <math.h>; the CARE solver is a private copy included by flm2_sdre.c.
 * controller_step() is what a timer interrupt at the control rate (10 kHz for the paper's weights)
 * would run: one CARE at the measured (or estimated) state, one torque out. main() stands in for
 * the firmware: it runs one step from rest towards 1.57 rad and prints the torque and the sizes.
 *
 *   cc -std=c99 -O2 -I generated/flm2 examples/embedded_step.c generated/flm2/flm2.c \
 *      generated/flm2/flm2_sdre.c -lm -o embedded_step
 */
#include <stdio.h>

#include "flm2.h"
#include "flm2_sdre.h"

static flm2_sdre_workspace ws;          /* the solver's workspace and the held gain */
static flm2_sdre_config cfg;            /* weights, SDC blend, fallback */

static void controller_init(void)
{
    cfg = flm2_sdre_config_paper();     /* Section 6.1's weights, the hold fallback */
    flm2_sdre_init(&ws);
}

/* One control step: the hub torque (N m) for the state x and the reference x_ref (flm2_N_STATES each);
 * *status receives the FLM2_STEP_* code (HELD and INITIAL still give a valid torque). */
static double controller_step(const double x[flm2_N_STATES], const double x_ref[flm2_N_STATES], int *status)
{
    double u[flm2_N_INPUTS];
    *status = flm2_sdre_control(&cfg, x, x_ref, &ws, u);
    if (*status > FLM2_STEP_INITIAL) return 0.0;   /* no gain: the safe output */
    return u[0];
}

int main(void)
{
    double x[flm2_N_STATES] = {0.0}, x_ref[flm2_N_STATES] = {1.57};
    int status;
    double u;
    controller_init();
    u = controller_step(x, x_ref, &status);
    printf("u %.17g\nstatus %s\nalpha %.17g\n", u, flm2_step_status_name(status), cfg.alpha);
    printf("bytes: config %lu, workspace %lu\n", flm2_sdre_sizes(0), flm2_sdre_sizes(1));
    return 0;
}
