#include "estimator/gnss/motion_window.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include "estimator/gnss/split_mix.hpp"
#include "estimator/lie/se3.hpp"
#include "estimator/solver/loss.hpp"

namespace relazy::gnss {
namespace {

constexpr int kCap = GnssWindow::kCapacity;

using detail::SplitMix64;

// Usable fixes in local coordinates (relative to the first fix, for conditioning).
struct Samples {
  int n = 0;
  double x0 = 0.0, y0 = 0.0;
  std::array<double, kCap> t{}, w{}, thr2{};
  // The odometry's variance at the point (per axis, ½ tr G Σ Gᵀ; 0 without errors): with the
  // fix's σ², what its residual may be (the inlier gate, DCS and χ², not the weights w).
  std::array<double, kCap> odo{};
  std::array<Eigen::Vector2d, kCap> f{}, a{};
  std::array<int, kCap> index{};
  std::array<std::uint8_t, kCap> in{};
};

struct Rigid {
  double theta = 0.0;
  Eigen::Vector2d p = Eigen::Vector2d::Zero();
  Eigen::Vector2d residual(const Samples& s, int k) const {
    const double c = std::cos(theta), sn = std::sin(theta);
    const Eigen::Vector2d& a = s.a[k];
    return s.f[k] - p - Eigen::Vector2d(c * a.x() - sn * a.y(), sn * a.x() + c * a.y());
  }
};

int classify(const Samples& s, const Rigid& h, std::array<std::uint8_t, kCap>& in) {
  int count = 0;
  for (int k = 0; k < s.n; ++k) {
    in[k] = h.residual(s, k).squaredNorm() <= s.thr2[k] ? 1 : 0;
    count += in[k];
  }
  return count;
}

double msac_cost(const Samples& s, const Rigid& h) {
  double cost = 0.0;
  for (int k = 0; k < s.n; ++k) cost += std::min(h.residual(s, k).squaredNorm() / s.thr2[k], 1.0);
  return cost;
}

// Weighted 2-D Procrustes (rotation + translation) of f_k ≈ p + R a_k with weights wk.
bool procrustes(const Samples& s, const std::array<double, kCap>& wk, Rigid& out) {
  double sw = 0.0;
  Eigen::Vector2d fb = Eigen::Vector2d::Zero(), ab = Eigen::Vector2d::Zero();
  for (int k = 0; k < s.n; ++k) {
    if (!(wk[k] > 0.0)) continue;
    sw += wk[k];
    fb += wk[k] * s.f[k];
    ab += wk[k] * s.a[k];
  }
  if (!(sw > 0.0)) return false;
  fb /= sw;
  ab /= sw;
  double dot = 0.0, cross = 0.0;
  for (int k = 0; k < s.n; ++k) {
    if (!(wk[k] > 0.0)) continue;
    const Eigen::Vector2d a = s.a[k] - ab, f = s.f[k] - fb;
    dot += wk[k] * (a.x() * f.x() + a.y() * f.y());
    cross += wk[k] * (a.x() * f.y() - a.y() * f.x());
  }
  if (!(std::hypot(dot, cross) > 0.0)) return false;
  out.theta = std::atan2(cross, dot);
  const double c = std::cos(out.theta), sn = std::sin(out.theta);
  out.p = fb - Eigen::Vector2d(c * ab.x() - sn * ab.y(), sn * ab.x() + c * ab.y());
  return true;
}

// A residual whitened by what it may be: the fix's σ² and the odometry's variance there.
double whitened2(const Samples& s, int k, const Eigen::Vector2d& r) {
  return r.squaredNorm() * s.w[k] / (1.0 + s.odo[k] * s.w[k]);
}

WindowFit fail(WindowFit f, PathErrorStatus why) {
  f.status = why;
  return f;
}

Eigen::Matrix2d rot2(double th) {
  const double c = std::cos(th), s = std::sin(th);
  Eigen::Matrix2d r;
  r << c, -s, s, c;
  return r;
}

}  // namespace

int predict_antenna_track(const GnssWindow& window, std::span<const PoseSample> poses,
                          const Eigen::Matrix4d& T_vehicle_antenna, double max_gap_s,
                          double max_extrapolation_s, std::span<Eigen::Vector2d> antenna_in_key,
                          std::span<AntennaOdometryError> errors) {
  const Eigen::Vector4d lever(T_vehicle_antenna(0, 3), T_vehicle_antenna(1, 3),
                              T_vehicle_antenna(2, 3), 1.0);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::size_t n = poses.size();
  int usable = 0;
  for (int i = 0; i < window.size(); ++i) {
    Eigen::Vector2d& out = antenna_in_key[static_cast<std::size_t>(i)];
    out = Eigen::Vector2d(nan, nan);
    const double t = window[i].t;
    if (n == 0 || !std::isfinite(t)) continue;
    Eigen::Matrix4d T;
    const Eigen::Matrix<double, 6, 6>* cov_lo = nullptr;
    const Eigen::Matrix<double, 6, 6>* cov_hi = nullptr;
    double alpha = 0.0;
    if (t <= poses[0].t) {
      if (poses[0].t - t > max_extrapolation_s) continue;
      T = poses[0].T_key_vehicle;
      cov_lo = cov_hi = &poses[0].cov;
    } else if (t >= poses[n - 1].t) {
      if (t - poses[n - 1].t > max_extrapolation_s) continue;
      T = poses[n - 1].T_key_vehicle;
      cov_lo = cov_hi = &poses[n - 1].cov;
    } else {
      // The samples [lo, lo+1] around t (binary search).
      std::size_t lo = 0, hi = n - 1;
      while (hi - lo > 1) {
        const std::size_t mid = (lo + hi) / 2;
        (poses[mid].t <= t ? lo : hi) = mid;
      }
      const double dt = poses[hi].t - poses[lo].t;
      if (dt > max_gap_s) continue;
      alpha = dt > 0.0 ? (t - poses[lo].t) / dt : 0.0;
      const Eigen::Matrix4d& A = poses[lo].T_key_vehicle;
      const lie::Vec6 xi = lie::se3_log(lie::se3_inverse(A) * poses[hi].T_key_vehicle);
      T = A * lie::se3_exp(alpha * xi);
      cov_lo = &poses[lo].cov;
      cov_hi = &poses[hi].cov;
    }
    const Eigen::Vector4d a = T * lever;
    out = a.head<2>();
    ++usable;
    if (!errors.empty()) {
      // δa = δρ + δφ × a: the x, y rows of [I | −[a]×].
      AntennaOdometryError& e = errors[static_cast<std::size_t>(i)];
      e.G << 1.0, 0.0, 0.0, 0.0, a.z(), -a.y(),  //
          0.0, 1.0, 0.0, -a.z(), 0.0, a.x();
      e.cov = (1.0 - alpha) * *cov_lo + alpha * *cov_hi;
    }
  }
  return usable;
}

namespace {

// The window's usable fixes (finite, at least min_fix) with their antenna positions, weights and
// inlier thresholds into s, then the checks every fit needs: enough of them, no gap between two
// longer than max_time_gap_s, t_key within reach. ok, or why not.
PathErrorStatus gather_samples(const GnssWindow& window,
                               std::span<const Eigen::Vector2d> antenna_in_key, double t_key,
                               const PathErrorConfig& cfg,
                               std::span<const AntennaOdometryError> errors, Samples& s) {
  const int min_points = std::max(cfg.min_points, 2);
  const int min_rank = fix_quality_rank(cfg.min_fix);
  int finite = 0;
  for (int i = 0; i < window.size(); ++i) {
    const GnssPoint& p = window[i];
    const Eigen::Vector2d& a = antenna_in_key[static_cast<std::size_t>(i)];
    if (!std::isfinite(p.t) || !std::isfinite(p.x) || !std::isfinite(p.y) || !a.allFinite())
      continue;
    ++finite;
    if (fix_quality_rank(p.fix) < min_rank) continue;
    if (s.n == 0) {
      s.x0 = p.x;
      s.y0 = p.y;
    }
    const double sigma = fix_sigma(p, cfg);
    s.t[s.n] = p.t;
    s.f[s.n] = Eigen::Vector2d(p.x - s.x0, p.y - s.y0);
    s.a[s.n] = a;
    s.w[s.n] = 1.0 / (sigma * sigma);
    if (!errors.empty()) {
      const AntennaOdometryError& e = errors[static_cast<std::size_t>(i)];
      s.odo[s.n] = std::max(0.0, 0.5 * (e.G * e.cov * e.G.transpose()).trace());
    }
    s.thr2[s.n] = cfg.inlier_sigma_multiple * cfg.inlier_sigma_multiple *
                  (sigma * sigma + s.odo[s.n]);
    s.index[s.n] = i;
    ++s.n;
  }
  if (s.n < min_points) {
    return finite >= min_points ? PathErrorStatus::fix_quality_below_minimum
                                : PathErrorStatus::too_few_points;
  }
  for (int k = 1; k < s.n; ++k) {
    if (s.t[k] - s.t[k - 1] > cfg.max_time_gap_s) return PathErrorStatus::time_gap_too_large;
  }
  if (!std::isfinite(t_key) || t_key < s.t[0] - cfg.max_extrapolation_s ||
      t_key > s.t[s.n - 1] + cfg.max_extrapolation_s) {
    return PathErrorStatus::time_gap_too_large;
  }
  return PathErrorStatus::ok;
}

// The odometry's error through the fit (motion_window.hpp, top): Σ_k S_k (Σ_k − Σ_nearer) S_kᵀ
// over each side of t_key, S_k the sum of A over the points at least as far from the key as k
// (s is in time order: before the key, farther is earlier; after it, later). A[k] is zero for a
// point the fit did not use. Symmetric and positive semi-definite (eigenvalues clamped: the
// interpolated Σ need not grow strictly along the track).
template <int R>
Eigen::Matrix<double, R, R> odometry_covariance(
    const Samples& s, const std::array<Eigen::Matrix<double, R, 6>, kCap>& A,
    std::span<const AntennaOdometryError> errors, double t_key) {
  using MatR = Eigen::Matrix<double, R, R>;
  using Mat6 = Eigen::Matrix<double, 6, 6>;
  MatR cov = MatR::Zero();
  auto sigma = [&](int k) -> const Mat6& {
    return errors[static_cast<std::size_t>(s.index[k])].cov;
  };
  int split = 0;  // first point after the key
  while (split < s.n && s.t[split] <= t_key) ++split;
  Eigen::Matrix<double, R, 6> S = Eigen::Matrix<double, R, 6>::Zero();
  for (int k = 0; k < split; ++k) {  // before the key: from the farthest towards it
    S += A[k];
    const Mat6 d = k + 1 < split ? Mat6(sigma(k) - sigma(k + 1)) : sigma(k);
    cov += S * d * S.transpose();
  }
  S.setZero();
  for (int k = s.n - 1; k >= split; --k) {  // after it: from the farthest back towards it
    S += A[k];
    const Mat6 d = k > split ? Mat6(sigma(k) - sigma(k - 1)) : sigma(k);
    cov += S * d * S.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<MatR> eig(0.5 * (cov + cov.transpose()));
  return eig.eigenvectors() * eig.eigenvalues().cwiseMax(0.0).asDiagonal() *
         eig.eigenvectors().transpose();
}

}  // namespace

WindowFit fit_window_odometry(const GnssWindow& window,
                              std::span<const Eigen::Vector2d> antenna_in_key, double t_key,
                              const PathErrorConfig& cfg,
                              std::span<const AntennaOdometryError> errors) {
  WindowFit f;
  f.t_key = t_key;
  const int min_points = std::max(cfg.min_points, 2);
  Samples s;
  const PathErrorStatus gathered = gather_samples(window, antenna_in_key, t_key, cfg, errors, s);
  f.points = s.n;
  if (gathered != PathErrorStatus::ok) return fail(f, gathered);
  // Heading needs the antenna to have moved: the track's extent (largest distance from its first
  // point; the track of a window is short and nearly straight, so this is its span).
  double extent = 0.0;
  for (int k = 1; k < s.n; ++k) extent = std::max(extent, (s.a[k] - s.a[0]).norm());
  if (extent < cfg.min_travel_m) return fail(f, PathErrorStatus::too_little_motion);

  // RANSAC over pairs (one fix from each half), visited in a seeded order without repetition.
  const int half = s.n / 2;
  const int pairs = half * (s.n - half);
  const int iterations = std::min(pairs, std::max(cfg.ransac_max_iterations, 1));
  const double log_fail = std::log(std::max(1.0 - cfg.ransac_confidence, 1e-12));
  SplitMix64 rng{cfg.ransac_seed};
  long long offset = 0, stride = 1;
  if (pairs > 1) {
    offset = rng.below(pairs);
    stride = 1 + rng.below(pairs - 1);
    while (std::gcd(stride, static_cast<long long>(pairs)) != 1) stride = stride % (pairs - 1) + 1;
  }
  const double min_baseline = 0.25 * cfg.min_travel_m;
  double best_cost = std::numeric_limits<double>::infinity();
  Rigid best{};
  int needed = iterations;
  for (int it = 0; it < needed; ++it) {
    const int p = static_cast<int>((offset + it * stride) % pairs);
    const int i = p / (s.n - half);
    const int j = half + p % (s.n - half);
    const Eigen::Vector2d da = s.a[j] - s.a[i], df = s.f[j] - s.f[i];
    if (!(da.norm() > min_baseline) || !(df.norm() > 0.0)) continue;
    Rigid h;
    h.theta = std::atan2(df.y(), df.x()) - std::atan2(da.y(), da.x());
    const Eigen::Matrix2d R = rot2(h.theta);
    h.p = 0.5 * (s.f[i] + s.f[j]) - R * (0.5 * (s.a[i] + s.a[j]));
    const double cost = msac_cost(s, h);
    if (cost < best_cost) {
      best_cost = cost;
      best = h;
      const double eps = static_cast<double>(classify(s, h, s.in)) / s.n;
      const double p_good = eps * eps;
      if (p_good >= 1.0 - 1e-12) {
        needed = it + 1;
      } else if (p_good > 0.0) {
        const double kk = std::ceil(log_fail / std::log(1.0 - p_good));
        needed = static_cast<int>(std::min<double>(iterations, std::max(kk, it + 1.0)));
      }
    }
  }
  if (!std::isfinite(best_cost)) return fail(f, PathErrorStatus::too_little_motion);

  // Procrustes on the consensus until the inlier set is stable.
  if (classify(s, best, s.in) < min_points) return fail(f, PathErrorStatus::all_outliers);
  std::array<double, kCap> wk{};
  auto inlier_weights = [&] {
    for (int k = 0; k < s.n; ++k) wk[k] = s.in[k] ? s.w[k] : 0.0;
  };
  inlier_weights();
  Rigid fit;
  if (!procrustes(s, wk, fit)) return fail(f, PathErrorStatus::too_little_motion);
  for (int round = 0; round < 5; ++round) {
    std::array<std::uint8_t, kCap> in2{};
    if (classify(s, fit, in2) < min_points) return fail(f, PathErrorStatus::all_outliers);
    bool same = true;
    for (int k = 0; k < s.n; ++k) same = same && in2[k] == s.in[k];
    if (same) break;
    s.in = in2;
    inlier_weights();
    if (!procrustes(s, wk, fit)) return fail(f, PathErrorStatus::too_little_motion);
  }
  // DCS over the inliers: a fix that the consensus kept but that still sits far out weighs less.
  const solver::RobustLoss dcs = solver::RobustLoss::dcs(cfg.fit_dcs_k);
  for (int round = 0; round < 5; ++round) {
    for (int k = 0; k < s.n; ++k)
      wk[k] = s.in[k] ? s.w[k] * dcs.weight(whitened2(s, k, fit.residual(s, k))) : 0.0;
    Rigid next;
    if (!procrustes(s, wk, next)) break;
    const bool converged =
        std::abs(next.theta - fit.theta) < 1e-12 && (next.p - fit.p).norm() < 1e-9;
    fit = next;
    if (converged) break;
  }
  int m = 0;
  double chi2 = 0.0;
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  const Eigen::Matrix2d R = rot2(fit.theta);
  Eigen::Matrix2d Jrot;
  Jrot << 0.0, -1.0, 1.0, 0.0;
  for (int k = 0; k < s.n; ++k) {
    if (!s.in[k]) continue;
    ++m;
    const Eigen::Vector2d r = fit.residual(s, k);
    wk[k] = s.w[k] * dcs.weight(whitened2(s, k, r));
    chi2 += wk[k] * r.squaredNorm() / (1.0 + s.odo[k] * s.w[k]);
    Eigen::Matrix<double, 2, 3> J;
    J.block<2, 2>(0, 0).setIdentity();
    J.col(2) = R * Jrot * s.a[k];
    H += wk[k] * J.transpose() * J;
  }
  f.inliers = m;
  for (int k = 0; k < s.n; ++k) f.inlier[static_cast<std::size_t>(s.index[k])] = s.in[k];
  Eigen::LDLT<Eigen::Matrix3d> ldlt(H);
  if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 0.0))
    return fail(f, PathErrorStatus::too_little_motion);
  const int dof = 2 * m - 3;
  const double scale = dof > 0 ? std::max(1.0, chi2 / dof) : 1.0;
  const Eigen::Matrix3d H_inv = ldlt.solve(Eigen::Matrix3d::Identity());
  f.cov_pose = scale * H_inv;
  if (!errors.empty()) {
    // δx̂ = −H⁻¹ Σ w_k J_kᵀ R δa_k, δa_k = G_k δ_k.
    std::array<Eigen::Matrix<double, 3, 6>, kCap> A{};
    for (int k = 0; k < s.n; ++k) {
      A[k].setZero();
      if (!s.in[k]) continue;
      Eigen::Matrix<double, 2, 3> J;
      J.block<2, 2>(0, 0).setIdentity();
      J.col(2) = R * Jrot * s.a[k];
      A[k] = wk[k] * H_inv * J.transpose() * R *
             errors[static_cast<std::size_t>(s.index[k])].G;
    }
    f.cov_odometry = odometry_covariance<3>(s, A, errors, t_key);
    f.cov_pose += f.cov_odometry;
  }
  f.x = fit.p.x() + s.x0;
  f.y = fit.p.y() + s.y0;
  f.theta = wrap_angle(fit.theta);
  f.status = PathErrorStatus::ok;
  set_window_bias(window, cfg, f);
  return f;
}

