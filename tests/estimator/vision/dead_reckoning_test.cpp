// Dead reckoning while VO is lost: the covariance VisualOdometry reports for the wheel-odometry
// motion, against the closed forms of the slip model (estimator/vision/dead_reckoning.hpp) and
// against the error of a simulated drive whose wheels slip at random.
//
// The images are blank (no features: every frame after the first is lost). The pose of the first
// frame seen from the current one is composed from the keyframe edges and the current T_ck, as
// the repeat's LocalizationChain does, and compared in the vehicle frame.
#include "estimator/vision/dead_reckoning.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>

#include "estimator/vision/visual_odometry.hpp"

namespace relazy::vision {
namespace {

using lie::Mat4;
using lie::Mat6;
using lie::Vec6;

const StereoCamera kCamera(100.0, 100.0, 80.0, 60.0, 0.24, 160, 120);

// VO on blank frames, with the pose of frame 0 relative to the current frame composed from the
// keyframe edges (vehicle frame).
class LostDrive {
 public:
  explicit LostDrive(const VoConfig& config = VoConfig{})
      : vo_(config, kCamera),
        left_(kCamera.height, kCamera.width, CV_8UC1, cv::Scalar(0)),
        right_(kCamera.height, kCamera.width, CV_8UC1, cv::Scalar(0)),
        T_vc_(vo_.config().T_vehicle_camera),
        T_cv_(lie::se3_inverse(T_vc_)),
        Ad_vc_(lie::se3_adjoint(T_vc_)) {}

  // One frame at time t with wheel odometry (v, omega) valid, or none when wheels == false.
  VoResult frame(double t, double v, double omega, bool wheels = true) {
    msg::WheelOdometry w;
    w.v_mps = v;
    w.omega_rps = omega;
    w.valid = true;
    StereoInput in;
    in.left = &left_;
    in.right = &right_;
    in.t_s = t;
    in.wheel = wheels ? &w : nullptr;
    const VoResult r = vo_.process(in);
    if (r.new_keyframe && r.keyframe->has_edge) kf_0_ = lie::compose(r.keyframe->T_k_km1, kf_0_);
    current_0_ = r.new_keyframe ? kf_0_ : lie::compose(r.T_ck, kf_0_);
    keyframes_ += r.new_keyframe;
    return r;
  }
  // T_{v,v0}: the first frame's vehicle pose seen from the current one, with its covariance.
  lie::TransformWithCovariance pose() const {
    return {T_vc_ * current_0_.T * T_cv_, Ad_vc_ * current_0_.cov * Ad_vc_.transpose()};
  }
  int keyframes() const { return keyframes_; }

