#pragma once
// TeachAutopilot: stands in for the person driving the teach run. Pure pursuit along the
// scenario's route at the taught speed (ramped up from rest and down to a stop at the end, with
// an acceleration limit), producing wheel surface speeds for the plant.
#include "tools/sim/world/plant.hpp"
#include "tools/sim/world/route.hpp"

namespace relazy::sim {

struct AutopilotConfig {
  double speed_mps = 0.8;
  double lookahead_m = 1.2;
  double max_accel_mps2 = 0.4;
  double track_width_m = 0.55;  // kinematic, for the wheel split
};

struct WheelCommand {
  double left_mps = 0.0, right_mps = 0.0;
};

class TeachAutopilot {
 public:
  TeachAutopilot(const Route& route, const AutopilotConfig& cfg) : route_(route), cfg_(cfg) {}

  // Wheel speeds for the current pose; dt_s is the time since the previous call.
  WheelCommand update(const Pose2& pose, double dt_s);
  // The route end is reached and the vehicle has stopped.
  bool finished() const { return finished_; }
  double progress_m() const { return s_; }

 private:
  const Route& route_;
  AutopilotConfig cfg_;
  double s_ = 0.0;
  double v_ = 0.0;
  bool finished_ = false;
};

}  // namespace relazy::sim
