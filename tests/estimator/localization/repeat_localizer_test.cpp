#include "estimator/localization/repeat_localizer.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "estimator/localization/localization_chain.hpp"
#include "tests/support/alloc_counter.hpp"

namespace relazy::localization {
namespace {

using lie::Mat4;
using lie::Mat6;
using lie::Vec3;
using lie::Vec6;

constexpr double kDeg = M_PI / 180.0;

Mat4 planar(double x, double y, double yaw) {
  Mat4 T = Mat4::Identity();
  T.topLeftCorner<3, 3>() = lie::so3_exp(Vec3(0, 0, yaw));
  T(0, 3) = x;
  T(1, 3) = y;
  return T;
}

// The left camera of a robot: optical frame (z forward, x right, y down) 0.5 m ahead, 1 m up,
// pitched 10 degrees down.
Mat4 vehicle_camera() {
  const lie::Mat3 C_optical = (lie::Mat3() << 0, 0, 1, -1, 0, 0, 0, -1, 0).finished();
  Mat4 T = Mat4::Identity();
  T.topLeftCorner<3, 3>() = lie::so3_exp(Vec3(0, 10 * kDeg, 0)) * C_optical;
  T.topRightCorner<3, 1>() = Vec3(0.5, 0.1, 1.0);
  return T;
}

LocalizerConfig make_config() {
  LocalizerConfig c;
  c.T_vehicle_camera = vehicle_camera();
  c.camera.fx = c.camera.fy = 500.0;
  c.camera.cx = 320.0;
  c.camera.cy = 240.0;
  c.camera.baseline_m = 0.24;
  c.pixel_sigma = 1.0;
  c.max_matches = 300;
  return c;
}

// Landmarks in the map camera frame and their stereo measurements in the live camera, for a
// true T_qm (vehicle frames).
std::vector<VisionMatch> make_matches(const LocalizerConfig& c, const Mat4& T_qm_true, int n,
                                      double pixel_noise, std::mt19937& rng) {
  const Mat4 T_cc = lie::se3_inverse(c.T_vehicle_camera) * T_qm_true * c.T_vehicle_camera;
  std::uniform_real_distribution<double> ux(-6, 6), uy(-2, 2), uz(3, 25);
  std::normal_distribution<double> noise(0.0, pixel_noise);
  std::vector<VisionMatch> out;
  while (static_cast<int>(out.size()) < n) {
    const Vec3 p_m(ux(rng), uy(rng), uz(rng));
    const Vec3 p_q = T_cc.topLeftCorner<3, 3>() * p_m + T_cc.topRightCorner<3, 1>();
    Vec3 uvu;
    if (!c.camera.project(p_q, &uvu)) continue;
    out.push_back({p_m, uvu + Vec3(noise(rng), noise(rng), noise(rng))});
  }
  return out;
}

Mat6 diag6(double pos, double rot) {
  Vec6 d;
  d << pos * pos, pos * pos, pos * pos, rot * rot, rot * rot, rot * rot;
  return d.asDiagonal();
}

double translation_error(const Mat4& a, const Mat4& b) {
  return (a.topRightCorner<3, 1>() - b.topRightCorner<3, 1>()).norm();
}
double rotation_error(const Mat4& a, const Mat4& b) {
  return lie::so3_log(a.topLeftCorner<3, 3>() * b.topLeftCorner<3, 3>().transpose()).norm();
}

TEST(RepeatLocalizer, VisionOnlyRecoversTruthFromNoiseFreeMatches) {
  const LocalizerConfig cfg = make_config();
  RepeatLocalizer loc(cfg);
  std::mt19937 rng(1);
  Vec6 xi;
  xi << 0.3, -0.25, 0.02, 0.01, -0.02, 6 * kDeg;
  const Mat4 T_true = lie::se3_exp(xi);
  const auto matches = make_matches(cfg, T_true, 200, 0.0, rng);
  LocalizationInput in;
  in.T_qm_prior = planar(0.0, 0.0, 0.0);  // 0.4 m and 6 degrees off
  in.cov_prior = diag6(100.0, 10.0);      // so weak its pull is below 1e-7 m
  in.matches = matches;
  const LocalizationResult r = loc.localize(in);
  EXPECT_TRUE(r.report.converged()) << solver::to_string(r.report.stop_reason);
  EXPECT_LT(translation_error(r.T_qm, T_true), 1e-6);
  EXPECT_LT(rotation_error(r.T_qm, T_true), 1e-7);
  EXPECT_EQ(r.vision_inliers, 200);
  EXPECT_TRUE(r.vision_used);
  EXPECT_FALSE(r.gnss_used);
  EXPECT_EQ(r.source, msg::LocalizationSource::vision);
  EXPECT_TRUE(r.safe);
}

// The solver works in camera frames; the covariance it reports must describe the error of T_qm
// in vehicle frames: the normalised estimation error squared averages 6 (6 DoF).
TEST(RepeatLocalizer, ANeighboursEdgeErrorIsEstimatedNotAveragedAway) {
  // Vertex m holds 15 of the landmarks q sees, its neighbour 200, brought into m's frame by
  // teach edges whose mean is off by (4, -3, 2) cm and (2, -3, 1) mrad, within their stated σ of
  // 5 cm and 5 mrad. Taken as exact, the neighbour's 200 landmarks pull T_qm by about that
  // error; with the edges' covariance (one correction for all of them) the result stays with
  // m's own landmarks, and its covariance says so.
  const LocalizerConfig c = make_config();
  RepeatLocalizer loc(c);
  std::mt19937 rng(11);
  const Mat4 T_true = planar(0.8, -0.2, 3 * kDeg);
  std::vector<VisionMatch> own = make_matches(c, T_true, 15, 0.5, rng);
  std::vector<VisionMatch> nb = make_matches(c, T_true, 200, 0.5, rng);
  Vec6 err;
  err << 0.04, -0.03, 0.02, 0.002, -0.003, 0.001;
  const Mat4 T_err = lie::se3_exp(err);  // camera frame m
  for (VisionMatch& m : nb)
    m.p_in_map_camera =
        T_err.topLeftCorner<3, 3>() * m.p_in_map_camera + T_err.topRightCorner<3, 1>();
  std::vector<Mat6> frame_cov = {Mat6::Zero(), diag6(0.05, 0.005)};

  std::vector<VisionMatch> all[2] = {own, own};
  for (int f = 0; f < 2; ++f)
    for (VisionMatch m : nb) {
      m.frame = f;
      all[f].push_back(m);
    }
  auto solve = [&](int neighbour_frame) {
    LocalizationInput in;
    in.T_qm_prior = planar(0.7, -0.1, 1 * kDeg);
    in.cov_prior = diag6(0.5, 0.1);
    in.matches = all[neighbour_frame];
    in.frame_cov = frame_cov;
    return loc.localize(in);
  };
  const LocalizationResult exact = solve(0);
  LocalizationResult relay = solve(1);
  {
    test::AllocCounter allocations;  // the relay terms and corrections are pooled too
    relay = solve(1);
    EXPECT_EQ(allocations.count(), 0u);
  }
  const double e_exact = translation_error(exact.T_qm, T_true);
  const double e_relay = translation_error(relay.T_qm, T_true);
  std::printf(
      "15 own + 200 neighbour landmarks, edge 5.4 cm off: error %.4f m taken as exact "
      "(sigma %.4f), %.4f m with the edge covariance (sigma %.4f)\n",
      e_exact, position_sigma(exact.cov), e_relay, position_sigma(relay.cov));
  EXPECT_GT(e_exact, 0.03);
  EXPECT_LT(e_relay, 0.5 * e_exact);
  EXPECT_GT(position_sigma(relay.cov), 2.0 * position_sigma(exact.cov));
  EXPECT_LT(e_relay, 3.0 * std::sqrt(relay.cov.topLeftCorner<3, 3>().trace()));
  EXPECT_EQ(relay.vision_inliers, 215);
  EXPECT_TRUE(relay.vision_used);
}

TEST(RepeatLocalizer, VisionCovarianceIsConsistentInVehicleFrames) {
  const LocalizerConfig cfg = make_config();
  RepeatLocalizer loc(cfg);
  std::mt19937 rng(7);
  Vec6 xi;
  xi << 0.1, 0.2, 0.0, 0.0, 0.0, -4 * kDeg;
  const Mat4 T_true = lie::se3_exp(xi);
  constexpr int kTrials = 300;
  double nees = 0.0;
  for (int t = 0; t < kTrials; ++t) {
    const auto matches = make_matches(cfg, T_true, 60, 1.0, rng);
    LocalizationInput in;
    in.T_qm_prior = T_true;
    in.cov_prior = diag6(1e3, 1e2);  // uninformative
    in.matches = matches;
    const LocalizationResult r = loc.localize(in);
    const Vec6 e = lie::se3_log(T_true * lie::se3_inverse(r.T_qm));  // left perturbation
    nees += e.dot(r.cov.inverse() * e);
  }
  nees /= kTrials;
  // Mean of 300 chi-square(6) samples: 6 +- 3 * sqrt(12 / 300) = 6 +- 0.6.
  EXPECT_NEAR(nees, 6.0, 0.6);
}

TEST(RepeatLocalizer, GnssOnlyFusesWithPriorLikeTheClosedForm) {
  const LocalizerConfig cfg = make_config();
  RepeatLocalizer loc(cfg);
  gnss::PathError pe;
  pe.status = gnss::PathErrorStatus::ok;
  pe.x = 0.10;
  pe.y = -0.20;
  pe.yaw = 2 * kDeg;
  pe.T_qm = planar(pe.x, pe.y, pe.yaw);
  pe.cov = Eigen::Matrix3d::Zero();
  LocalizationInput in;
  in.T_qm_prior = planar(0.0, 0.0, 0.0);
  in.cov_prior = diag6(0.2, 0.05);
  in.gnss = &pe;
  const LocalizationResult r = loc.localize(in);
  ASSERT_TRUE(r.report.converged());
  // Independent closed form: with the prior at the identity, the information-weighted mean of
  // the two measurements per axis, in the Lie algebra (xi = [rho; phi]) where both terms are
  // linear to first order. The remainder is the BCH term ½[ξ_gnss, ξ]: the axes fuse with different
  // weights (x, y 0.94, yaw 0.67), so ξ is not parallel to ξ_gnss and |½ φ × ρ (w_ρ − w_φ)| ≈ 1e-3
  // m.
  auto fuse = [](double prior, double sp, double meas, double sm) {
    return (prior / (sp * sp) + meas / (sm * sm)) / (1 / (sp * sp) + 1 / (sm * sm));
  };
  const double sx = cfg.gnss.sigma(0), syaw = cfg.gnss.sigma(5);
  const Vec6 xi_gnss = lie::se3_log(pe.T_qm);
  const Vec6 xi = lie::se3_log(r.T_qm);
  EXPECT_NEAR(xi(0), fuse(0.0, 0.2, xi_gnss(0), sx), 2e-3);
  EXPECT_NEAR(xi(1), fuse(0.0, 0.2, xi_gnss(1), sx), 2e-3);
  EXPECT_NEAR(xi(5), fuse(0.0, 0.05, xi_gnss(5), syaw), 1e-4);
  EXPECT_NEAR(xi(2), 0.0, 1e-6);  // z, roll, pitch: both say zero
  EXPECT_NEAR(xi(3), 0.0, 1e-6);
  EXPECT_NEAR(xi(4), 0.0, 1e-6);
  const double post_sx = 1.0 / std::sqrt(1 / (0.2 * 0.2) + 1 / (sx * sx));
  EXPECT_NEAR(std::sqrt(r.cov(0, 0)), post_sx, 0.05 * post_sx);
  EXPECT_TRUE(r.gnss_used);
  EXPECT_FALSE(r.vision_used);
  EXPECT_EQ(r.source, msg::LocalizationSource::gnss);
}

// A term that shares information with the prior enters with each part divided by its new share
// (gnss/information_ledger.hpp); a term with nothing new is not added.
TEST(RepeatLocalizer, GnssShareInflatesEachPartOfTheTermCovariance) {
  const LocalizerConfig cfg = make_config();
  RepeatLocalizer loc(cfg);
  gnss::PathError pe;
  pe.status = gnss::PathErrorStatus::ok;
  pe.x = 0.10;
  pe.y = -0.20;
  pe.yaw = 2 * kDeg;
  pe.T_qm = planar(pe.x, pe.y, pe.yaw);
  pe.cov_teach = Eigen::Vector3d(0.01 * 0.01, 0.01 * 0.01, 0.5 * kDeg * 0.5 * kDeg).asDiagonal();
  pe.cov_live = Eigen::Vector3d(0.02 * 0.02, 0.02 * 0.02, 1.0 * kDeg * 1.0 * kDeg).asDiagonal();
  pe.cov = pe.cov_teach + pe.cov_live;
  LocalizationInput in;
  in.T_qm_prior = planar(0.0, 0.0, 0.0);
  in.cov_prior = diag6(0.2, 0.05);
  in.gnss = &pe;
  in.gnss_share = {0.5, 0.25, 0.1};
  const LocalizationResult r = loc.localize(in);
  ASSERT_TRUE(r.report.converged());
  const double sx = cfg.gnss.sigma(0), syaw = cfg.gnss.sigma(5);
  const double var_x = sx * sx / 0.1 + 0.01 * 0.01 / 0.5 + 0.02 * 0.02 / 0.25;
  const double var_yaw =
      syaw * syaw / 0.1 + std::pow(0.5 * kDeg, 2) / 0.5 + std::pow(kDeg, 2) / 0.25;
  EXPECT_NEAR(r.cov(0, 0), 1.0 / (1 / (0.2 * 0.2) + 1 / var_x), 0.03 * r.cov(0, 0));
  EXPECT_NEAR(r.cov(5, 5), 1.0 / (1 / (0.05 * 0.05) + 1 / var_yaw), 0.03 * r.cov(5, 5));
  EXPECT_TRUE(r.gnss_used);

  in.gnss_share = {0.0, 1.0, 1.0};  // the teach window told the prior all it knows already
  const LocalizationResult none = loc.localize(in);
  EXPECT_FALSE(none.gnss_used);
  EXPECT_EQ(none.source, msg::LocalizationSource::dead_reckoning);
  EXPECT_TRUE(none.T_qm.isApprox(in.T_qm_prior));
  EXPECT_TRUE(none.cov.isApprox(in.cov_prior));
}

// A stationary robot's GNSS term (position only): the antenna's mean position pins x and y, the
// heading stays the prior's.
TEST(RepeatLocalizer, PositionOnlyGnssFixesPositionAndLeavesYawToThePrior) {
  const LocalizerConfig cfg = make_config();
  RepeatLocalizer loc(cfg);
  const Mat4 T_true = planar(0.10, -0.20, 2 * kDeg);  // T_qm
  // Teach vertex m in UTM, and the live vehicle q = m T_mq with its antenna at the lever arm.
  gnss::WindowFit teach;
  teach.status = gnss::PathErrorStatus::ok;
  teach.x = 500000.0;
  teach.y = 5000000.0;
  teach.theta = 0.4;
  teach.cov_pose = Eigen::Vector3d(1e-5, 1e-5, 1e-4).asDiagonal();
  const Mat4 T_0m = lie::se3_exp((Vec6() << 0, 0, 0, 0, 0, teach.theta).finished());
  Mat4 T_0m_utm = T_0m;
  T_0m_utm(0, 3) = teach.x;
  T_0m_utm(1, 3) = teach.y;
  const lie::Vec3 lever(0.35, -0.15, 0.0);
  const lie::Vec3 antenna = (T_0m_utm * lie::se3_inverse(T_true)).topLeftCorner<3, 3>() * lever +
                            (T_0m_utm * lie::se3_inverse(T_true)).topRightCorner<3, 1>();
  gnss::WindowFit live;
  live.status = gnss::PathErrorStatus::ok;
  live.heading_observed = false;
  live.x = antenna.x();
  live.y = antenna.y();
  live.antenna_key = lever.head<2>();
  live.cov_pose.topLeftCorner<2, 2>() = 1e-5 * Eigen::Matrix2d::Identity();
  const gnss::PathError pe = gnss::combine_position_only(teach, live);
  ASSERT_TRUE(pe.valid());
  ASSERT_TRUE(pe.position_only);
  LocalizationInput in;
  in.T_qm_prior = planar(0.35, 0.05, 2 * kDeg);  // 0.35 m off, heading right
  in.cov_prior = diag6(0.3, 0.05);
  in.gnss = &pe;
  const LocalizationResult r = loc.localize(in);
  ASSERT_TRUE(r.report.converged());
  EXPECT_TRUE(r.gnss_used);
  EXPECT_EQ(r.source, msg::LocalizationSource::gnss);
  EXPECT_LT(translation_error(r.T_qm, T_true), 0.005);
  // The heading moves only by the lever arm's share of the 0.35 m correction:
  // (0.38 × 0.05)² / (0.3² + (0.38 × 0.05)²) × 0.35 m / 0.38 m = 0.0037 rad.
  EXPECT_LT(rotation_error(r.T_qm, T_true), 0.3 * kDeg);
  // x, y from the fix (floor 3.3 cm, plus the lever arm (0.38 m) times the heading's 0.05 rad);
  // the heading's σ stays the prior's.
  EXPECT_LT(position_sigma(r.cov), 0.05);
  EXPECT_NEAR(std::sqrt(r.cov(5, 5)), 0.05, 0.05 * 0.05);
}

// The solver's state is in camera frames; the answer must not depend on where the camera is.
TEST(RepeatLocalizer, ResultIsIndependentOfTheCameraExtrinsics) {
  gnss::PathError pe;
  pe.status = gnss::PathErrorStatus::ok;
  pe.T_qm = planar(0.3, -0.4, 5 * kDeg);
  pe.cov = Eigen::Vector3d(1e-4, 2e-4, 1e-4).asDiagonal();
  LocalizationInput in;
  Vec6 xi;
  xi << 0.05, 0.02, 0.1, 0.02, -0.01, 0.0;
  in.T_qm_prior = lie::se3_exp(xi);
  in.cov_prior = diag6(0.3, 0.05);
  in.gnss = &pe;
  LocalizerConfig a = make_config();
  LocalizerConfig b = make_config();
  b.T_vehicle_camera = Mat4::Identity();
  RepeatLocalizer la(a), lb(b);
  const LocalizationResult ra = la.localize(in), rb = lb.localize(in);
  EXPECT_LT((ra.T_qm - rb.T_qm).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT((ra.cov - rb.cov).cwiseAbs().maxCoeff(), 1e-9);
}

TEST(RepeatLocalizer, DcsRejectsGnssThatDisagreesWithVision) {
  const LocalizerConfig cfg = make_config();
  RepeatLocalizer loc(cfg);
  std::mt19937 rng(3);
  const Mat4 T_true = planar(0.05, 0.15, 1 * kDeg);
  const auto matches = make_matches(cfg, T_true, 150, 0.5, rng);
  gnss::PathError pe;  // multipath jump: 3 m to the side
  pe.status = gnss::PathErrorStatus::ok;
  pe.x = 0.05;
  pe.y = 3.15;
  pe.yaw = 1 * kDeg;
  pe.T_qm = planar(pe.x, pe.y, pe.yaw);
  LocalizationInput in;
  in.T_qm_prior = planar(0, 0, 0);
  in.cov_prior = diag6(0.5, 0.1);
  in.matches = matches;
  in.gnss = &pe;
  const LocalizationResult r = loc.localize(in);
  EXPECT_LT(translation_error(r.T_qm, T_true), 0.01);
  EXPECT_FALSE(r.gnss_used);
  EXPECT_TRUE(r.vision_used);
  EXPECT_GT(r.gnss_whitened_error, cfg.gnss.dcs_k);
  EXPECT_EQ(r.source, msg::LocalizationSource::vision);
}

TEST(RepeatLocalizer, NoSensorsDeadReckonsAndFlagsUnsafeUncertainty) {
  const LocalizerConfig cfg = make_config();
  RepeatLocalizer loc(cfg);
  LocalizationInput in;
  in.T_qm_prior = planar(0.1, 0.0, 0.0);
  in.cov_prior = diag6(0.1, 0.01);
  LocalizationResult r = loc.localize(in);
  EXPECT_EQ(r.source, msg::LocalizationSource::dead_reckoning);
  EXPECT_EQ(r.T_qm, in.T_qm_prior);
  EXPECT_TRUE(r.safe);
  in.cov_prior = diag6(0.6, 0.01);  // beyond max_position_sigma_m = 0.5
  r = loc.localize(in);
  EXPECT_FALSE(r.safe);
  gnss::PathError invalid;  // status too_few_points
  in.gnss = &invalid;
  r = loc.localize(in);
  EXPECT_EQ(r.source, msg::LocalizationSource::dead_reckoning);
}

// Keyframes faster than new GNSS information (at night one every 0.1-0.2 m): a window with
// nothing new adds no term, but the estimate is still the one GNSS corrected a keyframe ago, and
// its source says GNSS, not dead reckoning — only while the caller says that information was
// fused (gnss_held) and the window is valid.
TEST(RepeatLocalizer, AWindowWithNothingNewKeepsTheEstimateButItsSourceStaysGnss) {
  const LocalizerConfig cfg = make_config();
  RepeatLocalizer loc(cfg);
  gnss::PathError pe;
  pe.status = gnss::PathErrorStatus::ok;
  pe.T_qm = planar(0.05, -0.02, 0.0);
  pe.cov = Eigen::Matrix3d::Zero();
  LocalizationInput in;
  in.T_qm_prior = planar(0.04, -0.02, 0.0);
  in.cov_prior = diag6(0.02, 0.01);
  in.gnss = &pe;
  in.gnss_share = {0.0, 0.0, 0.0};
  in.gnss_held = true;
  LocalizationResult r = loc.localize(in);
  EXPECT_EQ(r.T_qm, in.T_qm_prior);  // no term: the prior stands
  EXPECT_EQ(r.cov, in.cov_prior);
  EXPECT_FALSE(r.gnss_used);
  EXPECT_TRUE(r.gnss_held);
  EXPECT_EQ(r.source, msg::LocalizationSource::gnss);
  in.gnss_held = false;  // never fused (or rejected): dead reckoning
  r = loc.localize(in);
  EXPECT_EQ(r.source, msg::LocalizationSource::dead_reckoning);
  in.gnss_held = true;
  gnss::PathError invalid;  // no window: nothing holds
  in.gnss = &invalid;
  r = loc.localize(in);
  EXPECT_FALSE(r.gnss_held);
  EXPECT_EQ(r.source, msg::LocalizationSource::dead_reckoning);
  in.gnss = &pe;  // a share: the term is fused as usual, held is not needed
  in.gnss_share = {1.0, 1.0, 1.0};
  r = loc.localize(in);
  EXPECT_TRUE(r.gnss_used);
  EXPECT_FALSE(r.gnss_held);
  EXPECT_EQ(r.source, msg::LocalizationSource::gnss);
}

TEST(RepeatLocalizer, ANonFiniteEstimateIsNeverSafe) {
  // std::sqrt(std::max(0.0, NaN)) is 0: a NaN covariance must not read as certainty.
  Mat6 nan_cov = diag6(0.01, 0.01);
  nan_cov(1, 1) = std::nan("");
  EXPECT_EQ(position_sigma(nan_cov), HUGE_VAL);
  EXPECT_NEAR(position_sigma(diag6(0.1, 0.01)), 0.1, 1e-12);  // diag6 takes sigmas
  lie::Mat6 tall = diag6(0.1, 0.01);
  tall(2, 2) = 2.0 * 2.0;  // a z only vision pins down: not what the tracker steers by
  EXPECT_NEAR(position_sigma(tall), 0.1, 1e-12);

  const LocalizerConfig cfg = make_config();
  RepeatLocalizer loc(cfg);
  LocalizationInput in;
  in.T_qm_prior = planar(0.1, 0.0, 0.0);
  in.cov_prior = nan_cov;
  LocalizationResult r = loc.localize(in);
  EXPECT_FALSE(r.safe);
  EXPECT_TRUE(r.non_finite);
  in.cov_prior = diag6(0.01, 0.01);
  in.T_qm_prior(0, 3) = std::nan("");
  r = loc.localize(in);
  EXPECT_FALSE(r.safe);
  EXPECT_TRUE(r.non_finite);

  // NaN measurements: whatever the solver makes of them, a published-safe result is finite.
  std::mt19937 rng(3);
  in.T_qm_prior = planar(0.1, 0.0, 0.0);
  auto matches = make_matches(cfg, planar(0.12, 0.01, 0.0), 60, 0.5, rng);
  for (auto& m : matches) m.uvu.x() = std::nan("");
  in.matches = matches;
  r = loc.localize(in);
  EXPECT_TRUE(r.T_qm.allFinite());
  EXPECT_TRUE(r.cov.allFinite());
  EXPECT_NE(r.source, msg::LocalizationSource::vision);
  if (r.safe) {
    EXPECT_LE(position_sigma(r.cov), cfg.max_position_sigma_m);
  }
}

TEST(RepeatLocalizer, SteadyStateMakesNoHeapAllocation) {
  const LocalizerConfig cfg = make_config();
  RepeatLocalizer loc(cfg);
  std::mt19937 rng(5);
  const Mat4 T_true = planar(0.2, -0.1, 3 * kDeg);
  const auto a = make_matches(cfg, T_true, 120, 0.5, rng);
  const auto b = make_matches(cfg, T_true, 80, 0.5, rng);
  gnss::PathError pe;
  pe.status = gnss::PathErrorStatus::ok;
  pe.T_qm = T_true;
  LocalizationInput in;
  in.T_qm_prior = Mat4::Identity();
  in.cov_prior = diag6(0.5, 0.1);
  in.gnss = &pe;
  in.matches = a;
  loc.localize(in);  // warm-up at the largest shape
  test::AllocCounter count;
  for (int i = 0; i < 10; ++i) {
    in.matches = (i % 2) ? std::span<const VisionMatch>(a) : std::span<const VisionMatch>(b);
    const auto r = loc.localize(in);
    ASSERT_LT(translation_error(r.T_qm, T_true), 0.02);
  }
  EXPECT_EQ(count.count(), 0u);
}

// A straight teach path with a vertex every metre: T_{k+1,k} moves points 1 m back along x.
struct StraightPath {
  int vertices = 10;
  bool operator()(std::uint32_t k, lie::TransformWithCovariance& e) const {
    if (static_cast<int>(k) + 1 >= vertices) return false;
    e.T = planar(-1.0, 0.0, 0.0);
    e.cov = diag6(0.01, 0.001);
    return true;
  }
};

TEST(LocalizationChain, CarriesPriorForwardAndSwitchesToNearestVertex) {
  LocalizationChain chain;
  chain.reset(0, planar(0.0, 0.05, 0.0), diag6(0.01, 0.001));
  const lie::TransformWithCovariance step{planar(-0.4, 0.0, 0.0), diag6(0.005, 0.0005)};
  for (int i = 0; i < 3; ++i) chain.propagate(step);  // drove 1.2 m
  EXPECT_EQ(chain.advance_to_nearest(StraightPath{}), 1);
  EXPECT_EQ(chain.vertex(), 1u);
  EXPECT_NEAR(chain.T_qm()(0, 3), -0.2, 1e-12);  // vertex 1 is 0.2 m behind the robot
  EXPECT_NEAR(chain.T_qm()(1, 3), 0.05, 1e-12);
  // Covariance grew by three VO edges and one teach edge: at least their position variances.
  EXPECT_GT(chain.cov()(0, 0), 0.01 * 0.01 + 3 * 0.005 * 0.005 + 0.01 * 0.01 - 1e-12);
  // Drive back 1.6 m: vertex 0 again, 0.4 m ahead of the robot.
  const lie::TransformWithCovariance back{planar(0.4, 0.0, 0.0), diag6(0.005, 0.0005)};
  for (int i = 0; i < 4; ++i) chain.propagate(back);
  EXPECT_EQ(chain.advance_to_nearest(StraightPath{}), -1);
  EXPECT_EQ(chain.vertex(), 0u);
  EXPECT_NEAR(chain.T_qm()(0, 3), 0.4, 1e-12);
}

TEST(LocalizationChain, StopsAtTheEndOfThePath) {
  LocalizationChain chain;
  chain.reset(0, Mat4::Identity(), diag6(0.01, 0.001));
  chain.propagate({planar(-25.0, 0.0, 0.0), diag6(0.01, 0.001)});
  EXPECT_EQ(chain.advance_to_nearest(StraightPath{}), 9);
  EXPECT_EQ(chain.vertex(), 9u);
  EXPECT_NEAR(chain.T_qm()(0, 3), -16.0, 1e-9);
}

}  // namespace
}  // namespace relazy::localization
