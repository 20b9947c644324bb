/* gravity_loop.c -- a 1 kHz gravity-compensation loop around a gravsym header.
 *
 * Build (the header comes from `gravsym export-c ROBOT -o build --prefix arm`):
 *
 *     cc -std=c99 -O2 -Wall -Wextra -Werror -pedantic -I build examples/gravity_loop.c -o gravity_loop -lm
 *
 * -lm links the C maths library (sin, cos): the header calls them, and on Linux they live
 * in libm, not in libc.
 *
 * Two modes:
 *   ./gravity_loop              reads lines of ARM_N joint positions (rad or m) on stdin and
 *                               prints ARM_N holding torques (N m or N) per line;
 *   ./gravity_loop --loop S     runs S seconds at 1 kHz (absolute deadlines, CLOCK_MONOTONIC):
 *                               read_joints() -> arm_gravity() -> write_torques(), then prints
 *                               the cycles run, the deadlines missed and the longest compute.
 * Replace read_joints() and write_torques() with your robot's encoder and drive interface.
 */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "arm_gravity.h"

/* Stand-ins for the hardware: a slow sinusoid on every joint, torques discarded. */
static void read_joints(double t, arm_real q[ARM_N])
{
    int i;
    for (i = 0; i < ARM_N; ++i) {
        q[i] = (arm_real)(0.5 * sin(0.5 * t + i));
    }
}

static void write_torques(const arm_real tau[ARM_N])
{
    (void)tau;
}

static double seconds(const struct timespec *a)
{
    return (double)a->tv_sec + 1e-9 * (double)a->tv_nsec;
}

static int run_loop(double duration)
{
    const long period_ns = 1000000L; /* 1 kHz */
    struct timespec next, now, t0, t1;
    arm_real q[ARM_N], tau[ARM_N];
    long cycles = 0, missed = 0, total = (long)(duration * 1000.0);
    double worst = 0.0, start;

    clock_gettime(CLOCK_MONOTONIC, &next);
    start = seconds(&next);
    for (cycles = 0; cycles < total; ++cycles) {
        next.tv_nsec += period_ns;
        if (next.tv_nsec >= 1000000000L) {
            next.tv_nsec -= 1000000000L;
            next.tv_sec += 1;
        }
        clock_gettime(CLOCK_MONOTONIC, &t0);
        read_joints(seconds(&t0) - start, q);
        arm_gravity(q, tau);
        write_torques(tau);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        if (seconds(&t1) - seconds(&t0) > worst) {
            worst = seconds(&t1) - seconds(&t0);
        }
        clock_gettime(CLOCK_MONOTONIC, &now);
        if (seconds(&now) > seconds(&next)) {
            ++missed;
        }
        clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, NULL);
    }
    printf("cycles %ld missed %ld worst_compute_us %.3f\n", cycles, missed, 1e6 * worst);
    return 0;
}

int main(int argc, char **argv)
{
    arm_real q[ARM_N], tau[ARM_N];
    int i;

    if (argc == 3 && strcmp(argv[1], "--loop") == 0) {
        return run_loop(atof(argv[2]));
    }
    if (argc != 1) {
        fprintf(stderr, "usage: %s [--loop SECONDS] < positions\n", argv[0]);
        return 2;
    }
    for (;;) {
        for (i = 0; i < ARM_N; ++i) {
            double v;
            if (scanf("%lf", &v) != 1) {
                return i == 0 ? 0 : 1; /* end of input, or a short line */
            }
            q[i] = (arm_real)v;
        }
        arm_gravity(q, tau);
        for (i = 0; i < ARM_N; ++i) {
            printf(i + 1 < ARM_N ? "%.17g " : "%.17g\n", (double)tau[i]);
        }
    }
}
