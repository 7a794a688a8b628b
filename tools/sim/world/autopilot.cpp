#include "tools/sim/world/autopilot.hpp"

#include <algorithm>
#include <cmath>

namespace relazy::sim {

WheelCommand TeachAutopilot::update(const Pose2& pose, double dt_s) {
  const RouteProjection p = route_.project(pose.x, pose.y, s_, 3.0);
  s_ = std::max(s_, p.s);
  const double remaining = route_.length() - s_;
  // Speed profile: cruise, and v^2 = 2 a d to stop at the end of the route.
  double v_target = std::min(
      cfg_.speed_mps, std::sqrt(2.0 * cfg_.max_accel_mps2 * std::max(0.0, remaining - 0.05)));
  if (remaining < 0.05) v_target = 0.0;
  const double dv = cfg_.max_accel_mps2 * dt_s;
  v_ = std::clamp(v_target, v_ - dv, v_ + dv);
  if (remaining < 0.05 && v_ <= 1e-6) {
    finished_ = true;
    v_ = 0.0;
    return {};
  }
  // Pure pursuit towards the route point one lookahead ahead.
  const Pose2 goal = route_.at(s_ + cfg_.lookahead_m);
  const double dx = goal.x - pose.x, dy = goal.y - pose.y;
  const double alpha = std::remainder(std::atan2(dy, dx) - pose.yaw, 2.0 * M_PI);
  const double L = std::max(0.3, std::hypot(dx, dy));
  const double omega = 2.0 * v_ * std::sin(alpha) / L;
  return {v_ - 0.5 * omega * cfg_.track_width_m, v_ + 0.5 * omega * cfg_.track_width_m};
}

}  // namespace relazy::sim
