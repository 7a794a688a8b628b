// The path-tracking error on real receiver output: gpsd's nmea-rtk.log (a Trimble at 10 Hz, first
// a short DGPS walk with a real 1.4 m jump, later RTK-fixed and standing still), decoded by
// hal/gnss and projected by estimator/gnss/utm, as the localizer will see it.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <string>
#include <vector>

#include "estimator/gnss/path_error.hpp"
#include "estimator/gnss/utm.hpp"
#include "hal/gnss/gnss_decoder.hpp"
#include "tests/support/shared_data.hpp"

namespace relazy::gnss {
namespace {

// Every fix of the capture as a GnssPoint (t: UTC seconds of the day, as the receiver gives it).
std::vector<GnssPoint> decode_capture(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::vector<GnssPoint> out;
  hal::gnss::GnssDecoder decoder;
  UtmProjection utm;
  auto sink = [&](const msg::GnssFix& f) {
    if (f.fix == msg::FixType::none || !std::isfinite(f.lat_deg)) return;
    GnssPoint p;
    if (!utm.forward(f.lat_deg, f.lon_deg, p.x, p.y)) return;
    p.t = std::fmod(f.t_utc, 86400.0);
    p.sigma = f.sigma_h_m;
    p.fix = f.fix;
    out.push_back(p);
  };
  std::string line;
  msg::MonoNs t = 0;
  while (std::getline(in, line)) {
    if (!line.empty() && line[0] == '#') continue;  // gpsd's comment lines are not receiver bytes
    line += "\n";
    decoder.feed(reinterpret_cast<const std::uint8_t*>(line.data()), line.size(), ++t, sink);
  }
  decoder.finish(++t, sink);
  return out;
}

// Fixes with t in [t0, t1]; s: the distance between consecutive fixes (the tool's odometry
// stand-in), which is what a live window without wheel odometry would have.
std::vector<GnssPoint> segment(const std::vector<GnssPoint>& all, double t0, double t1) {
  std::vector<GnssPoint> out;
  for (const GnssPoint& p : all) {
    if (p.t < t0 - 1e-6 || p.t > t1 + 1e-6) continue;
    GnssPoint q = p;
    q.s = out.empty() ? 0.0 : out.back().s + std::hypot(p.x - out.back().x, p.y - out.back().y);
    out.push_back(q);
  }
  return out;
}

GnssWindow window_of(const std::vector<GnssPoint>& pts) {
  GnssWindow w;
  for (const GnssPoint& p : pts) w.push_live(p, 1e9);
  return w;
}

class RealCapture : public ::testing::Test {
 protected:
  void SetUp() override {
    RELAZY_REQUIRE_DATA("gnss/gpsd/nmea-rtk.log");
    fixes_ = decode_capture(test::shared_data_path("gnss/gpsd/nmea-rtk.log"));
    ASSERT_GT(fixes_.size(), 100u);
  }
  static constexpr double kWalkStart = 13 * 3600 + 28 * 60 + 19.6;  // 13:28:19.6, DGPS
  static constexpr double kRtkStart = 13 * 3600 + 39 * 60 + 0.3;    // 13:39:00.3, RTK fixed
  std::vector<GnssPoint> fixes_;
};

TEST_F(RealCapture, DgpsWalkIsBelowTheConfiguredMinimumFix) {
  const std::vector<GnssPoint> walk = segment(fixes_, kWalkStart + 0.3, kWalkStart + 1.2);
  ASSERT_GE(walk.size(), 9u);
  for (const GnssPoint& p : walk) EXPECT_EQ(p.fix, msg::FixType::dgps);
  PathErrorConfig cfg;  // min_fix rtk_float, as in config/sim.yaml
  const WindowFit f = fit_window(window_of(walk), walk.back().t, DriveDirection::forward, cfg);
  EXPECT_EQ(f.status, PathErrorStatus::fix_quality_below_minimum);
}

TEST_F(RealCapture, TheRealJumpIsRejectedAndTheWalkIsFitted) {
  // 13:28:19.7 - 20.6: the receiver starts moving; the 19.8 fix jumps 1.4 m south and back.
  const std::vector<GnssPoint> walk = segment(fixes_, kWalkStart + 0.1, kWalkStart + 1.0);
  ASSERT_EQ(walk.size(), 10u);
  const GnssWindow w = window_of(walk);
  int jump = -1;
  for (int i = 0; i < w.size(); ++i) {
    if (std::abs(w[i].t - (kWalkStart + 0.2)) < 1e-3) jump = i;
  }
  ASSERT_GE(jump, 0);
  PathErrorConfig cfg;
  cfg.min_fix = msg::FixType::dgps;
  const WindowFit f = fit_window(w, walk.back().t, DriveDirection::forward, cfg);
  ASSERT_EQ(f.status, PathErrorStatus::ok) << to_string(f.status);
  EXPECT_EQ(f.inlier[static_cast<std::size_t>(jump)], 0);
  EXPECT_GE(f.inliers, 6);
  // Walking pace: the fitted speed is 1.7 m/s; the receiver's own RMC speed is 1.1-1.7 m/s here.
  const double speed = std::hypot(f.beta_x, f.beta_y);
  EXPECT_GT(speed, 0.7);
  EXPECT_LT(speed, 2.0);
}

TEST_F(RealCapture, ErrorOfARigidlyMovedCopyOfRealFixesIsThatMotion) {
  // The live window is the real walk moved by a known planar motion G (rotation α about the first
  // fix, then a translation) and 100 s later: the estimate must be exactly the motion, real noise
  // and the real outlier included (RANSAC and least squares are equivariant).
  const std::vector<GnssPoint> teach_pts = segment(fixes_, kWalkStart + 0.1, kWalkStart + 1.0);
  const double alpha = 0.5, tx = 0.7, ty = -0.4, dt = 100.0;
  const double c = std::cos(alpha), s = std::sin(alpha);
  const double ox = teach_pts.front().x, oy = teach_pts.front().y;
  auto G = [&](double x, double y) {
    return Eigen::Vector2d(ox + c * (x - ox) - s * (y - oy) + tx,
                           oy + s * (x - ox) + c * (y - oy) + ty);
  };
  std::vector<GnssPoint> live_pts = teach_pts;
  for (GnssPoint& p : live_pts) {
    const Eigen::Vector2d g = G(p.x, p.y);
    p.x = g.x();
    p.y = g.y();
    p.t += dt;
  }
  PathErrorConfig cfg;
  cfg.min_fix = msg::FixType::dgps;
  const double t_m = teach_pts[5].t;
  const PathError e =
      compute_path_error(window_of(teach_pts), t_m, DriveDirection::forward, window_of(live_pts),
                         t_m + dt, DriveDirection::forward, cfg);
  ASSERT_TRUE(e.valid()) << to_string(e.status) << " " << to_string(e.side);
  // p_q = G p_m, θ_q = θ_m + α: r = C_q0 (p_m − G p_m), yaw = −α.
  const Eigen::Vector2d pm(e.teach.x, e.teach.y), pq = G(pm.x(), pm.y());
  const double th_q = e.teach.theta + alpha;
  const Eigen::Vector2d d = pm - pq;
  EXPECT_NEAR(e.x, std::cos(th_q) * d.x() + std::sin(th_q) * d.y(), 1e-6);
  EXPECT_NEAR(e.y, -std::sin(th_q) * d.x() + std::cos(th_q) * d.y(), 1e-6);
  EXPECT_NEAR(e.yaw, -alpha, 1e-9);
  EXPECT_EQ(e.teach.inliers, e.live.inliers);
}

TEST_F(RealCapture, StandingStillWithRtkIsTooLittleMotion) {
  const std::vector<GnssPoint> still = segment(fixes_, kRtkStart, kRtkStart + 1.2);
  ASSERT_GE(still.size(), 10u);
  double spread = 0.0;
  for (const GnssPoint& p : still) {
    EXPECT_EQ(p.fix, msg::FixType::rtk_fixed);
    spread = std::max(spread, std::hypot(p.x - still[0].x, p.y - still[0].y));
  }
  EXPECT_LT(spread, 0.02);  // a real RTK receiver standing still
  const WindowFit f = fit_window(window_of(still), still.back().t, DriveDirection::forward, {});
  EXPECT_EQ(f.status, PathErrorStatus::too_little_motion);
}

}  // namespace
}  // namespace relazy::gnss
