// Timing harness for pinocchio::computeGeneralizedGravity (bench/codegen.py builds and runs it).
//
// Usage: pin_gravity ROBOT.urdf CONFIGS.bin REFERENCE_OUT.bin SECONDS
//   CONFIGS.bin: int32 M, int32 nq, int32 N, int32 nv, then M*nq float64 Pinocchio
//                configurations, then N*nv float64 P (row-major) mapping Pinocchio's
//                generalized gravity to gravsym's independent coordinates, tau = P g
//                (the transpose of d(theta)/dq; selects and sums the mimic joints).
//   REFERENCE_OUT.bin: written, int32 M, int32 N, then M*N float64 tau = P g (double).
//   SECONDS: target duration of one timed repetition.
// Prints key=value lines: double_ns_per_call (best of 5 repetitions) and, when built with
// -DPIN_WITH_FLOAT=1, float_ns_per_call and float_max_abs_diff (float vs double Pinocchio).
#include <pinocchio/multibody.hpp>
#include <pinocchio/parsers/urdf.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

namespace {

double now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

template <typename Scalar>
struct Bench {
  using Model = pinocchio::ModelTpl<Scalar>;
  using Data = pinocchio::DataTpl<Scalar>;
  using Vec = Eigen::Matrix<Scalar, Eigen::Dynamic, 1>;

  // Runs all configurations once; g_out (M x nv) gets every result.
  static void pass(const Model &model, Data &data, const std::vector<Vec> &Q, Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic> &g_out) {
    for (std::size_t m = 0; m < Q.size(); ++m)
      g_out.col(static_cast<Eigen::Index>(m)) = pinocchio::computeGeneralizedGravity(model, data, Q[m]);
  }

  // Best-of-5 ns per call; g_out (nv x M) holds the results of the last pass.
  static double time(const Model &model, const std::vector<Vec> &Q, double target,
                     Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic> &g_out, double &checksum) {
    Data data(model);
    g_out.resize(model.nv, static_cast<Eigen::Index>(Q.size()));
    double t0 = now();
    pass(model, data, Q, g_out);
    double one = now() - t0;
    long reps = one > 0 ? static_cast<long>(std::ceil(target / one)) : 1;
    if (reps < 1) reps = 1;
    double best = 1e300;
    for (int r = 0; r < 5; ++r) {
      t0 = now();
      for (long k = 0; k < reps; ++k) {
        pass(model, data, Q, g_out);
        checksum += static_cast<double>(g_out(0, k % g_out.cols()));
      }
      best = std::min(best, now() - t0);
    }
    return 1e9 * best / (static_cast<double>(reps) * static_cast<double>(Q.size()));
  }
};

}  // namespace

int main(int argc, char **argv) {
  if (argc != 5) {
    std::cerr << "usage: " << argv[0] << " ROBOT.urdf CONFIGS.bin REFERENCE_OUT.bin SECONDS\n";
    return 2;
  }
  pinocchio::Model model;
  pinocchio::urdf::buildModel(argv[1], model);
  const double target = std::atof(argv[4]);

  std::ifstream in(argv[2], std::ios::binary);
  std::int32_t hdr[4];
  if (!in.read(reinterpret_cast<char *>(hdr), sizeof hdr)) { std::cerr << "bad header\n"; return 2; }
  const int M = hdr[0], nq = hdr[1], N = hdr[2], nv = hdr[3];
  if (nq != model.nq || nv != model.nv) {
    std::cerr << "configurations are nq=" << nq << " nv=" << nv << ", model has nq=" << model.nq << " nv=" << model.nv << "\n";
    return 2;
  }
  std::vector<Eigen::VectorXd> Q(M, Eigen::VectorXd(nq));
  for (auto &q : Q) in.read(reinterpret_cast<char *>(q.data()), sizeof(double) * nq);
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> P(N, nv);
  in.read(reinterpret_cast<char *>(P.data()), sizeof(double) * N * nv);
  if (!in) { std::cerr << "short read in " << argv[2] << "\n"; return 2; }

  double checksum = 0.0;
  Eigen::MatrixXd g;
  const double ns = Bench<double>::time(model, Q, target, g, checksum);
  std::printf("double_ns_per_call=%.3f\n", ns);

  // reference torques in gravsym's coordinates, row-major M x N
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> tau = (P * g).transpose();
  std::ofstream out(argv[3], std::ios::binary);
  const std::int32_t ohdr[2] = {M, N};
  out.write(reinterpret_cast<const char *>(ohdr), sizeof ohdr);
  out.write(reinterpret_cast<const char *>(tau.data()), sizeof(double) * M * N);
  if (!out) { std::cerr << "cannot write " << argv[3] << "\n"; return 2; }

#if PIN_WITH_FLOAT
  const pinocchio::ModelTpl<float> model_f = model.cast<float>();
  std::vector<Eigen::VectorXf> Qf;
  Qf.reserve(Q.size());
  for (const auto &q : Q) Qf.push_back(q.cast<float>());
  Eigen::MatrixXf gf;
  const double ns_f = Bench<float>::time(model_f, Qf, target, gf, checksum);
  std::printf("float_ns_per_call=%.3f\n", ns_f);
  const Eigen::MatrixXd tau_f = P * gf.cast<double>();
  std::printf("float_max_abs_diff=%.3e\n", (tau_f - tau.transpose()).cwiseAbs().maxCoeff());
#endif
  std::printf("checksum=%.6e\n", checksum);
  return 0;
}
