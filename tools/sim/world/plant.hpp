#pragma once
// SkidSteerPlant: the simulated vehicle body on flat ground.
//
// In:  left/right wheel surface speeds (m/s, forward positive) from the drives, held constant
//      over each integration step.
// Out: the true pose (x, y, yaw) in the world frame and the body velocities.
//
// Model (kinematic with slip): with track width B, commanded wheel speeds give
//   v = (v_r + v_l) / 2,  omega = yaw_slip * (v_r - v_l) / B,  v_y = -lateral_creep * v * omega
// (the body yaws less than the kinematic rate and creeps outwards in a turn), and the random slip
// factors of PlantConfig (scenario.hpp) on top: seeded, advanced by the distance the wheels roll
// in each step (so nothing changes at a standstill). Body velocities are constant over a step and
// integrated exactly on SE(2), so a constant input without random slip gives an exact line or
// circle whatever the step.
#include "tools/sim/world/scenario.hpp"
#include "tools/sim/world/sim_random.hpp"

namespace relazy::sim {

struct BodyVelocity {
  double v_x = 0.0;    // forward, m/s
  double v_y = 0.0;    // left, m/s
  double omega = 0.0;  // yaw rate, rad/s
};

class SkidSteerPlant {
 public:
  // The random slip factors start from their stationary distribution, drawn from `seed`.
  SkidSteerPlant(const PlantConfig& cfg, const Pose2& start, std::uint64_t seed = 1);

  // The body velocity the slip model gives for these wheel speeds.
  BodyVelocity body_velocity(double left_mps, double right_mps) const;
  void step(double left_mps, double right_mps, double dt_s);
  // Integrates a given body velocity (the teach autopilot's wheel commands go through step()).
  void integrate(const BodyVelocity& b, double dt_s);

  const Pose2& pose() const { return pose_; }
  const BodyVelocity& velocity() const { return vel_; }
  double distance_travelled() const { return odometer_; }
  // The random slip factors now (f_lon, f_yaw, f_heading).
  double longitudinal_slip() const { return f_lon_; }
  double yaw_slip_deviation() const { return f_yaw_; }
  double heading_drift() const { return f_heading_; }
  void reset(const Pose2& p) {
    pose_ = p;
    vel_ = {};
    odometer_ = 0.0;
  }

 private:
  void advance_slip(double rolled_m);

  PlantConfig cfg_;
  Rng rng_;
  double f_lon_ = 0.0, f_yaw_ = 0.0, f_heading_ = 0.0;
  Pose2 pose_;
  BodyVelocity vel_;
  double odometer_ = 0.0;
};

}  // namespace relazy::sim
