#include "estimator/gnss/information_ledger.hpp"

#include <gtest/gtest.h>

namespace relazy::gnss {
namespace {

using Mat6 = Eigen::Matrix<double, 6, 6>;

// A window of fixes at times t0, t0 + 0.125, ... (exact in binary), all inliers of `fit`; equal σ.
GnssWindow window_from(double t0, int n, WindowFit& fit) {
  std::vector<GnssPoint> pts;
  for (int i = 0; i < n; ++i) {
    GnssPoint p;
    p.t = t0 + 0.125 * i;
    p.x = p.y = 0.0;
    p.sigma = 0.02;
    p.fix = msg::FixType::rtk_fixed;
    p.s = 0.1 * i;
    pts.push_back(p);
  }
  GnssWindow w;
  for (const GnssPoint& p : pts) w.push_live(p, 100.0);
  fit.status = PathErrorStatus::ok;
  fit.inlier.fill(0);
  for (int i = 0; i < n; ++i) fit.inlier[static_cast<std::size_t>(i)] = 1;
  return w;
}

PathError valid_error(const WindowFit& teach, const WindowFit& live) {
  PathError e;
  e.status = PathErrorStatus::ok;
  e.teach = teach;
  e.live = live;
  return e;
}

Mat6 iso(double var) {
  return Mat6::Identity() * var;
}

TEST(GnssInformationLedger, TheFirstTermCountsWhole) {
  GnssInformationLedger ledger(PathErrorConfig{}, 12.0);
  WindowFit tf, lf;
  const GnssWindow teach = window_from(100.0, 10, tf), live = window_from(500.0, 10, lf);
  const GnssTermShare s = ledger.share(valid_error(tf, lf), teach, live, 3.0, iso(1e-4));
  EXPECT_DOUBLE_EQ(s.teach, 1.0);
  EXPECT_DOUBLE_EQ(s.live, 1.0);
  EXPECT_DOUBLE_EQ(s.floor, 1.0);
}

TEST(GnssInformationLedger, ASlidingWindowSharesOnlyItsNewFixes) {
  GnssInformationLedger ledger(PathErrorConfig{}, 12.0);
  WindowFit tf, lf;
  const GnssWindow teach = window_from(100.0, 10, tf), live = window_from(500.0, 10, lf);
  ledger.commit(valid_error(tf, lf), teach, live, 3.0, iso(1e-4));
  // Next keyframe 0.3 m on: the same teach window (same vertex), the live window one fix on.
  WindowFit lf2;
  const GnssWindow live2 = window_from(500.125, 10, lf2);
  const GnssTermShare s =
      ledger.share(valid_error(tf, lf2), teach, live2, 3.3, iso(1e-4));  // nothing forgotten
  EXPECT_NEAR(s.live, 0.1, 1e-12);          // 1 of 10 equal fixes is new
  EXPECT_EQ(s.teach, 0.0);                  // no teach fix is new
  EXPECT_NEAR(s.floor, 0.3 / 12.0, 1e-12);  // 0.3 m of the floor's 12 m
  EXPECT_FALSE(s.any());                    // so no term at all
}

TEST(GnssInformationLedger, WhatThePriorForgotCountsAgain) {
  GnssInformationLedger ledger(PathErrorConfig{}, 12.0);
  WindowFit tf, lf;
  const GnssWindow teach = window_from(100.0, 10, tf), live = window_from(500.0, 10, lf);
  ledger.commit(valid_error(tf, lf), teach, live, 3.0, iso(1e-4));
  WindowFit tf2, lf2;
  const GnssWindow teach2 = window_from(100.625, 10, tf2), live2 = window_from(500.125, 10, lf2);
  // Odometry doubled the variance in x and y, less in yaw: the prior keeps at most 1/2 of what
  // it was told (x, y), 1/1.25 in yaw — the largest, 0.8, rules.
  Mat6 prior = iso(2e-4);
  prior(5, 5) = 1.25e-4;
  const GnssTermShare s = ledger.share(valid_error(tf2, lf2), teach2, live2, 3.3, prior);
  const double r = 0.8;
  EXPECT_NEAR(s.live, 0.1 + 0.9 * (1 - r), 1e-9);
  EXPECT_NEAR(s.teach, 0.5 + 0.5 * (1 - r), 1e-9);  // 5 of 10 teach fixes are new
  EXPECT_NEAR(s.floor, 0.025 + 0.975 * (1 - r), 1e-9);
  EXPECT_TRUE(s.any());
}

TEST(GnssInformationLedger, OutliersAreNotCounted) {
  GnssInformationLedger ledger(PathErrorConfig{}, 12.0);
  WindowFit tf, lf;
  const GnssWindow teach = window_from(100.0, 10, tf), live = window_from(500.0, 10, lf);
  lf.inlier[9] = 0;  // the newest live fix was an outlier: not fused
  ledger.commit(valid_error(tf, lf), teach, live, 3.0, iso(1e-4));
  WindowFit lf2;
  const GnssWindow live2 = window_from(500.125, 10, lf2);  // 500.125 .. 501.25
  const GnssTermShare s = ledger.share(valid_error(tf, lf2), teach, live2, 3.3, iso(1e-4));
  EXPECT_NEAR(s.live, 0.2, 1e-12);  // the old outlier (501.125) and the newest fix are new
}

}  // namespace
}  // namespace relazy::gnss
