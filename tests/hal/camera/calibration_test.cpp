// relazy's YAML calibration: round trip, rectification of a synthetic rig against the pinhole
// model, clear errors; the PNG decoder against OpenCV's on colour/16-bit/palette-free variants;
// v4l2 errors without hardware.
#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <fstream>

#include "hal/camera/png_decoder.hpp"
#include "hal/camera/rectifier.hpp"
#include "hal/camera/stereo_source.hpp"
#include "tests/hal/camera/test_util.hpp"
#include "tests/support/alloc_counter.hpp"

using namespace relazy::hal::camera;

namespace {

StereoRig sample_rig() {
  StereoRig rig;
  rig.width = 640, rig.height = 480;
  rig.left = {450.0, 452.0, 318.0, 241.0, {-0.28, 0.07, 2e-4, 1e-5, 0.0}};
  rig.right = {455.0, 454.0, 322.0, 245.0, {-0.27, 0.06, -1e-4, 2e-5, 0.0}};
  // Right camera 0.12 m to the right, rotated 1 degree about y.
  const double a = 1.0 * M_PI / 180.0;
  rig.T_right_left << std::cos(a), 0, std::sin(a), -0.12, 0, 1, 0, 0.001, -std::sin(a), 0,
      std::cos(a), 0.002, 0, 0, 0, 1;
  rig.T_body_left(2, 3) = 0.3;
  return rig;
}

std::string load_error(const std::string& path) {
  try {
    load_stereo_rig_yaml(path);
  } catch (const CameraError& e) {
    return e.what();
  }
  return "(no error)";
}

}  // namespace

TEST(StereoCalibrationYaml, RoundTrips) {
  relazy::test::ScratchDir tmp;
  const StereoRig rig = sample_rig();
  save_stereo_rig_yaml((tmp / "c.yaml").string(), rig);
  const StereoRig back = load_stereo_rig_yaml((tmp / "c.yaml").string());
  EXPECT_EQ(back.width, 640);
  EXPECT_EQ(back.height, 480);
  EXPECT_FALSE(back.rectified);
  EXPECT_EQ(back.left.fx, rig.left.fx);
  EXPECT_EQ(back.right.distortion, rig.right.distortion);
  EXPECT_EQ((back.T_right_left - rig.T_right_left).norm(), 0.0);
  EXPECT_EQ((back.T_body_left - rig.T_body_left).norm(), 0.0);
}

TEST(StereoCalibrationYaml, ErrorsNameFileAndKey) {
  relazy::test::ScratchDir tmp;
  const std::string p = (tmp / "c.yaml").string();
  EXPECT_NE(load_error(p).find(p + ": cannot open"), std::string::npos);
  relazy::test::write_text(p, "foo: 1\n");
  EXPECT_NE(load_error(p).find("not a relazy stereo calibration"), std::string::npos);
  save_stereo_rig_yaml(p, sample_rig());
  std::ifstream in(p);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::string bad = text;
  bad.replace(bad.find("intrinsics: ["), 13, "intrinsics: [x, ");
  relazy::test::write_text(p, bad);
  EXPECT_NE(load_error(p).find(p + ": key 'left.intrinsics' holds a non-number"), std::string::npos)
      << load_error(p);
  relazy::test::write_text(p, text + "  bad: [\n");
  EXPECT_NE(load_error(p).find(p + ": line"), std::string::npos) << load_error(p);
  StereoRig r = sample_rig();
  r.T_right_left(0, 0) = 2.0;
  save_stereo_rig_yaml(p, r);
  EXPECT_NE(load_error(p).find("T_right_left' is not a rigid transform"), std::string::npos);
  r = sample_rig();
  r.rectified = true;
  save_stereo_rig_yaml(p, r);
  EXPECT_NE(load_error(p).find("rectified: true but left.distortion is not zero"),
            std::string::npos);
}

