// The skid-steer plant, the route and the teach autopilot against closed forms.
#include <gtest/gtest.h>

#include <cmath>

#include "tools/sim/world/autopilot.hpp"
#include "tools/sim/world/plant.hpp"
#include "tools/sim/world/route.hpp"

namespace relazy::sim {
namespace {

PlantConfig slip_plant() {
  PlantConfig c;
  c.track_width_m = 0.55;
  c.yaw_slip = 0.9;
  c.lateral_creep = 0.02;
  c.longitudinal_slip_sigma = 0.0;  // the deterministic slip only: closed forms below
  c.yaw_slip_sigma = 0.0;
  c.heading_drift_sigma_rad_per_m = 0.0;
  return c;
}

TEST(SkidSteerPlant, StraightLineAtEqualWheelSpeeds) {
  const Pose2 start{2.0, -1.0, 0.7};
  SkidSteerPlant plant(slip_plant(), start);
  const double v = 0.8, dt = 0.005;
  for (int i = 0; i < 2000; ++i) plant.step(v, v, dt);  // 10 s
  const double d = v * 10.0;
  EXPECT_NEAR(plant.pose().x, start.x + d * std::cos(start.yaw), 1e-9);
  EXPECT_NEAR(plant.pose().y, start.y + d * std::sin(start.yaw), 1e-9);
  EXPECT_NEAR(plant.pose().yaw, start.yaw, 1e-12);
  EXPECT_NEAR(plant.distance_travelled(), d, 1e-9);
}

// Constant wheel speeds: constant body twist (v, v_y, omega) with omega = slip (vr - vl) / B and
// v_y = -creep v omega: a circle of radius |(v, v_y)| / |omega| about c = p0 + C(yaw0) (-v_y, v) /
// omega.
TEST(SkidSteerPlant, CircleWithSlipAndCreepMatchesClosedForm) {
  const PlantConfig cfg = slip_plant();
  const Pose2 start{1.0, 3.0, -0.4};
  SkidSteerPlant plant(cfg, start);
  const double vl = 0.5, vr = 0.9, dt = 1.0 / 200.0;
  const double v = 0.5 * (vl + vr);
  const double omega = cfg.yaw_slip * (vr - vl) / cfg.track_width_m;
  const double vy = -cfg.lateral_creep * v * omega;
  const double c0 = std::cos(start.yaw), s0 = std::sin(start.yaw);
  const double cx = start.x + (c0 * (-vy) - s0 * v) / omega;
  const double cy = start.y + (s0 * (-vy) + c0 * v) / omega;
  const double radius = std::hypot(v, vy) / omega;
  const double period = 2.0 * M_PI / omega;
  const int steps = static_cast<int>(std::round(period / dt));
  double max_radius_err = 0.0;
  for (int i = 0; i < steps; ++i) {
    plant.step(vl, vr, dt);
    const double r = std::hypot(plant.pose().x - cx, plant.pose().y - cy);
    max_radius_err = std::max(max_radius_err, std::abs(r - radius));
    const double t = (i + 1) * dt;
    EXPECT_NEAR(std::remainder(plant.pose().yaw - (start.yaw + omega * t), 2 * M_PI), 0.0, 1e-9);
  }
  EXPECT_LT(max_radius_err, 1e-9);
  // After (almost exactly) one revolution the vehicle is back at the start.
  const double t_end = steps * dt;
  const double ang = omega * t_end;
  const double ex = (v * std::sin(ang) - vy * (1 - std::cos(ang))) / omega;
  const double ey = (v * (1 - std::cos(ang)) + vy * std::sin(ang)) / omega;
  EXPECT_NEAR(plant.pose().x, start.x + c0 * ex - s0 * ey, 1e-9);
  EXPECT_NEAR(plant.pose().y, start.y + s0 * ex + c0 * ey, 1e-9);
  EXPECT_NEAR(radius, 0.7 / (0.9 * 0.4 / 0.55), 1e-3);  // ~1.07 m, creep adds < 0.1 mm
}

TEST(SkidSteerPlant, YawSlipReducesTheTurnRate) {
  PlantConfig cfg = slip_plant();
  cfg.lateral_creep = 0.0;
  SkidSteerPlant plant(cfg, {});
  const BodyVelocity b = plant.body_velocity(-0.2, 0.2);  // turn on the spot
  EXPECT_DOUBLE_EQ(b.v_x, 0.0);
  EXPECT_NEAR(b.omega, 0.9 * 0.4 / 0.55, 1e-12);
  EXPECT_DOUBLE_EQ(b.v_y, 0.0);
}

TEST(Route, LinesAndArcsHaveTheirClosedFormGeometry) {
  const std::vector<RouteSegment> segs{
      {RouteSegment::Kind::line, 10.0, 0.0, 0.0},
      {RouteSegment::Kind::arc, 0.0, 5.0, M_PI / 2},   // left quarter circle
      {RouteSegment::Kind::arc, 0.0, 4.0, -M_PI / 2},  // right quarter circle
  };
  const Route r({0.0, 0.0, 0.0}, segs, 0.01);
  EXPECT_NEAR(r.length(), 10.0 + 5.0 * M_PI / 2 + 4.0 * M_PI / 2, 1e-9);
  // End of the line, halfway round the first arc (centre (10, 5)), end of both arcs.
  const Pose2 a = r.at(10.0);
  EXPECT_NEAR(a.x, 10.0, 1e-9);
  EXPECT_NEAR(a.y, 0.0, 1e-9);
  const Pose2 b = r.at(10.0 + 5.0 * M_PI / 4);
  EXPECT_NEAR(b.x, 10.0 + 5.0 * std::sin(M_PI / 4), 1e-4);
  EXPECT_NEAR(b.y, 5.0 - 5.0 * std::cos(M_PI / 4), 1e-4);
  EXPECT_NEAR(b.yaw, M_PI / 4, 1e-3);
  const Pose2 e = r.at(r.length());
  EXPECT_NEAR(e.x, 15.0 + 4.0, 1e-6);  // after the left arc: (15, 5) heading north; right arc
  EXPECT_NEAR(e.y, 5.0 + 4.0, 1e-6);   // of radius 4 ends at (19, 9) heading east
  EXPECT_NEAR(e.yaw, 0.0, 1e-9);
  // Projection: a point 0.3 m left of the line at s = 4.
  const RouteProjection p = r.project(4.0, 0.3);
  EXPECT_NEAR(p.s, 4.0, 1e-9);
  EXPECT_NEAR(p.lateral, 0.3, 1e-9);
  const RouteProjection q = r.project(4.0, -0.2);
  EXPECT_NEAR(q.lateral, -0.2, 1e-9);
}

TEST(TeachAutopilot, DrivesTheRouteWithSlipWithinACentimetreOrTwo) {
  const std::vector<RouteSegment> segs{
      {RouteSegment::Kind::line, 8.0, 0.0, 0.0}, {RouteSegment::Kind::arc, 0.0, 6.0, M_PI / 2},
      {RouteSegment::Kind::line, 5.0, 0.0, 0.0}, {RouteSegment::Kind::arc, 0.0, 6.0, -M_PI / 3},
      {RouteSegment::Kind::line, 4.0, 0.0, 0.0},
  };
  const Route route({0.0, 0.0, 0.0}, segs);
  SkidSteerPlant plant(slip_plant(), {0.0, 0.0, 0.0});
  AutopilotConfig ac;
  ac.speed_mps = 0.8;
  TeachAutopilot pilot(route, ac);
  const double dt = 0.005;
  double max_lat = 0.0, max_speed = 0.0;
  int steps = 0;
  while (!pilot.finished() && steps < 200 * 120) {
    const WheelCommand w = pilot.update(plant.pose(), dt);
    plant.step(w.left_mps, w.right_mps, dt);
    const RouteProjection p =
        route.project(plant.pose().x, plant.pose().y, pilot.progress_m(), 3.0);
    max_lat = std::max(max_lat, std::abs(p.lateral));
    max_speed = std::max(max_speed, plant.velocity().v_x);
    ++steps;
  }
  ASSERT_TRUE(pilot.finished()) << "stopped short at s = " << pilot.progress_m();
  const Pose2 end = route.at(route.length());
  EXPECT_LT(std::hypot(plant.pose().x - end.x, plant.pose().y - end.y), 0.1);
  EXPECT_LT(max_lat, 0.05);  // pure pursuit cuts arcs by ~L^2 / (8 R): 1.2^2 / 48 = 3 cm
  EXPECT_NEAR(max_speed, 0.8, 0.01);
  // At 0.8 m/s the 28 m route takes ~35 s plus the ramps.
  EXPECT_NEAR(steps * dt, route.length() / 0.8 + 0.8 / 0.4, 2.0);
}

// Random slip: seeded, frozen while the wheels stand still, and over many seeds the along-track
// and heading errors of a straight drive have the variance of an integrated Gauss-Markov factor,
// Var ∫₀ᴸ f ds = 2 σ² ℓ² (L/ℓ - 1 + e^{-L/ℓ}) — about 2 σ² ℓ L, relazy's per-√m slip model.
TEST(SkidSteerPlant, RandomSlipIsSeededFrozenAtAStandstillAndIntegratesAsAGaussMarkovFactor) {
  const PlantConfig cfg;  // the scenario defaults
  ASSERT_GT(cfg.longitudinal_slip_sigma, 0.0);
  ASSERT_GT(cfg.heading_drift_sigma_rad_per_m, 0.0);
  const double v = 0.8, dt = 0.005, L = 20.0;
  const int steps = static_cast<int>(L / (v * dt) + 0.5);
  {
    SkidSteerPlant a(cfg, {}, 3), b(cfg, {}, 3), c(cfg, {}, 4);
    const double f0 = a.longitudinal_slip(), h0 = a.heading_drift();
    for (int i = 0; i < 1000; ++i) a.step(0.0, 0.0, dt);
    EXPECT_EQ(a.longitudinal_slip(), f0);
    EXPECT_EQ(a.heading_drift(), h0);
    EXPECT_EQ(a.pose().x, 0.0);
    for (int i = 0; i < steps; ++i) {
      a.step(v, v, dt);
      b.step(v, v, dt);
      c.step(v, v, dt);
    }
    EXPECT_EQ(a.pose().x, b.pose().x);
    EXPECT_EQ(a.pose().yaw, b.pose().yaw);
    EXPECT_NE(a.pose().yaw, c.pose().yaw);
  }
  const int runs = 400;
  double sx = 0, sxx = 0, sy = 0, syy = 0;
  for (int r = 0; r < runs; ++r) {
    SkidSteerPlant p(cfg, {}, 1000 + r);
    for (int i = 0; i < steps; ++i) p.step(v, v, dt);
    const double ex = p.distance_travelled() - L, eyaw = p.pose().yaw;
    sx += ex;
    sxx += ex * ex;
    sy += eyaw;
    syy += eyaw * eyaw;
  }
  const double var_x = sxx / runs - (sx / runs) * (sx / runs);
  const double var_yaw = syy / runs - (sy / runs) * (sy / runs);
  const double l = cfg.slip_correlation_m;
  const double k = 2.0 * l * l * (L / l - 1.0 + std::exp(-L / l));
  const double want_x = cfg.longitudinal_slip_sigma * cfg.longitudinal_slip_sigma * k;
  const double want_yaw = cfg.heading_drift_sigma_rad_per_m * cfg.heading_drift_sigma_rad_per_m * k;
  // 400 samples: the sample variance is within +-14 % (95 %) of the true one.
  EXPECT_NEAR(var_x, want_x, 0.2 * want_x);
  EXPECT_NEAR(var_yaw, want_yaw, 0.2 * want_yaw);
}

}  // namespace
}  // namespace relazy::sim
