// The slip model refined online (estimator/vision/slip_calibration.hpp), on simulated drives
// whose wheels slip by a model the configuration does not know: the scales it finds against the
// true ones, and the NEES of dead reckoning with the refined model against the configured one.
//
// The world: a vehicle drives curves (curvature 0.15 sin(2πs/30) 1/m) at 0.8 m/s, 10 frames per
// second. Each frame's wheel step errs by ε ~ N(0, Σ_true(d, θ)), the slip model's covariance of
// the TRUE slip (a SlipModel of its own), as a left perturbation at the step's end; VO measures
// the true motion (its millimetres are below the wheels' centimetres, as the calibrator assumes).
#include "estimator/vision/slip_calibration.hpp"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <cmath>
#include <cstdio>
#include <random>

#include "estimator/vision/visual_odometry.hpp"
#include "tests/support/kitti.hpp"
#include "tests/support/shared_data.hpp"

namespace relazy::vision {
namespace {

using lie::Mat4;
using lie::Mat6;
using lie::Vec6;

constexpr double kSpeed = 0.8, kDt = 0.1;

// One drive of `metres`: calls step(d, θ, T_wheel, T_true) per frame.
template <class Step>
void drive(double metres, const SlipModel& truth, std::mt19937_64& rng, double s0, Step&& step) {
  std::normal_distribution<double> n01(0.0, 1.0);
  for (double s = s0; s < s0 + metres; s += kSpeed * kDt) {
    const double d = kSpeed * kDt;
    const double theta = 0.15 * std::sin(2 * M_PI * s / 30.0) * d;
    Vec6 xi = Vec6::Zero();
    xi(0) = d;
    xi(5) = theta;
    const Mat4 T_true = lie::se3_inverse(lie::se3_exp(xi));  // T_{v1,v0}
    const Mat6 cov = wheel_step_covariance(truth, d, theta);
    Vec6 eps;
    for (int i = 0; i < 6; ++i) eps(i) = std::sqrt(cov(i, i)) * n01(rng);
    step(d, theta, lie::se3_exp(eps) * T_true, T_true);
  }
}

SlipModel scaled(const SlipModel& m, double lon, double lat, double yaw) {
  SlipModel o = m;
  o.sigma_longitudinal_m_per_sqrt_m *= lon;
  o.sigma_lateral_m_per_sqrt_m *= lat;
  o.sigma_yaw_rad_per_sqrt_rad *= yaw;
  o.sigma_yaw_rad_per_sqrt_m *= yaw;
  return o;
}

SlipCalibrator calibrate(const SlipModel& configured, const SlipModel& truth, double metres,
                         std::uint64_t seed) {
  SlipCalibrator cal(configured, SlipCalibrationConfig{});
  std::mt19937_64 rng(seed);
  drive(metres, truth, rng, 0.0, [&](double d, double th, const Mat4& Tw, const Mat4& Tt) {
    cal.add_step(d, th, Tw, Tt, true);
  });
  return cal;
}

// NEES of (x, y, yaw) after dead reckoning 12 m with `model`'s covariance while the wheels slip
// by `truth`, over 300 drives.
double dead_reckoning_nees(const SlipModel& model, const SlipModel& truth, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  double sum = 0.0;
  constexpr int kDrives = 300;
  for (int k = 0; k < kDrives; ++k) {
    lie::TransformWithCovariance est{Mat4::Identity(), Mat6::Zero()};
    Mat4 T_true = Mat4::Identity();
    drive(12.0, truth, rng, 7.0 * k, [&](double d, double th, const Mat4& Tw, const Mat4& Tt) {
      est = lie::compose({Tw, wheel_step_covariance(model, d, th)}, est);
      T_true = Tt * T_true;
    });
    const Vec6 e6 = lie::se3_log(est.T * lie::se3_inverse(T_true));
    const Eigen::Vector3d e(e6(0), e6(1), e6(5));
    Eigen::Matrix3d P;
    constexpr int kIdx[3] = {0, 1, 5};
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) P(a, b) = est.cov(kIdx[a], kIdx[b]);
    sum += e.dot(P.ldlt().solve(e));
  }
  return sum / kDrives;
}

TEST(SlipCalibration, FindsTheTrueSlipAndMakesDeadReckoningConsistent) {
  const SlipModel configured;
  struct Case {
    double lon, lat, yaw;  // the true σ over the configured
  };
  for (const Case c : {Case{3.0, 2.0, 2.5}, Case{1.0, 1.0, 1.0}, Case{0.7, 1.5, 0.8}}) {
    SCOPED_TRACE(testing::Message() << "true sigma x " << c.lon << ", " << c.lat << ", " << c.yaw);
    const SlipModel truth = scaled(configured, c.lon, c.lat, c.yaw);
    const SlipCalibrator cal = calibrate(configured, truth, 2000.0, 11);
    EXPECT_EQ(cal.stretches(), 1000u);
    const SlipScales& s = cal.scales();
    std::printf("true variance scales %.2f %.2f %.2f: found %.2f %.2f %.2f over %u stretches\n",
                c.lon * c.lon, c.lat * c.lat, c.yaw * c.yaw, s.longitudinal, s.lateral, s.yaw,
                cal.stretches());
    // 1000 stretches: each moment to about √(2/1000) = 4.5 %; the lateral one less well, as the
    // yaw part's share of δ_y (up to half on these curves) is taken out of it first. The prior's
    // 10 pseudo-stretches pull by 1 % at most.
    EXPECT_NEAR(s.longitudinal, c.lon * c.lon, 0.2 * c.lon * c.lon);
    EXPECT_NEAR(s.lateral, c.lat * c.lat, 0.25 * c.lat * c.lat);
    EXPECT_NEAR(s.yaw, c.yaw * c.yaw, 0.25 * c.yaw * c.yaw);
    const double refined = dead_reckoning_nees(cal.model(), truth, 99);
    const double as_configured = dead_reckoning_nees(configured, truth, 99);
    std::printf("  dead reckoning 12 m: NEES %.2f refined, %.2f as configured\n", refined,
                as_configured);
    EXPECT_NEAR(refined, 3.0, 0.5);
  }
}

// Stretches VO did not see (lost, no wheels) are not used, and the model stays as configured until
// a stretch is complete; a part the configuration has no variance for stays at scale 1.
TEST(SlipCalibration, UsesOnlyWholeStretchesVoMeasured) {
  SlipModel configured;
  SlipCalibrator cal(configured, SlipCalibrationConfig{});
  std::mt19937_64 rng(3);
  const SlipModel truth = scaled(configured, 3.0, 3.0, 3.0);
  int frame = 0;
  drive(40.0, truth, rng, 0.0, [&](double d, double th, const Mat4& Tw, const Mat4& Tt) {
    // VO lost every 20th frame: no stretch of 2 m (25 frames) ever completes.
    cal.add_step(d, th, Tw, Tt, ++frame % 20 != 0);
  });
  EXPECT_EQ(cal.stretches(), 0u);
  EXPECT_EQ(cal.scales().longitudinal, 1.0);
  EXPECT_EQ(cal.model().sigma_longitudinal_m_per_sqrt_m,
            configured.sigma_longitudinal_m_per_sqrt_m);
  // A jump (VO relocalized 1 m to the side over a 2 m stretch: 70 σ of the largest lateral slip
  // allowed) is not slip.
  Mat4 wheels = Mat4::Identity(), vo = Mat4::Identity();
  wheels(0, 3) = vo(0, 3) = -2.0;
  vo(1, 3) = 1.0;
  cal.add_step(2.0, 0.0, wheels, vo, true);
  EXPECT_EQ(cal.stretches(), 0u);
  EXPECT_EQ(cal.rejected(), 1u);
  EXPECT_EQ(cal.scales().lateral, 1.0);

  SlipModel no_lateral = configured;
  no_lateral.sigma_lateral_m_per_sqrt_m = 0.0;
  const SlipCalibrator c2 = calibrate(no_lateral, truth, 200.0, 5);
  EXPECT_GT(c2.stretches(), 90u);
  EXPECT_EQ(c2.scales().lateral, 1.0);
  EXPECT_EQ(c2.model().sigma_lateral_m_per_sqrt_m, 0.0);
  EXPECT_GT(c2.scales().longitudinal, 4.0);
}

TEST(SlipCalibration, DisabledKeepsTheConfiguredModel) {
  SlipModel configured;
  SlipCalibrationConfig off;
  off.enabled = false;
  SlipCalibrator cal(configured, off);
  std::mt19937_64 rng(1);
  drive(50.0, scaled(configured, 3, 3, 3), rng, 0.0,
        [&](double d, double th, const Mat4& Tw, const Mat4& Tt) {
          cal.add_step(d, th, Tw, Tt, true);
        });
  EXPECT_EQ(cal.stretches(), 0u);
  EXPECT_EQ(cal.model().sigma_yaw_rad_per_sqrt_m, configured.sigma_yaw_rad_per_sqrt_m);
}

// A repeat starts from its teach's statistics: a calibrator restored from another's sums and fed
// the drive that follows ends exactly where one calibrator fed both drives does (the teach's
// unfinished stretch ends with the teach in both).
TEST(SlipCalibration, ARestoredCalibratorContinuesWhereTheTeachStopped) {
  const SlipModel configured;
  const SlipModel truth = scaled(configured, 2.0, 1.5, 2.0);
  SlipCalibrator both(configured, SlipCalibrationConfig{});
  SlipCalibrator teach(configured, SlipCalibrationConfig{});
  std::mt19937_64 rng(21);
  drive(150.0, truth, rng, 0.0, [&](double d, double th, const Mat4& Tw, const Mat4& Tt) {
    both.add_step(d, th, Tw, Tt, true);
    teach.add_step(d, th, Tw, Tt, true);
  });
  both.break_stretch();
  SlipCalibrator repeat(configured, SlipCalibrationConfig{});
  ASSERT_EQ(repeat.restore(teach.statistics(), 1e4), SlipCalibrator::Restore::restored);
  EXPECT_EQ(repeat.stretches(), teach.stretches());
  EXPECT_EQ(repeat.scales().longitudinal, teach.scales().longitudinal);
  drive(100.0, truth, rng, 150.0, [&](double d, double th, const Mat4& Tw, const Mat4& Tt) {
    both.add_step(d, th, Tw, Tt, true);
    repeat.add_step(d, th, Tw, Tt, true);
  });
  EXPECT_GT(teach.stretches(), 70u);
  EXPECT_EQ(repeat.stretches(), both.stretches());
  EXPECT_EQ(repeat.scales().longitudinal, both.scales().longitudinal);
  EXPECT_EQ(repeat.scales().lateral, both.scales().lateral);
  EXPECT_EQ(repeat.scales().yaw, both.scales().yaw);
  EXPECT_EQ(repeat.model().sigma_yaw_rad_per_sqrt_m, both.model().sigma_yaw_rad_per_sqrt_m);
}

// Carried as at most max_stretches: the moment equations' solution ŝ stays the teach's, its weight
// against the prior's n0 = 10 becomes max_stretches, s = (K ŝ + n0) / (K + n0); and so a day whose
// ground slips otherwise moves the restored model further than one that carries the whole teach.
TEST(SlipCalibration, CarriedStatisticsCountAsAtMostTheirCap) {
  const SlipModel configured;
  const SlipCalibrator teach = calibrate(configured, scaled(configured, 3.0, 1.0, 1.0), 400.0, 8);
  const double n = teach.stretches(), n0 = SlipCalibrationConfig{}.prior_stretches;
  ASSERT_GT(n, 190.0);
  const double s_teach = teach.scales().longitudinal;
  const double raw = (s_teach * (n + n0) - n0) / n;  // ŝ, from the teach's shrunk scale
  SlipCalibrator capped(configured, SlipCalibrationConfig{});
  ASSERT_EQ(capped.restore(teach.statistics(), 25.0), SlipCalibrator::Restore::restored);
  EXPECT_EQ(capped.stretches(), 25u);
  EXPECT_NEAR(capped.scales().longitudinal, (25.0 * raw + n0) / (25.0 + n0), 1e-9 * s_teach);
  SlipCalibrator whole(configured, SlipCalibrationConfig{});
  ASSERT_EQ(whole.restore(teach.statistics(), 1e4), SlipCalibrator::Restore::restored);
  EXPECT_EQ(whole.scales().longitudinal, s_teach);
  // Today the wheels slip as configured (scale 1), for 60 m.
  std::mt19937_64 rng(9);
  drive(60.0, configured, rng, 0.0, [&](double d, double th, const Mat4& Tw, const Mat4& Tt) {
    capped.add_step(d, th, Tw, Tt, true);
    whole.add_step(d, th, Tw, Tt, true);
  });
  std::printf("teach longitudinal scale %.2f; after 60 m of scale-1 ground: %.2f carried as 25 "
              "stretches, %.2f carried whole\n",
              s_teach, capped.scales().longitudinal, whole.scales().longitudinal);
  EXPECT_GT(s_teach, 6.0);
  EXPECT_LT(capped.scales().longitudinal, 0.75 * whole.scales().longitudinal);
}

// Statistics that cannot be continued leave the calibrator as configured, and say why.
TEST(SlipCalibration, StatisticsThatCannotBeContinuedAreRefused) {
  const SlipModel configured;
  const SlipCalibrator teach = calibrate(configured, scaled(configured, 2.0, 2.0, 2.0), 60.0, 4);
  using R = SlipCalibrator::Restore;
  auto unchanged = [&](const SlipCalibrator& c) {
    return c.stretches() == 0 && c.scales().longitudinal == 1.0 &&
           c.model().sigma_lateral_m_per_sqrt_m == configured.sigma_lateral_m_per_sqrt_m;
  };
  SlipModel other = configured;
  other.sigma_tilt_rad_per_sqrt_m *= 2.0;  // another configuration, even of a part not refined
  SlipCalibrator c1(other, SlipCalibrationConfig{});
  EXPECT_EQ(c1.restore(teach.statistics(), 25.0), R::other_model);
  EXPECT_EQ(c1.stretches(), 0u);
  SlipCalibrator c2(configured, SlipCalibrationConfig{});
  SlipStatistics broken = teach.statistics();
  broken.part_sum[1][1] = std::nan("");
  EXPECT_EQ(c2.restore(broken, 25.0), R::invalid);
  EXPECT_TRUE(unchanged(c2));
  EXPECT_EQ(c2.restore(SlipCalibrator(configured, SlipCalibrationConfig{}).statistics(), 25.0),
            R::empty);
  EXPECT_EQ(c2.restore(teach.statistics(), 0.0), R::empty);
  EXPECT_TRUE(unchanged(c2));
  SlipCalibrationConfig off;
  off.enabled = false;
  SlipCalibrator c3(configured, off);
  EXPECT_EQ(c3.restore(teach.statistics(), 25.0), R::disabled);
  EXPECT_TRUE(unchanged(c3));
}

}  // namespace
}  // namespace relazy::vision

