// The like-for-like Ceres Solver job for `armcal calibrate`: the same standard-DH model (joint angle
// θ₀ + g·q, Hayati β where armcal adds it, world_from_base and a tool point), the same free parameters
// (armcal's identifiability, exported by `ceres_problem export`), the same training CSV and whitening
// (L with LᵀL = weight·Σ⁻¹ per measurement, from its covariance columns or σ = sigma_m), autodiff cost
// functions, Levenberg–Marquardt with DENSE_NORMAL_CHOLESKY, then the same robust rounds as armcal
// (Huber, threshold 3σ with σ = median whitened residual norm / 1.538172, three rounds after the
// plain least-squares solve) and the covariance of the free parameters (ceres::Covariance with
// DENSE_SVD, scaled by σ²). One thread, as armcal.
//
// Build: g++ -O3 -DNFREE=<free parameters> -I/usr/include/eigen3 calib.cc -lceres -lglog -lgflags
// Run:   ceres_calib <problem.txt> <train.csv> <result.txt>

#include <ceres/ceres.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#ifndef NFREE
#error "compile with -DNFREE=<number of free parameters>"
#endif

namespace {

struct Row {
  int a, d, alpha, theta, beta, gain;  // parameter indices; beta, gain −1 if absent
};

struct Chain {
  std::vector<std::string> names;
  std::vector<double> values;
  int base[6];  // x y z roll pitch yaw
  std::vector<Row> rows;
  int tool[3];
  std::vector<int> free;
  std::vector<int> free_pos;  // per parameter: position in `free`, or −1
  double sigma_m = 1e-3, k_sigmas = 3.0, median_chi3 = 1.538172;
  int rounds = 3, max_iterations = 100;
  double ftol = 1e-9, xtol = 1e-9, gtol = 1e-12;
};

Chain read_problem(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open");
  Chain c;
  std::string key;
  int version = 0;
  in >> key >> version;
  if (key != "armcal-ceres-problem" || version != 1) throw std::runtime_error(path + ": not a problem file");
  while (in >> key) {
    if (key == "params") {
      int n;
      in >> n;
      c.names.resize(n);
      c.values.resize(n);
      for (int i = 0; i < n; ++i) in >> c.names[i] >> c.values[i];
    } else if (key == "base") {
      for (int& b : c.base) in >> b;
    } else if (key == "rows") {
      int n;
      in >> n;
      for (int i = 0; i < n; ++i) {
        std::string dh;
        Row r;
        in >> dh >> r.a >> r.d >> r.alpha >> r.theta >> r.beta >> r.gain;
        c.rows.push_back(r);
      }
    } else if (key == "tool") {
      for (int& t : c.tool) in >> t;
    } else if (key == "free") {
      int n;
      in >> n;
      c.free.resize(n);
      for (int& f : c.free) in >> f;
    } else if (key == "sigma_m") {
      in >> c.sigma_m;
    } else if (key == "huber_k_sigmas") {
      in >> c.k_sigmas;
    } else if (key == "robust_rounds") {
      in >> c.rounds;
    } else if (key == "median_chi3") {
      in >> c.median_chi3;
    } else if (key == "max_iterations") {
      in >> c.max_iterations;
    } else if (key == "ftol") {
      in >> c.ftol;
    } else if (key == "xtol") {
      in >> c.xtol;
    } else if (key == "gtol") {
      in >> c.gtol;
    } else {
      throw std::runtime_error(path + ": unknown key " + key);
    }
  }
  if (static_cast<int>(c.free.size()) != NFREE) throw std::runtime_error("NFREE does not match the problem's free count");
  c.free_pos.assign(c.values.size(), -1);
  for (size_t k = 0; k < c.free.size(); ++k) c.free_pos[c.free[k]] = static_cast<int>(k);
  return c;
}

struct Measurement {
  std::vector<double> q;
  double m[3];
  double L[9];  // row-major, upper triangular: whitened residual L·(p − m)
};

std::vector<Measurement> read_csv(const std::string& path, const Chain& c) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open");
  std::string line;
  std::getline(in, line);
  std::vector<std::string> head;
  {
    std::stringstream ss(line);
    std::string h;
    while (std::getline(ss, h, ',')) head.push_back(h);
  }
  auto col = [&](const std::string& name) {
    auto it = std::find(head.begin(), head.end(), name);
    return it == head.end() ? -1 : static_cast<int>(it - head.begin());
  };
  int n_joints = 0;
  for (const Row& r : c.rows) n_joints += r.gain >= 0;
  std::vector<int> qcol;
  for (int j = 0; j < n_joints; ++j) qcol.push_back(col("q" + std::to_string(j + 1)));
  const int xyz[3] = {col("x"), col("y"), col("z")};
  const int wcol = col("weight");
  const int cov[6] = {col("cov_xx"), col("cov_xy"), col("cov_xz"), col("cov_yy"), col("cov_yz"), col("cov_zz")};
  std::vector<Measurement> out;
  std::vector<double> v;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    v.clear();
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) v.push_back(std::strtod(cell.c_str(), nullptr));
    Measurement m;
    for (int qc : qcol) m.q.push_back(v.at(qc));
    for (int k = 0; k < 3; ++k) m.m[k] = v.at(xyz[k]);
    const double w = wcol >= 0 ? v.at(wcol) : 1.0;
    Eigen::Matrix3d info;
    if (cov[0] >= 0) {
      Eigen::Matrix3d s;
      s << v.at(cov[0]), v.at(cov[1]), v.at(cov[2]), v.at(cov[1]), v.at(cov[3]), v.at(cov[4]), v.at(cov[2]),
          v.at(cov[4]), v.at(cov[5]);
      info = s.inverse() * w;
    } else {
      info = Eigen::Matrix3d::Identity() * (w / (c.sigma_m * c.sigma_m));
    }
    const Eigen::Matrix3d L = Eigen::LLT<Eigen::Matrix3d>(info).matrixL().transpose();
    for (int r = 0; r < 3; ++r)
      for (int k = 0; k < 3; ++k) m.L[3 * r + k] = L(r, k);
    out.push_back(m);
  }
  return out;
}

