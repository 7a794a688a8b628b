// Stereo VO on real data: KITTI 06 (frames 0-50, ~60 m straight drive, ground truth) and EuRoC
// V1_01 (static platform, unrectified: rectified here with OpenCV as the EuRoC reader does).
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <fstream>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "estimator/vision/visual_odometry.hpp"
#include "tests/support/alloc_counter.hpp"
#include "tests/support/kitti.hpp"
#include "tests/support/shared_data.hpp"
#include "tests/support/temp_path.hpp"

namespace relazy::vision {
namespace {

double rotation_deg(const lie::Mat3& R) {
  return std::acos(std::clamp((R.trace() - 1.0) / 2.0, -1.0, 1.0)) * 180.0 / M_PI;
}

struct KittiRun {
  double dist = 0, t_err = 0, r_err = 0, yaw_err = 0;
  double seg_r_err = 0, seg_yaw_err = 0;    // frames 11-50 (relative motion)
  double head_r_err = 0, head_yaw_err = 0;  // frames 0-11 (where poses.txt is interpolated)
  int keyframes = 0, lost = 0;
  bool ok = false;
};

// Runs the VO once over KITTI 06 frames 0-50 (shared by the tests below).
const KittiRun& kitti_run() {
  static KittiRun run;
  static bool done = false;
  if (done) return run;
  done = true;
  const std::string dir = test::shared_data_path("kitti/seq06_0-50");
  const auto gt = test::read_kitti_poses(dir + "/poses.txt");
  if (gt.size() != 51u) return run;
  char name[64];
  std::vector<cv::Mat> L, R;
  for (int i = 0; i < 51; ++i) {
    std::snprintf(name, sizeof name, "/image_l/%06d.png", i);
    L.push_back(cv::imread(dir + name, cv::IMREAD_GRAYSCALE));
    std::snprintf(name, sizeof name, "/image_r/%06d.png", i);
    R.push_back(cv::imread(dir + name, cv::IMREAD_GRAYSCALE));
    if (L.back().empty() || R.back().empty()) return run;
  }
  const StereoCamera cam = test::read_kitti_calib(dir + "/calib.txt", L[0].cols, L[0].rows);
  if (!cam.valid()) return run;
  VisualOdometry vo(VoConfig{}, cam);
  lie::Mat4 T_w_c = lie::Mat4::Identity();
  constexpr int kSegmentStart = 11;
  lie::Mat4 T_w_c_segment_start = lie::Mat4::Identity();
  int keyframes = 0, lost = 0;
  std::uint64_t steady_allocs = 0;
  for (int i = 0; i < 51; ++i) {
    StereoInput in;
    in.left = &L[static_cast<std::size_t>(i)];
    in.right = &R[static_cast<std::size_t>(i)];
    in.t_s = 0.1 * i;
    test::AllocCounter c;
    const VoResult r = vo.process(in);
    if (i >= 5) steady_allocs += c.count();
    if (r.status == VoStatus::kBadInput) return run;
    keyframes += r.new_keyframe;
    lost += r.status == VoStatus::kLost;
    T_w_c = lie::se3_inverse(r.T_c_world);
    if (i == kSegmentStart) T_w_c_segment_start = T_w_c;
    if (r.new_keyframe && r.keyframe->has_edge) {
      // The edge and its covariance are usable: symmetric, positive definite.
      const lie::Mat6& S = r.keyframe->T_k_km1.cov;
      EXPECT_LT((S - S.transpose()).norm(), 1e-12 * S.norm());
      EXPECT_GT(S.ldlt().vectorD().minCoeff(), 0.0);
    }
  }
  const lie::Mat4 E = lie::se3_inverse(gt.back()) * T_w_c;
  const double dist = (gt.back().topRightCorner<3, 1>() - gt.front().topRightCorner<3, 1>()).norm();
  const double t_err = (T_w_c.topRightCorner<3, 1>() - gt.back().topRightCorner<3, 1>()).norm();
  const double r_err = rotation_deg(E.topLeftCorner<3, 3>());
  // Heading: rotation about the camera's vertical (y) axis.
  const double yaw_err = std::atan2(E(0, 2), E(2, 2)) * 180.0 / M_PI;
  {
    const lie::Vec3 phi_est = lie::so3_log(T_w_c.topLeftCorner<3, 3>());
    const lie::Vec3 phi_gt = lie::so3_log(gt.back().topLeftCorner<3, 3>());
    std::printf(
        "final rotation (deg) est %.3f %.3f %.3f gt %.3f %.3f %.3f; t est %.2f %.2f %.2f gt %.2f "
        "%.2f %.2f\n",
        phi_est.x() * 57.3, phi_est.y() * 57.3, phi_est.z() * 57.3, phi_gt.x() * 57.3,
        phi_gt.y() * 57.3, phi_gt.z() * 57.3, T_w_c(0, 3), T_w_c(1, 3), T_w_c(2, 3),
        gt.back()(0, 3), gt.back()(1, 3), gt.back()(2, 3));
  }
  std::printf("rotation error %.3f deg of which heading (about y) %.3f deg\n", r_err, yaw_err);
  std::printf(
      "KITTI 06 0-50: driven %.2f m, end-point error %.3f m (%.3f %%), heading error %.3f deg, "
      "keyframes %d, lost %d, allocations after frame 5: %llu\n",
      dist, t_err, 100.0 * t_err / dist, r_err, keyframes, lost,
      static_cast<unsigned long long>(steady_allocs));
  vo.timings().print(stdout);
  const lie::Mat4 seg_gt = lie::se3_inverse(gt[kSegmentStart]) * gt.back();
  const lie::Mat4 seg_est = lie::se3_inverse(T_w_c_segment_start) * T_w_c;
  const lie::Mat4 Es = lie::se3_inverse(seg_gt) * seg_est;
  const double seg_r = rotation_deg(Es.topLeftCorner<3, 3>());
  const double seg_yaw = std::atan2(Es(0, 2), Es(2, 2)) * 180.0 / M_PI;
  std::printf("frames %d-50: rotation error %.3f deg, heading %.3f deg\n", kSegmentStart, seg_r,
              seg_yaw);
  const lie::Mat4 Eh =
      lie::se3_inverse(lie::se3_inverse(gt.front()) * gt[kSegmentStart]) * T_w_c_segment_start;
  const double head_r = rotation_deg(Eh.topLeftCorner<3, 3>());
  const double head_yaw = std::atan2(Eh(0, 2), Eh(2, 2)) * 180.0 / M_PI;
  std::printf("frames 0-%d: rotation error %.3f deg, heading %.3f deg\n", kSegmentStart, head_r,
              head_yaw);
  run = KittiRun{dist,   t_err,    r_err,     yaw_err, seg_r, seg_yaw,
                 head_r, head_yaw, keyframes, lost,    true};
  return run;
}

TEST(VisualOdometry, KittiSeq06EndPointTranslationError) {
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50");
  const KittiRun& r = kitti_run();
  ASSERT_TRUE(r.ok) << "KITTI images or poses unreadable";
  EXPECT_GT(r.dist, 55.0);
  EXPECT_LT(r.t_err / r.dist, 0.015);
  EXPECT_EQ(r.lost, 0);
}

// tests/support/kitti: calib.txt rows bare (as in the shared excerpt) or labelled "P0:" (as in
// KITTI's own files) give the same camera: fx, fy, cx, cy of P0, baseline -P1[0,3] / P1[0,0].
TEST(KittiFiles, CalibReaderAcceptsBareAndLabelledRows) {
  const char* rows[2] = {"707.0912 0 601.8873 0 0 707.0912 183.1104 0 0 0 1 0",
                         "707.0912 0 601.8873 -379.8145 0 707.0912 183.1104 0 0 0 1 0"};
  for (const bool labelled : {false, true}) {
    const std::string path = test::temp_path("calib.txt");
    {
      std::ofstream f(path);
      f << (labelled ? "P0: " : "") << rows[0] << "\n"
        << (labelled ? "P1: " : "") << rows[1] << "\n";
    }
    const StereoCamera c = test::read_kitti_calib(path, 1226, 370);
    ASSERT_TRUE(c.valid()) << (labelled ? "labelled" : "bare");
    EXPECT_EQ(c.fx, 707.0912);
    EXPECT_EQ(c.fy, 707.0912);
    EXPECT_EQ(c.cx, 601.8873);
    EXPECT_EQ(c.cy, 183.1104);
    EXPECT_NEAR(c.baseline_m, 379.8145 / 707.0912, 1e-15);
    EXPECT_EQ(c.width, 1226);
    EXPECT_EQ(c.height, 370);
    std::remove(path.c_str());
  }
  EXPECT_FALSE(test::read_kitti_calib("/nonexistent/calib.txt", 1226, 370).valid());
  EXPECT_TRUE(test::read_kitti_poses("/nonexistent/poses.txt").empty());
}

// Per-axis statistics of the per-frame rotation increments phi_i = log(R_{i-1}^T R_i) of
// poses.txt over frames i in [first, last], in millidegrees: their standard deviation, and the
// RMS of their frame-to-frame change phi_i - phi_{i-1}.
struct IncrementStats {
  lie::Vec3 std_mdeg = lie::Vec3::Zero();
  lie::Vec3 change_rms_mdeg = lie::Vec3::Zero();
};

IncrementStats rotation_increment_stats(const std::vector<lie::Mat4>& poses, int first, int last) {
  std::vector<lie::Vec3> inc;
  for (int i = first; i <= last; ++i) {
    const lie::Mat3 dR = poses[static_cast<std::size_t>(i - 1)].topLeftCorner<3, 3>().transpose() *
                         poses[static_cast<std::size_t>(i)].topLeftCorner<3, 3>();
    inc.push_back(lie::so3_log(dR) * (180.0 / M_PI) * 1e3);
  }
  IncrementStats s;
  lie::Vec3 mean = lie::Vec3::Zero();
  for (const auto& v : inc) mean += v;
  mean /= static_cast<double>(inc.size());
  for (const auto& v : inc) s.std_mdeg += (v - mean).cwiseAbs2();
  s.std_mdeg = (s.std_mdeg / static_cast<double>(inc.size() - 1)).cwiseSqrt();
  for (std::size_t k = 1; k < inc.size(); ++k)
    s.change_rms_mdeg += (inc[k] - inc[k - 1]).cwiseAbs2();
  s.change_rms_mdeg = (s.change_rms_mdeg / static_cast<double>(inc.size() - 1)).cwiseSqrt();
  return s;
}

// The heading target ("final heading error under 0.5 deg against poses.txt") cannot be
// checked on frames 0-11 of this excerpt: there poses.txt is not a measurement but a
// constant-rate interpolation. A car at ~12 m/s does not turn at a rate constant to a tenth of a
// millidegree per frame, yet the rotation increments of poses.txt in frames 1-11 vary by about
// that, some 500 times less than in frames 12-50 (46-70 mdeg). This test states it as a checked
// fact of the data: the increments' spread in frames 1-11 is below 1/50 of that in frames 12-50
// on every axis, and so is their frame-to-frame change.
TEST(VisualOdometry, KittiSeq06PosesAreInterpolatedBeforeFrame11) {
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50/poses.txt");
  const auto gt = test::read_kitti_poses(test::shared_data_path("kitti/seq06_0-50/poses.txt"));
  ASSERT_EQ(gt.size(), 51u);
  const IncrementStats early = rotation_increment_stats(gt, 1, 11);
  const IncrementStats late = rotation_increment_stats(gt, 12, 50);
  std::printf(
      "poses.txt rotation increments (mdeg, x y z): std frames 1-11 %.3f %.3f %.3f, 12-50 %.1f "
      "%.1f %.1f; frame-to-frame change RMS 1-11 %.3f %.3f %.3f, 12-50 %.1f %.1f %.1f\n",
      early.std_mdeg.x(), early.std_mdeg.y(), early.std_mdeg.z(), late.std_mdeg.x(),
      late.std_mdeg.y(), late.std_mdeg.z(), early.change_rms_mdeg.x(), early.change_rms_mdeg.y(),
      early.change_rms_mdeg.z(), late.change_rms_mdeg.x(), late.change_rms_mdeg.y(),
      late.change_rms_mdeg.z());
  for (int a = 0; a < 3; ++a) {
    EXPECT_LT(early.std_mdeg(a), late.std_mdeg(a) / 50.0) << "axis " << a;
    EXPECT_LT(early.change_rms_mdeg(a), late.change_rms_mdeg(a) / 50.0) << "axis " << a;
  }
}

// The heading target, asserted where poses.txt is a measurement: over frames 11-50
// (about 47 m) the VO's final heading (rotation about the camera's vertical axis) and its full
// rotation, relative to frame 11, are within 0.5 deg of poses.txt. Frames 0-11 are left out
// because poses.txt is interpolated there (KittiSeq06PosesAreInterpolatedBeforeFrame11).
TEST(VisualOdometry, KittiSeq06FinalHeadingError) {
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50");
  const KittiRun& r = kitti_run();
  ASSERT_TRUE(r.ok) << "KITTI images or poses unreadable";
  EXPECT_LT(std::abs(r.seg_yaw_err), 0.5) << "heading over frames 11-50";
  EXPECT_LT(r.seg_r_err, 0.5) << "full rotation over frames 11-50";
}

// Whole run, frames 0-50, against poses.txt including its interpolated frames 0-11: a
// regression bound, not the target. About 0.55 deg of the VO's heading difference to poses.txt
// builds up in frames 0-11, where poses.txt turns at a constant interpolated rate while the
// images say otherwise (OpenCV's essential matrix between frames 0 and 9, independent of this
// VO, gives +0.43 deg of yaw, the VO +0.37 deg, poses.txt -0.35 deg); the VO is not tuned to it.
// Measured: 0.64 deg heading, 0.99 deg full rotation; the bounds leave margin for noise only.
TEST(VisualOdometry, KittiSeq06WholeRunHeadingRegression) {
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50");
  const KittiRun& r = kitti_run();
  ASSERT_TRUE(r.ok) << "KITTI images or poses unreadable";
  EXPECT_LT(std::abs(r.yaw_err), 1.0) << "heading, frames 0-50";
  EXPECT_LT(r.r_err, 1.5) << "full rotation, frames 0-50";
}

// EuRoC V1_01, first 40 frames: the platform stands still (ground truth moves < 3 mm). The
// images are unrectified (radial-tangential); they are rectified here from sensor.yaml the way the
// EuRoC reader does (cv::stereoRectify, maps once, cv::remap per frame).
struct EurocCam {
  cv::Matx33d K;
  cv::Vec4d dist;
  lie::Mat4 T_BS;
};

EurocCam read_euroc_sensor(const std::string& path) {
  cv::FileStorage fs(path, cv::FileStorage::READ);
  EurocCam c;
  std::vector<double> intr, dist, T;
  fs["intrinsics"] >> intr;
  fs["distortion_coefficients"] >> dist;
  cv::FileNode tn = fs["T_BS"];
  tn["data"] >> T;
  c.K = cv::Matx33d(intr[0], 0, intr[2], 0, intr[1], intr[3], 0, 0, 1);
  c.dist = cv::Vec4d(dist[0], dist[1], dist[2], dist[3]);
  for (int i = 0; i < 16; ++i) c.T_BS(i / 4, i % 4) = T[static_cast<std::size_t>(i)];
  return c;
}

// The 40 rectified frames of EuRoC V1_01's static start, read once.
struct EurocStatic {
  StereoCamera cam;
  double baseline_m = 0.0;  // |r_c1_c0| from sensor.yaml
  std::vector<cv::Mat> left, right;
  std::vector<double> t_s;
};

const EurocStatic& euroc_static() {
  static EurocStatic e;
  static bool done = false;
  if (done) return e;
  done = true;
  const std::string dir = test::shared_data_path("euroc/v101_static/mav0");
  const EurocCam c0 = read_euroc_sensor(dir + "/cam0/sensor.yaml");
  const EurocCam c1 = read_euroc_sensor(dir + "/cam1/sensor.yaml");
  const lie::Mat4 T_c1_c0 = lie::se3_inverse(c1.T_BS) * c0.T_BS;
  cv::Matx33d R;
  cv::Vec3d t;
  for (int r = 0; r < 3; ++r) {
    for (int k = 0; k < 3; ++k) R(r, k) = T_c1_c0(r, k);
    t(r) = T_c1_c0(r, 3);
  }
  const cv::Size size(752, 480);
  cv::Mat R1, R2, P1, P2, Q;
  cv::stereoRectify(c0.K, c0.dist, c1.K, c1.dist, size, R, t, R1, R2, P1, P2, Q,
                    cv::CALIB_ZERO_DISPARITY, 0.0);
  cv::Mat m0x, m0y, m1x, m1y;
  cv::initUndistortRectifyMap(c0.K, c0.dist, R1, P1, size, CV_16SC2, m0x, m0y);
  cv::initUndistortRectifyMap(c1.K, c1.dist, R2, P2, size, CV_16SC2, m1x, m1y);
  StereoCamera& cam = e.cam;
  cam.fx = P1.at<double>(0, 0);
  cam.fy = P1.at<double>(1, 1);
  cam.cx = P1.at<double>(0, 2);
  cam.cy = P1.at<double>(1, 2);
  cam.baseline_m = -P2.at<double>(0, 3) / P2.at<double>(0, 0);
  cam.width = size.width;
  cam.height = size.height;
  // The rectified baseline is the distance between the two camera centres.
  e.baseline_m = T_c1_c0.topRightCorner<3, 1>().norm();

  std::ifstream csv(dir + "/cam0/data.csv");
  std::string line;
  std::vector<std::string> stamps;
  while (std::getline(csv, line)) {
    if (line.empty() || line[0] == '#') continue;
    stamps.push_back(line.substr(0, line.find(',')));
  }
  for (const auto& s : stamps) {
    const cv::Mat lr = cv::imread(dir + "/cam0/data/" + s + ".png", cv::IMREAD_GRAYSCALE);
    const cv::Mat rr = cv::imread(dir + "/cam1/data/" + s + ".png", cv::IMREAD_GRAYSCALE);
    if (lr.empty() || rr.empty()) break;
    e.left.emplace_back();
    e.right.emplace_back();
    cv::remap(lr, e.left.back(), m0x, m0y, cv::INTER_LINEAR);
    cv::remap(rr, e.right.back(), m1x, m1y, cv::INTER_LINEAR);
    e.t_s.push_back(std::stod(s) * 1e-9);
  }
  return e;
}

TEST(VisualOdometry, EurocStaticDrift) {
  RELAZY_REQUIRE_DATA("euroc/v101_static/mav0/cam0/data.csv");
  const EurocStatic& e = euroc_static();
  ASSERT_EQ(e.left.size(), 40u);
  const StereoCamera& cam = e.cam;
  // The rectified baseline is the distance between the two camera centres.
  EXPECT_NEAR(cam.baseline_m, e.baseline_m, 1e-3);
  VoConfig config;
  config.features.cell_px = 32;
  VisualOdometry vo(config, cam);
  VoResult last;
  int keyframes = 0;
  for (std::size_t i = 0; i < e.left.size(); ++i) {
    StereoInput in;
    in.left = &e.left[i];
    in.right = &e.right[i];
    in.t_s = e.t_s[i];
    last = vo.process(in);
    ASSERT_TRUE(last.status == VoStatus::kTracking || last.status == VoStatus::kInitialized)
        << to_string(last.status) << " at frame " << i;
    keyframes += last.new_keyframe;
  }
  const lie::Mat4 T_w_c = lie::se3_inverse(last.T_c_world);
  const double drift_m = T_w_c.topRightCorner<3, 1>().norm();
  const double drift_deg = rotation_deg(T_w_c.topLeftCorner<3, 3>());
  std::printf(
      "EuRoC V1_01 static, 40 frames: drift %.4f m, %.4f deg, keyframes %d, tracked %d, "
      "baseline %.4f m\n",
      drift_m, drift_deg, keyframes, last.tracked, cam.baseline_m);
  vo.timings().print(stdout);
  EXPECT_LT(drift_m, 0.01);
  EXPECT_LT(drift_deg, 0.2);
  EXPECT_EQ(keyframes, 1) << "a static platform makes no keyframe after the first";
}

// The camera blinded for ten frames (blank images) while the wheels stand still: VO is lost,
// dead-reckons on the wheels without growing its covariance or making keyframes, and relocks on
// the reference keyframe's landmarks as soon as it sees them again.
TEST(VisualOdometry, RelocksOnTheReferenceKeyframeAfterBlindFrames) {
  RELAZY_REQUIRE_DATA("euroc/v101_static/mav0/cam0/data.csv");
  const EurocStatic& e = euroc_static();
  ASSERT_EQ(e.left.size(), 40u);
  VoConfig config;
  config.features.cell_px = 32;
  VisualOdometry vo(config, e.cam);
  const cv::Mat blank(e.cam.height, e.cam.width, CV_8UC1, cv::Scalar(0));
  msg::WheelOdometry still;
  still.valid = true;
  int keyframes = 0;
  lie::Mat6 cov_before_blind = lie::Mat6::Zero();
  for (std::size_t i = 0; i < e.left.size(); ++i) {
    const bool blind = i >= 15 && i < 25;
    StereoInput in;
    in.left = blind ? &blank : &e.left[i];
    in.right = blind ? &blank : &e.right[i];
    in.t_s = e.t_s[i];
    in.wheel = &still;
    const VoResult r = vo.process(in);
    keyframes += r.new_keyframe;
    if (i == 14) cov_before_blind = r.T_ck.cov;
    if (blind) {
      ASSERT_EQ(r.status, VoStatus::kLost) << i;
      EXPECT_EQ(r.reference_keyframe_id, 0u);
      EXPECT_LT((r.T_ck.cov - cov_before_blind).cwiseAbs().maxCoeff(), 1e-15) << i;
    } else if (i > 0) {
      ASSERT_EQ(r.status, VoStatus::kTracking) << "frame " << i;
      EXPECT_EQ(r.reference_keyframe_id, 0u);
      EXPECT_GT(r.tracked, 100);
      const double moved = r.T_ck.T.topRightCorner<3, 1>().norm();
      EXPECT_LT(moved, 0.01);
    }
  }
  EXPECT_EQ(keyframes, 1) << "no keyframe while blind and standing";
}

}  // namespace
}  // namespace relazy::vision
