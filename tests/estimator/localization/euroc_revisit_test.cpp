// Repeat localization on a real revisit: EuRoC V1_01, the same place seen ~98 s apart, 0.41 m and
// 37.5 degrees between the two body poses, no prior (../shared/data/euroc/revisit).
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <vector>

#include "estimator/localization/map_matcher.hpp"
#include "estimator/localization/repeat_localizer.hpp"
#include "estimator/vision/features.hpp"
#include "estimator/vision/stereo_matcher.hpp"
#include "hal/camera/stereo_source.hpp"
#include "tests/support/shared_data.hpp"

namespace relazy::localization {
namespace {

lie::Mat4 pose(double qw, double qx, double qy, double qz, double x, double y, double z) {
  lie::Mat4 T = lie::Mat4::Identity();
  T.topLeftCorner<3, 3>() = Eigen::Quaterniond(qw, qx, qy, qz).normalized().toRotationMatrix();
  T.topRightCorner<3, 1>() = lie::Vec3(x, y, z);
  return T;
}

struct Keyframe {
  hal::camera::StereoCalibration calib;
  vision::StereoFeatureSet stereo{2000};
};

Keyframe load(const std::string& dir) {
  auto src = hal::camera::open_stereo_source("euroc:" + dir);
  msg::StereoFrame f;
  EXPECT_EQ(src->read(f), hal::camera::ReadStatus::ok) << src->last_error();
  Keyframe k;
  k.calib = src->calibration();
  vision::StereoCamera cam{k.calib.fx, k.calib.fy, k.calib.cx, k.calib.cy, k.calib.baseline_m,
                           k.calib.width, k.calib.height};
  vision::FeatureConfig fc;
  fc.max_features = 2000;
  fc.cell_px = 32;
  vision::FeatureExtractor fe(fc, k.calib.width, k.calib.height);
  vision::FeatureSet left(2000), right(2000);
  fe.extract(src->pool().left(f.pool_slot), left);
  fe.extract(src->pool().right(f.pool_slot), right);
  vision::StereoMatcher sm({}, cam, 2000);
  sm.match(left, right, src->pool().left(f.pool_slot), src->pool().right(f.pool_slot), k.stereo);
  return k;
}

TEST(EurocRevisit, RelocalizesWithoutPriorToCentimetres) {
  RELAZY_REQUIRE_DATA("euroc/revisit/teach/mav0");
  const Keyframe teach = load(test::shared_data_path("euroc/revisit/teach"));
  const Keyframe repeat = load(test::shared_data_path("euroc/revisit/repeat"));
  ASSERT_GT(teach.stereo.size, 100);
  ASSERT_GT(repeat.stereo.size, 100);

  // Ground truth: T_{c_q c_m} = T_cb T_bw(repeat) T_wb(teach) T_bc.
  const lie::Mat4 T_wb_teach =
      pose(0.338337, 0.608466, -0.535476, 0.478082, 1.573832, 2.023348, 1.738755);
  const lie::Mat4 T_wb_repeat =
      pose(0.478634, 0.415595, -0.700197, 0.328505, 1.872115, 1.786064, 1.586159);
  const lie::Mat4 T_bc = teach.calib.T_body_left_rect;
  const lie::Mat4 T_cc_true =
      lie::se3_inverse(T_bc) * lie::se3_inverse(T_wb_repeat) * T_wb_teach * T_bc;

  const auto& c = teach.calib;
  vision::StereoCamera cam{c.fx, c.fy, c.cx, c.cy, c.baseline_m, c.width, c.height};
  MapMatcher matcher({}, cam, 2000, 2000);
  std::vector<VisionMatch> matches(2000);
  const MapMatchResult mr =
      matcher.match(std::span(teach.stereo.p_c.data(), static_cast<std::size_t>(teach.stereo.size)),
                    std::span(teach.stereo.desc.data(), static_cast<std::size_t>(teach.stereo.size)),
                    repeat.stereo, nullptr, matches);
  ASSERT_TRUE(mr.ok) << mr.candidates << " candidates, " << mr.inliers << " inliers";
  matches.resize(static_cast<std::size_t>(mr.inliers));

  // Localize in camera frames (T_vehicle_camera = identity), prior = the RANSAC estimate with a
  // deliberately weak covariance.
  LocalizerConfig lc;
  lc.camera = {c.fx, c.fy, c.cx, c.cy, c.baseline_m};
  lc.pixel_sigma = 0.5;
  lc.max_matches = 2000;
  RepeatLocalizer loc(lc);
  LocalizationInput in;
  in.T_qm_prior = mr.T_cq_cm;
  in.cov_prior = lie::Mat6::Identity();
  in.matches = matches;
  const LocalizationResult r = loc.localize(in);
  const lie::Vec6 err = lie::se3_log(T_cc_true * lie::se3_inverse(r.T_qm));
  double residual_px = 0.0;
  for (const auto& m : matches) {
    const lie::Vec3 p = r.T_qm.topLeftCorner<3, 3>() * m.p_in_map_camera + r.T_qm.topRightCorner<3, 1>();
    residual_px += (vision::stereo_project(cam, p) - m.uvu).norm();
  }
  residual_px /= static_cast<double>(matches.size());
  std::printf("revisit: %d candidates, %d inliers, mean residual %.2f px, error vs ground truth "
              "%.4f m, %.3f deg, sigma %.4f m\n",
              mr.candidates, mr.inliers, residual_px, err.head<3>().norm(),
              err.tail<3>().norm() * 180 / M_PI, position_sigma(r.cov));
  EXPECT_TRUE(r.vision_used);
  // The estimate explains the images: sub-pixel-class residuals over every inlier.
  EXPECT_LT(residual_px, 1.5);
  // Against the ground truth the bound is looser than the vision: the ground-truth relative pose
  // itself reprojects these matched landmarks with a ~16 px mean residual (about 2 degrees: the
  // two frames' ground-truth poses are not exactly at the image times, or the Vicon-to-camera
  // calibration is off). So: relocalized from 0.41 m and 37.5 degrees to within 8 cm and 3 degrees.
  EXPECT_LT(err.head<3>().norm(), 0.08);
  EXPECT_LT(err.tail<3>().norm(), 3.0 * M_PI / 180);
}

}  // namespace
}  // namespace relazy::localization
