#pragma once
// Skid-steer kinematics: vehicle speed v (x forward) and yaw rate omega (z up) to and from the
// left/right wheel surface speeds, with the *effective* track width B from the configuration
// (a skid-steer vehicle turns as if its track were wider than the geometric one):
//   v_left = v - omega B / 2,   v_right = v + omega B / 2
//   v = (v_left + v_right) / 2, omega = (v_right - v_left) / B
#include "src/msg/wheel_odometry.hpp"

namespace relazy::control {

struct WheelSpeeds {
  double left_mps = 0.0;
  double right_mps = 0.0;
};

class SkidSteerKinematics {
 public:
  explicit SkidSteerKinematics(double effective_track_width_m) : track_(effective_track_width_m) {}

  WheelSpeeds wheels(double v_mps, double omega_rps) const {
    return {v_mps - 0.5 * omega_rps * track_, v_mps + 0.5 * omega_rps * track_};
  }
  // Scales both wheels down together so neither exceeds max_wheel_mps (keeps the curvature).
  WheelSpeeds wheels_limited(double v_mps, double omega_rps, double max_wheel_mps) const;

  msg::WheelOdometry odometry(msg::MonoNs t, double left_mps, double right_mps, bool valid) const {
    msg::WheelOdometry o;
    o.t_mono = t;
    o.left_mps = left_mps;
    o.right_mps = right_mps;
    o.v_mps = 0.5 * (left_mps + right_mps);
    o.omega_rps = (right_mps - left_mps) / track_;
    o.valid = valid;
    return o;
  }
  double track_width() const { return track_; }

 private:
  double track_;
};

}  // namespace relazy::control
