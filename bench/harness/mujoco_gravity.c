/* Timing harness for MuJoCo's C API gravity (bench/peers.py builds and runs it against the
 * libmujoco and headers of the mujoco wheel).
 *
 * What one call is: copy q into d->qpos, mj_kinematics (body poses), mj_comPos (centres of
 * mass, the com-based motion subspaces cdof), mj_rne(m, d, 0, tau): the recursive
 * Newton-Euler bias force with flg_acc = 0, which at zero velocity (d->qvel = 0 and d->cvel,
 * d->cdof_dot = 0 from mj_resetData, never changed) is the gravity term alone, the holding
 * torque dV/dtheta on every dof.
 *
 * Usage: mujoco_gravity MODEL.mjb|MODEL.xml CONFIGS.bin OUT.bin SECONDS
 *   MODEL.mjb    a compiled model (mj_saveModel: the very model the Python binding timed), or XML
 *   CONFIGS.bin  M x nq full qpos vectors (io_matrix.h format)
 *   OUT.bin      written: M x nv results of the last pass
 * Prints key=value lines: ns_per_call (best of 5 repetitions), nq, nv, checksum.
 */
#define _POSIX_C_SOURCE 199309L
#include "io_matrix.h"

#include <string.h>

#include <mujoco/mujoco.h>

int main(int argc, char **argv) {
    if (argc != 5) { fprintf(stderr, "usage: %s MODEL.xml CONFIGS.bin OUT.bin SECONDS\n", argv[0]); return 2; }
    char err[1000] = "";
    const size_t len = strlen(argv[1]);
    mjModel *m = len > 4 && strcmp(argv[1] + len - 4, ".mjb") == 0 ? mj_loadModel(argv[1], NULL)
                                                                   : mj_loadXML(argv[1], NULL, err, sizeof err);
    if (!m) { fprintf(stderr, "cannot load %s %s\n", argv[1], err); return 2; }
    mjData *d = mj_makeData(m);
    int32_t M, nq;
    double *q = bench_read(argv[2], &M, &nq);
    if (nq != m->nq) { fprintf(stderr, "configurations have %d columns, the model has nq=%d\n", nq, m->nq); return 2; }
    const double target = atof(argv[4]);
    const int nv = m->nv;
    double *tau = calloc((size_t)M * (size_t)nv, sizeof *tau);
    if (!tau) { fprintf(stderr, "out of memory\n"); return 2; }
    mj_resetData(m, d); /* qvel = 0 */

    double ns = 0.0, checksum = 0.0;
#define PASS                                                         \
    for (int32_t k = 0; k < M; ++k) {                                \
        mju_copy(d->qpos, q + (size_t)k * (size_t)nq, nq);           \
        mj_kinematics(m, d);                                         \
        mj_comPos(m, d);                                             \
        mj_rne(m, d, 0, tau + (size_t)k * (size_t)nv);               \
    }
    BENCH_TIME(PASS, M, tau, nv, target, ns, checksum);
    printf("ns_per_call=%.3f\n", ns);
    printf("nq=%d\nnv=%d\n", nq, nv);
    printf("checksum=%.6e\n", checksum);
    bench_write(argv[3], tau, M, nv);
    mj_deleteData(d);
    mj_deleteModel(m);
    return 0;
}
