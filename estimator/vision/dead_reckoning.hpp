#pragma once
// Dead reckoning: the covariance of the motion VisualOdometry takes from its prior when tracking
// is lost (visual_odometry.hpp).
//
// In:  one frame step of the prior: with wheel odometry, the distance driven d = |v| dt and the
//      angle turned |θ| = |ω| dt; without it (constant-velocity prior, or none), the time dt.
// Out: the 6x6 covariance of that step's motion T_{v1,v0} in the vehicle frame v1 at the end of
//      the step (x forward, y left, z up; left perturbation, translation first, DESIGN.md §5).
//
// Slip model (wheel odometry). Each short stretch of ground slips independently of the others, so
// the errors of a step are sums of many independent small slips and their variances add: the
// variance grows with the distance driven (σ per √m) and with the angle turned (σ per √rad), not
// with their squares, and it is exactly zero while the wheels stand still:
//   Σ_v = diag(σ_lon² d, σ_lat² d, σ_z² d, σ_tilt² d, σ_tilt² d, σ_yaw,θ² |θ| + σ_yaw,d² d).
// σ_yaw,θ is the skid-steer yaw slip (the body turns by a varying fraction of the wheels' turn),
// σ_yaw,d the heading a straight drive picks up (uneven ground, wheel radii). Composing the steps
// (lie::compose, Σ = Σ₁ + Ad(T₁) Σ₂ Ad(T₁)ᵀ) carries the heading error into the lateral position:
// on a straight line of length L the lateral variance is σ_lat² L + σ_yaw,d² L³/3.
// Slip that stays correlated over a stretch (the same surface) makes the variance grow faster
// than d over that stretch; the σ per √m is the long-run rate (2 σ_slip² ℓ for a slip factor of
// standard deviation σ_slip correlated over ℓ metres).
//
// Without wheel odometry the prior is only VO's last velocity, and the step's covariance grows
// with time, standing still or not: Σ_v = diag(σ_t² dt ×3, σ_r² dt ×3).
//
// Pure computation: no I/O, no allocation.
#include "estimator/lie/se3.hpp"

namespace relazy::vision {

struct SlipModel {
  double sigma_longitudinal_m_per_sqrt_m = 0.03;
  double sigma_lateral_m_per_sqrt_m = 0.01;
  double sigma_vertical_m_per_sqrt_m = 0.005;
  double sigma_yaw_rad_per_sqrt_rad = 0.03;
  double sigma_yaw_rad_per_sqrt_m = 0.002;
  double sigma_tilt_rad_per_sqrt_m = 0.001;
  // No wheel odometry: per √s, whatever the motion.
  double no_wheels_sigma_translation_m_per_sqrt_s = 0.5;
  double no_wheels_sigma_rotation_rad_per_sqrt_s = 0.1;
};

// The covariance of one wheel-odometry step that drove `distance_m` (>= 0) and turned `turn_rad`
// (its absolute value is used), in the vehicle frame at the end of the step.
lie::Mat6 wheel_step_covariance(const SlipModel& model, double distance_m, double turn_rad);
// The covariance of a step of `dt_s` seconds (>= 0) without wheel odometry, vehicle frame.
lie::Mat6 time_step_covariance(const SlipModel& model, double dt_s);

}  // namespace relazy::vision
