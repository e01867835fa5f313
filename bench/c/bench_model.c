/* Time flm2_f and flm2_sdc per call in a C loop (no Python in the way).
 * Prints: "<function> <ns per call> <checksum>". */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <time.h>

#include "flm2.h"

#define NS flm2_N_STATES

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

int main(void)
{
    const long n = 2000000;
    double x[NS] = {0.3, 1.0, 0.01, 0.2, -0.003, 1.0}, xd[NS], A[NS * NS], B[NS];
    double sum = 0.0, t0;
    long k;
    t0 = now();
    for (k = 0; k < n; ++k) {
        x[1] = 1e-7 * (double)(k % 1000);
        flm2_f(x, 0.1, xd);
        sum += xd[3];
    }
    printf("flm2_f %.2f %g\n", (now() - t0) / n * 1e9, sum);
    t0 = now();
    for (k = 0; k < n; ++k) {
        x[1] = 1e-7 * (double)(k % 1000);
        flm2_sdc(x, 0.5, A, B);
        sum += A[7] + B[3];
    }
    printf("flm2_sdc %.2f %g\n", (now() - t0) / n * 1e9, sum);
    return 0;
}
