#include "estimator/vision/slip_calibration.hpp"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>

namespace relazy::vision {
namespace {

// The configured model's part alone: longitudinal, lateral, yaw (both yaw terms) or the rest
// (vertical and tilt).
SlipModel only(const SlipModel& m, int part) {
  SlipModel o = m;
  o.sigma_longitudinal_m_per_sqrt_m = part == 0 ? m.sigma_longitudinal_m_per_sqrt_m : 0.0;
  o.sigma_lateral_m_per_sqrt_m = part == 1 ? m.sigma_lateral_m_per_sqrt_m : 0.0;
  o.sigma_yaw_rad_per_sqrt_rad = part == 2 ? m.sigma_yaw_rad_per_sqrt_rad : 0.0;
  o.sigma_yaw_rad_per_sqrt_m = part == 2 ? m.sigma_yaw_rad_per_sqrt_m : 0.0;
  o.sigma_vertical_m_per_sqrt_m = part == 3 ? m.sigma_vertical_m_per_sqrt_m : 0.0;
  o.sigma_tilt_rad_per_sqrt_m = part == 3 ? m.sigma_tilt_rad_per_sqrt_m : 0.0;
  return o;
}

// Σ ← Σ_step + Ad(T_step) Σ Ad(T_step)ᵀ: the step appended at the stretch's end (lie::compose).
void append(lie::Mat6& cov, const lie::Mat6& Ad_step, const lie::Mat6& step) {
  cov = step + Ad_step * cov * Ad_step.transpose();
}

}  // namespace

bool same_slip_parts(const SlipModel& a, const SlipModel& b) {
  return a.sigma_longitudinal_m_per_sqrt_m == b.sigma_longitudinal_m_per_sqrt_m &&
         a.sigma_lateral_m_per_sqrt_m == b.sigma_lateral_m_per_sqrt_m &&
         a.sigma_vertical_m_per_sqrt_m == b.sigma_vertical_m_per_sqrt_m &&
         a.sigma_yaw_rad_per_sqrt_rad == b.sigma_yaw_rad_per_sqrt_rad &&
         a.sigma_yaw_rad_per_sqrt_m == b.sigma_yaw_rad_per_sqrt_m &&
         a.sigma_tilt_rad_per_sqrt_m == b.sigma_tilt_rad_per_sqrt_m;
}

SlipCalibrator::SlipCalibrator(const SlipModel& configured, const SlipCalibrationConfig& config)
    : configured_(configured), config_(config), model_(configured) {}

SlipStatistics SlipCalibrator::statistics() const {
  SlipStatistics s;
  s.configured = configured_;
  for (int c = 0; c < 3; ++c) {
    s.moment[c] = moment_[c];
    for (int g = 0; g < 4; ++g) s.part_sum[g][c] = part_sum_[g][c];
  }
  s.stretches = stretches_;
  s.rejected = rejected_;
  return s;
}

SlipCalibrator::Restore SlipCalibrator::restore(const SlipStatistics& s, double max_stretches) {
  if (!config_.enabled) return Restore::disabled;
  if (!same_slip_parts(s.configured, configured_)) return Restore::other_model;
  bool valid = true;
  for (int c = 0; c < 3; ++c) {
    valid = valid && std::isfinite(s.moment[c]) && s.moment[c] >= 0.0;
    for (int g = 0; g < 4; ++g)
      valid = valid && std::isfinite(s.part_sum[g][c]) && s.part_sum[g][c] >= 0.0;
  }
  if (!valid) return Restore::invalid;
  if (s.stretches == 0 || !(max_stretches >= 1.0)) return Restore::empty;
  // Scaled to at most max_stretches: the raw solution of the moment equations is unchanged,
  // only its weight against the prior and the stretches to come.
  const double n = static_cast<double>(s.stretches);
  const double keep = std::min(1.0, std::floor(max_stretches) / n);
  for (int c = 0; c < 3; ++c) {
    moment_[c] = keep * s.moment[c];
    for (int g = 0; g < 4; ++g) part_sum_[g][c] = keep * s.part_sum[g][c];
  }
  stretches_ = static_cast<std::uint32_t>(std::lround(keep * n));
  rejected_ = s.rejected;
  update_model();
  return Restore::restored;
}

void SlipCalibrator::break_stretch() {
  distance_ = 0.0;
  T_wheel_.setIdentity();
  T_vo_.setIdentity();
  part_lon_.setZero();
  part_lat_.setZero();
  part_yaw_.setZero();
  part_rest_.setZero();
}

void SlipCalibrator::add_step(double distance_m, double turn_rad, const lie::Mat4& T_wheel,
                              const lie::Mat4& T_vo, bool vo_valid) {
  if (!config_.enabled) return;
  const double d = std::abs(distance_m);
  if (!vo_valid || !std::isfinite(d) || !std::isfinite(turn_rad) || !T_wheel.allFinite() ||
      !T_vo.allFinite()) {
    break_stretch();
    return;
  }
  const lie::Mat6 Ad = lie::se3_adjoint(T_wheel);
  append(part_lon_, Ad, wheel_step_covariance(only(configured_, 0), d, turn_rad));
  append(part_lat_, Ad, wheel_step_covariance(only(configured_, 1), d, turn_rad));
  append(part_yaw_, Ad, wheel_step_covariance(only(configured_, 2), d, turn_rad));
  append(part_rest_, Ad, wheel_step_covariance(only(configured_, 3), d, turn_rad));
  T_wheel_ = T_wheel * T_wheel_;
  T_vo_ = T_vo * T_vo_;
  distance_ += d;
  if (distance_ >= config_.stretch_m) finish_stretch();
}

void SlipCalibrator::finish_stretch() {
  const lie::Vec6 e = lie::se3_log(T_wheel_ * lie::se3_inverse(T_vo_));
  constexpr int kIndex[3] = {0, 1, 5};  // x, y, ψ in ξ = [ρ; φ]
  const lie::Mat6* parts[4] = {&part_lon_, &part_lat_, &part_yaw_, &part_rest_};
  bool jump = !e.allFinite();
  for (int c = 0; c < 3 && !jump; ++c) {
    const int i = kIndex[c];
    double var = 0.0;
    for (int g = 0; g < 4; ++g) var += (*parts[g])(i, i);
    const double bound = config_.outlier_sigmas * config_.outlier_sigmas * config_.max_scale * var;
    jump = var > 0.0 && e(i) * e(i) > bound;
  }
  if (jump) {
    ++rejected_;
  } else {
    for (int c = 0; c < 3; ++c) {
      const int i = kIndex[c];
      moment_[c] += e(i) * e(i);
      for (int g = 0; g < 4; ++g) part_sum_[g][c] += (*parts[g])(i, i);
    }
    ++stretches_;
    update_model();
  }
  break_stretch();
}

void SlipCalibrator::update_model() {
  // Σ_g s_g P[g][c] = moment_c − P[rest][c]; a part the configuration gives no variance keeps
  // its scale of 1 (nothing to scale): its column moves to the right-hand side.
  Eigen::Matrix3d P;
  Eigen::Vector3d b;
  bool free[3];
  for (int g = 0; g < 3; ++g) free[g] = part_sum_[g][g] > 0.0;
  for (int c = 0; c < 3; ++c) {
    b(c) = moment_[c] - part_sum_[3][c];
    for (int g = 0; g < 3; ++g) {
      P(c, g) = free[g] ? part_sum_[g][c] : 0.0;
      if (!free[g]) b(c) -= part_sum_[g][c];
    }
  }
  for (int g = 0; g < 3; ++g) {  // its own equation becomes s_g = 1
    if (free[g]) continue;
    P.row(g).setZero();
    P(g, g) = 1.0;
    b(g) = 1.0;
  }
  const Eigen::Vector3d raw = P.fullPivLu().solve(b);
  const double n = stretches_, n0 = std::max(config_.prior_stretches, 0.0);
  auto shrink = [&](double r) {
    const double s = (n * std::max(r, 0.0) + n0) / (n + n0);
    return std::isfinite(s) ? std::clamp(s, config_.min_scale, config_.max_scale) : 1.0;
  };
  scales_.longitudinal = shrink(raw(0));
  scales_.lateral = shrink(raw(1));
  scales_.yaw = shrink(raw(2));
  model_ = configured_;
  model_.sigma_longitudinal_m_per_sqrt_m *= std::sqrt(scales_.longitudinal);
  model_.sigma_lateral_m_per_sqrt_m *= std::sqrt(scales_.lateral);
  model_.sigma_yaw_rad_per_sqrt_rad *= std::sqrt(scales_.yaw);
  model_.sigma_yaw_rad_per_sqrt_m *= std::sqrt(scales_.yaw);
}

}  // namespace relazy::vision
