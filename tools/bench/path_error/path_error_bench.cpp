// path_error_bench: the lazy GNSS path-tracking error per live keyframe (10 teach + 10 live fixes,
// RTK noise, one gross outlier per window), estimator/gnss/path_error.hpp against a naive
// implementation of the same algorithm that a first version might use: std::vector copies of the
// windows and inlier sets, RANSAC over every pair of the same minimal samples (one fix from each
// half of the window), and Eigen dynamic-size least squares (QR) with a dynamic inverse for the
// covariance. Both are checked to give the same answer before timing. Prints CPU time per
// evaluation, the ratio, and the heap allocations per evaluation of each.
#include <benchmark/benchmark.h>

#include <Eigen/Dense>
#include <cmath>
#include <cstdio>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "estimator/gnss/path_error.hpp"
#include "tests/estimator/gnss/synthetic_drive.hpp"
#include "tests/support/alloc_counter.hpp"

namespace {

using namespace relazy::gnss;

// --- The naive baseline
// ---------------------------------------------------------------------------
struct NaivePose {
  bool ok = false;
  double x = 0, y = 0, theta = 0;
  Eigen::MatrixXd cov;
};

NaivePose naive_fit(const GnssWindow& w, double t_key, bool reverse, const PathErrorConfig& cfg) {
  NaivePose out;
  std::vector<GnssPoint> pts;
  for (const GnssPoint& p : w.points()) {
    if (fix_quality_rank(p.fix) >= fix_quality_rank(cfg.min_fix)) pts.push_back(p);
  }
  const int n = static_cast<int>(pts.size());
  if (n < cfg.min_points) return out;
  for (int k = 1; k < n; ++k) {
    if (pts[k].t - pts[k - 1].t > cfg.max_time_gap_s) return out;
  }
  const double t0 = pts[0].t, x0 = pts[0].x, y0 = pts[0].y;
  std::vector<double> thr2(n), wgt(n);
  for (int k = 0; k < n; ++k) {
    const double s =
        std::max(std::isfinite(pts[k].sigma) ? pts[k].sigma : cfg.default_sigma_m, cfg.min_sigma_m);
    wgt[k] = 1.0 / (s * s);
    thr2[k] = cfg.inlier_sigma_multiple * cfg.inlier_sigma_multiple * s * s;
  }
  auto residual2 = [&](int k, double tc, double ax, double ay, double bx, double by) {
    const double dt = pts[k].t - t0 - tc;
    const double ex = pts[k].x - x0 - (ax + bx * dt), ey = pts[k].y - y0 - (ay + by * dt);
    return ex * ex + ey * ey;
  };
  // RANSAC over the same hypotheses (one fix from each half).
  const int half = n / 2;
  double best = 1e300, tc = 0, ax = 0, ay = 0, bx = 0, by = 0;
  for (int i = 0; i < half; ++i) {
    for (int j = half; j < n; ++j) {
      const double dt = pts[j].t - pts[i].t;
      if (!(dt > 1e-6)) continue;
      const double hbx = (pts[j].x - pts[i].x) / dt, hby = (pts[j].y - pts[i].y) / dt;
      double cost = 0;
      for (int k = 0; k < n; ++k) {
        cost += std::min(
            residual2(k, pts[i].t - t0, pts[i].x - x0, pts[i].y - y0, hbx, hby) / thr2[k], 1.0);
      }
      if (cost < best) {
        best = cost;
        tc = pts[i].t - t0;
        ax = pts[i].x - x0;
        ay = pts[i].y - y0;
        bx = hbx;
        by = hby;
      }
    }
  }
  std::vector<int> inliers;
  for (int k = 0; k < n; ++k) {
    if (residual2(k, tc, ax, ay, bx, by) <= thr2[k]) inliers.push_back(k);
  }
  Eigen::MatrixXd P;
  for (int round = 0; round < 6; ++round) {
    const int m = static_cast<int>(inliers.size());
    if (m < cfg.min_points) return out;
    // Weighted mean time, then [1, t − t̄] least squares for x and y.
    double sw = 0, st = 0;
    for (int k : inliers) {
      sw += wgt[k];
      st += wgt[k] * (pts[k].t - t0);
    }
    tc = st / sw;
    Eigen::MatrixXd A(m, 2);
    Eigen::VectorXd bxv(m), byv(m);
    for (int r = 0; r < m; ++r) {
      const int k = inliers[r];
      const double sq = std::sqrt(wgt[k]);
      A(r, 0) = sq;
      A(r, 1) = sq * (pts[k].t - t0 - tc);
      bxv(r) = sq * (pts[k].x - x0);
      byv(r) = sq * (pts[k].y - y0);
    }
    const Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(A);
    const Eigen::VectorXd sx = qr.solve(bxv), sy = qr.solve(byv);
    ax = sx(0);
    bx = sx(1);
    ay = sy(0);
    by = sy(1);
    const double chi2 = (A * sx - bxv).squaredNorm() + (A * sy - byv).squaredNorm();
    const int dof = 2 * m - 4;
    P = (A.transpose() * A).inverse() * (dof > 0 ? std::max(1.0, chi2 / dof) : 1.0);
    std::vector<int> next;
    for (int k = 0; k < n; ++k) {
      if (residual2(k, tc, ax, ay, bx, by) <= thr2[k]) next.push_back(k);
    }
    if (next == inliers) break;
    inliers = next;
  }
  const double speed = std::hypot(bx, by);
  if (speed < cfg.min_speed_mps) return out;
  const double delta = t_key - t0 - tc;
  double theta = std::atan2(by, bx) + (reverse ? M_PI : 0.0);
  theta = wrap_angle(theta);
  const Eigen::Vector2d l = cfg.T_vehicle_antenna.block<2, 1>(0, 3);
  Eigen::MatrixXd C(2, 2);
  C << std::cos(theta), -std::sin(theta), std::sin(theta), std::cos(theta);
  const Eigen::VectorXd pv = Eigen::Vector2d(x0 + ax + bx * delta, y0 + ay + by * delta) - C * l;
  // Covariance of (x, y, θ) from the parameters (ax, ay, bx, by).
  Eigen::MatrixXd Pf = Eigen::MatrixXd::Zero(4, 4);
  Pf(0, 0) = Pf(1, 1) = P(0, 0);
  Pf(2, 2) = Pf(3, 3) = P(1, 1);
  Pf(0, 2) = Pf(2, 0) = Pf(1, 3) = Pf(3, 1) = P(0, 1);
  Eigen::MatrixXd dC(2, 2);
  dC << -std::sin(theta), -std::cos(theta), std::cos(theta), -std::sin(theta);
  Eigen::MatrixXd dth(1, 2);
  dth << -by / (speed * speed), bx / (speed * speed);
  Eigen::MatrixXd J = Eigen::MatrixXd::Zero(3, 4);
  J.block(0, 0, 2, 2).setIdentity();
  J.block(0, 2, 2, 2) = delta * Eigen::MatrixXd::Identity(2, 2) - (dC * l) * dth;
  J.block(2, 2, 1, 2) = dth;
  out.cov = J * Pf * J.transpose();
  out.x = pv(0);
  out.y = pv(1);
  out.theta = theta;
  out.ok = true;
  return out;
}

struct NaiveError {
  bool ok = false;
  double x = 0, y = 0, yaw = 0;
  Eigen::MatrixXd cov;
};

NaiveError naive_path_error(const GnssWindow& teach, double t_m, const GnssWindow& live, double t_q,
                            const PathErrorConfig& cfg) {
  NaiveError e;
  const NaivePose m = naive_fit(teach, t_m, false, cfg);
  const NaivePose q = naive_fit(live, t_q, false, cfg);
  if (!m.ok || !q.ok) return e;
  Eigen::MatrixXd Cq0(2, 2);
  Cq0 << std::cos(q.theta), std::sin(q.theta), -std::sin(q.theta), std::cos(q.theta);
  const Eigen::VectorXd d = Eigen::Vector2d(m.x - q.x, m.y - q.y);
  const Eigen::VectorXd r = Cq0 * d;
  Eigen::MatrixXd dCq0(2, 2);
  dCq0 << -std::sin(q.theta), std::cos(q.theta), -std::cos(q.theta), -std::sin(q.theta);
  Eigen::MatrixXd J = Eigen::MatrixXd::Zero(3, 6);
  J.block(0, 0, 2, 2) = Cq0;
  J(2, 2) = 1.0;
  J.block(0, 3, 2, 2) = -Cq0;
  J.block(0, 5, 2, 1) = dCq0 * d;
  J(2, 5) = -1.0;
  Eigen::MatrixXd P = Eigen::MatrixXd::Zero(6, 6);
  P.block(0, 0, 3, 3) = m.cov;
  P.block(3, 3, 3, 3) = q.cov;
  e.cov = J * P * J.transpose();
  e.x = r(0);
  e.y = r(1);
  e.yaw = wrap_angle(m.theta - q.theta);
  e.ok = true;
  return e;
}

// --- The benchmark input: 10 + 10 fixes
// -----------------------------------------------------------
struct Input {
  GnssWindow teach, live;
  double t_m = 20.0, t_q = 30.0;
  PathErrorConfig cfg;
};

Input make_input() {
  Input in;
  relazy::gnss::test::Drive teach, live;
  teach.heading0 = 0.6;
  teach.t0 = in.t_m;
  live = teach;
  live.p0 += Eigen::Vector2d(0.1, -0.2);
  live.heading0 += 0.03;
  live.t0 = in.t_q;
  relazy::gnss::test::FixModel m;
  m.noise = 0.02;
  m.rate_hz = 10.0;
  std::mt19937_64 rng(1);
  auto tf = relazy::gnss::test::teach_fixes(teach, in.t_m, 0.5, m, &rng);
  auto lf = relazy::gnss::test::live_fixes(live, in.t_q, 1.0, m, &rng);
  // One gross outlier per window.
  tf[tf.size() / 2].x += 2.0;
  lf[lf.size() - 4].y -= 3.0;
  in.teach.recall_teach(tf, 0.5);
  // The last 0.95 m: 10 live fixes.
  for (const GnssPoint& p : lf) in.live.push_live(p, 0.95);
  return in;
}

const Input& input() {
  static const Input in = make_input();
  return in;
}

void BM_PathError_FixedSize(benchmark::State& state) {
  const Input& in = input();
  for (auto _ : state) {
    PathError e = compute_path_error(in.teach, in.t_m, DriveDirection::forward, in.live, in.t_q,
                                     DriveDirection::forward, in.cfg);
    benchmark::DoNotOptimize(e);
  }
}
BENCHMARK(BM_PathError_FixedSize);

void BM_PathError_NaiveDynamic(benchmark::State& state) {
  const Input& in = input();
  for (auto _ : state) {
    NaiveError e = naive_path_error(in.teach, in.t_m, in.live, in.t_q, in.cfg);
    benchmark::DoNotOptimize(e);
  }
}
BENCHMARK(BM_PathError_NaiveDynamic);

// Records each benchmark's time per iteration for the ratio printed at the end.
class RatioReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const Run& r : runs) {
      if (r.run_type == Run::RT_Iteration && r.iterations > 0) {
        // CPU time: the machine is shared, wall time includes waiting for a core. In ns.
        ns_[r.benchmark_name()] = r.GetAdjustedCPUTime();
      }
    }
    ConsoleReporter::ReportRuns(runs);
  }
  double ns(const std::string& name) const {
    const auto it = ns_.find(name);
    return it == ns_.end() ? NAN : it->second;
  }

 private:
  std::map<std::string, double> ns_;
};