// Tool point in the world: world_from_base = Tx Ty Tz Rz(yaw) Ry(pitch) Rx(roll), then per row
// Tz(d)·Rz(θ₀ + g·q)·Tx(a)·Rx(α)[·Ry(β)], then the tool point Tx Ty Tz.
template <typename T>
void tool_position(const Chain& c, const T* x, const std::vector<double>& q, T p[3]) {
  auto val = [&](int i) -> T {
    const int f = c.free_pos[i];
    return f >= 0 ? x[f] : T(c.values[i]);
  };
  // A fixed parameter of exactly zero is the identity motion: skipped, as armcal skips it.
  auto zero = [&](int i) { return c.free_pos[i] < 0 && c.values[i] == 0.0; };
  T R[3][3];  // R[column][row]: the frame's axes in the world
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) R[i][j] = T(i == j ? 1.0 : 0.0);
  T o[3] = {T(0.0), T(0.0), T(0.0)};
  auto trans = [&](int axis, const T& v) {
    for (int r = 0; r < 3; ++r) o[r] += R[axis][r] * v;
  };
  auto rot = [&](int axis, const T& v) {
    const int i = axis == 0 ? 1 : (axis == 1 ? 2 : 0);
    const int j = axis == 0 ? 2 : (axis == 1 ? 0 : 1);
    using std::cos;
    using std::sin;
    const T cs = cos(v), sn = sin(v);
    for (int r = 0; r < 3; ++r) {
      const T ci = R[i][r], cj = R[j][r];
      R[i][r] = ci * cs + cj * sn;
      R[j][r] = cj * cs - ci * sn;
    }
  };
  auto tr = [&](int axis, int param) {
    if (!zero(param)) trans(axis, val(param));
  };
  auto rt = [&](int axis, int param) {
    if (!zero(param)) rot(axis, val(param));
  };
  tr(0, c.base[0]);
  tr(1, c.base[1]);
  tr(2, c.base[2]);
  rt(2, c.base[5]);
  rt(1, c.base[4]);
  rt(0, c.base[3]);
  size_t joint = 0;
  for (const Row& row : c.rows) {
    tr(2, row.d);
    if (row.gain >= 0) {
      rot(2, val(row.theta) + val(row.gain) * q[joint++]);
    } else {
      rt(2, row.theta);
    }
    tr(0, row.a);
    rt(0, row.alpha);
    if (row.beta >= 0) rt(1, row.beta);
  }
  for (int k = 0; k < 3; ++k) tr(k, c.tool[k]);
  for (int k = 0; k < 3; ++k) p[k] = o[k];
}

struct PositionCost {
  const Chain* chain;
  const Measurement* m;
  template <typename T>
  bool operator()(const T* x, T* r) const {
    T p[3];
    tool_position(*chain, x, m->q, p);
    const T e[3] = {p[0] - m->m[0], p[1] - m->m[1], p[2] - m->m[2]};
    for (int t = 0; t < 3; ++t) r[t] = m->L[3 * t] * e[0] + m->L[3 * t + 1] * e[1] + m->L[3 * t + 2] * e[2];
    return true;
  }
};

