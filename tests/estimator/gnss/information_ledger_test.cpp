#include "estimator/gnss/information_ledger.hpp"

#include <gtest/gtest.h>

#include <cmath>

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


// A float live window's bias (WindowFit::t_bias) is shared by the terms that follow within its
// correlation time: each adds h = (1 − ρ)/(1 + ρ), ρ = exp(−Δt/τ), of it (plus what the prior
// forgot), however small (the bias part then enters large, the rest of the term as it is); a
// window back in RTK fixed ends the episode, and the next bias counts whole.
TEST(GnssInformationLedger, AFloatBiasCountsByItsCorrelationTime) {
  PathErrorConfig cfg;
  cfg.bias_correlation_s = 60.0;
  GnssInformationLedger ledger(cfg, 12.0);
  WindowFit tf, lf;
  const GnssWindow teach = window_from(100.0, 10, tf), live = window_from(500.0, 10, lf);
  lf.t_bias = 500.5;
  GnssTermShare s = ledger.share(valid_error(tf, lf), teach, live, 3.0, iso(1e-4));
  EXPECT_DOUBLE_EQ(s.live_bias, 1.0);  // the first
  EXPECT_DOUBLE_EQ(s.teach_bias, 1.0);  // no teach bias: nothing to share
  ledger.commit(valid_error(tf, lf), teach, live, 3.0, iso(1e-4));

  auto h = [](double dt) {
    const double rho = std::exp(-dt / 60.0);
    return (1 - rho) / (1 + rho);
  };
  WindowFit lf2;
  const GnssWindow live2 = window_from(502.0, 10, lf2);
  lf2.t_bias = 502.5;  // 2 s later: h = 0.0167
  s = ledger.share(valid_error(tf, lf2), teach, live2, 4.6, iso(1e-4));  // nothing forgotten
  EXPECT_NEAR(s.live_bias, h(2.0), 1e-12);
  ledger.commit(valid_error(tf, lf2), teach, live2, 4.6, iso(1e-4));

  WindowFit lf3;
  const GnssWindow live3 = window_from(503.0, 10, lf3);
  lf3.t_bias = 503.5;  // 1 s on: h = 0.0083, below the kMinShare that drops whole terms
  s = ledger.share(valid_error(tf, lf3), teach, live3, 5.4, iso(1e-4));
  EXPECT_NEAR(s.live_bias, h(1.0), 1e-12);
  ledger.commit(valid_error(tf, lf3), teach, live3, 5.4, iso(1e-4));
  WindowFit lf4;
  const GnssWindow live4 = window_from(504.0, 10, lf4);
  lf4.t_bias = 504.5;  // 1 s after the last that fused it
  s = ledger.share(valid_error(tf, lf4), teach, live4, 6.2, iso(1e-4));
  EXPECT_NEAR(s.live_bias, h(1.0), 1e-12);
  // What the prior forgot counts again, as for the fixes: r = 0.5.
  s = ledger.share(valid_error(tf, lf4), teach, live4, 6.2, iso(2e-4));
  EXPECT_NEAR(s.live_bias, h(1.0) + (1 - h(1.0)) * 0.5, 1e-9);
  // Back in RTK fixed: the episode ends, the next float bias is new.
  WindowFit lf5;
  const GnssWindow live5 = window_from(505.0, 10, lf5);
  ledger.commit(valid_error(tf, lf5), teach, live5, 7.0, iso(1e-4));
  WindowFit lf6;
  const GnssWindow live6 = window_from(506.0, 10, lf6);
  lf6.t_bias = 506.5;
  s = ledger.share(valid_error(tf, lf6), teach, live6, 7.8, iso(1e-4));
  EXPECT_DOUBLE_EQ(s.live_bias, 1.0);
}

}  // namespace
}  // namespace relazy::gnss
