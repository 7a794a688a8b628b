#include "estimator/gnss/path_error.hpp"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "tests/estimator/gnss/synthetic_drive.hpp"
#include "tests/support/alloc_counter.hpp"

namespace relazy::gnss {
namespace {

using test::Drive;
using test::FixModel;

constexpr double kDeg = M_PI / 180.0;

// A repeat scenario: the teach drive passes vertex m at t_m; the live drive reaches keyframe q at
// t_q. Builds both windows the way the localizer does.
struct Scenario {
  Drive teach, live;
  double t_m = 20.0, t_q = 30.0;
  double width = 1.0;
  FixModel teach_fixes, live_fixes;

  GnssWindow teach_window(std::mt19937_64* rng = nullptr) const {
    return test::teach_window(test::teach_fixes(teach, t_m, width / 2, teach_fixes, rng),
                              width / 2);
  }
  GnssWindow live_window(std::mt19937_64* rng = nullptr) const {
    return test::live_window(test::live_fixes(live, t_q, width, live_fixes, rng), live.speed * t_q,
                             width);
  }
  test::TruePathError truth() const {
    return test::true_path_error(teach.pose(t_m), live.pose(t_q));
  }
  PathError evaluate(const PathErrorConfig& cfg, std::mt19937_64* rng = nullptr) const {
    const GnssWindow tw = teach_window(rng), lw = live_window(rng);
    return compute_path_error(
        tw, t_m, teach.direction > 0 ? DriveDirection::forward : DriveDirection::reverse, lw, t_q,
        live.direction > 0 ? DriveDirection::forward : DriveDirection::reverse, cfg);
  }
};

// Live drive parallel to the teach drive, offset by (along, lateral) metres in the teach frame at
// the vertex, and rotated by `dyaw` about the live path point at t_q.
Scenario straight_scenario(double speed, double heading, double along, double lateral,
                           double dyaw) {
  Scenario sc;
  sc.teach.heading0 = heading;
  sc.teach.speed = speed;
  sc.teach.t0 = sc.t_m;
  const Eigen::Vector2d fwd(std::cos(heading), std::sin(heading)), left(-fwd.y(), fwd.x());
  sc.live.heading0 = heading + dyaw;
  sc.live.speed = speed * 0.8;
  sc.live.t0 = sc.t_q;
  sc.live.p0 = sc.teach.p0 + along * fwd + lateral * left;
  return sc;
}

TEST(PathError, StraightNoiseFreeDrivesRecoverTheErrorExactly) {
  PathErrorConfig cfg;
  for (double speed : {0.5, 1.0, 1.5, 2.0}) {
    for (double heading : {0.3, 2.0, -2.5}) {
      for (double dyaw : {0.0, 4.0 * kDeg, -7.0 * kDeg}) {
        const Scenario sc = straight_scenario(speed, heading, 0.2, -0.3, dyaw);
        const PathError e = sc.evaluate(cfg);
        ASSERT_TRUE(e.valid()) << to_string(e.status) << " " << to_string(e.side);
        const auto t = sc.truth();
        EXPECT_NEAR(e.x, t.x, 1e-3) << "speed " << speed;
        EXPECT_NEAR(e.y, t.y, 1e-3) << "speed " << speed;
        EXPECT_NEAR(e.yaw, t.yaw, 0.05 * kDeg) << "speed " << speed;
        EXPECT_EQ(e.teach.inliers, e.teach.points);
        EXPECT_EQ(e.live.inliers, e.live.points);
        // eq. (8): T_qm carries (x, y) and the rotation Rz(yaw), zero z / roll / pitch.
        EXPECT_NEAR(e.T_qm(0, 3), t.x, 1e-3);
        EXPECT_NEAR(e.T_qm(1, 3), t.y, 1e-3);
        EXPECT_NEAR(std::atan2(e.T_qm(1, 0), e.T_qm(0, 0)), t.yaw, 0.05 * kDeg);
        EXPECT_EQ(e.T_qm(2, 3), 0.0);
        EXPECT_EQ(e.T_qm(2, 2), 1.0);
      }
    }
  }
}

// --- Arcs: the bias of the constant-velocity model
// -------------------------------------------------
//
// One window: fixes at times t_i on a circle of curvature κ driven at speed v (ω = κ v), fitted by
// eqs. (3)-(4) and extrapolated to t_k. Work in the path frame at the mean time t̄ (x along the
// travel direction, y to the left), with τ = t − t̄ and the sample moments S = ⟨τ²⟩, M3 = ⟨τ³⟩,
// M4 = ⟨τ⁴⟩ (⟨τ⟩ = 0), Δ = t_k − t̄. To the orders needed:
//   x(τ) = v τ − v ω² τ³/6,   y(τ) = v ω τ²/2 + O(ω³).
// Least squares gives x̄ = ⟨x⟩ = −v ω² M3/6, β_x = ⟨τ x⟩/S = v − v ω² M4/(6 S),
// ȳ = ⟨y⟩ = v ω S/2, β_y = ⟨τ y⟩/S = v ω M3/(2 S). Against the truth at Δ,
// (v Δ − v ω² Δ³/6, v ω Δ²/2), the errors in the t̄ frame are
//   e_x = (v ω²/6)(Δ³ − M3 − M4 Δ/S),     e_y = (v ω/2)(S − Δ² + M3 Δ/S),
// and the heading error is e_θ = atan2(β_y, β_x) − ω Δ = ω (M3/(2S) − Δ) + O(ω³).
// Rotating (e_x, e_y) by −ωΔ into the true frame at t_k:
//   e_along = e_x + ω Δ e_y,   e_lateral = e_y   (+ O(ω³)).
// A teach window centred on the vertex (Δ ≈ 0, S ≈ T²/12, T = W/v) is biased towards the centre
// of curvature by ≈ κ W²/24 with no heading error; the live window ending at the keyframe
// (Δ = T/2) is biased outwards by ≈ κ W²/12 and lags in heading by κ W/2. With the robot on the
// path, the path-tracking error is biased laterally by ≈ κ W²/24 + κ W²/12 = κ W²/8: 1.25 cm at
// R = 10 m, W = 1 m, below 1.5 cm for every R ≥ 10 m. The heading lag also rotates a non-zero
// error vector r by κ W/2 (an along-track term |r_y| κ W/2, not lateral).
struct WindowBias {
  double along, lateral, heading;
};
WindowBias constant_velocity_bias(const GnssWindow& w, double t_k, double speed, double curvature) {
  double tb = 0.0;
  for (const GnssPoint& p : w.points()) tb += p.t;
  tb /= w.size();
  double S = 0.0, M3 = 0.0, M4 = 0.0;
  for (const GnssPoint& p : w.points()) {
    const double u = p.t - tb;
    S += u * u;
    M3 += u * u * u;
    M4 += u * u * u * u;
  }
  S /= w.size();
  M3 /= w.size();
  M4 /= w.size();
  const double v = speed, om = curvature * speed, D = t_k - tb;
  const double ex = v * om * om / 6.0 * (D * D * D - M3 - M4 * D / S);
  const double ey = v * om / 2.0 * (S - D * D + M3 * D / S);
  return {ex + om * D * ey, ey, om * (M3 / (2.0 * S) - D)};
}

// Arc scenario: teach on a circle of radius R (signed curvature); the live drive on the concentric
// circle offset by `lateral` (so its curvature is 1/(R − lateral) for a left turn), its keyframe
// `along` metres past the vertex.
Scenario arc_scenario(double radius, int turn, double lateral, double along) {
  Scenario sc;
  const double kappa = turn / radius;
  sc.teach.heading0 = 0.4;
  sc.teach.speed = 1.0;
  sc.teach.curvature = kappa;
  sc.teach.t0 = sc.t_m;
  // The live path: concentric circle, radius R − turn·lateral.
  const double r_live = radius - turn * lateral;
  const double phi = along / radius;  // angle past the vertex
  const Eigen::Vector2d c =
      sc.teach.p0 + (1.0 / kappa) * Eigen::Vector2d(-std::sin(0.4), std::cos(0.4));
  const double h = 0.4 + turn * phi;
  sc.live.heading0 = h;
  sc.live.speed = 0.7;
  sc.live.curvature = turn / r_live;
  sc.live.t0 = sc.t_q;
  sc.live.p0 = c + (1.0 / sc.live.curvature) * Eigen::Vector2d(std::sin(h), -std::cos(h));
  return sc;
}

TEST(PathError, ArcsAreBiasedExactlyAsTheConstantVelocityModelPredicts) {
  PathErrorConfig cfg;
  double worst_pos = 0.0, worst_yaw = 0.0, worst_bias = 0.0;
  for (double radius : {10.0, 20.0, 50.0}) {
    for (int turn : {1, -1}) {
      for (double lateral : {0.0, 0.15, -0.25}) {
        for (double along : {0.0, 0.2}) {
          const Scenario sc = arc_scenario(radius, turn, lateral, along);
          const GnssWindow tw = sc.teach_window(), lw = sc.live_window();
          const PathError e = compute_path_error(tw, sc.t_m, DriveDirection::forward, lw, sc.t_q,
                                                 DriveDirection::forward, cfg);
          ASSERT_TRUE(e.valid()) << to_string(e.status);

          // The estimate predicted from the truth and the analytic window biases.
          const test::Pose2 m = sc.teach.pose(sc.t_m), q = sc.live.pose(sc.t_q);
          const WindowBias bm =
              constant_velocity_bias(tw, sc.t_m, sc.teach.speed, sc.teach.curvature);
          const WindowBias bq =
              constant_velocity_bias(lw, sc.t_q, sc.live.speed, sc.live.curvature);
          auto shifted = [](const test::Pose2& p, const WindowBias& b) {
            const Eigen::Vector2d f(std::cos(p.theta), std::sin(p.theta)), l(-f.y(), f.x());
            return test::Pose2{p.p + b.along * f + b.lateral * l, p.theta + b.heading};
          };
          const auto predicted = test::true_path_error(shifted(m, bm), shifted(q, bq));
          const auto truth = test::true_path_error(m, q);

          SCOPED_TRACE(testing::Message() << "R " << radius << " turn " << turn << " lateral "
                                          << lateral << " along " << along);
          // The neglected terms are O(W (W/R)^3) with small coefficients: under 0.05 mm here.
          worst_pos =
              std::max({worst_pos, std::abs(e.x - predicted.x), std::abs(e.y - predicted.y)});
          worst_yaw = std::max(worst_yaw, std::abs(e.yaw - predicted.yaw));
          worst_bias = std::max(worst_bias, std::abs(e.y - truth.y));
          EXPECT_NEAR(e.x, predicted.x, 5e-5);
          EXPECT_NEAR(e.y, predicted.y, 5e-5);
          EXPECT_NEAR(e.yaw, predicted.yaw, 0.001 * kDeg);
          // The lateral bias stays under 1.5 cm; with the robot on the path so does the whole one.
          EXPECT_LT(std::abs(predicted.y - truth.y), 0.015);
          EXPECT_LT(std::abs(e.y - truth.y), 0.015);
          if (lateral == 0.0 && along == 0.0) {
            EXPECT_LT(std::hypot(e.x - truth.x, e.y - truth.y), 0.015);
          }
          // ... and is really there (so the prediction above is a real check): ≈ κ W²/8.
          if (radius == 10.0 && lateral == 0.0 && along == 0.0) {
            EXPECT_NEAR(e.y - truth.y, turn * 1.0 / (8.0 * radius), 1.5e-3);
            EXPECT_NEAR(e.yaw - truth.yaw, turn * 1.0 / (2.0 * radius), 0.2 * kDeg);
          }
        }
      }
    }
  }
  std::printf("arcs: |estimate - predicted| <= %.2e m, %.2e deg; lateral bias <= %.4f m\n",
              worst_pos, worst_yaw / kDeg, worst_bias);
}

// --- Noise and outliers
// ---------------------------------------------------------------------------

TEST(PathError, RtkNoiseWithTwentyPercentOutliersStaysUnderTwoCentimetresRms) {
  PathErrorConfig cfg;
  std::mt19937_64 rng(42);
  double sum_lat2 = 0.0, sum_along2 = 0.0, sum_yaw2 = 0.0;
  int valid = 0, outliers_kept = 0;
  const int trials = 1000;
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  for (int trial = 0; trial < trials; ++trial) {
    Scenario sc =
        straight_scenario(1.0, 3.0 * uni(rng), 0.3 * uni(rng), 0.3 * uni(rng), 3 * kDeg * uni(rng));
    for (FixModel* m : {&sc.teach_fixes, &sc.live_fixes}) {
      m->sigma = 0.02;
      m->noise = 0.02;
      m->outlier_probability = 0.2;
    }
    const GnssWindow tw = sc.teach_window(&rng), lw = sc.live_window(&rng);
    const PathError e = compute_path_error(tw, sc.t_m, DriveDirection::forward, lw, sc.t_q,
                                           DriveDirection::forward, cfg);
    if (!e.valid()) continue;
    ++valid;
    const auto t = sc.truth();
    sum_along2 += (e.x - t.x) * (e.x - t.x);
    sum_lat2 += (e.y - t.y) * (e.y - t.y);
    sum_yaw2 += (e.yaw - t.yaw) * (e.yaw - t.yaw);
    // No inlier may be 1 m or more off its line: every gross outlier was rejected.
    for (const GnssWindow* w : {&tw, &lw}) {
      const WindowFit& f = w == &tw ? e.teach : e.live;
      for (int i = 0; i < w->size(); ++i) {
        if (!f.inlier[static_cast<std::size_t>(i)]) continue;
        const double dt = (*w)[i].t - f.t_bar;
        if (std::hypot((*w)[i].x - f.x_bar - f.beta_x * dt, (*w)[i].y - f.y_bar - f.beta_y * dt) >
            0.5)
          ++outliers_kept;
      }
    }
  }
  const double rms_lat = std::sqrt(sum_lat2 / valid);
  RecordProperty("rms_lateral_m", std::to_string(rms_lat));
  std::printf("valid %d/%d, RMS lateral %.4f m, along %.4f m, yaw %.3f deg\n", valid, trials,
              rms_lat, std::sqrt(sum_along2 / valid), std::sqrt(sum_yaw2 / valid) / kDeg);
  EXPECT_GE(valid, 990);  // invalid only when a window has fewer than min_points good fixes
  EXPECT_EQ(outliers_kept, 0);
  EXPECT_LT(rms_lat, 0.02);
}

TEST(PathError, CovarianceMatchesMonteCarloScatter) {
  PathErrorConfig cfg;
  std::mt19937_64 rng(7);
  const Scenario base = [] {
    Scenario sc = straight_scenario(1.0, 0.7, 0.1, 0.2, 2 * kDeg);
    for (FixModel* m : {&sc.teach_fixes, &sc.live_fixes}) {
      m->sigma = 0.02;
      m->noise = 0.02;
    }
    return sc;
  }();
  const auto t = base.truth();
  const int trials = 2000;
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero(), predicted = Eigen::Matrix3d::Zero();
  for (int i = 0; i < trials; ++i) {
    const PathError e = base.evaluate(cfg, &rng);
    ASSERT_TRUE(e.valid());
    const Eigen::Vector3d d(e.x - t.x, e.y - t.y, e.yaw - t.yaw);
    scatter += d * d.transpose();
    predicted += e.cov;
  }
  scatter /= trials;
  predicted /= trials;
  for (int k = 0; k < 3; ++k) {
    // The reduced-χ² inflation (never below 1) makes the prediction slightly conservative.
    const double ratio = predicted(k, k) / scatter(k, k);
    EXPECT_GT(ratio, 0.85) << "axis " << k;
    EXPECT_LT(ratio, 1.35) << "axis " << k;
  }
  // Cross-correlation x–yaw is real (the live heading error moves r) and must be predicted too.
  const double rho_s = scatter(0, 2) / std::sqrt(scatter(0, 0) * scatter(2, 2));
  const double rho_p = predicted(0, 2) / std::sqrt(predicted(0, 0) * predicted(2, 2));
  EXPECT_NEAR(rho_p, rho_s, 0.1);
}

// --- Bias ----------------------------------------------------------------------------------------

TEST(PathError, ConstantBiasOnTeachAndLiveCancels) {
  PathErrorConfig cfg;
  for (double noise : {0.0, 0.02}) {
    Scenario sc = straight_scenario(1.0, 1.1, 0.1, 0.25, 3 * kDeg);
    for (FixModel* m : {&sc.teach_fixes, &sc.live_fixes}) m->noise = noise;
    std::mt19937_64 rng_a(3), rng_b(3);
    const PathError clean = sc.evaluate(cfg, &rng_a);
    Scenario biased = sc;
    biased.teach_fixes.bias = biased.live_fixes.bias = Eigen::Vector2d(0.3, -0.4);  // 0.5 m
    const PathError e = biased.evaluate(cfg, &rng_b);
    ASSERT_TRUE(clean.valid() && e.valid());
    EXPECT_NEAR(e.x, clean.x, 1e-9);
    EXPECT_NEAR(e.y, clean.y, 1e-9);
    EXPECT_NEAR(e.yaw, clean.yaw, 1e-12);
    EXPECT_EQ(e.teach.inliers, clean.teach.inliers);
    const auto t = sc.truth();
    if (noise == 0.0) {
      EXPECT_NEAR(e.x, t.x, 1e-3);
      EXPECT_NEAR(e.y, t.y, 1e-3);
    }
  }
}

TEST(PathError, BiasOnTheTeachWindowOnlyShiftsTheErrorByIt) {
  // The contrast to the test above: a bias that differs between teach and live is not cancelled,
  // it appears rotated into the live frame: Δr = C_q0 b.
  PathErrorConfig cfg;
  Scenario sc = straight_scenario(1.0, 0.5, 0.0, 0.0, 0.0);
  const PathError clean = sc.evaluate(cfg);
  sc.teach_fixes.bias = Eigen::Vector2d(0.3, -0.4);
  const PathError e = sc.evaluate(cfg);
  ASSERT_TRUE(clean.valid() && e.valid());
  const double th = sc.live.pose(sc.t_q).theta;
  EXPECT_NEAR(e.x - clean.x, std::cos(th) * 0.3 + std::sin(th) * -0.4, 1e-6);
  EXPECT_NEAR(e.y - clean.y, -std::sin(th) * 0.3 + std::cos(th) * -0.4, 1e-6);
}

// --- No GNSS term, and why
// ------------------------------------------------------------------------

TEST(PathError, StationaryRobotIsTooLittleMotion) {
  PathErrorConfig cfg;
  Scenario sc = straight_scenario(1.0, 0.2, 0.0, 0.0, 0.0);
  // The live robot stands still for 2 s: fixes scatter by 2 cm around one point, odometry is 0.
  GnssWindow live;
  std::mt19937_64 rng(5);
  std::normal_distribution<double> n(0.0, 0.02);
  const Eigen::Vector2d p = sc.live.position(sc.t_q);
  for (int k = 0; k < 20; ++k) {
    GnssPoint f;
    f.t = sc.t_q - 2.0 + 0.1 * k;
    f.x = p.x() + n(rng);
    f.y = p.y() + n(rng);
    f.sigma = 0.02;
    f.fix = msg::FixType::rtk_fixed;
    f.s = 12.0;
    live.push_live(f, 1.0);
  }
  const GnssWindow teach = sc.teach_window();
  PathError e = compute_path_error(teach, sc.t_m, DriveDirection::forward, live, sc.t_q,
                                   DriveDirection::forward, cfg);
  EXPECT_FALSE(e.valid());
  EXPECT_EQ(e.status, PathErrorStatus::too_little_motion);
  EXPECT_EQ(e.side, WindowSide::live);
  // Even when the odometry claims motion (wheel slip), the fitted speed gives it away.
  GnssWindow slipping;
  for (int i = 0; i < live.size(); ++i) {
    GnssPoint f = live[i];
    f.s = 0.1 * i;
    slipping.push_live(f, 10.0);
  }
  e = compute_path_error(teach, sc.t_m, DriveDirection::forward, slipping, sc.t_q,
                         DriveDirection::forward, cfg);
  EXPECT_EQ(e.status, PathErrorStatus::too_little_motion);
  EXPECT_EQ(e.side, WindowSide::live);
}

TEST(PathError, SingleFixIsTooFewPoints) {
  PathErrorConfig cfg;
  const Scenario sc = straight_scenario(1.0, 0.2, 0.0, 0.0, 0.0);
  const std::vector<GnssPoint> fixes =
      test::teach_fixes(sc.teach, sc.t_m, 0.5, sc.teach_fixes, nullptr);
  GnssWindow one;
  one.recall_teach(std::span<const GnssPoint>(fixes).subspan(fixes.size() / 2, 1), 0.5);
  ASSERT_EQ(one.size(), 1);
  const PathError e = compute_path_error(one, sc.t_m, DriveDirection::forward, sc.live_window(),
                                         sc.t_q, DriveDirection::forward, cfg);
  EXPECT_EQ(e.status, PathErrorStatus::too_few_points);
  EXPECT_EQ(e.side, WindowSide::teach);
  GnssWindow empty;
  EXPECT_EQ(fit_window(empty, 0.0, DriveDirection::forward, cfg).status,
            PathErrorStatus::too_few_points);
}

TEST(PathError, ThreeSecondGapIsTimeGapTooLarge) {
  PathErrorConfig cfg;
  const Scenario sc = straight_scenario(0.2, 0.2, 0.0, 0.0, 0.0);  // 0.2 m/s: 5 s for the window
  std::vector<GnssPoint> fixes = test::live_fixes(sc.live, sc.t_q, 1.0, sc.live_fixes, nullptr);
  std::vector<GnssPoint> gapped;
  for (const GnssPoint& p : fixes) {
    if (p.t > sc.t_q - 3.5 && p.t < sc.t_q - 0.5) continue;  // 3 s without fixes
    gapped.push_back(p);
  }
  const GnssWindow live = test::live_window(gapped, sc.live.speed * sc.t_q, 1.0);
  const PathError e = compute_path_error(sc.teach_window(), sc.t_m, DriveDirection::forward, live,
                                         sc.t_q, DriveDirection::forward, cfg);
  EXPECT_EQ(e.status, PathErrorStatus::time_gap_too_large);
  EXPECT_EQ(e.side, WindowSide::live);
  // A keyframe 3 s after the last fix of an otherwise good window: same reason.
  const Scenario sc2 = straight_scenario(1.0, 0.2, 0.0, 0.0, 0.0);
  const PathError e2 =
      compute_path_error(sc2.teach_window(), sc2.t_m, DriveDirection::forward, sc2.live_window(),
                         sc2.t_q + 3.0, DriveDirection::forward, cfg);
  EXPECT_EQ(e2.status, PathErrorStatus::time_gap_too_large);
  EXPECT_EQ(e2.side, WindowSide::live);
}

TEST(PathError, FixesBelowMinimumQualityAreNotUsed) {
  PathErrorConfig cfg;
  cfg.min_fix = msg::FixType::rtk_float;
  const Scenario sc = straight_scenario(1.0, 0.2, 0.0, 0.0, 0.0);
  std::vector<GnssPoint> fixes = test::teach_fixes(sc.teach, sc.t_m, 0.5, sc.teach_fixes, nullptr);
  for (GnssPoint& p : fixes) p.fix = msg::FixType::single;
  const PathError e =
      compute_path_error(test::teach_window(fixes, 0.5), sc.t_m, DriveDirection::forward,
                         sc.live_window(), sc.t_q, DriveDirection::forward, cfg);
  EXPECT_EQ(e.status, PathErrorStatus::fix_quality_below_minimum);
  EXPECT_EQ(e.side, WindowSide::teach);
  // With a few single fixes mixed in, the RTK ones carry the window.
  for (std::size_t i = 0; i < fixes.size(); ++i) {
    fixes[i].fix = i % 3 == 0 ? msg::FixType::single : msg::FixType::rtk_fixed;
  }
  const PathError ok =
      compute_path_error(test::teach_window(fixes, 0.5), sc.t_m, DriveDirection::forward,
                         sc.live_window(), sc.t_q, DriveDirection::forward, cfg);
  EXPECT_TRUE(ok.valid());
  EXPECT_LT(ok.teach.points, test::teach_window(fixes, 0.5).size());
}

TEST(PathError, ScatteredFixesAreAllOutliers) {
  PathErrorConfig cfg;
  const Scenario sc = straight_scenario(1.0, 0.2, 0.0, 0.0, 0.0);
  FixModel m;
  m.outlier_probability = 1.0;  // every fix displaced 1-5 m in a random direction
  std::mt19937_64 rng(11);
  const GnssWindow live = test::live_window(test::live_fixes(sc.live, sc.t_q, 1.0, m, &rng),
                                            sc.live.speed * sc.t_q, 1.0);
  const PathError e = compute_path_error(sc.teach_window(), sc.t_m, DriveDirection::forward, live,
                                         sc.t_q, DriveDirection::forward, cfg);
  EXPECT_EQ(e.status, PathErrorStatus::all_outliers);
  EXPECT_EQ(e.side, WindowSide::live);
}

// --- Reverse driving and the lever arm
// ------------------------------------------------------------

TEST(PathError, ReverseDrivingAndLeverArmGiveTheVehicleFrameError) {
  for (int teach_dir : {1, -1}) {
    for (int live_dir : {1, -1}) {
      for (double dyaw : {0.0, 6 * kDeg}) {
        Scenario sc = straight_scenario(0.8, 2.2, 0.15, -0.2, dyaw);
        sc.teach.direction = teach_dir;
        sc.live.direction = live_dir;
        const Eigen::Vector3d lever(0.6, -0.8, 1.2);  // 1 m in the plane, 1.2 m up
        sc.teach_fixes.lever = sc.live_fixes.lever = lever;
        PathErrorConfig cfg;
        cfg.T_vehicle_antenna.block<3, 1>(0, 3) = lever;
        const PathError e = sc.evaluate(cfg);
        ASSERT_TRUE(e.valid());
        const auto t = sc.truth();
        SCOPED_TRACE(testing::Message()
                     << "teach " << teach_dir << " live " << live_dir << " dyaw " << dyaw);
        EXPECT_NEAR(e.x, t.x, 1e-3);
        EXPECT_NEAR(e.y, t.y, 1e-3);
        EXPECT_NEAR(wrap_angle(e.yaw - t.yaw), 0.0, 0.05 * kDeg);
        // Opposite driving directions: the vehicle frames face opposite ways.
        if (teach_dir != live_dir) {
          EXPECT_GT(std::abs(e.yaw), 170 * kDeg);
        }
        // Without the lever arm, the antenna error is not the vehicle error when the frames turn.
        PathErrorConfig no_lever;
        const PathError a = sc.evaluate(no_lever);
        ASSERT_TRUE(a.valid());
        const Eigen::Vector2d l(lever.x(), lever.y());
        const Eigen::Matrix2d Cqm = Eigen::Rotation2Dd(t.yaw).toRotationMatrix();
        // Antenna error: r_antenna = C_qm l + r − l (the antenna of m seen from the antenna of q).
        const Eigen::Vector2d expect_a = Cqm * l + Eigen::Vector2d(t.x, t.y) - l;
        EXPECT_NEAR(a.x, expect_a.x(), 1e-3);
        EXPECT_NEAR(a.y, expect_a.y(), 1e-3);
        if (teach_dir != live_dir) {
          EXPECT_GT(std::hypot(a.x - t.x, a.y - t.y), 1.9);
        }
      }
    }
  }
}

TEST(PathError, DriveDirectionFromOdometrySpeedSign) {
  EXPECT_EQ(drive_direction_from_speed(0.4), DriveDirection::forward);
  EXPECT_EQ(drive_direction_from_speed(-0.4), DriveDirection::reverse);
  EXPECT_EQ(drive_direction_from_speed(0.0), DriveDirection::forward);
}

// --- Real-time properties
// -------------------------------------------------------------------------

TEST(PathError, IsDeterministicAndAllocationFree) {
  PathErrorConfig cfg;
  Scenario sc = straight_scenario(1.0, 0.9, 0.1, 0.1, 0.02);
  for (FixModel* m : {&sc.teach_fixes, &sc.live_fixes}) {
    m->noise = 0.02;
    m->outlier_probability = 0.3;
  }
  std::mt19937_64 rng(9);
  const GnssWindow tw = sc.teach_window(&rng), lw = sc.live_window(&rng);
  const PathError first = compute_path_error(tw, sc.t_m, DriveDirection::forward, lw, sc.t_q,
                                             DriveDirection::forward, cfg);
  relazy::test::AllocCounter allocs;
  for (int i = 0; i < 100; ++i) {
    const PathError e = compute_path_error(tw, sc.t_m, DriveDirection::forward, lw, sc.t_q,
                                           DriveDirection::forward, cfg);
    ASSERT_EQ(e.x, first.x);
    ASSERT_EQ(e.y, first.y);
    ASSERT_EQ(e.yaw, first.yaw);
    ASSERT_EQ(e.live.inliers, first.live.inliers);
  }
  EXPECT_EQ(allocs.count(), 0u);
}

TEST(WrapAngle, MapsIntoHalfOpenInterval) {
  EXPECT_DOUBLE_EQ(wrap_angle(M_PI), M_PI);
  EXPECT_DOUBLE_EQ(wrap_angle(-M_PI), M_PI);
  EXPECT_NEAR(wrap_angle(3 * M_PI / 2), -M_PI / 2, 1e-15);
  EXPECT_NEAR(wrap_angle(-7.0), -7.0 + 2 * M_PI, 1e-15);
}

}  // namespace
}  // namespace relazy::gnss
