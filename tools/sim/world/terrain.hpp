#pragma once
// TerrainField: ground that is not flat — gentle slopes and bumps under the vehicle, a smooth
// field of the place (from the world seed, the same every run).
//
// In:  a planar vehicle pose (x, y, yaw).
// Out: the ground's gradient there and the vehicle's attitude on it,
//      R_world_vehicle = Rz(yaw) Ry(pitch) Rx(roll), pitch < 0 nose up where the ground rises
//      ahead, roll > 0 where it rises to the left.
//
// Model: a height field h(x, y) = sum of plane waves with seeded directions, wavelengths
// (0.5..1.5 x terrain.wavelength_m) and phases, scaled so that the slope along any horizontal
// direction has rms tan(terrain.tilt_deg): a few degrees of roll and pitch. The plant integrates
// planar motion and the renderer's ground stays a plane; the attitude tilts the camera (the view
// pitches and rolls as on a bumpy yard) and moves the antenna horizontally by about its height
// times the tilt, which is what tests relazy's planar GNSS assumption.
#include <array>
#include <cstdint>

#include <Eigen/Core>

#include "tools/sim/world/scenario.hpp"

namespace relazy::sim {

class TerrainField {
 public:
  TerrainField(const TerrainConfig& cfg, std::uint64_t world_seed);
  // (dh/dx, dh/dy) at a world point.
  Eigen::Vector2d slope(double x, double y) const;
  void attitude(const Pose2& p, double& roll, double& pitch) const;
  Eigen::Matrix3d R_world_vehicle(const Pose2& p) const;

 private:
  static constexpr int kWaves = 8;
  struct Wave {
    double kx = 0.0, ky = 0.0, phase = 0.0, amp = 0.0;
  };
  std::array<Wave, kWaves> waves_{};
};

}  // namespace relazy::sim
