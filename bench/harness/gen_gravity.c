/* Timing harness for a gravsym-generated C header (bench/codegen.py builds and runs it).
 *
 * Build-time macros (all required):
 *   GEN_HEADER  the header to include, as a string:      -DGEN_HEADER='"/path/ur5_gravity.h"'
 *   GEN_PREFIX  the function prefix:                     -DGEN_PREFIX=ur5
 *   GEN_UPPER   the prefix upper-cased (for the macros): -DGEN_UPPER=UR5
 *   GEN_REAL    the header's scalar type:                -DGEN_REAL=double | float
 *
 * Usage: gen_gravity CONFIGS.bin REFERENCE.bin|- SECONDS
 *   CONFIGS.bin    int32 M, int32 N, then M*N float64 configurations (row-major)
 *   REFERENCE.bin  int32 M, int32 N, then M*N float64 reference torques, or "-" for none
 *   SECONDS        target duration of one timed repetition
 * Prints key=value lines: ns_per_call (best of 5 repetitions), calls, max_abs_diff,
 * max_rel_diff (max abs diff / max |reference|), checksum.
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include GEN_HEADER

#define GEN_CAT_(a, b) a##b
#define GEN_CAT(a, b) GEN_CAT_(a, b)
#define GEN_GRAVITY GEN_CAT(GEN_PREFIX, _gravity)
#define GEN_N GEN_CAT(GEN_UPPER, _N)

typedef GEN_REAL real_t;

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static double *read_matrix(const char *path, int32_t *rows, int32_t *cols) {
    FILE *f = fopen(path, "rb");
    if (!f) { fprintf(stderr, "cannot open %s\n", path); exit(2); }
    int32_t hdr[2];
    if (fread(hdr, sizeof hdr, 1, f) != 1) { fprintf(stderr, "bad header in %s\n", path); exit(2); }
    size_t n = (size_t)hdr[0] * (size_t)hdr[1];
    double *data = malloc(n * sizeof *data);
    if (!data || fread(data, sizeof *data, n, f) != n) { fprintf(stderr, "short read in %s\n", path); exit(2); }
    fclose(f);
    *rows = hdr[0]; *cols = hdr[1];
    return data;
}

/* One pass over all configurations; the torques go to tau (M*N). */
static void pass(const real_t *q, real_t *tau, int32_t M) {
    for (int32_t m = 0; m < M; ++m)
        GEN_GRAVITY(q + (size_t)m * GEN_N, tau + (size_t)m * GEN_N);
}

int main(int argc, char **argv) {
    if (argc != 4) { fprintf(stderr, "usage: %s CONFIGS.bin REFERENCE.bin|- SECONDS\n", argv[0]); return 2; }
    int32_t M, N;
    double *q64 = read_matrix(argv[1], &M, &N);
    if (N != GEN_N) { fprintf(stderr, "configurations have %d columns, header has N=%d\n", N, GEN_N); return 2; }
    double target = atof(argv[3]);

    real_t *q = malloc((size_t)M * N * sizeof *q), *tau = malloc((size_t)M * N * sizeof *tau);
    for (size_t i = 0; i < (size_t)M * N; ++i) q[i] = (real_t)q64[i];

    /* calibrate: passes per repetition so that one repetition takes about `target` seconds */
    double t0 = now();
    pass(q, tau, M);
    double one = now() - t0;
    long reps = one > 0 ? (long)ceil(target / one) : 1;
    if (reps < 1) reps = 1;

    double best = 1e300, checksum = 0.0;
    for (int r = 0; r < 5; ++r) {
        t0 = now();
        for (long k = 0; k < reps; ++k) {
            pass(q, tau, M);
            checksum += (double)tau[(size_t)(k % M) * N];  /* keeps every pass observable */
        }
        double dt = now() - t0;
        if (dt < best) best = dt;
    }
    printf("ns_per_call=%.3f\n", 1e9 * best / ((double)reps * M));
    printf("calls=%ld\n", reps * (long)M);
    printf("checksum=%.6e\n", checksum);

    if (strcmp(argv[2], "-") != 0) {
        int32_t Mr, Nr;
        double *ref = read_matrix(argv[2], &Mr, &Nr);
        if (Mr != M || Nr != N) { fprintf(stderr, "reference is %dx%d, expected %dx%d\n", Mr, Nr, M, N); return 2; }
        double dmax = 0.0, rmax = 0.0;
        for (size_t i = 0; i < (size_t)M * N; ++i) {
            double d = fabs((double)tau[i] - ref[i]);
            if (d > dmax || isnan(d)) dmax = isnan(d) ? INFINITY : d;
            if (fabs(ref[i]) > rmax) rmax = fabs(ref[i]);
        }
        printf("max_abs_diff=%.3e\n", dmax);
        printf("max_rel_diff=%.3e\n", rmax > 0 ? dmax / rmax : dmax);
        free(ref);
    }
    free(q64); free(q); free(tau);
    return 0;
}
