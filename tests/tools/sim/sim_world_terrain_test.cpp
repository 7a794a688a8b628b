// Ground that is not flat: a few degrees of roll and pitch, smooth over metres, the same every
// run; it tilts the antenna's lever arm, so the GNSS position moves by about its height x tilt.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>

#include "tools/sim/world/gnss_receiver.hpp"
#include "tools/sim/world/terrain.hpp"

namespace relazy::sim {
namespace {

constexpr double kDeg = M_PI / 180.0;

TEST(TerrainField, RollAndPitchAreAFewDegreesAndSmooth) {
  TerrainConfig cfg;  // default: 2 deg rms over ~15 m
  const TerrainField a(cfg, 7), b(cfg, 7), other(cfg, 8);
  double ss_roll = 0.0, ss_pitch = 0.0, max_tilt = 0.0, max_step = 0.0;
  int n = 0;
  for (double x = -200.0; x < 200.0; x += 1.7) {
    for (double y = -200.0; y < 200.0; y += 2.3, ++n) {
      const Pose2 p{x, y, 0.01 * x + 0.02 * y};
      double roll = 0.0, pitch = 0.0, roll2 = 0.0, pitch2 = 0.0;
      a.attitude(p, roll, pitch);
      ss_roll += roll * roll;
      ss_pitch += pitch * pitch;
      max_tilt = std::max({max_tilt, std::abs(roll), std::abs(pitch)});
      // 10 cm further ahead the attitude has barely changed: slopes and bumps, not steps.
      a.attitude({x + 0.1 * std::cos(p.yaw), y + 0.1 * std::sin(p.yaw), p.yaw}, roll2, pitch2);
      max_step = std::max({max_step, std::abs(roll2 - roll), std::abs(pitch2 - pitch)});
      b.attitude(p, roll2, pitch2);
      ASSERT_EQ(roll, roll2);  // a property of the place (world seed), not of the run
      ASSERT_EQ(pitch, pitch2);
    }
  }
  EXPECT_NEAR(std::sqrt(ss_roll / n) / kDeg, 2.0, 0.5);
  EXPECT_NEAR(std::sqrt(ss_pitch / n) / kDeg, 2.0, 0.5);
  EXPECT_LT(max_tilt / kDeg, 10.0);
  EXPECT_LT(max_step / kDeg, 0.5);
  double r1 = 0.0, p1 = 0.0, r2 = 0.0, p2 = 0.0;
  a.attitude({3.0, 4.0, 0.0}, r1, p1);
  other.attitude({3.0, 4.0, 0.0}, r2, p2);
  EXPECT_NE(r1, r2);  // another world, another ground
  // Flat when configured so.
  cfg.tilt_deg = 0.0;
  const TerrainField flat(cfg, 7);
  flat.attitude({3.0, 4.0, 0.5}, r1, p1);
  EXPECT_EQ(r1, 0.0);
  EXPECT_EQ(p1, 0.0);
}

// The attitude's signs: the ground rising ahead pitches the nose up (x axis up), rising to the
// left rolls the left side up.
TEST(TerrainField, AttitudeFollowsTheSlopeUnderTheVehicle) {
  const TerrainField t(TerrainConfig{}, 3);
  for (double yaw : {0.0, 1.0, -2.5}) {
    const Pose2 p{5.0, -7.0, yaw};
    const Eigen::Vector2d g = t.slope(p.x, p.y);
    const Eigen::Matrix3d R = t.R_world_vehicle(p);
    const Eigen::Vector3d fwd = R.col(0), left = R.col(1);
    const Eigen::Vector2d f(std::cos(yaw), std::sin(yaw)), l(-std::sin(yaw), std::cos(yaw));
    // The body axes climb as the ground does along them (tan of the slope angle).
    EXPECT_NEAR(fwd.z() / fwd.head<2>().norm(), g.dot(f), 1e-9);
    EXPECT_NEAR(left.z() / std::hypot(left.head<2>().dot(l), left.head<2>().dot(f)),
                g.dot(l) * std::cos(std::atan(g.dot(f))), 2e-3);
  }
}

// The receiver's antenna is the lever arm rotated by the full attitude: 1 m up, tilted ~2 deg,
// it sits ~3.5 cm (rms per axis) away from where a flat-ground lever arm would put it.
TEST(GnssReceiverSim, TiltMovesTheAntennaByItsHeightTimesTheTilt) {
  Scenario s = parse_scenario(
      "route: {segments: [{line: 5}]}\ngnss: {lever_arm: [0.35, -0.15, 1.0]}\n", "t");
  GnssReceiverSim rx(s, 1);
  const TerrainField terrain(s.terrain, s.world_seed);
  double ss = 0.0;
  int n = 0;
  for (int k = 0; k < 2000; ++k, ++n) {
    const Pose2 p{0.37 * k - 300.0, 0.11 * k, 0.003 * k};
    std::size_t bytes = 0;
    rx.epoch(0.1 * k, p, {}, bytes);
    const GnssEpochTruth& t = rx.last_truth();
    const Eigen::Vector3d la = terrain.R_world_vehicle(p) * s.gnss.lever_arm;
    EXPECT_NEAR(t.antenna_x, p.x + la.x(), 1e-12);
    EXPECT_NEAR(t.antenna_y, p.y + la.y(), 1e-12);
    const double c = std::cos(p.yaw), sn = std::sin(p.yaw);
    const Eigen::Vector2d flat(p.x + c * 0.35 + sn * 0.15, p.y + sn * 0.35 - c * 0.15);
    ss += (Eigen::Vector2d(t.antenna_x, t.antenna_y) - flat).squaredNorm() / 2.0;
  }
  EXPECT_NEAR(std::sqrt(ss / n), 1.0 * std::tan(2.0 * kDeg), 0.012);
}

}  // namespace
}  // namespace relazy::sim
