// Scenario files: the shipped examples load; mistakes are reported with file and line.
#include <gtest/gtest.h>

#include <yaml-cpp/yaml.h>

#include <cmath>

#include "tools/sim/world/route.hpp"
#include "tools/sim/world/scenario.hpp"

namespace relazy::sim {
namespace {

// The route stays clear of every box of s (at its home pose) by more than the robot's half width.
void expect_route_clears_boxes(const Scenario& s, const Route& r) {
  for (double d = 0.0; d < r.length(); d += 0.25) {
    const Pose2 p = r.at(d);
    for (const Box& b : s.boxes) {
      const double c = std::cos(b.yaw), sn = std::sin(b.yaw);
      const double lx = c * (p.x - b.x) + sn * (p.y - b.y),
                   ly = -sn * (p.x - b.x) + c * (p.y - b.y);
      const Rect footprint{-b.size_x / 2, -b.size_y / 2, b.size_x / 2, b.size_y / 2};
      EXPECT_GT(footprint.distance(lx, ly), 0.8) << "s = " << d << " box at " << b.x << ", " << b.y;
    }
  }
}

TEST(Scenario, IndoorOutdoorExampleLoads) {
  const Scenario s = load_scenario(RELAZY_SOURCE_DIR "/tools/sim/scenarios/indoor_outdoor.yaml");
  EXPECT_EQ(s.name, "indoor_outdoor");
  const Route r(s.start, s.route);
  EXPECT_NEAR(r.length(), 30 + 50 + 22 + 46 + 3 * 8 * M_PI / 2, 1e-6);
  ASSERT_EQ(s.indoor.size(), 1u);
  EXPECT_TRUE(s.indoors(38.0, 30.0));
  EXPECT_FALSE(s.indoors(38.0, 10.0));
  // About 30 m of the route is indoors.
  double indoor = 0.0;
  for (double d = 0.0; d < r.length(); d += 0.1) {
    const Pose2 p = r.at(d);
    if (s.indoors(p.x, p.y)) indoor += 0.1;
  }
  EXPECT_NEAR(indoor, 30.0, 0.2);
  // The camera mount is config/sim.yaml's: optical axis along the vehicle's x.
  EXPECT_NEAR(s.camera.T_vehicle_camera(0, 2), 1.0, 1e-12);
  EXPECT_NEAR(s.camera.T_vehicle_camera(1, 0), -1.0, 1e-12);
  EXPECT_NEAR(s.camera.T_vehicle_camera(2, 1), -1.0, 1e-12);
  EXPECT_DOUBLE_EQ(s.drives.gear_ratio, 20.0);
  EXPECT_TRUE(s.drives.right_inverted);
}

// The second scenario is another kind of route: the southern hemisphere, right turns, a radius
// tighter than indoor_outdoor's 8 m, a U-turn and a short underpass.
TEST(Scenario, UnderpassSouthIsAnotherKindOfRoute) {
  const Scenario s = load_scenario(RELAZY_SOURCE_DIR "/tools/sim/scenarios/underpass_south.yaml");
  EXPECT_LT(s.origin_lat_deg, 0.0);
  double right = 0.0, min_radius = 1e9, u_turn = 0.0;
  for (const RouteSegment& seg : s.route) {
    if (seg.kind != RouteSegment::Kind::arc) continue;
    if (seg.angle_rad < 0.0) right += -seg.angle_rad;
    min_radius = std::min(min_radius, seg.radius_m);
    u_turn = std::max(u_turn, std::abs(seg.angle_rad));
  }
  EXPECT_GT(right, M_PI);
  EXPECT_LE(min_radius, 3.0);
  EXPECT_NEAR(u_turn, M_PI, 1e-9);
  const Route r(s.start, s.route);
  double under = 0.0;
  for (double d = 0.0; d < r.length(); d += 0.1) {
    const Pose2 p = r.at(d);
    if (s.indoors(p.x, p.y)) under += 0.1;
  }
  EXPECT_NEAR(under, 8.0, 0.2);
  EXPECT_NEAR(r.length(), 25 + 20 + 15 + 8 + 14 + M_PI * (6 / 2.0 + 4 / 2.0 + 3 + 5 / 2.0), 1e-6);
  // The route stays clear of every box by more than the half width of the robot.
  expect_route_clears_boxes(s, r);
}

// The experiment's default route has the paper's proportions: 350 m, 120 of them indoors (here
// 123: up one aisle of the hall, a U-turn, down the other), and clears every box by more than the
// robot's half width (the movable ones on every day:
// DayLayout.ShippedScenariosMovablesNeverBlockTheRoute).
TEST(Scenario, IndoorOutdoorPaperHasThePapersIndoorWeight) {
  const Scenario s =
      load_scenario(RELAZY_SOURCE_DIR "/tools/sim/scenarios/indoor_outdoor_paper.yaml");
  EXPECT_EQ(s.name, "indoor_outdoor_paper");
  const Route r(s.start, s.route);
  EXPECT_NEAR(r.length(), 20 + 56 + 56 + 2 + 72 + 40 + 10 + 5 * 8 * M_PI / 2 + 10 * M_PI, 1e-6);
  EXPECT_NEAR(r.length(), 350.0, 1.0);
  double indoor = 0.0, first_in = -1.0, last_in = -1.0;
  for (double d = 0.0; d < r.length(); d += 0.1) {
    const Pose2 p = r.at(d);
    if (!s.indoors(p.x, p.y)) continue;
    indoor += 0.1;
    if (first_in < 0.0) first_in = d;
    last_in = d;
  }
  // Inside from the door at y = 18 (x = 38) to the door at y = 18 (x = 58): 46 + 10 pi + 46 m,
  // in one stretch.
  EXPECT_NEAR(indoor, 46 + 10 * M_PI + 46, 0.2);
  EXPECT_NEAR(last_in - first_in, indoor, 0.2);
  // Far enough from its end that the GNSS re-fixes outdoors (refix_time_s 35 s: 28 m) before the
  // last legs: 350 - 123 - 45 m behind the hall.
  EXPECT_GT(r.length() - last_in, 150.0);
  expect_route_clears_boxes(s, r);
}

// The simulated antenna sits ahead of the axle and to the right, and config/sim.yaml tells relazy
// exactly that: a heading error then moves the reported position, as on the paper's robot.
TEST(Scenario, AntennaLeverArmIsHorizontalAndMatchesConfigSim) {
  const Scenario s = load_scenario(RELAZY_SOURCE_DIR "/tools/sim/scenarios/indoor_outdoor.yaml");
  EXPECT_GT(s.gnss.lever_arm.x(), 0.2);
  EXPECT_GT(std::abs(s.gnss.lever_arm.y()), 0.1);
  const YAML::Node cfg = YAML::LoadFile(RELAZY_SOURCE_DIR "/config/sim.yaml");
  const YAML::Node xyz = cfg["robot"]["T_vehicle_antenna"]["xyz"];
  ASSERT_TRUE(xyz && xyz.IsSequence() && xyz.size() == 3);
  for (std::size_t i = 0; i < 3; ++i)
    EXPECT_DOUBLE_EQ(xyz[i].as<double>(), s.gnss.lever_arm[static_cast<Eigen::Index>(i)]) << i;
  const YAML::Node rpy = cfg["robot"]["T_vehicle_antenna"]["rpy_deg"];
  for (std::size_t i = 0; rpy && i < rpy.size(); ++i) EXPECT_EQ(rpy[i].as<double>(), 0.0);
  // The default of a scenario without the key is a horizontal lever arm too.
  const Scenario d = parse_scenario("route: {segments: [{line: 5}]}\n", "d");
  EXPECT_GT(d.gnss.lever_arm.head<2>().norm(), 0.2);
}

TEST(Scenario, UnknownKeyIsAnErrorWithItsLine) {
  try {
    parse_scenario("route:\n  segments: [{line: 5}]\ngnss:\n  rate_hz: 10\n  sigmaa: 1\n",
                   "x.yaml");
    FAIL() << "no error";
  } catch (const ScenarioError& e) {
    EXPECT_STREQ(e.what(), "x.yaml:5: unknown key 'sigmaa'");
  }
}

TEST(Scenario, BadValuesAreRejected) {
  EXPECT_THROW(parse_scenario("route: {segments: []}\n", "a"), ScenarioError);
  EXPECT_THROW(parse_scenario("route: {segments: [{arc: {radius: 0, angle_deg: 90}}]}\n", "a"),
               ScenarioError);
  EXPECT_THROW(parse_scenario("route: {segments: [{line: 5}]}\nplant: {rate_hz: 50}\n", "a"),
               ScenarioError);
  EXPECT_THROW(parse_scenario("route: {segments: [{line: 5}]}\ncamera: {width: foo}\n", "a"),
               ScenarioError);
  EXPECT_THROW(parse_scenario("route: [\n", "a"), ScenarioError);
  EXPECT_THROW(load_scenario("/nonexistent/scenario.yaml"), ScenarioError);
}

TEST(Scenario, LightingIsPiecewiseLinearInTime) {
  Scenario s = parse_scenario(
      "route: {segments: [{line: 5}]}\nlighting: {outdoor: [[0, 1.0], [100, 0.2]], indoor: 0.5}\n",
      "l");
  EXPECT_DOUBLE_EQ(s.lighting.outdoor_at(-1.0), 1.0);
  EXPECT_DOUBLE_EQ(s.lighting.outdoor_at(50.0), 0.6);
  EXPECT_DOUBLE_EQ(s.lighting.outdoor_at(500.0), 0.2);
  s.lighting.scale = 0.5;
  EXPECT_DOUBLE_EQ(s.lighting.outdoor_at(50.0), 0.3);
  EXPECT_DOUBLE_EQ(s.lighting.indoor, 0.5);
}

}  // namespace
}  // namespace relazy::sim
