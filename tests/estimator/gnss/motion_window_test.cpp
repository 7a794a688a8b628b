// Motion-compensated GNSS windows (estimator/gnss/motion_window.hpp) against the paper's
// constant-velocity regression (path_error.hpp) and the synthetic drives' truth.
#include "estimator/gnss/motion_window.hpp"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "estimator/lie/se3.hpp"
#include "tests/estimator/gnss/synthetic_drive.hpp"
#include "tests/support/alloc_counter.hpp"

namespace relazy::gnss {
namespace {

using test::Drive;
using test::FixModel;

constexpr double kDeg = M_PI / 180.0;

Eigen::Matrix4d planar(const test::Pose2& p) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T(0, 0) = std::cos(p.theta);
  T(0, 1) = -std::sin(p.theta);
  T(1, 0) = std::sin(p.theta);
  T(1, 1) = std::cos(p.theta);
  T(0, 3) = p.p.x();
  T(1, 3) = p.p.y();
  return T;
}

// Odometry of a drive: vehicle poses in the key vehicle frame (the drive's pose at t_key), sampled
// at `rate_hz` over [t0, t1] (what repeat VO or the teach edges give, here exact).
std::vector<PoseSample> odometry(const Drive& d, double t_key, double t0, double t1,
                                 double rate_hz = 15.0) {
  std::vector<PoseSample> out;
  const Eigen::Matrix4d T_w_key_inv = planar(d.pose(t_key)).inverse();
  for (double t = t0; t <= t1 + 1e-9; t += 1.0 / rate_hz)
    out.push_back({t, T_w_key_inv * planar(d.pose(t))});
  return out;
}

WindowFit odometry_fit(const GnssWindow& w, const Drive& d, double t_key,
                       const PathErrorConfig& cfg) {
  const std::vector<PoseSample> poses =
      odometry(d, t_key, w[0].t - 0.2, std::max(w[w.size() - 1].t, t_key) + 0.2);
  std::vector<Eigen::Vector2d> a(static_cast<std::size_t>(w.size()));
  EXPECT_EQ(predict_antenna_track(w, poses, cfg.T_vehicle_antenna, 0.5, 0.5, a), w.size());
  return fit_window_odometry(w, a, t_key, cfg);
}

// The paper's eqs. (3)-(5) and the odometry model on a straight line at constant speed: the same
// heading for any noise (θ = atan2(Σ w Δt Δy, Σ w Δt Δx) in both), the same position when the
// odometry speed equals the fitted speed (noise-free fixes), with a lever arm, forwards and in
// reverse.
TEST(MotionWindow, StraightLineAtConstantSpeedEqualsThePaperRegression) {
  for (int direction : {1, -1}) {
    for (double heading : {0.0, 0.7, -2.5}) {
      Drive d;
      d.heading0 = heading;
      d.speed = 0.8;
      d.t0 = 30.0;
      d.direction = direction;
      FixModel m;
      m.lever = Eigen::Vector3d(0.4, -0.2, 0.8);
      PathErrorConfig cfg;
      cfg.T_vehicle_antenna.block<3, 1>(0, 3) = m.lever;
      const DriveDirection dir = direction > 0 ? DriveDirection::forward : DriveDirection::reverse;
      SCOPED_TRACE(testing::Message() << "direction " << direction << " heading " << heading);
      // Noise-free: both exact.
      const GnssWindow w =
          test::live_window(test::live_fixes(d, 30.0, 1.0, m, nullptr), d.speed * 30.0, 1.0);
      const WindowFit cv = fit_window(w, 30.0, dir, cfg);
      const WindowFit od = odometry_fit(w, d, 30.0, cfg);
      ASSERT_EQ(cv.status, PathErrorStatus::ok);
      ASSERT_EQ(od.status, PathErrorStatus::ok);
      const test::Pose2 truth = d.pose(30.0);
      // (1e-9: the UTM coordinates' rounding, 5e5 m at 1e-16 relative, over 1 m windows)
      EXPECT_NEAR(od.x, cv.x, 1e-8);
      EXPECT_NEAR(od.y, cv.y, 1e-8);
      EXPECT_NEAR(wrap_angle(od.theta - cv.theta), 0.0, 1e-9);
      EXPECT_NEAR(od.x, truth.p.x(), 1e-8);
      EXPECT_NEAR(od.y, truth.p.y(), 1e-8);
      EXPECT_NEAR(wrap_angle(od.theta - truth.theta), 0.0, 1e-9);
      // With noise (well inside the reported σ, so no fix is down-weighted): the same heading.
      m.noise = 0.005;
      m.sigma = 0.02;
      std::mt19937_64 rng(11);
      for (int trial = 0; trial < 20; ++trial) {
        const GnssWindow wn =
            test::live_window(test::live_fixes(d, 30.0, 1.0, m, &rng), d.speed * 30.0, 1.0);
        const WindowFit cvn = fit_window(wn, 30.0, dir, cfg);
        const WindowFit odn = odometry_fit(wn, d, 30.0, cfg);
        ASSERT_EQ(cvn.status, PathErrorStatus::ok);
        ASSERT_EQ(odn.status, PathErrorStatus::ok);
        ASSERT_EQ(cvn.inliers, odn.inliers);
        EXPECT_NEAR(wrap_angle(odn.theta - cvn.theta), 0.0, 1e-9);
        // Position differs only by (|β| − v)(t_key − t̄) along the heading.
        const double speed_cv = std::hypot(cvn.beta_x, cvn.beta_y);
        const Eigen::Vector2d along(std::cos(cvn.theta), std::sin(cvn.theta));
        const double travel = direction > 0 ? 1.0 : -1.0;
        const Eigen::Vector2d expected = Eigen::Vector2d(cvn.x, cvn.y) -
                                         travel * (speed_cv - d.speed) * (30.0 - cvn.t_bar) * along;
        EXPECT_NEAR(odn.x, expected.x(), 1e-6);
        EXPECT_NEAR(odn.y, expected.y(), 1e-6);
      }
    }
  }
}

// Arcs of radius 5-50 m: the live window of the last metre, the teach window centred on the
// vertex. The constant-velocity live heading is the antenna's chord direction, that of W/2 ago
// turned forward by the lever arm's lead (an antenna a metres ahead of the axle moves in the
// direction the vehicle will have a metres on): it lags by κ (W/2 − a), W/(2R) with the antenna
// over the axle. The odometry model's heading is the heading at the keyframe (within 0.1°), and
// so is the path-tracking error.
TEST(MotionWindow, ArcsHaveNoHeadingLagWhileConstantVelocityLagsByHalfTheWindow) {
  const double width = 1.0;
  double worst_od = 0.0;
  for (const Eigen::Vector3d& lever :
       {Eigen::Vector3d(0.0, 0.0, 0.7), Eigen::Vector3d(0.3, 0.1, 0.7)}) {
    for (double radius : {5.0, 8.0, 20.0, 50.0}) {
      for (int turn : {1, -1}) {
        Drive teach;
        teach.heading0 = 0.4;
        teach.speed = 1.0;
        teach.curvature = turn / radius;
        teach.t0 = 20.0;
        // The live run: the same circle 0.1 m inside/outside, slower, keyframe 0.2 m past m.
        Drive live = teach;
        const double lateral = 0.1;
        const double r_live = radius - turn * lateral;
        const Eigen::Vector2d c =
            teach.p0 + radius * turn * Eigen::Vector2d(-std::sin(0.4), std::cos(0.4));
        const double h = 0.4 + turn * 0.2 / radius;
        live.heading0 = h;
        live.speed = 0.6;
        live.curvature = turn / r_live;
        live.t0 = 50.0;
        live.p0 = c + r_live * turn * Eigen::Vector2d(std::sin(h), -std::cos(h));
        FixModel m;
        m.lever = lever;
        PathErrorConfig cfg;
        cfg.T_vehicle_antenna.block<3, 1>(0, 3) = m.lever;
        const GnssWindow tw =
            test::teach_window(test::teach_fixes(teach, 20.0, width / 2, m, nullptr), width / 2);
        const GnssWindow lw = test::live_window(test::live_fixes(live, 50.0, width, m, nullptr),
                                                live.speed * 50.0, width);
        const auto truth = test::true_path_error(teach.pose(20.0), live.pose(50.0));
        SCOPED_TRACE(testing::Message()
                     << "R " << radius << " turn " << turn << " lever x " << lever.x());

        const PathError cv = compute_path_error(tw, 20.0, DriveDirection::forward, lw, 50.0,
                                                DriveDirection::forward, cfg);
        ASSERT_TRUE(cv.valid());
        const double lag = turn * (width / 2.0 - lever.x()) / r_live;
        EXPECT_NEAR(cv.live.theta - live.pose(50.0).theta, -lag, 0.1 * std::abs(lag));
        if (lever.x() == 0.0) {
          EXPECT_NEAR(cv.yaw - truth.yaw, turn * width / (2.0 * r_live),
                      0.1 * width / (2 * r_live));
        }

        const PathError od = combine_window_fits(odometry_fit(tw, teach, 20.0, cfg),
                                                 odometry_fit(lw, live, 50.0, cfg));
        ASSERT_TRUE(od.valid()) << to_string(od.status);
        EXPECT_LT(std::abs(od.yaw - truth.yaw), 0.1 * kDeg);
        EXPECT_LT(std::abs(wrap_angle(od.live.theta - live.pose(50.0).theta)), 0.1 * kDeg);
        EXPECT_LT(std::abs(wrap_angle(od.teach.theta - teach.pose(20.0).theta)), 0.1 * kDeg);
        EXPECT_NEAR(od.x, truth.x, 1e-3);
        EXPECT_NEAR(od.y, truth.y, 1e-3);
        worst_od = std::max(worst_od, std::abs(od.yaw - truth.yaw));
      }
    }
  }
  std::printf("arcs R 5-50 m: odometry-window yaw error <= %.2e deg\n", worst_od / kDeg);
}

// Outliers: RANSAC then DCS keep the fit on the inliers; with RTK-like noise the heading and
// position errors are consistent with the fit's covariance (NEES of (x, y, θ) near 3).
TEST(MotionWindow, OutliersAreRejectedAndCovarianceMatchesScatter) {
  Drive d;
  d.heading0 = 1.0;
  d.speed = 0.7;
  d.curvature = 1.0 / 8.0;
  d.t0 = 40.0;
  FixModel m;
  m.noise = 0.02;
  m.sigma = 0.02;
  m.outlier_probability = 0.2;
  PathErrorConfig cfg;
  std::mt19937_64 rng(5);
  const test::Pose2 truth = d.pose(40.0);
  double nees = 0.0;
  int n = 0;
  for (int trial = 0; trial < 400; ++trial) {
    const GnssWindow w =
        test::live_window(test::live_fixes(d, 40.0, 1.0, m, &rng), d.speed * 40.0, 1.0);
    const WindowFit f = odometry_fit(w, d, 40.0, cfg);
    if (f.status != PathErrorStatus::ok) continue;
    const Eigen::Vector3d e(f.x - truth.p.x(), f.y - truth.p.y(),
                            wrap_angle(f.theta - truth.theta));
    ASSERT_LT(std::hypot(e.x(), e.y()), 0.1) << "trial " << trial;
    nees += e.dot(f.cov_pose.ldlt().solve(e));
    ++n;
  }
  EXPECT_GE(n, 390);
  nees /= n;
  std::printf("odometry window, 20%% outliers: mean NEES %.2f over %d windows\n", nees, n);
  // With DCS and the χ² scaling the covariance is conservative, never optimistic.
  EXPECT_GT(nees, 1.5);
  EXPECT_LT(nees, 3.6);
}

TEST(MotionWindow, StationaryRobotIsTooLittleMotion) {
  Drive d;
  d.speed = 1e-4;
  d.t0 = 10.0;
  FixModel m;
  PathErrorConfig cfg;
  GnssWindow w;
  for (double t = 8.0; t <= 10.0; t += 0.1) w.push_live(test::make_fix(d, t, 0.0, m, nullptr), 1.0);
  EXPECT_EQ(odometry_fit(w, d, 10.0, cfg).status, PathErrorStatus::too_little_motion);
}

TEST(MotionWindow, FixesOutsideTheOdometryAreUnusable) {
  Drive d;
  d.t0 = 10.0;
  FixModel m;
  PathErrorConfig cfg;
  const GnssWindow w =
      test::live_window(test::live_fixes(d, 10.0, 1.0, m, nullptr), d.speed * 10.0, 1.0);
  // Odometry only for the last 0.3 s: the older fixes have no predicted antenna position.
  const std::vector<PoseSample> poses = odometry(d, 10.0, 9.7, 10.0);
  std::vector<Eigen::Vector2d> a(static_cast<std::size_t>(w.size()));
  const int usable = predict_antenna_track(w, poses, cfg.T_vehicle_antenna, 0.5, 0.05, a);
  EXPECT_LT(usable, w.size());
  EXPECT_GE(usable, 3);
  for (int i = 0; i < w.size(); ++i)
    EXPECT_EQ(a[static_cast<std::size_t>(i)].allFinite(), w[i].t >= 9.65) << w[i].t;
  EXPECT_EQ(fit_window_odometry(w, a, 10.0, cfg).status, PathErrorStatus::too_little_motion);
}

// Odometry with a random walk away from the key, as repeat VO, wheels or the teach edges give it:
// samples every 1/rate_hz s over [t0, t1], one at t_key; each step from a sample to the next one
// farther from the key gets a left perturbation ε ~ N(0, q ds) (q per metre driven: x, y, z,
// roll, pitch, yaw), and each sample carries the covariance the steps add up to,
// Σ_far = Σ_near + Ad(T̃_key,near) q ds Ad(T̃_key,near)ᵀ.
std::vector<PoseSample> noisy_odometry(const Drive& d, double t_key, double t0, double t1,
                                       const lie::Vec6& q_per_m, std::mt19937_64& rng,
                                       double rate_hz = 15.0) {
  std::normal_distribution<double> n01(0.0, 1.0);
  const Eigen::Matrix4d T_w_key_inv = planar(d.pose(t_key)).inverse();
  auto truth = [&](double t) -> Eigen::Matrix4d { return T_w_key_inv * planar(d.pose(t)); };
  std::vector<PoseSample> before, after;
  for (int side : {-1, 1}) {
    std::vector<PoseSample>& out = side < 0 ? before : after;
    PoseSample near{t_key, Eigen::Matrix4d::Identity(), lie::Mat6::Zero()};
    for (double t = t_key + side / rate_hz; side < 0 ? t >= t0 - 1e-9 : t <= t1 + 1e-9;
         t += side / rate_hz) {
      const Eigen::Matrix4d T_near_far = truth(near.t).inverse() * truth(t);
      const double ds = T_near_far.topRightCorner<3, 1>().norm();
      lie::Vec6 eps;
      for (int k = 0; k < 6; ++k) eps(k) = std::sqrt(q_per_m(k) * ds) * n01(rng);
      const lie::Mat6 A = lie::se3_adjoint(near.T_key_vehicle);
      PoseSample far{t, near.T_key_vehicle * lie::se3_exp(eps) * T_near_far,
                     near.cov + A * lie::Mat6(ds * q_per_m.asDiagonal()) * A.transpose()};
      out.push_back(far);
      near = far;
    }
  }
  std::vector<PoseSample> all(before.rbegin(), before.rend());
  all.push_back({t_key, Eigen::Matrix4d::Identity(), lie::Mat6::Zero()});
  all.insert(all.end(), after.begin(), after.end());
  return all;
}

// The odometry's own error across a window, through the fit (WindowFit::cov_odometry): with poor
// odometry (wheels in the dark: 3 cm along, 1 cm across and 1° per √m) and good fixes (5 mm),
// a trailing live window and a centred teach window on a curve have a NEES of (x, y, θ) near 3
// (χ²(3)); the same fits with the odometry taken as exact are overconfident, their heading most.
TEST(MotionWindow, TheOdometrysErrorAcrossTheWindowIsInItsCovariance) {
  Drive d;
  d.heading0 = 0.4;
  d.speed = 0.8;
  d.curvature = 1.0 / 8.0;
  d.t0 = 40.0;
  FixModel m;
  m.noise = m.sigma = 0.005;
  m.lever = Eigen::Vector3d(0.35, -0.15, 0.9);
  PathErrorConfig cfg;
  cfg.T_vehicle_antenna.block<3, 1>(0, 3) = m.lever;
  lie::Vec6 q;
  const double yaw = 1.0 * kDeg;
  q << 0.03 * 0.03, 0.01 * 0.01, 0.01 * 0.01, 0.2 * kDeg * 0.2 * kDeg, 0.2 * kDeg * 0.2 * kDeg,
      yaw * yaw;
  const test::Pose2 truth = d.pose(40.0);
  for (bool centred : {false, true}) {
    SCOPED_TRACE(centred ? "centred (teach) window" : "trailing (live) window");
    std::mt19937_64 rng(centred ? 21 : 12);
    double nees = 0.0, nees_exact = 0.0, nees_yaw_exact = 0.0, inliers = 0.0,
           inliers_exact = 0.0;
    int n = 0;
    for (int trial = 0; trial < 600; ++trial) {
      const GnssWindow w =
          centred ? test::teach_window(test::teach_fixes(d, 40.0, 0.5, m, &rng), 0.5)
                  : test::live_window(test::live_fixes(d, 40.0, 1.0, m, &rng), d.speed * 40.0,
                                      1.0);
      const std::vector<PoseSample> poses =
          noisy_odometry(d, 40.0, w[0].t - 0.2, std::max(w[w.size() - 1].t, 40.0) + 0.2, q, rng);
      std::vector<Eigen::Vector2d> a(static_cast<std::size_t>(w.size()));
      std::vector<AntennaOdometryError> err(static_cast<std::size_t>(w.size()));
      ASSERT_EQ(predict_antenna_track(w, poses, cfg.T_vehicle_antenna, 0.5, 0.5, a, err),
                w.size());
      const WindowFit f = fit_window_odometry(w, a, 40.0, cfg, err);
      const WindowFit exact = fit_window_odometry(w, a, 40.0, cfg);
      ASSERT_EQ(f.status, PathErrorStatus::ok);
      ASSERT_EQ(exact.status, PathErrorStatus::ok);
      // There are no outliers: the gates, widened by the odometry's variance, keep the fixes
      // that gates of the fixes' σ alone would throw out as the track bends away from them.
      inliers += static_cast<double>(f.inliers) / f.points;
      inliers_exact += static_cast<double>(exact.inliers) / exact.points;
      EXPECT_TRUE(f.cov_odometry.isApprox(f.cov_odometry.transpose()));
      const Eigen::Vector3d e(f.x - truth.p.x(), f.y - truth.p.y(),
                              wrap_angle(f.theta - truth.theta));
      nees += e.dot(f.cov_pose.ldlt().solve(e));
      nees_exact += e.dot(exact.cov_pose.ldlt().solve(e));
      nees_yaw_exact += e.z() * e.z() / exact.cov_pose(2, 2);
      ++n;
    }
    nees /= n;
    nees_exact /= n;
    nees_yaw_exact /= n;
    inliers /= n;
    inliers_exact /= n;
    std::printf("%s window, odometry 3 cm and 1 deg per sqrt(m): NEES %.2f with its error, %.2f "
                "without (yaw alone %.2f of 1); inliers %.1f %% and %.1f %%\n",
                centred ? "centred" : "trailing", nees, nees_exact, nees_yaw_exact,
                100 * inliers, 100 * inliers_exact);
    EXPECT_GT(inliers, 0.97);
    // χ²(3) averages 3; 600 windows give a standard error of √(6/600) = 0.1 on the mean.
    EXPECT_NEAR(nees, 3.0, 0.45);
    EXPECT_GT(nees_exact, 2.0 * nees);
  }
}

// No odometry error given and odometry errors of zero give the same fit, bit for bit.
TEST(MotionWindow, ZeroOdometryErrorChangesNothing) {
  Drive d;
  d.curvature = 1.0 / 10.0;
  d.t0 = 20.0;
  FixModel m;
  m.noise = 0.02;
  m.outlier_probability = 0.2;
  PathErrorConfig cfg;
  std::mt19937_64 rng(3);
  for (int trial = 0; trial < 50; ++trial) {
    const GnssWindow w =
        test::live_window(test::live_fixes(d, 20.0, 1.0, m, &rng), d.speed * 20.0, 1.0);
    const std::vector<PoseSample> poses = odometry(d, 20.0, w[0].t - 0.2, 20.2);
    std::vector<Eigen::Vector2d> a(static_cast<std::size_t>(w.size()));
    std::vector<AntennaOdometryError> err(static_cast<std::size_t>(w.size()));
    predict_antenna_track(w, poses, cfg.T_vehicle_antenna, 0.5, 0.5, a, err);
    const WindowFit f = fit_window_odometry(w, a, 20.0, cfg, err);
    const WindowFit g = fit_window_odometry(w, a, 20.0, cfg);
    ASSERT_EQ(f.status, g.status);
    EXPECT_EQ(f.x, g.x);
    EXPECT_EQ(f.theta, g.theta);
    EXPECT_TRUE(f.cov_odometry.isZero(0.0));
    EXPECT_EQ(f.cov_pose, g.cov_pose);
  }
}

TEST(MotionWindow, IsAllocationFree) {
  Drive d;
  d.t0 = 10.0;
  d.curvature = 0.1;
  FixModel m;
  m.noise = 0.01;
  std::mt19937_64 rng(3);
  PathErrorConfig cfg;
  const GnssWindow w =
      test::live_window(test::live_fixes(d, 10.0, 1.0, m, &rng), d.speed * 10.0, 1.0);
  const std::vector<PoseSample> poses = odometry(d, 10.0, 8.0, 10.2);
  std::vector<Eigen::Vector2d> a(static_cast<std::size_t>(w.size()));
  const relazy::test::AllocCounter allocations;
  predict_antenna_track(w, poses, cfg.T_vehicle_antenna, 0.5, 0.5, a);
  const WindowFit f1 = fit_window_odometry(w, a, 10.0, cfg);
  const WindowFit f2 = fit_window_odometry(w, a, 10.0, cfg);
  EXPECT_EQ(allocations.count(), 0u);
  ASSERT_EQ(f1.status, PathErrorStatus::ok);
  EXPECT_EQ(f1.x, f2.x);
  EXPECT_EQ(f1.theta, f2.theta);
}

// A robot standing still: no heading in its window, but its antenna's mean position, found
// despite an outlier, with the covariance of a mean.
TEST(MotionWindow, AStationaryWindowGivesTheAntennaMeanWithoutHeading) {
  PathErrorConfig cfg;
  std::mt19937_64 rng(7);
  std::normal_distribution<double> n(0.0, 0.015);
  const Eigen::Vector2d antenna(500010.0, 5000020.0);
  GnssWindow w;
  std::array<Eigen::Vector2d, GnssWindow::kCapacity> a{};
  const Eigen::Vector2d lever(0.35, -0.15);
  for (int i = 0; i < 40; ++i) {
    GnssPoint p;
    p.t = 100.0 + 0.1 * i;
    p.x = antenna.x() + n(rng) + (i == 17 ? 1.0 : 0.0);  // one gross outlier
    p.y = antenna.y() + n(rng);
    p.sigma = 0.015;
    p.fix = msg::FixType::rtk_fixed;
    p.s = 3.0;
    w.push_live(p, cfg.width_m);
    a[static_cast<std::size_t>(i)] = lever;
  }
  const std::span<const Eigen::Vector2d> track(a.data(), static_cast<std::size_t>(w.size()));
  EXPECT_EQ(fit_window_odometry(w, track, 104.0, cfg).status, PathErrorStatus::too_little_motion);
  const double theta = 0.7;  // the vehicle's heading; the hint is off by 3 degrees
  const WindowFit f = fit_window_position(w, track, 104.0, theta + 3 * M_PI / 180, cfg);
  ASSERT_EQ(f.status, PathErrorStatus::ok);
  EXPECT_FALSE(f.heading_observed);
  EXPECT_EQ(f.inliers, 39);
  EXPECT_EQ(f.inlier[17], 0);
  const double se = 0.015 / std::sqrt(39.0);
  EXPECT_NEAR(f.x, antenna.x(), 4 * se);
  EXPECT_NEAR(f.y, antenna.y(), 4 * se);
  EXPECT_NEAR(std::sqrt(f.cov_pose(0, 0)), se, 0.3 * se);
  EXPECT_TRUE(f.antenna_key.isApprox(lever));
}


// RTK float: each window's fixes share one bias (drawn per window, N(0, σ_b²) per axis) besides
// their white noise; the fit's cov_pose sees only the scatter, cov_bias the shared part. Over many
// windows the position error's covariance is cov_pose + cov_bias (NEES of x, y near 2), while
// cov_pose alone is far too small; the heading is untouched by the bias. RTK fixed windows carry
// no bias part, and bias_correlation_s = 0 turns it off.
TEST(MotionWindow, FloatFixesShareABiasThatTheWindowDoesNotAverageAway) {
  Drive d;
  d.heading0 = 0.4;
  d.speed = 0.8;
  d.curvature = 1.0 / 15.0;
  d.t0 = 30.0;
  constexpr double kBias = 0.10, kWhite = 0.02;
  FixModel m;
  m.noise = kWhite;
  m.sigma = std::hypot(kBias, kWhite);  // the whole error, as an honest float receiver says
  PathErrorConfig cfg;
  std::mt19937_64 rng(11);
  std::normal_distribution<double> n01(0.0, 1.0);
  const test::Pose2 truth = d.pose(30.0);
  double nees_total = 0.0, nees_scatter = 0.0, nees_heading = 0.0;
  int n = 0;
  for (int trial = 0; trial < 400; ++trial) {
    m.bias = kBias * Eigen::Vector2d(n01(rng), n01(rng));
    std::vector<GnssPoint> fixes = test::live_fixes(d, 30.0, 1.0, m, &rng);
    for (GnssPoint& p : fixes) p.fix = msg::FixType::rtk_float;
    const GnssWindow w = test::live_window(fixes, d.speed * 30.0, 1.0);
    const WindowFit f = odometry_fit(w, d, 30.0, cfg);
    ASSERT_EQ(f.status, PathErrorStatus::ok);
    ASSERT_TRUE(f.has_bias());
    EXPECT_NEAR(f.cov_bias(0, 0), m.sigma * m.sigma, 1e-12);  // every inlier float: share 1
    EXPECT_EQ(f.cov_bias(0, 1), 0.0);
    EXPECT_GT(f.t_bias, w[0].t);
    EXPECT_LT(f.t_bias, w[w.size() - 1].t);
    const Eigen::Vector2d e(f.x - truth.p.x(), f.y - truth.p.y());
    nees_total += e.dot((f.cov_pose.topLeftCorner<2, 2>() + f.cov_bias).ldlt().solve(e));
    nees_scatter += e.dot(f.cov_pose.topLeftCorner<2, 2>().ldlt().solve(e));
    const double eh = wrap_angle(f.theta - truth.theta);
    nees_heading += eh * eh / f.cov_pose(2, 2);
    ++n;
  }
  nees_total /= n;
  nees_scatter /= n;
  nees_heading /= n;
  std::printf(
      "float windows: position NEES %.2f with the bias part, %.1f without; heading NEES %.2f\n",
      nees_total, nees_scatter, nees_heading);
  // The σ is the whole error, counted once as scatter and once as bias: conservative by at most
  // a factor 2 in variance (E[NEES] = 2 × (b² + w²)/(b² + w² + (b² + w²)/n) ≈ 1.8 here).
  EXPECT_GT(nees_total, 1.2);
  EXPECT_LT(nees_total, 2.4);
  EXPECT_GT(nees_scatter, 8.0);
  EXPECT_LT(nees_heading, 1.5);  // the heading's σ from σ = 0.102 m per fix: the bias adds nothing

  // Half the window RTK fixed (σ 0.01 m): the bias enters by the float fixes' weight share (no
  // bias drawn here, so that every fix is an inlier).
  m.bias.setZero();
  m.noise = 0.005;
  std::vector<GnssPoint> mixed = test::live_fixes(d, 30.0, 1.0, m, &rng);
  double w_all = 0.0, w_float = 0.0;
  for (std::size_t i = 0; i < mixed.size(); ++i) {
    if (i % 2 == 0) {
      mixed[i].fix = msg::FixType::rtk_float;
      w_float += 1.0 / (m.sigma * m.sigma);
    } else {
      mixed[i].sigma = 0.01;
      mixed[i].fix = msg::FixType::rtk_fixed;
    }
  }
  const GnssWindow wm = test::live_window(mixed, d.speed * 30.0, 1.0);
  const WindowFit fm = odometry_fit(wm, d, 30.0, cfg);
  ASSERT_EQ(fm.status, PathErrorStatus::ok);
  for (int i = 0; i < wm.size(); ++i) {
    ASSERT_TRUE(fm.inlier[static_cast<std::size_t>(i)]);
    w_all += 1.0 / (wm[i].sigma * wm[i].sigma);
  }
  w_float = 0.0;
  for (int i = 0; i < wm.size(); ++i)
    if (wm[i].fix == msg::FixType::rtk_float) w_float += 1.0 / (wm[i].sigma * wm[i].sigma);
  const double share = w_float / w_all;
  EXPECT_NEAR(fm.cov_bias(1, 1), share * share * m.sigma * m.sigma, 1e-12);

  // RTK fixed only, or the model off: no bias part.
  std::vector<GnssPoint> fixed = test::live_fixes(d, 30.0, 1.0, m, &rng);
  const WindowFit ff = odometry_fit(test::live_window(fixed, d.speed * 30.0, 1.0), d, 30.0, cfg);
  ASSERT_EQ(ff.status, PathErrorStatus::ok);
  EXPECT_FALSE(ff.has_bias());
  EXPECT_EQ(ff.cov_bias.norm(), 0.0);
  PathErrorConfig white = cfg;
  white.bias_correlation_s = 0.0;
  for (GnssPoint& p : fixed) p.fix = msg::FixType::rtk_float;
  const WindowFit fw =
      odometry_fit(test::live_window(fixed, d.speed * 30.0, 1.0), d, 30.0, white);
  ASSERT_EQ(fw.status, PathErrorStatus::ok);
  EXPECT_FALSE(fw.has_bias());

  // (`fixed` is all float now.) The paper's regression carries it the same way, and the path error keeps it apart from the
  // fits' scatter (position only: the live vehicle's position bias, rotated into q).
  const WindowFit fc = fit_window(test::live_window(fixed, d.speed * 30.0, 1.0), 30.0,
                                  DriveDirection::forward, cfg);
  ASSERT_EQ(fc.status, PathErrorStatus::ok);
  EXPECT_NEAR(fc.cov_bias(0, 0), m.sigma * m.sigma, 1e-12);
  const PathError pe = combine_window_fits(ff, fc);
  ASSERT_TRUE(pe.valid());
  EXPECT_EQ(pe.cov_teach_bias.norm(), 0.0);
  EXPECT_NEAR(pe.cov_live_bias(0, 0), m.sigma * m.sigma, 1e-12);
  EXPECT_NEAR(pe.cov_live_bias(1, 1), m.sigma * m.sigma, 1e-12);
  EXPECT_EQ(pe.cov_live_bias.col(2).norm() + pe.cov_live_bias.row(2).norm(), 0.0);
  EXPECT_NEAR((pe.cov - pe.cov_teach - pe.cov_live - pe.cov_live_bias).norm(), 0.0, 1e-15);
}

}  // namespace
}  // namespace relazy::gnss
