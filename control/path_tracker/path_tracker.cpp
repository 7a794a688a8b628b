#include "control/path_tracker/path_tracker.hpp"

#include <algorithm>
#include <cmath>

namespace relazy::control {

const char* to_string(TrackerStatus::Mode m) {
  switch (m) {
    case TrackerStatus::Mode::no_path:
      return "no path";
    case TrackerStatus::Mode::no_estimate:
      return "no estimate";
    case TrackerStatus::Mode::tracking:
      return "tracking";
    case TrackerStatus::Mode::off_path:
      return "off path";
    case TrackerStatus::Mode::finished:
      return "finished";
    case TrackerStatus::Mode::invalid_pose:
      return "invalid pose";
  }
  return "?";
}

PathTracker::PathTracker(const PathTrackerConfig& cfg, const TaughtPath& path)
    : cfg_(cfg), path_(path) {}

void PathTracker::reset() {
  have_est_ = new_est_ = tracking_ = false;
  v_cmd_ = integral_ = 0.0;
  hint_ = 0;
  status_ = TrackerStatus{};
}

void PathTracker::add_odometry(const msg::WheelOdometry& o) {
  odo_[odo_head_ % kOdometryHistory] = o;
  ++odo_head_;
}

void PathTracker::estimate_pose(const TaughtPath& path, const msg::LocalizationEstimate& e,
                                double& x, double& y, double& yaw) {
  const std::size_t m = std::min<std::size_t>(e.vertex_index, path.size() ? path.size() - 1 : 0);
  const PathVertex& v = path.vertex(m);
  // T_mq = T_qm^-1: C_mq = C_qm^T, r = -C_mq t_qm.
  const Eigen::Matrix3d C_mq = e.T_qm.topLeftCorner<3, 3>().transpose();
  const Eigen::Vector3d r = -C_mq * e.T_qm.topRightCorner<3, 1>();
  const double c = std::cos(v.yaw), s = std::sin(v.yaw);
  x = v.x + c * r.x() - s * r.y();
  y = v.y + s * r.x() + c * r.y();
  yaw = v.yaw + std::atan2(C_mq(1, 0), C_mq(0, 0));
}

bool PathTracker::set_estimate(const msg::LocalizationEstimate& e) {
  if (path_.size() < 2 || e.source == msg::LocalizationSource::none) return false;
  if (have_est_ && e.t_mono <= est_.t_mono) return false;
  double x = 0, y = 0, yaw = 0;
  if (msg::is_finite(e)) estimate_pose(path_, e, x, y, yaw);
  if (!msg::is_finite(e) || !std::isfinite(x) || !std::isfinite(y) || !std::isfinite(yaw)) {
    ++rejected_;
    return false;
  }
  est_ = e;
  have_est_ = true;
  new_est_ = true;
  est_x_ = x;
  est_y_ = y;
  est_yaw_ = yaw;
  hint_ = std::min<std::size_t>(e.vertex_index, path_.size() - 2);
  return true;
}

void PathTracker::carry_forward(msg::MonoNs from, msg::MonoNs to, double& x, double& y,
                                double& yaw) const {
  // Each odometry sample's (v, omega) holds from the previous sample's time to its own; after
  // the newest sample it is extrapolated to `to`.
  const std::size_t n = std::min(odo_head_, kOdometryHistory);
  msg::MonoNs t = from;
  auto advance = [&](double v, double w, msg::MonoNs until) {
    if (until <= t) return;
    const double dt = static_cast<double>(until - t) * 1e-9;
    const double dyaw = w * dt;
    if (std::abs(dyaw) < 1e-9) {
      x += v * dt * std::cos(yaw);
      y += v * dt * std::sin(yaw);
    } else {  // exact arc for constant (v, omega)
      x += v / w * (std::sin(yaw + dyaw) - std::sin(yaw));
      y -= v / w * (std::cos(yaw + dyaw) - std::cos(yaw));
    }
    yaw += dyaw;
    t = until;
  };
  const msg::WheelOdometry* last = nullptr;
  for (std::size_t k = 0; k < n; ++k) {
    const msg::WheelOdometry& o = odo_[(odo_head_ - n + k) % kOdometryHistory];
    if (!o.valid) continue;
    if (o.t_mono > from) advance(o.v_mps, o.omega_rps, std::min(o.t_mono, to));
    last = &o;
    if (o.t_mono >= to) return;
  }
  if (last) advance(last->v_mps, last->omega_rps, to);
}

msg::DriveCommand PathTracker::update(msg::MonoNs now, double dt_s) {
  msg::DriveCommand cmd;
  cmd.t_mono = now;
  cmd.source = msg::CommandSource::tracker;
  if (path_.size() < 2) {
    status_.mode = TrackerStatus::Mode::no_path;
    v_cmd_ = 0;
    return cmd;
  }
  if (!have_est_) {
    status_.mode = TrackerStatus::Mode::no_estimate;
    v_cmd_ = 0;
    return cmd;
  }
  // Both poses move with the odometry since the last cycle; the tracked pose then closes a
  // fraction of its gap to the estimate's (a first-order blend with smoothing_s), so a new
  // noisy estimate steers the robot smoothly instead of as a step.
  if (new_est_) {
    double ex = est_x_, ey = est_y_, eyaw = est_yaw_;
    carry_forward(est_.t_mono, now, ex, ey, eyaw);
    // A tracked pose that went bad (tracking_ cleared) is replaced, not blended with.
    const bool snap = !tracking_ || std::hypot(ex - trk_x_, ey - trk_y_) > cfg_.snap_distance_m ||
                      std::abs(wrap_angle(eyaw - trk_yaw_)) > cfg_.snap_heading_rad;
    ref_x_ = ex;
    ref_y_ = ey;
    ref_yaw_ = eyaw;
    if (snap) {
      trk_x_ = ex;
      trk_y_ = ey;
      trk_yaw_ = eyaw;
    }
    new_est_ = false;
    tracking_ = true;
  } else {
    double dx = 0, dy = 0, dyaw = 0;
    carry_forward(t_last_, now, dx, dy, dyaw);
    auto apply = [&](double& x, double& y, double& yaw) {
      const double c = std::cos(yaw), s = std::sin(yaw);
      x += c * dx - s * dy;
      y += s * dx + c * dy;
      yaw += dyaw;
    };
    apply(trk_x_, trk_y_, trk_yaw_);
    apply(ref_x_, ref_y_, ref_yaw_);
  }
  t_last_ = now;
  const double g = cfg_.smoothing_s > 0 ? 1.0 - std::exp(-dt_s / cfg_.smoothing_s) : 1.0;
  trk_x_ += g * (ref_x_ - trk_x_);
  trk_y_ += g * (ref_y_ - trk_y_);
  trk_yaw_ += g * wrap_angle(ref_yaw_ - trk_yaw_);
  const double x = trk_x_, y = trk_y_, yaw = trk_yaw_;
  const PathProjection p = path_.project(x, y, yaw, hint_);
  if (!p.valid) {
    // Never "zero error at s = 0": command zero, and start afresh from the next estimate.
    status_.mode = TrackerStatus::Mode::invalid_pose;
    tracking_ = false;
    v_cmd_ = 0;
    integral_ = 0;
    return cmd;
  }
  hint_ = p.segment;
  status_.x = x;
  status_.y = y;
  status_.yaw = yaw;
  status_.segment = p.segment;
  status_.lateral_m = p.lateral_m;
  status_.heading_rad = p.heading_rad;
  status_.s_m = p.s;
  status_.remaining_m = path_.length() - p.s;

  if (std::abs(p.lateral_m) > cfg_.max_lateral_m ||
      std::abs(p.heading_rad) > cfg_.max_heading_rad) {
    status_.mode = TrackerStatus::Mode::off_path;
    v_cmd_ = 0;
    return cmd;
  }
  if (status_.remaining_m < cfg_.arrive_tolerance_m) {
    status_.mode = TrackerStatus::Mode::finished;
    v_cmd_ = 0;
    return cmd;
  }
  status_.mode = TrackerStatus::Mode::tracking;

  // Speed: taught profile, curvature ahead, errors, uncertainty, end of path.
  double v_lim = std::min(cfg_.max_speed_mps, path_.speed_at(p.s));
  const double horizon = std::max(1.0, 2.0 * v_cmd_);
  const double k_ahead = path_.max_abs_curvature(p.s, p.s + horizon);
  if (k_ahead > 1e-6) {
    v_lim = std::min(
        {v_lim, std::sqrt(cfg_.max_lateral_accel_mps2 / k_ahead), cfg_.max_omega_rps / k_ahead});
  }
  auto factor = [&](double value, double slow, double stop) {
    if (value <= slow) return 1.0;
    return std::max(cfg_.min_speed_factor, 1.0 - (value - slow) / (stop - slow));
  };
  const double sigma = msg::horizontal_sigma_m(est_);
  v_lim *= std::min({factor(std::abs(p.lateral_m), cfg_.slow_lateral_m, cfg_.max_lateral_m),
                     factor(std::abs(p.heading_rad), cfg_.slow_heading_rad, cfg_.max_heading_rad),
                     factor(sigma, cfg_.slow_sigma_m, cfg_.max_sigma_m)});
  v_lim = std::min(v_lim,
                   std::sqrt(2.0 * cfg_.end_decel_mps2 *
                             std::max(0.0, status_.remaining_m - cfg_.arrive_tolerance_m * 0.5)));
  status_.speed_limit_mps = v_lim;
  const double dv_up = cfg_.max_accel_mps2 * dt_s, dv_down = cfg_.max_decel_mps2 * dt_s;
  v_cmd_ = std::clamp(v_lim, v_cmd_ - dv_down, v_cmd_ + dv_up);
  v_cmd_ = std::max(0.0, v_cmd_);

  // Steering.
  const double k_ff = path_.curvature_at(p.s + v_cmd_ * cfg_.preview_s);
  status_.curvature_ff = k_ff;
  const double e_y = p.lateral_m, e_th = p.heading_rad;
  const double i_max = cfg_.integral_limit * 0.1 * cfg_.k_lateral / std::max(cfg_.k_integral, 1e-9);
  // Conditional integration: only near the path, so converging from a large offset does not
  // wind the integral up (that would overshoot and then drift back slowly).
  if (std::abs(e_y) < cfg_.integrate_within_m && std::abs(e_th) < cfg_.integrate_within_rad) {
    integral_ = std::clamp(integral_ + e_y * v_cmd_ * dt_s, -i_max, i_max);
  }
  const double denom = std::max(0.2, 1.0 - p.curvature * e_y);
  const double kappa_cmd = k_ff * std::cos(e_th) / denom - cfg_.k_lateral * e_y -
                           cfg_.k_heading * std::sin(e_th) - cfg_.k_integral * integral_;
  cmd.v_mps = v_cmd_;
  cmd.omega_rps = std::clamp(v_cmd_ * kappa_cmd, -cfg_.max_omega_rps, cfg_.max_omega_rps);
  return cmd;
}

}  // namespace relazy::control
