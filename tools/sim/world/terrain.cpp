#include "tools/sim/world/terrain.hpp"

#include <Eigen/Geometry>
#include <cmath>

#include "tools/sim/world/sim_random.hpp"

namespace relazy::sim {

TerrainField::TerrainField(const TerrainConfig& cfg, std::uint64_t world_seed) {
  Rng rng(hash_combine(world_seed, 0x5445525241ull));  // "TERRA"
  // One wave's slope along a direction at angle a to it: A k cos(a) cos(phase): variance
  // A^2 k^2 / 4 averaged over a. kWaves of them with A_i k_i = 2 tan(tilt) / sqrt(kWaves) sum
  // to tan^2(tilt).
  const double ak = 2.0 * std::tan(cfg.tilt_deg * M_PI / 180.0) / std::sqrt(double{kWaves});
  for (Wave& w : waves_) {
    const double dir = rng.uniform(0.0, 2.0 * M_PI);
    const double k = 2.0 * M_PI / (cfg.wavelength_m * rng.uniform(0.5, 1.5));
    w = {k * std::cos(dir), k * std::sin(dir), rng.uniform(0.0, 2.0 * M_PI), ak / k};
  }
}

Eigen::Vector2d TerrainField::slope(double x, double y) const {
  Eigen::Vector2d g = Eigen::Vector2d::Zero();
  for (const Wave& w : waves_) {
    const double c = w.amp * std::cos(w.kx * x + w.ky * y + w.phase);
    g.x() += c * w.kx;
    g.y() += c * w.ky;
  }
  return g;
}

void TerrainField::attitude(const Pose2& p, double& roll, double& pitch) const {
  const Eigen::Vector2d g = slope(p.x, p.y);
  const double c = std::cos(p.yaw), s = std::sin(p.yaw);
  pitch = -std::atan(c * g.x() + s * g.y());  // rising ahead: nose up
  roll = std::atan(-s * g.x() + c * g.y());   // rising to the left: left side up
}

Eigen::Matrix3d TerrainField::R_world_vehicle(const Pose2& p) const {
  double roll = 0.0, pitch = 0.0;
  attitude(p, roll, pitch);
  return (Eigen::AngleAxisd(p.yaw, Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

}  // namespace relazy::sim
