#include "estimator/gnss/gnss_window.hpp"

#include <gtest/gtest.h>

#include <vector>

#include "tests/support/alloc_counter.hpp"

namespace relazy::gnss {
namespace {

GnssPoint point(double t, double s) {
  GnssPoint p;
  p.t = t;
  p.x = 100.0 + s;
  p.y = 200.0;
  p.sigma = 0.02;
  p.fix = msg::FixType::rtk_fixed;
  p.s = s;
  return p;
}

TEST(GnssWindow, RecallTeachKeepsPointsWithinHalfWidthInTimeOrder) {
  std::vector<GnssPoint> teach;
  // Out of time order on purpose, s from -1 m to +1 m in 0.1 m steps (t = s + 10).
  for (int k = 10; k >= -10; --k) teach.push_back(point(10.0 + 0.1 * k, 0.1 * k));
  GnssWindow w;
  w.recall_teach(teach, 0.5);
  ASSERT_EQ(w.size(), 11);  // s = -0.5 .. 0.5
  for (int i = 0; i < w.size(); ++i) {
    EXPECT_LE(std::abs(w[i].s), 0.5 + 1e-12);
    if (i > 0) {
      EXPECT_GT(w[i].t, w[i - 1].t);
    }
  }
  EXPECT_FALSE(w.truncated());
}

TEST(GnssWindow, RecallTeachBeyondCapacityKeepsThePointsNearestTheVertex) {
  std::vector<GnssPoint> teach;
  const int n = 3 * GnssWindow::kCapacity;
  for (int k = 0; k < n; ++k) {
    const double s = -0.5 + 1.0 * k / (n - 1);
    teach.push_back(point(s, s));
  }
  GnssWindow w;
  w.recall_teach(teach, 0.5);
  ASSERT_EQ(w.size(), GnssWindow::kCapacity);
  EXPECT_TRUE(w.truncated());
  // The kept points are the kCapacity smallest |s|: all within the central third (+ one step).
  const double step = 1.0 / (n - 1);
  for (int i = 0; i < w.size(); ++i) EXPECT_LE(std::abs(w[i].s), 0.5 / 3.0 + step);
  for (int i = 1; i < w.size(); ++i) EXPECT_GT(w[i].t, w[i - 1].t);
}

TEST(GnssWindow, PushLiveKeepsTheLastWidthMetresTravelled) {
  GnssWindow w;
  // 1 m/s, 10 Hz: s = t.
  for (int k = 0; k <= 50; ++k) w.push_live(point(0.1 * k, 0.1 * k), 1.0);
  ASSERT_EQ(w.size(), 11);  // s in [4.0, 5.0]
  EXPECT_NEAR(w[0].s, 4.0, 1e-9);
  EXPECT_NEAR(w[w.size() - 1].s, 5.0, 1e-9);
  // The keyframe 0.3 m further on: the window keeps s >= 4.3.
  w.trim_live(5.3, 1.0);
  EXPECT_EQ(w.size(), 8);
  EXPECT_NEAR(w[0].s, 4.3, 1e-9);
}

TEST(GnssWindow, PushLiveWhenFullDropsTheOldestWithoutAllocating) {
  GnssWindow w;
  test::AllocCounter allocs;
  // A stationary-odometry window (s constant) never trims by distance: capacity bounds it.
  for (int k = 0; k < 2 * GnssWindow::kCapacity; ++k) w.push_live(point(0.1 * k, 0.0), 1.0);
  EXPECT_EQ(allocs.count(), 0u);
  EXPECT_EQ(w.size(), GnssWindow::kCapacity);
  EXPECT_TRUE(w.truncated());
  EXPECT_NEAR(w[0].t, 0.1 * GnssWindow::kCapacity, 1e-9);
}

TEST(GnssWindow, LateFixIsInsertedInTimeOrder) {
  GnssWindow w;
  w.push_live(point(1.0, 1.0), 5.0);
  w.push_live(point(3.0, 3.0), 5.0);
  w.push_live(point(2.0, 2.0), 5.0);
  ASSERT_EQ(w.size(), 3);
  EXPECT_EQ(w[1].t, 2.0);
}

TEST(PathDistance, InterpolatesTheTeachEdgesInTime) {
  // Vertices at t = 0, 1, 3 with distances 0, 0.5, 2.5 (edges of 0.5 m and 2 m).
  const std::vector<double> vt{0.0, 1.0, 3.0}, vs{0.0, 0.5, 2.5};
  EXPECT_DOUBLE_EQ(path_distance_at(0.5, vt, vs), 0.25);
  EXPECT_DOUBLE_EQ(path_distance_at(1.0, vt, vs), 0.5);
  EXPECT_DOUBLE_EQ(path_distance_at(2.0, vt, vs), 1.5);
  EXPECT_DOUBLE_EQ(path_distance_at(-1.0, vt, vs), -0.5);  // extrapolated with the first edge
  EXPECT_DOUBLE_EQ(path_distance_at(4.0, vt, vs), 3.5);    // and the last
  EXPECT_DOUBLE_EQ(path_distance_at(7.0, std::span<const double>(vt).first(1),
                                    std::span<const double>(vs).first(1)),
                   0.0);
  // Relative to vertex 1, then recalled within ±0.5 m of it.
  std::vector<GnssPoint> fixes;
  for (int k = 0; k <= 30; ++k) fixes.push_back(point(0.1 * k, 0.0));
  assign_path_distance(fixes, vt, vs, 0.5);
  EXPECT_DOUBLE_EQ(fixes[10].s, 0.0);
  EXPECT_NEAR(fixes[20].s, 1.0, 1e-12);
  GnssWindow w;
  w.recall_teach(fixes, 0.501);  // (a hair over 0.5 m: the end fixes are exactly at ±0.5 m)
  // t in [0, 1] covers s in [-0.5, 0]; t in [1, 1.5] covers s in [0, 0.5].
  ASSERT_EQ(w.size(), 16);
  EXPECT_NEAR(w[0].t, 0.0, 1e-12);
  EXPECT_NEAR(w[w.size() - 1].t, 1.5, 1e-12);
}

TEST(FixQualityRank, OrdersFixTypesByPositionQuality) {
  using msg::FixType;
  EXPECT_LT(fix_quality_rank(FixType::none), fix_quality_rank(FixType::single));
  EXPECT_LT(fix_quality_rank(FixType::single), fix_quality_rank(FixType::dgps));
  EXPECT_LT(fix_quality_rank(FixType::dgps), fix_quality_rank(FixType::rtk_float));
  EXPECT_LT(fix_quality_rank(FixType::rtk_float), fix_quality_rank(FixType::rtk_fixed));
  EXPECT_EQ(fix_quality_rank(FixType::dead_reckoning), 0);
  EXPECT_EQ(fix_quality_rank(FixType::manual), 0);
}

}  // namespace
}  // namespace relazy::gnss