namespace relazy::vision {
namespace {

// VO feeds the calibrator with the right frames and conventions: KITTI 06 frames 0-50 (60 m) with
// wheel odometry made from the ground truth (speed and yaw rate per frame, vehicle frame). With
// the wheels' speed slipping by 3 × the configured longitudinal σ the longitudinal variance comes
// out several times the configured; with exact wheels, below it (VO's own error is all that is
// left). A frame or sign error would make every stretch a jump (rejected) or scale 16.
TEST(SlipCalibration, VisualOdometryRefinesFromKittiWithSlippingWheels) {
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50");
  const std::string dir = test::shared_data_path("kitti/seq06_0-50");
  const test::KittiFrames k = test::read_kitti_frames(dir);
  const std::vector<Mat4> gt = test::read_kitti_poses(dir + "/poses.txt");
  ASSERT_FALSE(k.left.empty());
  ASSERT_EQ(gt.size(), k.left.size());
  VoConfig config;
  config.T_vehicle_camera = test::kitti_vehicle_camera();
  const Mat4 T_cv = lie::se3_inverse(config.T_vehicle_camera);
  auto run = [&](double slip_sigma_m_per_sqrt_m) {
    VisualOdometry vo(config, k.camera);
    std::mt19937_64 rng(4);
    std::normal_distribution<double> n01(0.0, 1.0);
    for (std::size_t i = 0; i < k.left.size(); ++i) {
      StereoInput in;
      in.left = &k.left[i];
      in.right = &k.right[i];
      in.t_s = 0.1 * static_cast<double>(i);
      msg::WheelOdometry w;
      if (i > 0) {
        // The vehicle's motion over the frame, T_{v_{i-1}, v_i}, as the wheels' twist.
        const Mat4 T = config.T_vehicle_camera * lie::se3_inverse(gt[i - 1]) * gt[i] * T_cv;
        const double d = T.topRightCorner<3, 1>().norm();
        w.v_mps = (d + slip_sigma_m_per_sqrt_m * std::sqrt(d) * n01(rng)) / 0.1;
        w.omega_rps = lie::so3_log(T.topLeftCorner<3, 3>())(2) / 0.1;
        w.valid = true;
        in.wheel = &w;
      }
      vo.process(in);
    }
    return vo.slip_calibration();
  };
  const double configured = config.dead_reckoning.sigma_longitudinal_m_per_sqrt_m;
  const SlipCalibrator slipping = run(3.0 * configured);
  const SlipCalibrator exact = run(0.0);
  std::printf("KITTI 06 0-50: %u stretches (%u rejected); longitudinal variance x %.2f with the "
              "wheels slipping at 3 sigma (x 9 true), x %.2f with exact wheels\n",
              slipping.stretches(), slipping.rejected(), slipping.scales().longitudinal,
              exact.scales().longitudinal);
  EXPECT_GE(slipping.stretches(), 20u);
  EXPECT_EQ(slipping.rejected(), 0u);
  EXPECT_GT(slipping.scales().longitudinal, 3.0);
  EXPECT_LT(exact.scales().longitudinal, 1.0);
}

}  // namespace
}  // namespace relazy::vision
