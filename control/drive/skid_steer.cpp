#include "control/drive/skid_steer.hpp"

#include <algorithm>
#include <cmath>

namespace relazy::control {

WheelSpeeds SkidSteerKinematics::wheels_limited(double v_mps, double omega_rps,
                                                double max_wheel_mps) const {
  WheelSpeeds w = wheels(v_mps, omega_rps);
  const double m = std::max(std::abs(w.left_mps), std::abs(w.right_mps));
  if (m > max_wheel_mps && m > 0.0) {
    const double s = max_wheel_mps / m;
    w.left_mps *= s;
    w.right_mps *= s;
  }
  return w;
}

}  // namespace relazy::control