 private:
  VisualOdometry vo_;
  cv::Mat left_, right_;
  Mat4 T_vc_, T_cv_;
  Mat6 Ad_vc_;
  lie::TransformWithCovariance kf_0_{Mat4::Identity(), Mat6::Zero()};
  lie::TransformWithCovariance current_0_{Mat4::Identity(), Mat6::Zero()};
  int keyframes_ = 0;
};

double sq(double x) {
  return x * x;
}

TEST(DeadReckoning, StepCovarianceFollowsTheSlipModel) {
  SlipModel m;
  const Mat6 c = wheel_step_covariance(m, 2.0, -0.5);
  EXPECT_DOUBLE_EQ(c(0, 0), sq(m.sigma_longitudinal_m_per_sqrt_m) * 2.0);
  EXPECT_DOUBLE_EQ(c(1, 1), sq(m.sigma_lateral_m_per_sqrt_m) * 2.0);
  EXPECT_DOUBLE_EQ(c(2, 2), sq(m.sigma_vertical_m_per_sqrt_m) * 2.0);
  EXPECT_DOUBLE_EQ(c(3, 3), sq(m.sigma_tilt_rad_per_sqrt_m) * 2.0);
  EXPECT_DOUBLE_EQ(c(5, 5),
                   sq(m.sigma_yaw_rad_per_sqrt_rad) * 0.5 + sq(m.sigma_yaw_rad_per_sqrt_m) * 2.0);
  EXPECT_EQ(wheel_step_covariance(m, 0.0, 0.0), Mat6::Zero());
  EXPECT_DOUBLE_EQ(time_step_covariance(m, 2.0)(0, 0),
                   sq(m.no_wheels_sigma_translation_m_per_sqrt_s) * 2.0);
}

TEST(DeadReckoning, CovarianceDoesNotGrowWhileTheWheelsStandStill) {
  LostDrive d;
  double t = 0.0;
  d.frame(t, 0.0, 0.0);
  for (int i = 0; i < 30; ++i) d.frame(t += 0.1, 0.8, 0.05);  // 2.4 m
  const auto before = d.pose();
  ASSERT_GT(before.cov(1, 1), 0.0);
  for (int i = 0; i < 300; ++i) {
    const VoResult r = d.frame(t += 0.1, 0.0, 0.0);
    ASSERT_EQ(r.status, VoStatus::kLost);
    ASSERT_TRUE(r.used_wheel_prior);
  }
  const auto after = d.pose();
  EXPECT_LT((after.cov - before.cov).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_LT((after.T - before.T).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(DeadReckoning, WithoutWheelsTheCovarianceGrowsPerSecond) {
  LostDrive d;
  const SlipModel m;
  double t = 0.0;
  d.frame(t, 0.0, 0.0, false);
  for (int i = 0; i < 100; ++i) d.frame(t += 0.1, 0.0, 0.0, false);  // 10 s
  const Mat6 c = d.pose().cov;
  EXPECT_NEAR(c(0, 0), sq(m.no_wheels_sigma_translation_m_per_sqrt_s) * 10.0, 1e-9);
  EXPECT_NEAR(c(5, 5), sq(m.no_wheels_sigma_rotation_rad_per_sqrt_s) * 10.0, 1e-9);
}

// Straight line of length L: the heading random walk (σ_yaw,d² per metre) moves the start
// sideways by the lever arm to it, ∫₀ᴸ σ² s² ds = σ² L³/3, on top of the lateral slip; pitch does
// the same to height.
TEST(DeadReckoning, StraightLineGrowsPerMetreAsTheModelSays) {
  LostDrive d;
  const SlipModel m;
  double t = 0.0;
  const double dt = 0.05, v = 0.8;
  d.frame(t, 0.0, 0.0);
  const int n = 750;  // 30 m
  for (int i = 0; i < n; ++i) d.frame(t += dt, v, 0.0);
  const double L = n * v * dt;
  const auto p = d.pose();
  EXPECT_NEAR(p.T(0, 3), -L, 1e-9);  // the start is L behind
  const Mat6& c = p.cov;
  EXPECT_NEAR(c(0, 0), sq(m.sigma_longitudinal_m_per_sqrt_m) * L, 1e-3 * c(0, 0));
  const double lateral =
      sq(m.sigma_lateral_m_per_sqrt_m) * L + sq(m.sigma_yaw_rad_per_sqrt_m) * L * L * L / 3.0;
  EXPECT_NEAR(c(1, 1), lateral, 0.01 * lateral);
  const double vertical =
      sq(m.sigma_vertical_m_per_sqrt_m) * L + sq(m.sigma_tilt_rad_per_sqrt_m) * L * L * L / 3.0;
  EXPECT_NEAR(c(2, 2), vertical, 0.01 * vertical);
  EXPECT_NEAR(c(5, 5), sq(m.sigma_yaw_rad_per_sqrt_m) * L, 1e-6 * c(5, 5));
  // At 30 m the lateral sigma is a fifth of a metre with the defaults: inside a 0.5 m limit.
  EXPECT_NEAR(std::sqrt(c(1, 1)), 0.196, 0.005);
}

// Arc of radius R through angle Θ = L/R: every point u of the arc is a chord 2R sin((L-u)/2R)
// from the end, so the heading noise (σ_yaw,d² + σ_yaw,θ²/R per metre) adds
// ∫₀ᴸ 4R² sin²(w/2R) dw = 2R² (L - R sin Θ) to the trace of the planar position covariance.
TEST(DeadReckoning, ArcMatchesTheClosedForm) {
  LostDrive d;
  const SlipModel m;
  const double dt = 0.05, v = 0.8, R = 8.0;
  double t = 0.0;
  d.frame(t, 0.0, 0.0);
  const int n = 314;  // ~90 degrees
  for (int i = 0; i < n; ++i) d.frame(t += dt, v, v / R);
  const double L = n * v * dt, theta = L / R;
  const auto p = d.pose();
  const Mat6& c = p.cov;
  const double q_yaw = sq(m.sigma_yaw_rad_per_sqrt_m) + sq(m.sigma_yaw_rad_per_sqrt_rad) / R;
  EXPECT_NEAR(c(5, 5), q_yaw * L, 1e-6 * c(5, 5));
  const double trace_xy =
      (sq(m.sigma_longitudinal_m_per_sqrt_m) + sq(m.sigma_lateral_m_per_sqrt_m)) * L +
      q_yaw * 2.0 * R * R * (L - R * std::sin(theta));
  EXPECT_NEAR(c(0, 0) + c(1, 1), trace_xy, 0.01 * trace_xy);
  // The start seen from the end: a chord of 2R sin(Θ/2).
  const double chord = p.T.topRightCorner<2, 1>().norm();
  EXPECT_NEAR(chord, 2.0 * R * std::sin(0.5 * theta), 1e-9);
}

// A drive whose wheels slip at random, independently per 1 cm of ground, with the model's
// variances: the dead-reckoned pose's error against the true pose, whitened by the covariance VO
// reports, has the chi-square mean of its dimension (NEES). Planar (x, y, yaw) and full 6-DoF.
TEST(DeadReckoning, NeesOfTheDeadReckonedPoseMatchesItsDimension) {
  const SlipModel m;
  const double dt = 0.1, v = 0.8;
  const int frames = 150, substeps = 8, runs = 300;
  std::mt19937_64 rng(20261218);
  std::normal_distribution<double> gauss(0.0, 1.0);
  double sum3 = 0.0, sum3sq = 0.0, sum6 = 0.0;
  for (int run = 0; run < runs; ++run) {
    LostDrive d;
    double t = 0.0;
    d.frame(t, 0.0, 0.0);
    Mat4 T_true = Mat4::Identity();  // T_{v,v0}
    for (int i = 1; i <= frames; ++i) {
      const double omega = 0.3 * std::sin(2.0 * M_PI * i * dt / 10.0) + 0.05;
      d.frame(t += dt, v, omega);
      const double h = dt / substeps;
      const Mat6 cov = wheel_step_covariance(m, v * h, omega * h);
      for (int s = 0; s < substeps; ++s) {
        Vec6 xi = Vec6::Zero();
        xi(0) = v * h;
        xi(5) = omega * h;
        Vec6 noise;
        for (int k = 0; k < 6; ++k) noise(k) = std::sqrt(cov(k, k)) * gauss(rng);
        T_true = lie::se3_exp(noise) * lie::se3_inverse(lie::se3_exp(xi)) * T_true;
      }
    }
    const auto est = d.pose();
    const Vec6 e = lie::se3_log(T_true * lie::se3_inverse(est.T));  // left perturbation
    Eigen::Vector3d e3(e(0), e(1), e(5));
    Eigen::Matrix3d c3;
    const auto pick = [](int a) { return a == 2 ? 5 : a; };  // x, y, yaw
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) c3(a, b) = est.cov(pick(a), pick(b));
    const double nees3 = e3.dot(c3.ldlt().solve(e3));
    sum3 += nees3;
    sum3sq += nees3 * nees3;
    sum6 += e.dot(est.cov.ldlt().solve(e));
  }
  const double mean3 = sum3 / runs;
  const double sd3 = std::sqrt(std::max(0.0, sum3sq / runs - mean3 * mean3));
  const double half_ci = 1.96 * sd3 / std::sqrt(static_cast<double>(runs));
  const double mean6 = sum6 / runs;
  std::printf("planar NEES over %d drives of %.0f m: %.3f, 95%% CI [%.3f, %.3f]; 6-DoF %.3f\n",
              runs, frames * v * dt, mean3, mean3 - half_ci, mean3 + half_ci, mean6);
  // chi2(3) has variance 6: the mean of 300 is 3 +- 0.28 (95 %).
  EXPECT_NEAR(mean3, 3.0, 0.4);
  EXPECT_NEAR(mean6, 6.0, 0.6);
}

// Lost frames make keyframes by the dead-reckoned motion (keyframe_rules.hpp): a straight drive
// gets one every max_translation_m, a tight turn one every max_rotation_rad, a standstill none
// (before: every lost frame was a keyframe).
TEST(DeadReckoning, KeyframesWhileLostAreSpacedByTheKeyframeRules) {
  const KeyframeRules rules = KeyframeRules{}.validated();  // 1 m, 10 deg
  struct Leg {
    double v, omega;
    int frames;
  };
  for (const Leg leg : {Leg{0.8, 0.0, 250}, Leg{0.4, 0.2, 250}, Leg{0.0, 0.0, 250}}) {
    SCOPED_TRACE(leg.omega);
    LostDrive d;
    double t = 0.0;
    const double dt = 0.1;
    d.frame(t, 0.0, 0.0);
    int keyframes = 0;
    for (int i = 0; i < leg.frames; ++i) {
      const VoResult r = d.frame(t += dt, leg.v, leg.omega);
      ASSERT_EQ(r.status, VoStatus::kLost);
      if (!r.new_keyframe) continue;
      ++keyframes;
      EXPECT_EQ(r.keyframe->reason, KeyframeReason::kLost);
      const Mat4& T = r.keyframe->T_k_km1.T;
      const double moved = T.topRightCorner<3, 1>().norm();
      const double turned =
          std::acos(std::clamp((T.topLeftCorner<3, 3>().trace() - 1.0) * 0.5, -1.0, 1.0));
      // The rule that fired, passed by less than one frame's motion.
      if (leg.omega == 0.0) {
        EXPECT_GE(moved, rules.max_translation_m);
        EXPECT_LT(moved, rules.max_translation_m + leg.v * dt + 1e-9);
      } else {
        EXPECT_GE(turned, rules.max_rotation_rad);
        EXPECT_LT(turned, rules.max_rotation_rad + leg.omega * dt + 1e-9);
      }
    }
    if (leg.v == 0.0) {
      EXPECT_EQ(keyframes, 0);
    } else {
      // Every ceil(threshold / step) frames: 13 frames of 8 cm, 9 frames of 1.15 deg.
      const double steps = leg.omega == 0.0 ? std::ceil(rules.max_translation_m / (leg.v * dt))
                                            : std::ceil(rules.max_rotation_rad / (leg.omega * dt));
      EXPECT_EQ(keyframes, static_cast<int>(leg.frames / steps));
    }
  }
}

}  // namespace
}  // namespace relazy::vision