TEST(StereoRectifier, RectifiedRaysOfAPointShareARow) {
  // Independent check: project 3D points through each raw camera with cv::projectPoints
  // (distortion included), undistort+rectify those pixels with the rectifier's R1/R2 and the
  // rectified pinhole; the two rows agree and the disparity gives the depth.
  const StereoRig rig = sample_rig();
  StereoRectifier rect(rig, "sample");
  const StereoCalibration& c = rect.calibration();
  EXPECT_NEAR(c.baseline_m, (rig.T_right_left.topRightCorner<3, 1>().norm()), 1e-9);
  cv::Matx33d K0(rig.left.fx, 0, rig.left.cx, 0, rig.left.fy, rig.left.cy, 0, 0, 1);
  cv::Matx33d K1(rig.right.fx, 0, rig.right.cx, 0, rig.right.fy, rig.right.cy, 0, 0, 1);
  std::vector<double> D0(rig.left.distortion.begin(), rig.left.distortion.end());
  std::vector<double> D1(rig.right.distortion.begin(), rig.right.distortion.end());
  cv::Matx33d R;
  cv::Vec3d T;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) R(i, j) = rig.T_right_left(i, j);
    T[i] = rig.T_right_left(i, 3);
  }
  cv::Mat rvec;
  cv::Rodrigues(R, rvec);
  std::vector<cv::Point3d> pts = {{0.3, -0.2, 3.0}, {-0.5, 0.4, 5.0}, {0.1, 0.1, 1.5}};
  std::vector<cv::Point2d> p0, p1;
  cv::projectPoints(pts, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K0, D0, p0);
  cv::projectPoints(pts, rvec, T, K1, D1, p1);
  cv::Matx34d P(c.fx, 0, c.cx, 0, 0, c.fy, c.cy, 0, 0, 0, 1, 0);
  std::vector<cv::Point2d> r0, r1;
  cv::undistortPoints(p0, r0, K0, D0, rect.R_left_rect_left(), P);
  cv::undistortPoints(p1, r1, K1, D1, rect.R_right_rect_right(), P);
  for (std::size_t i = 0; i < pts.size(); ++i) {
    EXPECT_NEAR(r0[i].y, r1[i].y, 1e-3) << i;
    // Depth in the rectified frame: z_rect = (R1 * p).z.
    cv::Vec3d pr = rect.R_left_rect_left() * cv::Vec3d(pts[i].x, pts[i].y, pts[i].z);
    EXPECT_NEAR(c.fx * c.baseline_m / (r0[i].x - r1[i].x), pr[2], 1e-3 * pr[2]) << i;
  }
}

TEST(StereoRectifier, RemapMatchesOpenCvRemap) {
  // The allocation-free lookup against cv::remap (INTER_LINEAR, zero border) on random texture.
  const StereoRig rig = sample_rig();
  StereoRectifier rect(rig, "sample");
  cv::Mat raw(rig.height, rig.width, CV_8UC1), mine(rig.height, rig.width, CV_8UC1), ref;
  cv::randu(raw, 0, 256);
  cv::GaussianBlur(raw, raw, cv::Size(5, 5), 1.5);  // smooth, so 1/32 vs 1/128 px weights agree
  rect.remap_left(raw, mine);
  cv::Mat mx, my;
  cv::Matx34d P(rect.calibration().fx, 0, rect.calibration().cx, 0, 0, rect.calibration().fy,
                rect.calibration().cy, 0, 0, 0, 1, 0);
  cv::Matx33d K0(rig.left.fx, 0, rig.left.cx, 0, rig.left.fy, rig.left.cy, 0, 0, 1);
  std::vector<double> D0(rig.left.distortion.begin(), rig.left.distortion.end());
  cv::initUndistortRectifyMap(K0, D0, rect.R_left_rect_left(), cv::Mat(P).colRange(0, 3),
                              raw.size(), CV_32FC1, mx, my);
  // Exact bilinear interpolation in double precision, zero outside the image.
  cv::Mat exact(raw.size(), CV_8UC1);
  for (int y = 0; y < raw.rows; ++y)
    for (int x = 0; x < raw.cols; ++x) {
      const double u = mx.at<float>(y, x), v = my.at<float>(y, x);
      const int x0 = static_cast<int>(std::floor(u)), y0 = static_cast<int>(std::floor(v));
      const double a = u - x0, b = v - y0;
      auto at = [&](int xx, int yy) {
        return (xx >= 0 && yy >= 0 && xx < raw.cols && yy < raw.rows) ? raw.at<std::uint8_t>(yy, xx)
                                                                      : 0.0;
      };
      const double val = (1 - b) * ((1 - a) * at(x0, y0) + a * at(x0 + 1, y0)) +
                         b * ((1 - a) * at(x0, y0 + 1) + a * at(x0 + 1, y0 + 1));
      exact.at<std::uint8_t>(y, x) = static_cast<std::uint8_t>(std::lround(val));
    }
  EXPECT_LE(cv::norm(exact, mine, cv::NORM_INF), 1.0);
  // OpenCV quantizes positions to 1/32 px: within 2 grey levels, and rarely different.
  cv::remap(raw, ref, mx, my, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(0));
  EXPECT_LE(cv::norm(ref, mine, cv::NORM_INF), 2.0);
  EXPECT_LT(cv::norm(ref, mine, cv::NORM_L1) / static_cast<double>(ref.total()), 0.2);
  relazy::test::AllocCounter allocs;
  rect.remap_right(raw, mine);
  EXPECT_EQ(allocs.count(), 0u);
}

