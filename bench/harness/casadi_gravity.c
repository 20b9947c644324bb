/* Timing harness for a CasADi-generated C function q -> tau (bench/peers.py builds and runs it,
 * compiled together with the generated source at -O2).
 *
 * Build-time macros: CASADI_HEADER (the generated header, as a string) and CASADI_FUN (the
 * function's name). The function has one input (the joint positions) and one output.
 *
 * Usage: casadi_gravity CONFIGS.bin OUT.bin SECONDS
 *   CONFIGS.bin  M x n_in configurations in the function's joint order (io_matrix.h format)
 *   OUT.bin      written: M x n_out outputs of the last pass
 * Prints key=value lines: ns_per_call (best of 5 repetitions, the function call alone, its
 * work arrays allocated once), n_in, n_out, checksum.
 */
#define _POSIX_C_SOURCE 199309L
#include "io_matrix.h"

#include CASADI_HEADER

#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#define FUN CASADI_FUN
#define FUN_WORK CAT(CASADI_FUN, _work)
#define FUN_NNZ_IN CAT(CASADI_FUN, _sparsity_in)
#define FUN_NNZ_OUT CAT(CASADI_FUN, _sparsity_out)

/* Nonzeros of a CasADi compressed sparsity pattern: nrow, ncol, then 1 for dense, or else
 * colind[ncol + 1] (starting with 0) and row[nnz]. */
static casadi_int nnz(const casadi_int *sp) {
    if (!sp) return 0;
    if (sp[2] == 1) return sp[0] * sp[1];
    return sp[2 + sp[1]];
}

int main(int argc, char **argv) {
    if (argc != 4) { fprintf(stderr, "usage: %s CONFIGS.bin OUT.bin SECONDS\n", argv[0]); return 2; }
    int32_t M, n;
    double *q = bench_read(argv[1], &M, &n);
    const double target = atof(argv[3]);
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    if (FUN_WORK(&sz_arg, &sz_res, &sz_iw, &sz_w)) { fprintf(stderr, "work query failed\n"); return 2; }
    const casadi_int n_in = nnz(FUN_NNZ_IN(0)), n_out = nnz(FUN_NNZ_OUT(0));
    if (n_in != n) { fprintf(stderr, "configurations have %d columns, the function takes %lld\n", n, (long long)n_in); return 2; }
    const casadi_real **arg = calloc((size_t)sz_arg + 1, sizeof *arg);
    casadi_real **res = calloc((size_t)sz_res + 1, sizeof *res);
    casadi_int *iw = calloc((size_t)sz_iw + 1, sizeof *iw);
    casadi_real *w = calloc((size_t)sz_w + 1, sizeof *w);
    double *tau = calloc((size_t)M * (size_t)n_out, sizeof *tau);
    if (!arg || !res || !iw || !w || !tau) { fprintf(stderr, "out of memory\n"); return 2; }

    double ns = 0.0, checksum = 0.0;
#define PASS                                                         \
    for (int32_t m = 0; m < M; ++m) {                                \
        arg[0] = q + (size_t)m * (size_t)n_in;                       \
        res[0] = tau + (size_t)m * (size_t)n_out;                    \
        FUN(arg, res, iw, w, 0);                                     \
    }
    BENCH_TIME(PASS, M, tau, n_out, target, ns, checksum);
    printf("ns_per_call=%.3f\n", ns);
    printf("n_in=%lld\nn_out=%lld\n", (long long)n_in, (long long)n_out);
    printf("checksum=%.6e\n", checksum);
    bench_write(argv[2], tau, M, (int32_t)n_out);
    return 0;
}
