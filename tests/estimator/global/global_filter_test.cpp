// GlobalFilter (the robot_localization + navsat_transform baseline) against closed forms and
// Monte Carlo: position-only convergence at a standstill, heading observed only by driving, the
// two-point heading initialisation's covariance, NEES over simulated drives with a GNSS gap,
// the innovation gate, and the teach run's UTM track.
#include "estimator/global/global_filter.hpp"
#include "estimator/global/teach_track.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include <Eigen/Cholesky>

namespace relazy::global {
namespace {

constexpr double kPi = 3.14159265358979323846;

struct Rng {
  std::mt19937_64 gen{42};
  std::normal_distribution<double> n{0.0, 1.0};
  double operator()() { return n(gen); }
  Vec2 vec2(double s) { return {s * (*this)(), s * (*this)()}; }
  Vec3 sample(const Mat3& cov) {
    const Mat3 L = cov.llt().matrixL();
    return L * Vec3((*this)(), (*this)(), (*this)());
  }
};

Mat3 diag3(double a, double b, double c) {
  return Vec3(a, b, c).asDiagonal();
}

Vec3 error(const Vec3& est, const Vec3& truth) {
  Vec3 e = est - truth;
  e.z() = wrap_angle(e.z());
  return e;
}

TEST(GlobalFilter, ComposeAndBetweenAreInverse) {
  const Vec3 a(3.0, -2.0, 2.5), d(0.7, 0.2, 1.1);
  const Vec3 b = compose(a, d);
  EXPECT_NEAR((between(a, b) - d).norm(), 0.0, 1e-12);
  // Driving 1 m forward at heading 90° moves north.
  const Vec3 n = compose(Vec3(0, 0, kPi / 2), Vec3(1, 0, 0));
  EXPECT_NEAR(n.x(), 0.0, 1e-12);
  EXPECT_NEAR(n.y(), 1.0, 1e-12);
  EXPECT_NEAR(wrap_angle(compose(Vec3(0, 0, 3.0), Vec3(0, 0, 0.5)).z()), 3.5 - 2 * kPi, 1e-12);
}

TEST(GlobalFilter, StandingStillFixesAverageThePositionAndLeaveTheHeadingUnobserved) {
  // Antenna at the vehicle origin: n fixes of σ at one place are a mean, P_xy = 1/(1/P0 + n/σ²);
  // nothing observes ψ, so its variance stays.
  GlobalFilter f;
  const double p0 = 1.0, yaw0 = 0.3 * 0.3, sigma = 0.05;
  f.reset(Vec3(100.0, 200.0, 0.4), diag3(p0, p0, yaw0));
  Rng rng;
  const Vec2 truth(100.3, 199.8);
  Vec2 sum = Vec2::Zero();
  const int n = 400;
  for (int i = 0; i < n; ++i) {
    const Vec2 z = truth + rng.vec2(sigma);
    sum += z;
    f.predict(Vec3::Zero(), Mat3::Zero());
    EXPECT_EQ(f.update(z, sigma, Vec2::Zero()).status, UpdateStatus::used);
  }
  const double p_n = 1.0 / (1.0 / p0 + n / (sigma * sigma));
  EXPECT_NEAR(f.P()(0, 0), p_n, 1e-9);
  EXPECT_NEAR(f.P()(1, 1), p_n, 1e-9);
  EXPECT_NEAR(f.P()(2, 2), yaw0, 1e-12);
  EXPECT_NEAR(f.x().z(), 0.4, 1e-12);
  // The estimate is the prior-weighted mean of the fixes.
  const Vec2 mean =
      (Vec2(100.0, 200.0) / p0 + sum / (sigma * sigma)) / (1.0 / p0 + n / (sigma * sigma));
  EXPECT_NEAR((f.x().head<2>() - mean).norm(), 0.0, 1e-6);
}

TEST(GlobalFilter, DrivingStraightWithNoisyFixesConvergesInPositionAndHeading) {
  // Start 0.5 m and 0.2 rad off; drive 60 m east at 0.1 m per step (noisy odometry), a fix of
  // 5 cm every step with the antenna on a lever arm. Heading is observed through the motion.
  GlobalFilter f;
  Rng rng;
  Vec3 truth(500.0, 300.0, 0.0);
  f.reset(truth + Vec3(0.5, -0.4, 0.2), diag3(0.6 * 0.6, 0.6 * 0.6, 0.3 * 0.3));
  const Vec2 lever(0.35, -0.15);
  const double sigma = 0.05;
  const Mat3 Q = diag3(0.003 * 0.003, 0.001 * 0.001, 0.0005 * 0.0005);
  const double yaw_sigma0 = std::sqrt(f.P()(2, 2));
  for (int i = 0; i < 600; ++i) {
    const Vec3 d(0.1, 0.0, 0.0);
    truth = compose(truth, d);
    f.predict(d + rng.sample(Q), Q);
    const Vec2 z = antenna_in_reference(truth, lever) + rng.vec2(sigma);
    f.update(z, sigma, lever);
  }
  const Vec3 e = error(f.x(), truth);
  const double yaw_sigma = std::sqrt(f.P()(2, 2));
  const double pos_sigma = std::sqrt(f.P()(1, 1));
  std::printf("after 60 m: error %.3f %.3f m %.4f rad, sigma %.3f m %.4f rad\n", e.x(), e.y(),
              e.z(), pos_sigma, yaw_sigma);
  EXPECT_LT(yaw_sigma, 0.01);  // from 0.3 rad
  EXPECT_LT(yaw_sigma, 0.05 * yaw_sigma0);
  EXPECT_LT(std::abs(e.z()), 3.0 * yaw_sigma + 1e-3);
  EXPECT_LT(std::abs(e.y()), 3.0 * pos_sigma + 1e-3);
  EXPECT_LT(e.head<2>().norm(), 0.05);
}

TEST(GlobalFilter, TheGnssCourseInitialisesTheHeadingWithTheTwoPointCovariance) {
  // Monte Carlo over the start-up: first fix, then odometry carries the antenna 4 m along a
  // heading of 30°; the second fix gives ψ. The spread of the result must match P.
  const double heading = 30.0 * kPi / 180.0, sigma = 0.03;
  const Vec2 lever(0.35, -0.15);
  const Mat3 Q = diag3(0.01 * 0.01, 0.004 * 0.004, 0.002 * 0.002);  // the whole 4 m of odometry
  Rng rng;
  const int trials = 4000;
  Mat3 spread = Mat3::Zero(), P_mean = Mat3::Zero();
  Vec3 bias = Vec3::Zero();
  for (int i = 0; i < trials; ++i) {
    GlobalFilter f;
    const Vec3 start(1000.0, 2000.0, heading);
    EXPECT_EQ(f.update(antenna_in_reference(start, lever) + rng.vec2(sigma), sigma, lever).status,
              UpdateStatus::waiting);
    EXPECT_EQ(f.state(), FilterState::waiting_for_heading);
    // 2 m: not yet far enough.
    f.predict(Vec3(2.0, 0.0, 0.0), 0.5 * Q);
    EXPECT_EQ(
        f.update(antenna_in_reference(compose(start, Vec3(2, 0, 0)), lever), sigma, lever).status,
        UpdateStatus::waiting);
    f.predict(Vec3(2.0, 0.0, 0.0) + rng.sample(Q), 0.5 * Q);
    const Vec3 end = compose(start, Vec3(4.0, 0.0, 0.0));
    const UpdateResult r =
        f.update(antenna_in_reference(end, lever) + rng.vec2(sigma), sigma, lever);
    ASSERT_EQ(r.status, UpdateStatus::initialised);
    ASSERT_TRUE(f.tracking());
    const Vec3 e = error(f.x(), end);
    bias += e;
    spread += e * e.transpose();
    P_mean += f.P();
  }
  bias /= trials;
  spread /= trials;
  P_mean /= trials;
  std::printf("init: sigma yaw %.4f rad (spread %.4f), x %.4f (%.4f), y %.4f (%.4f)\n",
              std::sqrt(P_mean(2, 2)), std::sqrt(spread(2, 2)), std::sqrt(P_mean(0, 0)),
              std::sqrt(spread(0, 0)), std::sqrt(P_mean(1, 1)), std::sqrt(spread(1, 1)));
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(spread(k, k) / P_mean(k, k), 1.0, 0.1) << "axis " << k;
    EXPECT_LT(std::abs(bias(k)), 4.0 * std::sqrt(P_mean(k, k) / trials)) << "axis " << k;
  }
  // yaw σ ≈ √(2σ² + lateral odometry²) / 4 m.
  EXPECT_NEAR(std::sqrt(P_mean(2, 2)), std::hypot(std::sqrt(2.0) * sigma, 0.004) / 4.0, 0.002);
}

TEST(GlobalFilter, NeesIsConsistentOverCurvedDrivesWithAGnssGap) {
  // 200 simulated drives: an S-curve of 80 m, fixes of 4 cm at every 0.2 m step except 25 m
  // without GNSS (the building), odometry drawn from its Q. The mean NEES of 3 states must lie
  // in the 99% band of a χ²(3) average over the runs, at several points along the drive.
  const int runs = 200, steps = 400;
  const double sigma = 0.04;
  const Vec2 lever(0.35, -0.15);
  const Mat3 Q = diag3(0.006 * 0.006, 0.002 * 0.002, 0.001 * 0.001);
  std::vector<double> nees_sum(steps, 0.0);
  Rng rng;
  for (int run = 0; run < runs; ++run) {
    Vec3 truth(300.0, 400.0, 1.0);
    GlobalFilter f;
    const Mat3 P0 = diag3(0.2 * 0.2, 0.2 * 0.2, 0.05 * 0.05);
    f.reset(truth + rng.sample(P0), P0);
    for (int i = 0; i < steps; ++i) {
      const Vec3 d(0.2, 0.0, 0.006 * std::sin(i * 0.02));
      truth = compose(truth, d);
      f.predict(d + rng.sample(Q), Q);
      const bool indoors = i >= 150 && i < 275;
      if (!indoors) f.update(antenna_in_reference(truth, lever) + rng.vec2(sigma), sigma, lever);
      const Vec3 e = error(f.x(), truth);
      nees_sum[static_cast<std::size_t>(i)] += e.dot(f.P().ldlt().solve(e));
    }
  }
  // χ²(3)/runs averaged: mean 3, σ √(6/runs); 99%: ±2.58σ (plus a little for linearisation).
  const double band = 2.58 * std::sqrt(6.0 / runs) + 0.1;
  for (int i : {20, 100, 149, 200, 274, 300, 399}) {
    const double nees = nees_sum[static_cast<std::size_t>(i)] / runs;
    std::printf("step %3d: mean NEES %.2f\n", i, nees);
    EXPECT_NEAR(nees, 3.0, band) << "step " << i;
  }
}

TEST(GlobalFilter, GateRefusesAJumpAndWithoutOneTheJumpGoesIntoThePose) {
  const Vec3 x0(10.0, 20.0, 0.0);
  const Mat3 P0 = diag3(0.02 * 0.02, 0.02 * 0.02, 0.01 * 0.01);
  GlobalFilterConfig gated;
  gated.gate_nis = 13.8;  // χ²(2) at 99.9%
  GlobalFilter a(gated), b;
  a.reset(x0, P0);
  b.reset(x0, P0);
  const Vec2 z(12.0, 20.0);  // 2 m off
  const UpdateResult ra = a.update(z, 0.02, Vec2::Zero());
  EXPECT_EQ(ra.status, UpdateStatus::gated);
  EXPECT_EQ(a.x(), x0);
  EXPECT_NEAR(ra.innovation.x(), 2.0, 1e-12);
  EXPECT_NEAR(ra.nis, 4.0 / (2 * 0.02 * 0.02), 1e-6);
  const UpdateResult rb = b.update(z, 0.02, Vec2::Zero());
  EXPECT_EQ(rb.status, UpdateStatus::used);
  EXPECT_NEAR(b.x().x(), 11.0, 1e-9);  // equal weights: half way
}

TEST(GlobalFilter, RefusesNonFiniteInputs) {
  GlobalFilter f;
  f.reset(Vec3(1, 2, 0.1), Mat3::Identity());
  const Vec3 x = f.x();
  EXPECT_FALSE(f.predict(Vec3(NAN, 0, 0), Mat3::Zero()));
  EXPECT_EQ(f.update(Vec2(INFINITY, 0), 0.1, Vec2::Zero()).status, UpdateStatus::bad_input);
  EXPECT_EQ(f.update(Vec2(1, 2), 0.0, Vec2::Zero()).status, UpdateStatus::bad_input);
  EXPECT_EQ(f.x(), x);
  EXPECT_EQ(f.P(), Mat3::Identity());
}

// A taught drive: vertices every 0.5 m along a curve, 10 Hz fixes at 1 m/s (5 per vertex).
struct TaughtDrive {
  std::vector<TrackVertex> vertices;
  std::vector<TrackFix> fixes;
  std::vector<Vec3> truth;
};

TaughtDrive taught_drive(int n, const Vec2& lever, double sigma, Rng& rng, bool gnss = true) {
  TaughtDrive t;
  Vec3 pose(600000.0, 5000000.0, 0.7);
  const Mat3 Q = diag3(0.004 * 0.004, 0.0015 * 0.0015, 0.001 * 0.001);
  for (int k = 0; k < n; ++k) {
    TrackVertex v;
    v.t_s = 100.0 + 0.5 * k;
    if (k > 0) {
      const Vec3 d(0.5, 0.0, 0.02 * std::sin(k * 0.05));
      for (int i = 1; i <= 5 && gnss; ++i) {  // fixes between the vertices
        const double a = i / 5.0;
        const Vec3 at = compose(pose, a * d);
        t.fixes.push_back(
            {v.t_s - 0.5 + 0.1 * i, antenna_in_reference(at, lever) + rng.vec2(sigma), sigma});
      }
      pose = compose(pose, d);
      v.has_edge = true;
      v.d = d + rng.sample(Q);
      v.Q = Q;
    }
    t.vertices.push_back(v);
    t.truth.push_back(pose);
  }
  return t;
}

TEST(TeachTrack, GivesEveryTaughtVertexItsUtmPoseIncludingThoseBeforeTheHeadingWasKnown) {
  Rng rng;
  const Vec2 lever(0.35, -0.15);
  const TaughtDrive t = taught_drive(200, lever, 0.02, rng);
  std::vector<Vec3> poses(t.vertices.size());
  std::vector<Mat3> covs(t.vertices.size());
  TeachTrackReport rep;
  ASSERT_TRUE(teach_utm_track(t.vertices, t.fixes, lever, {}, poses, covs, &rep));
  // The heading is known once the antenna has driven init_distance_m (3 m = 6 vertices).
  EXPECT_GE(rep.first_tracked_vertex, 6);
  EXPECT_LE(rep.first_tracked_vertex, 8);
  // The fixes of the first 3 m only start the filter; every later one is used.
  EXPECT_EQ(rep.fixes_used + rep.fixes_startup, static_cast<int>(t.fixes.size()));
  EXPECT_NEAR(rep.fixes_startup, 30, 2);
  EXPECT_EQ(rep.fixes_gated + rep.fixes_skipped, 0);
  double worst = 0.0, worst_yaw = 0.0;
  for (std::size_t k = 0; k < poses.size(); ++k) {
    const Vec3 e = error(poses[k], t.truth[k]);
    worst = std::max(worst, e.head<2>().norm());
    worst_yaw = std::max(worst_yaw, std::abs(e.z()));
    if (static_cast<int>(k) >= rep.first_tracked_vertex) {
      EXPECT_LT(e.head<2>().norm(), 4.0 * std::sqrt(covs[k].trace()) + 0.01) << "vertex " << k;
    }
  }
  std::printf("teach track: worst %.3f m, %.4f rad\n", worst, worst_yaw);
  EXPECT_LT(worst, 0.08);
  EXPECT_LT(worst_yaw, 0.03);
}

TEST(TeachTrack, WithoutGnssThereIsNoTrack) {
  Rng rng;
  const TaughtDrive t = taught_drive(50, Vec2::Zero(), 0.02, rng, /*gnss=*/false);
  std::vector<Vec3> poses(t.vertices.size());
  std::vector<Mat3> covs(t.vertices.size());
  TeachTrackReport rep;
  EXPECT_FALSE(teach_utm_track(t.vertices, t.fixes, Vec2::Zero(), {}, poses, covs, &rep));
  EXPECT_EQ(rep.first_tracked_vertex, -1);
}

}  // namespace
}  // namespace relazy::global
