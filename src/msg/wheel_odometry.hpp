#pragma once
// WheelOdometry: produced by the motor thread from the drives' velocity actuals (control/drive),
// consumed by the estimator as a motion prior.
#include "src/msg/time.hpp"

namespace relazy::msg {

struct WheelOdometry {
  MonoNs t_mono = 0;
  double v_mps = 0.0;       // forward speed of the vehicle frame (x forward)
  double omega_rps = 0.0;   // yaw rate about the vehicle z axis (z up)
  double left_mps = 0.0;    // wheel surface speeds
  double right_mps = 0.0;
  bool valid = false;       // false when a drive is not reporting
};

}  // namespace relazy::msg