TEST(PngDecoder, MatchesOpenCvOnGrayColourAnd16Bit) {
  relazy::test::ScratchDir tmp;
  cv::Mat gray(37, 53, CV_8UC1), color(37, 53, CV_8UC3), deep(37, 53, CV_16UC1);
  cv::randu(gray, 0, 256);
  cv::randu(color, 0, 256);
  cv::randu(deep, 0, 65536);
  cv::Mat dst(37, 53, CV_8UC1);
  PngDecoder dec;
  auto decode = [&](const cv::Mat& img, int compression) {
    std::vector<std::uint8_t> buf;
    cv::imencode(".png", img, buf, {cv::IMWRITE_PNG_COMPRESSION, compression});
    EXPECT_TRUE(dec.decode_gray(buf.data(), buf.size(), dst)) << dec.error();
    return buf;
  };
  decode(gray, 9);
  EXPECT_EQ(cv::norm(gray, dst, cv::NORM_INF), 0.0);
  auto buf = decode(deep, 1);
  EXPECT_EQ(cv::norm(cv::imdecode(buf, cv::IMREAD_GRAYSCALE), dst, cv::NORM_INF), 0.0);
  buf = decode(color, 3);
  // libpng's and OpenCV's RGB->gray weights differ slightly: within 1 grey level.
  EXPECT_LE(cv::norm(cv::imdecode(buf, cv::IMREAD_GRAYSCALE), dst, cv::NORM_INF), 1.0);

  // A truncated file fails with a message, and decoding allocates nothing.
  std::vector<std::uint8_t> g;
  cv::imencode(".png", gray, g);
  relazy::test::AllocCounter allocs;
  const bool truncated_ok = dec.decode_gray(g.data(), g.size() / 2, dst);
  const bool whole_ok = dec.decode_gray(g.data(), g.size(), dst);
  EXPECT_EQ(allocs.count(), 0u);
  EXPECT_FALSE(truncated_ok);
  EXPECT_TRUE(whole_ok);
  EXPECT_FALSE(dec.decode_gray(g.data(), g.size() / 2, dst));
  EXPECT_NE(std::string(dec.error()).find("truncated"), std::string::npos) << dec.error();
  cv::Mat wrong(10, 10, CV_8UC1);
  EXPECT_FALSE(dec.decode_gray(g.data(), g.size(), wrong));
  EXPECT_NE(std::string(dec.error()).find("expected 10x10"), std::string::npos);
}

TEST(V4l2Source, NeedsCalibrationAndExistingDevice) {
  auto error_of = [](const std::string& uri, const SourceOptions& o = {}) -> std::string {
    try {
      open_stereo_source(uri, o);
    } catch (const CameraError& e) {
      return e.what();
    }
    return "(no error)";
  };
  EXPECT_NE(error_of("v4l2:/dev/video97").find("needs a calibration file"), std::string::npos);
  relazy::test::ScratchDir tmp;
  const std::string cal = (tmp / "c.yaml").string();
  save_stereo_rig_yaml(cal, sample_rig());
  std::string e = error_of("v4l2:/dev/video97,/dev/video98?calib=" + cal);
  EXPECT_NE(e.find("/dev/video97: no such device"), std::string::npos) << e;
  SourceOptions o;
  o.calibration_path = (tmp / "missing.yaml").string();
  e = error_of("v4l2:/dev/video97", o);
  EXPECT_NE(e.find("missing.yaml: cannot open calibration file"), std::string::npos) << e;
  EXPECT_NE(error_of("v4l2:a,b,c?calib=" + cal).find("expected v4l2:"), std::string::npos);
}
