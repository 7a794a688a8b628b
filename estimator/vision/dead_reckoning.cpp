#include "estimator/vision/dead_reckoning.hpp"

#include <algorithm>
#include <cmath>

namespace relazy::vision {

lie::Mat6 wheel_step_covariance(const SlipModel& m, double distance_m, double turn_rad) {
  const double d = std::max(distance_m, 0.0);
  const double th = std::abs(turn_rad);
  const double tilt = m.sigma_tilt_rad_per_sqrt_m * m.sigma_tilt_rad_per_sqrt_m * d;
  lie::Mat6 cov = lie::Mat6::Zero();
  cov.diagonal() << m.sigma_longitudinal_m_per_sqrt_m * m.sigma_longitudinal_m_per_sqrt_m * d,
      m.sigma_lateral_m_per_sqrt_m * m.sigma_lateral_m_per_sqrt_m * d,
      m.sigma_vertical_m_per_sqrt_m * m.sigma_vertical_m_per_sqrt_m * d, tilt, tilt,
      m.sigma_yaw_rad_per_sqrt_rad * m.sigma_yaw_rad_per_sqrt_rad * th +
          m.sigma_yaw_rad_per_sqrt_m * m.sigma_yaw_rad_per_sqrt_m * d;
  return cov;
}

lie::Mat6 time_step_covariance(const SlipModel& m, double dt_s) {
  const double t = std::max(dt_s, 0.0);
  const double st = m.no_wheels_sigma_translation_m_per_sqrt_s;
  const double sr = m.no_wheels_sigma_rotation_rad_per_sqrt_s;
  lie::Mat6 cov = lie::Mat6::Zero();
  cov.diagonal() << st * st * t, st * st * t, st * st * t, sr * sr * t, sr * sr * t, sr * sr * t;
  return cov;
}

}  // namespace relazy::vision