WindowFit fit_window_position(const GnssWindow& window,
                              std::span<const Eigen::Vector2d> antenna_in_key, double t_key,
                              double theta_hint, const PathErrorConfig& cfg,
                              std::span<const AntennaOdometryError> errors) {
  WindowFit f;
  f.t_key = t_key;
  f.heading_observed = false;
  const int min_points = std::max(cfg.min_points, 2);
  Samples s;
  const PathErrorStatus gathered = gather_samples(window, antenna_in_key, t_key, cfg, errors, s);
  f.points = s.n;
  if (gathered != PathErrorStatus::ok) return fail(f, gathered);
  if (!std::isfinite(theta_hint)) return fail(f, PathErrorStatus::too_little_motion);
  // Each fix's vehicle position under the hinted heading, p_k = f_k − R(θ_hint) a_k: the same
  // point for every inlier, to within the hint's error times the track's small extent.
  const Eigen::Matrix2d R = rot2(theta_hint);
  std::array<Eigen::Vector2d, kCap> p{};
  std::array<double, kCap> px{}, py{};
  for (int k = 0; k < s.n; ++k) {
    p[k] = s.f[k] - R * s.a[k];
    px[k] = p[k].x();
    py[k] = p[k].y();
  }
  // Start from the component-wise median (robust to up to half outliers), then the weighted mean
  // of the inliers until the inlier set is stable.
  const auto mid = static_cast<std::ptrdiff_t>(s.n / 2);
  std::nth_element(px.begin(), px.begin() + mid, px.begin() + s.n);
  std::nth_element(py.begin(), py.begin() + mid, py.begin() + s.n);
  Eigen::Vector2d centre(px[static_cast<std::size_t>(mid)], py[static_cast<std::size_t>(mid)]);
  int m = 0;
  for (int round = 0; round < 6; ++round) {
    bool changed = false;
    m = 0;
    for (int k = 0; k < s.n; ++k) {
      const std::uint8_t in = (p[k] - centre).squaredNorm() <= s.thr2[k] ? 1 : 0;
      changed = changed || in != s.in[k];
      s.in[k] = in;
      m += in;
    }
    if (m < min_points) return fail(f, PathErrorStatus::all_outliers);
    double sw = 0.0;
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    for (int k = 0; k < s.n; ++k) {
      if (!s.in[k]) continue;
      sw += s.w[k];
      mean += s.w[k] * p[k];
    }
    centre = mean / sw;
    if (!changed && round > 0) break;
  }
  // f̄ = p + R(θ) ā exactly, whatever θ: the measurement is the antenna's mean, ā its mean track.
  double sw = 0.0, chi2 = 0.0;
  Eigen::Vector2d fb = Eigen::Vector2d::Zero(), ab = Eigen::Vector2d::Zero();
  for (int k = 0; k < s.n; ++k) {
    if (!s.in[k]) continue;
    sw += s.w[k];
    fb += s.w[k] * s.f[k];
    ab += s.w[k] * s.a[k];
    chi2 += whitened2(s, k, p[k] - centre);
  }
  fb /= sw;
  ab /= sw;
  f.inliers = m;
  for (int k = 0; k < s.n; ++k) f.inlier[static_cast<std::size_t>(s.index[k])] = s.in[k];
  const int dof = 2 * m - 2;
  const double scale = dof > 0 ? std::max(1.0, chi2 / dof) : 1.0;
  f.cov_pose.setZero();
  f.cov_pose.topLeftCorner<2, 2>() = (scale / sw) * Eigen::Matrix2d::Identity();
  if (!errors.empty()) {
    // ā = Σ w_k a_k / Σ w: its error R δā enters as the fixes' mean's would.
    std::array<Eigen::Matrix<double, 2, 6>, kCap> A{};
    for (int k = 0; k < s.n; ++k) {
      A[k].setZero();
      if (s.in[k]) A[k] = (s.w[k] / sw) * R * errors[static_cast<std::size_t>(s.index[k])].G;
    }
    f.cov_odometry.topLeftCorner<2, 2>() = odometry_covariance<2>(s, A, errors, t_key);
    f.cov_pose += f.cov_odometry;
  }
  f.x = fb.x() + s.x0;
  f.y = fb.y() + s.y0;
  f.antenna_key = ab;
  f.theta = wrap_angle(theta_hint);
  f.status = PathErrorStatus::ok;
  set_window_bias(window, cfg, f);
  return f;
}

}  // namespace relazy::gnss
