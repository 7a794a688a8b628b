#include "tools/sim/world/plant.hpp"

#include <algorithm>
#include <cmath>

namespace relazy::sim {

SkidSteerPlant::SkidSteerPlant(const PlantConfig& cfg, const Pose2& start, std::uint64_t seed)
    : cfg_(cfg), rng_(hash_combine(seed, 0x534C4950ull)), pose_(start) {  // "SLIP"
  f_lon_ = cfg_.longitudinal_slip_sigma * rng_.normal();
  f_yaw_ = cfg_.yaw_slip_sigma * rng_.normal();
  f_heading_ = cfg_.heading_drift_sigma_rad_per_m * rng_.normal();
}

BodyVelocity SkidSteerPlant::body_velocity(double left_mps, double right_mps) const {
  BodyVelocity b;
  b.v_x = (1.0 - f_lon_) * 0.5 * (left_mps + right_mps);
  b.omega =
      (cfg_.yaw_slip + f_yaw_) * (right_mps - left_mps) / cfg_.track_width_m + f_heading_ * b.v_x;
  b.v_y = -cfg_.lateral_creep * b.v_x * b.omega;
  return b;
}

void SkidSteerPlant::step(double left_mps, double right_mps, double dt_s) {
  integrate(body_velocity(left_mps, right_mps), dt_s);
  advance_slip(0.5 * (std::abs(left_mps) + std::abs(right_mps)) * dt_s);
}

// Exact discretisation of the OU process over `rolled_m`: x' = a x + σ √(1 - a²) n, a = e^{-Δ/ℓ}.
void SkidSteerPlant::advance_slip(double rolled_m) {
  if (rolled_m <= 0.0) return;
  const double a = std::exp(-rolled_m / cfg_.slip_correlation_m);
  const double b = std::sqrt(std::max(0.0, 1.0 - a * a));
  f_lon_ = a * f_lon_ + cfg_.longitudinal_slip_sigma * b * rng_.normal();
  f_yaw_ = a * f_yaw_ + cfg_.yaw_slip_sigma * b * rng_.normal();
  f_heading_ = a * f_heading_ + cfg_.heading_drift_sigma_rad_per_m * b * rng_.normal();
}

void SkidSteerPlant::integrate(const BodyVelocity& b, double dt_s) {
  // SE(2) exponential of the body twist (v_x, v_y, omega) * dt, applied on the right.
  const double th = b.omega * dt_s;
  double a, c;  // sin(th)/th and (1 - cos(th))/th
  if (std::abs(th) < 1e-6) {
    a = 1.0 - th * th / 6.0;
    c = 0.5 * th;
  } else {
    a = std::sin(th) / th;
    c = (1.0 - std::cos(th)) / th;
  }
  const double dx = (a * b.v_x - c * b.v_y) * dt_s;  // displacement in the body frame at the start
  const double dy = (c * b.v_x + a * b.v_y) * dt_s;
  const double cy = std::cos(pose_.yaw), sy = std::sin(pose_.yaw);
  pose_.x += cy * dx - sy * dy;
  pose_.y += sy * dx + cy * dy;
  pose_.yaw = std::remainder(pose_.yaw + th, 2.0 * M_PI);
  odometer_ += std::hypot(b.v_x, b.v_y) * dt_s;
  vel_ = b;
}

}  // namespace relazy::sim
