#include "estimator/gnss/path_error.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <numeric>

#include "estimator/gnss/split_mix.hpp"

namespace relazy::gnss {
namespace {

constexpr int kCap = GnssWindow::kCapacity;

using detail::SplitMix64;

// The usable fixes of a window in local coordinates (relative to the first one, for conditioning).
struct Samples {
  int n = 0;
  double t0 = 0.0, x0 = 0.0, y0 = 0.0;
  std::array<double, kCap> t{}, x{}, y{}, w{}, thr2{};
  std::array<int, kCap> index{};  // position in the window
  std::array<std::uint8_t, kCap> in{};
};

// A constant-velocity model: p(t) = (ax, ay) + (bx, by) (t − tc).
struct Line {
  double tc, ax, ay, bx, by;
  double r2(const Samples& s, int k) const {
    const double dt = s.t[k] - tc;
    const double ex = s.x[k] - (ax + bx * dt);
    const double ey = s.y[k] - (ay + by * dt);
    return ex * ex + ey * ey;
  }
};

// Marks the inliers of `line`; returns their number.
int classify(const Samples& s, const Line& line, std::array<std::uint8_t, kCap>& in) {
  int count = 0;
  for (int k = 0; k < s.n; ++k) {
    in[k] = line.r2(s, k) <= s.thr2[k] ? 1 : 0;
    count += in[k];
  }
  return count;
}

// MSAC cost of a hypothesis: truncated normalised squared residuals (lower is better).
double msac_cost(const Samples& s, const Line& line) {
  double cost = 0.0;
  for (int k = 0; k < s.n; ++k) cost += std::min(line.r2(s, k) / s.thr2[k], 1.0);
  return cost;
}

struct LeastSquares {
  bool ok = false;
  Line line{};
  double sum_w = 0.0, stt = 0.0, chi2 = 0.0;
  int m = 0;
};

// σ-weighted least squares of eqs. (3)-(4) on the marked samples.
LeastSquares fit_inliers(const Samples& s, const std::array<std::uint8_t, kCap>& in) {
  LeastSquares ls;
  double sw = 0.0, st = 0.0, sx = 0.0, sy = 0.0;
  for (int k = 0; k < s.n; ++k) {
    if (!in[k]) continue;
    sw += s.w[k];
    st += s.w[k] * s.t[k];
    sx += s.w[k] * s.x[k];
    sy += s.w[k] * s.y[k];
    ++ls.m;
  }
  if (ls.m < 2 || !(sw > 0.0)) return ls;
  const double tb = st / sw, xb = sx / sw, yb = sy / sw;
  double stt = 0.0, stx = 0.0, sty = 0.0;
  for (int k = 0; k < s.n; ++k) {
    if (!in[k]) continue;
    const double dt = s.t[k] - tb;
    stt += s.w[k] * dt * dt;
    stx += s.w[k] * dt * (s.x[k] - xb);
    sty += s.w[k] * dt * (s.y[k] - yb);
  }
  if (!(stt > 0.0)) return ls;
  ls.line = Line{tb, xb, yb, stx / stt, sty / stt};
  ls.sum_w = sw;
  ls.stt = stt;
  for (int k = 0; k < s.n; ++k) {
    if (in[k]) ls.chi2 += s.w[k] * ls.line.r2(s, k);
  }
  ls.ok = true;
  return ls;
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

const char* to_string(PathErrorStatus s) {
  switch (s) {
    case PathErrorStatus::ok:
      return "ok";
    case PathErrorStatus::too_few_points:
      return "too_few_points";
    case PathErrorStatus::too_little_motion:
      return "too_little_motion";
    case PathErrorStatus::all_outliers:
      return "all_outliers";
    case PathErrorStatus::fix_quality_below_minimum:
      return "fix_quality_below_minimum";
    case PathErrorStatus::time_gap_too_large:
      return "time_gap_too_large";
  }
  return "unknown";
}

const char* to_string(WindowSide s) {
  switch (s) {
    case WindowSide::none:
      return "none";
    case WindowSide::teach:
      return "teach";
    case WindowSide::live:
      return "live";
  }
  return "none";
}

double wrap_angle(double a) {
  constexpr double kPi = std::numbers::pi;
  a = std::remainder(a, 2.0 * kPi);  // [−π, π]
  if (a <= -kPi) a += 2.0 * kPi;
  return a;
}

WindowFit fit_window(const GnssWindow& window, double t_key, DriveDirection direction,
                     const PathErrorConfig& cfg) {
  WindowFit f;
  f.t_key = t_key;
  const int min_points = std::max(cfg.min_points, 2);

  // Usable fixes: finite, and of at least the configured quality.
  Samples s;
  const int min_rank = fix_quality_rank(cfg.min_fix);
  int finite = 0;
  double s_min = std::numeric_limits<double>::infinity(), s_max = -s_min;
  for (int i = 0; i < window.size(); ++i) {
    const GnssPoint& p = window[i];
    if (!std::isfinite(p.t) || !std::isfinite(p.x) || !std::isfinite(p.y)) continue;
    ++finite;
    if (fix_quality_rank(p.fix) < min_rank) continue;
    if (s.n == 0) {
      s.t0 = p.t;
      s.x0 = p.x;
      s.y0 = p.y;
    }
    const double sigma = fix_sigma(p, cfg);
    s.t[s.n] = p.t - s.t0;
    s.x[s.n] = p.x - s.x0;
    s.y[s.n] = p.y - s.y0;
    s.w[s.n] = 1.0 / (sigma * sigma);
    const double thr = cfg.inlier_sigma_multiple * sigma;
    s.thr2[s.n] = thr * thr;
    s.index[s.n] = i;
    s_min = std::min(s_min, p.s);
    s_max = std::max(s_max, p.s);
    ++s.n;
  }
  f.points = s.n;
  if (s.n < min_points) {
    return fail(f, finite >= min_points ? PathErrorStatus::fix_quality_below_minimum
                                        : PathErrorStatus::too_few_points);
  }

  // The window is in time order: gaps between consecutive fixes, and how far t_key lies outside.
  for (int k = 1; k < s.n; ++k) {
    if (s.t[k] - s.t[k - 1] > cfg.max_time_gap_s)
      return fail(f, PathErrorStatus::time_gap_too_large);
  }
  const double tk = t_key - s.t0;
  if (!std::isfinite(tk) || tk < s.t[0] - cfg.max_extrapolation_s ||
      tk > s.t[s.n - 1] + cfg.max_extrapolation_s) {
    return fail(f, PathErrorStatus::time_gap_too_large);
  }
  if (s_max - s_min < cfg.min_travel_m) return fail(f, PathErrorStatus::too_little_motion);

  // RANSAC. Minimal sample: one fix from each half of the window, so that the two are well apart
  // in time and the hypothesis' velocity is well conditioned. The pairs are visited in a seeded
  // pseudo-random order without repetition, p_k = (offset + k stride) mod pairs with
  // gcd(stride, pairs) = 1, and the search stops once the best consensus so far makes an
  // all-inlier sample likely enough (standard adaptive RANSAC), or all pairs were tried.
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
  double best_cost = std::numeric_limits<double>::infinity();
  Line best{};
  int needed = iterations;
  for (int it = 0; it < needed; ++it) {
    const int p = static_cast<int>((offset + it * stride) % pairs);
    const int i = p / (s.n - half);
    const int j = half + p % (s.n - half);
    const double dt = s.t[j] - s.t[i];
    if (!(dt > 1e-6)) continue;
    const Line h{s.t[i], s.x[i], s.y[i], (s.x[j] - s.x[i]) / dt, (s.y[j] - s.y[i]) / dt};
    const double cost = msac_cost(s, h);
    if (cost < best_cost) {
      best_cost = cost;
      best = h;
      const double eps = static_cast<double>(classify(s, h, s.in)) / s.n;
      const double p_good = eps * eps;  // both fixes of a sample are inliers
      if (p_good >= 1.0 - 1e-12) {
        needed = it + 1;
      } else if (p_good > 0.0) {
        const double k = std::ceil(log_fail / std::log(1.0 - p_good));
        needed = static_cast<int>(std::min<double>(iterations, std::max(k, it + 1.0)));
      }
    }
  }
  if (!std::isfinite(best_cost)) return fail(f, PathErrorStatus::too_little_motion);

  // Least squares on the consensus, re-classified against the fitted line until stable.
  if (classify(s, best, s.in) < min_points) return fail(f, PathErrorStatus::all_outliers);
  LeastSquares ls = fit_inliers(s, s.in);
  for (int round = 0; round < 5; ++round) {
    if (!ls.ok) return fail(f, PathErrorStatus::too_little_motion);
    std::array<std::uint8_t, kCap> in2{};
    if (classify(s, ls.line, in2) < min_points) return fail(f, PathErrorStatus::all_outliers);
    bool same = true;
    for (int k = 0; k < s.n; ++k) same = same && in2[k] == s.in[k];
    if (same) break;
    s.in = in2;
    ls = fit_inliers(s, s.in);
  }
  if (!ls.ok) return fail(f, PathErrorStatus::too_little_motion);
  f.inliers = ls.m;
  for (int k = 0; k < s.n; ++k) f.inlier[static_cast<std::size_t>(s.index[k])] = s.in[k];

  const Line& L = ls.line;
  const double speed = std::hypot(L.bx, L.by);
  double t_first = std::numeric_limits<double>::infinity(), t_last = -t_first;
  for (int k = 0; k < s.n; ++k) {
    if (!s.in[k]) continue;
    t_first = std::min(t_first, s.t[k]);
    t_last = std::max(t_last, s.t[k]);
  }
  f.t_bar = L.tc + s.t0;
  f.x_bar = L.ax + s.x0;
  f.y_bar = L.ay + s.y0;
  f.beta_x = L.bx;
  f.beta_y = L.by;
  if (speed < cfg.min_speed_mps || speed * (t_last - t_first) < cfg.min_travel_m) {
    return fail(f, PathErrorStatus::too_little_motion);
  }

  // Covariance of (x̄, ȳ, β_x, β_y) about the weighted mean time: diag(1/Σw, 1/Σw, 1/S_tt, 1/S_tt),
  // scaled by the reduced χ² (2 m observations, 4 parameters) when it exceeds one.
  const int dof = 2 * ls.m - 4;
  const double scale = dof > 0 ? std::max(1.0, ls.chi2 / dof) : 1.0;
  f.cov_fit.setZero();
  f.cov_fit(0, 0) = f.cov_fit(1, 1) = scale / ls.sum_w;
  f.cov_fit(2, 2) = f.cov_fit(3, 3) = scale / ls.stt;

  // Extrapolate to t_key, heading by eq. (5) (reversed when driving backwards), then move from the
  // antenna to the vehicle origin: p_vehicle = p_antenna − C_0v r_v^{av}.
  const double delta = tk - L.tc;
  double theta = std::atan2(L.by, L.bx);
  if (direction == DriveDirection::reverse) theta += std::numbers::pi;
  theta = wrap_angle(theta);
  const Eigen::Vector2d lever = cfg.T_vehicle_antenna.block<2, 1>(0, 3);
  const Eigen::Matrix2d C0v = rot2(theta);
  const Eigen::Vector2d p_antenna(f.x_bar + L.bx * delta, f.y_bar + L.by * delta);
  const Eigen::Vector2d p_vehicle = p_antenna - C0v * lever;
  f.x = p_vehicle.x();
  f.y = p_vehicle.y();
  f.theta = theta;

  // d(x, y, θ)/d(x̄, ȳ, β_x, β_y).
  const double v2 = speed * speed;
  const Eigen::RowVector2d dtheta_dbeta(-L.by / v2, L.bx / v2);
  Eigen::Matrix2d dC0v;  // dC_0v/dθ
  dC0v << -std::sin(theta), -std::cos(theta), std::cos(theta), -std::sin(theta);
  const Eigen::Vector2d dp_dtheta = -dC0v * lever;
  Eigen::Matrix<double, 3, 4> J = Eigen::Matrix<double, 3, 4>::Zero();
  J.block<2, 2>(0, 0).setIdentity();
  J.block<2, 2>(0, 2) = delta * Eigen::Matrix2d::Identity() + dp_dtheta * dtheta_dbeta;
  J.block<1, 2>(2, 2) = dtheta_dbeta;
  f.cov_pose = J * f.cov_fit * J.transpose();
  f.status = PathErrorStatus::ok;
  set_window_bias(window, cfg, f);
  return f;
}

double fix_sigma(const GnssPoint& p, const PathErrorConfig& cfg) {
  return std::max(std::isfinite(p.sigma) && p.sigma > 0.0 ? p.sigma : cfg.default_sigma_m,
                  cfg.min_sigma_m);
}

void set_window_bias(const GnssWindow& window, const PathErrorConfig& cfg, WindowFit& f) {
  f.cov_bias.setZero();
  f.t_bias = std::numeric_limits<double>::quiet_NaN();
  if (!(cfg.bias_correlation_s > 0.0)) return;
  const int fixed_rank = fix_quality_rank(msg::FixType::rtk_fixed);
  double w_all = 0.0, w_biased = 0.0, wt_biased = 0.0, sigma2_sum = 0.0;
  int n_biased = 0;
  for (int i = 0; i < window.size(); ++i) {
    if (!f.inlier[static_cast<std::size_t>(i)]) continue;
    const GnssPoint& p = window[i];
    const double sigma = fix_sigma(p, cfg);
    const double w = 1.0 / (sigma * sigma);
    w_all += w;
    if (fix_quality_rank(p.fix) >= fixed_rank) continue;
    w_biased += w;
    wt_biased += w * p.t;
    sigma2_sum += sigma * sigma;
    ++n_biased;
  }
  if (n_biased == 0 || !(w_all > 0.0)) return;
  const double share = w_biased / w_all;
  f.cov_bias = (share * share * sigma2_sum / n_biased) * Eigen::Matrix2d::Identity();
  f.t_bias = wt_biased / w_biased;
}

PathError compute_path_error(const GnssWindow& teach, double t_m, DriveDirection teach_direction,
                             const GnssWindow& live, double t_q, DriveDirection live_direction,
                             const PathErrorConfig& cfg) {
  const WindowFit tf = fit_window(teach, t_m, teach_direction, cfg);
  if (tf.status != PathErrorStatus::ok) return combine_window_fits(tf, WindowFit{});
  return combine_window_fits(tf, fit_window(live, t_q, live_direction, cfg));
}

namespace {

// e carries both fits; false, with the failed window's status and side in e, when one failed.
bool carry_fits(const WindowFit& teach, const WindowFit& live, PathError& e) {
  e.teach = teach;
  e.live = live;
  if (teach.status != PathErrorStatus::ok) {
    e.status = teach.status;
    e.side = WindowSide::teach;
    return false;
  }
  if (live.status != PathErrorStatus::ok) {
    e.status = live.status;
    e.side = WindowSide::live;
    return false;
  }
  return true;
}

}  // namespace

PathError combine_window_fits(const WindowFit& teach, const WindowFit& live) {
  PathError e;
  if (!carry_fits(teach, live, e)) return e;
  // eq. (7): r_q^{mq} = C_q0 (r_0^{m0} − r_0^{q0}); C_qm = C_q0 C_0m = Rz(θ_m − θ_q).
  const Eigen::Matrix2d Cq0 = rot2(live.theta).transpose();
  const Eigen::Vector2d d(teach.x - live.x, teach.y - live.y);
  const Eigen::Vector2d r = Cq0 * d;
  e.x = r.x();
  e.y = r.y();
  e.yaw = wrap_angle(teach.theta - live.theta);
  // eq. (8): planar T_qm (the paper writes its rotation with θ_qm = −yaw).
  const double c = std::cos(e.yaw), sn = std::sin(e.yaw);
  e.T_qm.setIdentity();
  e.T_qm(0, 0) = c;
  e.T_qm(0, 1) = -sn;
  e.T_qm(1, 0) = sn;
  e.T_qm(1, 1) = c;
  e.T_qm(0, 3) = e.x;
  e.T_qm(1, 3) = e.y;
  // First-order propagation of the two (independent) windows' pose covariances.
  Eigen::Matrix2d dCq0;  // dC_q0/dθ_q
  const double cq = std::cos(live.theta), sq = std::sin(live.theta);
  dCq0 << -sq, cq, -cq, -sq;
  Eigen::Matrix3d Jm = Eigen::Matrix3d::Zero(), Jq = Eigen::Matrix3d::Zero();
  Jm.block<2, 2>(0, 0) = Cq0;
  Jm(2, 2) = 1.0;
  Jq.block<2, 2>(0, 0) = -Cq0;
  Jq.block<2, 1>(0, 2) = dCq0 * d;
  Jq(2, 2) = -1.0;
  e.cov_teach = Jm * teach.cov_pose * Jm.transpose();
  e.cov_live = Jq * live.cov_pose * Jq.transpose();
  // A position bias moves r_q^{mq} by ∓C_q0 b and leaves the yaw.
  e.cov_teach_bias.setZero();
  e.cov_live_bias.setZero();
  e.cov_teach_bias.topLeftCorner<2, 2>() = Cq0 * teach.cov_bias * Cq0.transpose();
  e.cov_live_bias.topLeftCorner<2, 2>() = Cq0 * live.cov_bias * Cq0.transpose();
  e.cov = e.cov_teach + e.cov_live + e.cov_teach_bias + e.cov_live_bias;
  e.status = PathErrorStatus::ok;
  e.side = WindowSide::none;
  return e;
}

PathError combine_position_only(const WindowFit& teach, const WindowFit& live) {
  PathError e;
  if (!carry_fits(teach, live, e)) return e;
  // g = C_m0 (f̄ − p_m): the live antenna's mean position in m's vehicle frame.
  const Eigen::Matrix2d Cm0 = rot2(teach.theta).transpose();
  const Eigen::Vector2d d(live.x - teach.x, live.y - teach.y);
  const Eigen::Vector2d g = Cm0 * d;
  e.position_only = true;
  e.antenna_in_m = g;
  e.antenna_in_q = live.antenna_key;
  e.x = g.x();
  e.y = g.y();
  e.yaw = 0.0;
  // dg/d(p_m, θ_m) = [−C_m0, −J g] (J the 90° rotation); dg/df̄ = C_m0.
  Eigen::Matrix<double, 2, 3> Jm;
  Jm.block<2, 2>(0, 0) = -Cm0;
  Jm.col(2) = Eigen::Vector2d(g.y(), -g.x());
  e.cov_teach.setZero();
  e.cov_live.setZero();
  e.cov_teach.topLeftCorner<2, 2>() = Jm * teach.cov_pose * Jm.transpose();
  e.cov_live.topLeftCorner<2, 2>() = Cm0 * live.cov_pose.topLeftCorner<2, 2>() * Cm0.transpose();
  e.cov_teach_bias.setZero();
  e.cov_live_bias.setZero();
  e.cov_teach_bias.topLeftCorner<2, 2>() = Cm0 * teach.cov_bias * Cm0.transpose();
  e.cov_live_bias.topLeftCorner<2, 2>() = Cm0 * live.cov_bias * Cm0.transpose();
  e.cov = e.cov_teach + e.cov_live + e.cov_teach_bias + e.cov_live_bias;
  e.status = PathErrorStatus::ok;
  e.side = WindowSide::none;
  return e;
}

}  // namespace relazy::gnss