template <typename F>
double allocations_per_call(F&& f) {
  f();                                      // warm-up
  const relazy::test::AllocCounter allocs;  // this thread's heap allocations
  constexpr int kCalls = 1000;
  for (int i = 0; i < kCalls; ++i) f();
  return static_cast<double>(allocs.count()) / kCalls;
}

}  // namespace

int main(int argc, char** argv) {
  const Input& in = input();
  const PathError fast = compute_path_error(in.teach, in.t_m, DriveDirection::forward, in.live,
                                            in.t_q, DriveDirection::forward, in.cfg);
  const NaiveError slow = naive_path_error(in.teach, in.t_m, in.live, in.t_q, in.cfg);
  std::printf("input: %d teach + %d live fixes (one outlier each); inliers %d + %d\n",
              in.teach.size(), in.live.size(), fast.teach.inliers, fast.live.inliers);
  if (!fast.valid() || !slow.ok || std::abs(fast.x - slow.x) > 1e-9 ||
      std::abs(fast.y - slow.y) > 1e-9 || std::abs(fast.yaw - slow.yaw) > 1e-9 ||
      (fast.cov - Eigen::Matrix3d(slow.cov)).norm() > 1e-12) {
    std::fprintf(stderr,
                 "path_error_bench: the two implementations disagree (%.9f %.9f vs %.9f %.9f)\n",
                 fast.x, fast.y, slow.x, slow.y);
    return 1;
  }
  std::printf("both implementations agree: x %.6f y %.6f yaw %.6f\n", fast.x, fast.y, fast.yaw);
  const double a_fast = allocations_per_call([&] {
    PathError e = compute_path_error(in.teach, in.t_m, DriveDirection::forward, in.live, in.t_q,
                                     DriveDirection::forward, in.cfg);
    benchmark::DoNotOptimize(e);
  });
  const double a_slow = allocations_per_call([&] {
    NaiveError e = naive_path_error(in.teach, in.t_m, in.live, in.t_q, in.cfg);
    benchmark::DoNotOptimize(e);
  });

  benchmark::Initialize(&argc, argv);
  RatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  benchmark::Shutdown();
  const double t_fast = reporter.ns("BM_PathError_FixedSize");
  const double t_slow = reporter.ns("BM_PathError_NaiveDynamic");
  std::printf(
      "path error per keyframe (CPU time): fixed-size %.2f us (%.1f allocations), naive %.2f us "
      "(%.1f "
      "allocations): %.1fx faster\n",
      t_fast * 1e-3, a_fast, t_slow * 1e-3, a_slow, t_slow / t_fast);
  return 0;
}