// σ of the whitened residuals from their median norm (armcal's robust scale).
double robust_sigma(const Chain& c, const std::vector<double>& x, const std::vector<Measurement>& data) {
  std::vector<double> norms;
  norms.reserve(data.size());
  for (const Measurement& m : data) {
    double r[3];
    PositionCost{&c, &m}(x.data(), r);
    norms.push_back(std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]));
  }
  std::sort(norms.begin(), norms.end());
  const double pos = 0.5 * static_cast<double>(norms.size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(pos)), hi = static_cast<size_t>(std::ceil(pos));
  const double t = pos - static_cast<double>(lo);
  const double median = norms[lo] * (1.0 - t) + norms[hi] * t;
  return std::max(median / c.median_chi3, 1e-12);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: %s <problem.txt> <train.csv> <result.txt>\n", argv[0]);
    return 2;
  }
  try {
    const Chain chain = read_problem(argv[1]);
    const std::vector<Measurement> data = read_csv(argv[2], chain);
    std::vector<double> x(NFREE);
    for (int k = 0; k < NFREE; ++k) x[k] = chain.values[chain.free[k]];

    ceres::Problem::Options popts;
    popts.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    ceres::Problem problem(popts);
    ceres::LossFunctionWrapper loss(nullptr, ceres::TAKE_OWNERSHIP);
    for (const Measurement& m : data) {
      problem.AddResidualBlock(
          new ceres::AutoDiffCostFunction<PositionCost, 3, NFREE>(new PositionCost{&chain, &m}), &loss, x.data());
    }
    ceres::Solver::Options opts;
    opts.minimizer_type = ceres::TRUST_REGION;
    opts.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
    opts.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
    opts.max_num_iterations = chain.max_iterations;
    opts.function_tolerance = chain.ftol;
    opts.parameter_tolerance = chain.xtol;
    opts.gradient_tolerance = chain.gtol;
    opts.num_threads = 1;
    opts.logging_type = ceres::SILENT;
    std::ostringstream log;
    int iterations = 0;
    ceres::Solver::Summary summary;
    ceres::Solve(opts, &problem, &summary);
    iterations += static_cast<int>(summary.iterations.size()) - 1;
    log << "round 0 squared: " << summary.iterations.size() - 1 << " iterations, "
        << ceres::TerminationTypeToString(summary.termination_type) << ", cost " << summary.final_cost << "\n";
    for (int round = 1; round <= chain.rounds; ++round) {
      const double k = chain.k_sigmas * robust_sigma(chain, x, data);
      loss.Reset(new ceres::HuberLoss(k), ceres::TAKE_OWNERSHIP);
      ceres::Solve(opts, &problem, &summary);
      iterations += static_cast<int>(summary.iterations.size()) - 1;
      log << "round " << round << " huber k=" << k << ": " << summary.iterations.size() - 1 << " iterations, "
          << ceres::TerminationTypeToString(summary.termination_type) << ", cost " << summary.final_cost << "\n";
    }
    const double sigma = robust_sigma(chain, x, data);
    ceres::Covariance::Options copts;
    copts.num_threads = 1;
    copts.algorithm_type = ceres::DENSE_SVD;  // faster here than the default SPARSE_QR (28 vs 33 ms)
    ceres::Covariance covariance(copts);
    const std::vector<std::pair<const double*, const double*>> blocks = {{x.data(), x.data()}};
    if (!covariance.Compute(blocks, &problem)) throw std::runtime_error("covariance: singular");
    std::vector<double> cov(NFREE * NFREE);
    covariance.GetCovarianceBlock(x.data(), x.data(), cov.data());

    std::ofstream out(argv[3]);
    out.precision(17);
    out << log.str();
    out << "iterations " << iterations << "\nsigma_whitened " << sigma << "\n";
    std::vector<double> full = chain.values;
    for (int k = 0; k < NFREE; ++k) full[chain.free[k]] = x[k];
    for (size_t i = 0; i < full.size(); ++i) out << "param " << chain.names[i] << " " << full[i] << "\n";
    for (int k = 0; k < NFREE; ++k)
      out << "std " << chain.names[chain.free[k]] << " " << std::sqrt(cov[k * NFREE + k]) * sigma << "\n";
    std::printf("ceres: %zu measurements, %d free parameters, %d iterations over %d rounds, final cost %.6g\n",
                data.size(), NFREE, iterations, chain.rounds + 1, summary.final_cost);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "ceres_calib: %s\n", e.what());
    return 1;
  }
  return 0;
}
