// euroc: source on the real EuRoC V1_01 frames: pairs and times from data.csv, the rectified
// baseline against the two T_BS read by OpenCV's own YAML parser, and rectification checked on the
// images themselves: ORB matches between rectified left and right lie on the same row.
#include <gtest/gtest.h>

#include <opencv2/core/persistence.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <filesystem>
#include <fstream>

#include "hal/camera/stereo_source.hpp"
#include "tests/hal/camera/test_util.hpp"
#include "tests/support/alloc_counter.hpp"
#include "tests/support/shared_data.hpp"

namespace fs = std::filesystem;
using namespace relazy::hal::camera;

namespace {

const char* kSeq = "euroc/v101_static";

cv::Vec3d T_BS_translation(const std::string& sensor_yaml) {
  cv::FileStorage fsr(sensor_yaml, cv::FileStorage::READ);
  std::vector<double> d;
  fsr["T_BS"]["data"] >> d;
  EXPECT_EQ(d.size(), 16u);
  return {d[3], d[7], d[11]};
}

// Median |row difference| of cross-checked ORB matches with a plausible disparity sign ignored.
double median_row_error(const cv::Mat& left, const cv::Mat& right, std::size_t* matches) {
  auto orb = cv::ORB::create(1500);
  std::vector<cv::KeyPoint> kl, kr;
  cv::Mat dl, dr;
  orb->detectAndCompute(left, cv::noArray(), kl, dl);
  orb->detectAndCompute(right, cv::noArray(), kr, dr);
  cv::BFMatcher bf(cv::NORM_HAMMING, true);
  std::vector<cv::DMatch> m;
  bf.match(dl, dr, m);
  std::vector<double> dy;
  for (const auto& x : m)
    if (x.distance < 40) dy.push_back(std::abs(kl[x.queryIdx].pt.y - kr[x.trainIdx].pt.y));
  *matches = dy.size();
  if (dy.empty()) return 1e9;
  std::nth_element(dy.begin(), dy.begin() + dy.size() / 2, dy.end());
  return dy[dy.size() / 2];
}

std::string error_of(const std::string& uri) {
  try {
    open_stereo_source(uri);
  } catch (const CameraError& e) {
    return e.what();
  }
  return "(no error)";
}

}  // namespace

TEST(EurocSource, PairsAndTimesFromDataCsv) {
  RELAZY_REQUIRE_DATA(kSeq);
  const std::string dir = relazy::test::shared_data_path(kSeq);
  auto src = open_stereo_source("euroc:" + dir);
  EXPECT_EQ(src->frame_count(), 40);
  EXPECT_EQ(src->frames_dropped(), 0u);
  std::ifstream csv(dir + "/mav0/cam0/data.csv");
  std::string line;
  std::vector<long long> stamps;
  while (std::getline(csv, line))
    if (!line.empty() && line[0] != '#')
      stamps.push_back(std::stoll(line.substr(0, line.find(','))));
  ASSERT_EQ(stamps.size(), 40u);
  relazy::msg::StereoFrame f;
  for (std::size_t i = 0; i < stamps.size(); ++i) {
    ASSERT_EQ(src->read(f), ReadStatus::ok) << src->last_error();
    EXPECT_NEAR(f.t_sensor_s, static_cast<double>(stamps[i]) * 1e-9, 1e-6);
    EXPECT_EQ(f.width, 752);
    EXPECT_EQ(f.height, 480);
    src->pool().release(f.pool_slot);
  }
  EXPECT_EQ(src->read(f), ReadStatus::end_of_stream);
}

TEST(EurocSource, RectifiedBaselineMatchesCalibration) {
  RELAZY_REQUIRE_DATA(kSeq);
  const std::string dir = relazy::test::shared_data_path(kSeq);
  auto src = open_stereo_source("euroc:" + dir);
  const cv::Vec3d t0 = T_BS_translation(dir + "/mav0/cam0/sensor.yaml");
  const cv::Vec3d t1 = T_BS_translation(dir + "/mav0/cam1/sensor.yaml");
  const double baseline = cv::norm(t0 - t1);
  EXPECT_NEAR(baseline, 0.110, 0.001);
  EXPECT_NEAR(src->calibration().baseline_m, baseline, 0.001);
  const StereoCalibration& c = src->calibration();
  EXPECT_GT(c.fx, 300.0);
  EXPECT_LT(c.fx, 500.0);
  EXPECT_DOUBLE_EQ(c.fx, c.fy);  // stereoRectify gives one focal length
  // T_body_left_rect: translation is cam0's T_BS translation, rotation orthonormal.
  const Eigen::Vector3d r_body = c.T_body_left_rect.topRightCorner<3, 1>();
  EXPECT_NEAR((r_body - Eigen::Vector3d(t0[0], t0[1], t0[2])).norm(), 0.0, 1e-12);
  Eigen::Matrix3d C = c.T_body_left_rect.topLeftCorner<3, 3>();
  EXPECT_NEAR((C * C.transpose() - Eigen::Matrix3d::Identity()).norm(), 0.0, 1e-9);
}

TEST(EurocSource, RectifiedMatchesLieOnTheSameRow) {
  RELAZY_REQUIRE_DATA(kSeq);
  const std::string dir = relazy::test::shared_data_path(kSeq);
  auto src = open_stereo_source("euroc:" + dir);
  relazy::msg::StereoFrame f;
  ASSERT_EQ(src->read(f), ReadStatus::ok);
  std::size_t n_rect = 0, n_raw = 0;
  const double rect =
      median_row_error(src->pool().left(f.pool_slot), src->pool().right(f.pool_slot), &n_rect);
  // The same pair unrectified, for contrast.
  std::ifstream csv(dir + "/mav0/cam0/data.csv");
  std::string line;
  std::getline(csv, line);
  std::getline(csv, line);
  const std::string name = line.substr(line.find(',') + 1);
  const double raw =
      median_row_error(cv::imread(dir + "/mav0/cam0/data/" + name, cv::IMREAD_GRAYSCALE),
                       cv::imread(dir + "/mav0/cam1/data/" + name, cv::IMREAD_GRAYSCALE), &n_raw);
  std::printf("ORB matches: rectified %zu, median |dy| %.3f px; raw %zu, median |dy| %.3f px\n",
              n_rect, rect, n_raw, raw);
  EXPECT_GT(n_rect, 100u);
  EXPECT_LT(rect, 1.0);
  EXPECT_LT(rect, raw);
}

TEST(EurocSource, NoHeapAllocationPerFrameAfterWarmUp) {
  RELAZY_REQUIRE_DATA(kSeq);
  auto src = open_stereo_source("euroc:" + relazy::test::shared_data_path(kSeq));
  relazy::msg::StereoFrame f;
  ASSERT_EQ(src->read(f), ReadStatus::ok);
  src->pool().release(f.pool_slot);
  relazy::test::AllocCounter allocs;
  for (int i = 0; i < 20; ++i) {
    ASSERT_EQ(src->read(f), ReadStatus::ok) << src->last_error();
    src->pool().release(f.pool_slot);
  }
  EXPECT_EQ(allocs.count(), 0u);
}

TEST(EurocSource, BadSensorYamlAndMissingImageAreNamed) {
  RELAZY_REQUIRE_DATA(kSeq);
  const fs::path src_dir = relazy::test::shared_data_path(kSeq);
  relazy::test::ScratchDir tmp;
  for (const char* cam : {"cam0", "cam1"}) {
    fs::create_directories(tmp / (std::string("mav0/") + cam));
    fs::create_directory_symlink(src_dir / "mav0" / cam / "data",
                                 tmp / (std::string("mav0/") + cam + "/data"));
    fs::copy_file(src_dir / "mav0" / cam / "data.csv",
                  tmp / (std::string("mav0/") + cam + "/data.csv"));
    fs::copy_file(src_dir / "mav0" / cam / "sensor.yaml",
                  tmp / (std::string("mav0/") + cam + "/sensor.yaml"));
  }
  ASSERT_EQ(open_stereo_source("euroc:" + tmp.path().string())->frame_count(), 40);

  // Equidistant (fisheye) model: refused, naming the file.
  const fs::path y1 = tmp / "mav0/cam1/sensor.yaml";
  std::ifstream in(y1);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  in.close();
  std::string bad = text;
  bad.replace(bad.find("radial-tangential"), 17, "equidistant");
  relazy::test::write_text(y1, bad);
  std::string e = error_of("euroc:" + tmp.path().string());
  EXPECT_NE(e.find(y1.string() + ": distortion_model 'equidistant'"), std::string::npos) << e;

  bad = text;
  bad.replace(bad.find("intrinsics: ["), 13, "intrinsics: [1, ");
  relazy::test::write_text(y1, bad);
  e = error_of("euroc:" + tmp.path().string());
  EXPECT_NE(e.find(y1.string() + ": key 'intrinsics' has 5 numbers"), std::string::npos) << e;
  relazy::test::write_text(y1, text);

  // A listed image that is not there.
  std::ofstream(tmp / "mav0/cam1/data.csv", std::ios::app)
      << "1403715275262142976,1403715275262142976.png\n";
  std::ofstream(tmp / "mav0/cam0/data.csv", std::ios::app)
      << "1403715275262142976,1403715275262142976.png\n";
  e = error_of("euroc:" + tmp.path().string());
  EXPECT_NE(e.find("cam0/data/1403715275262142976.png: cannot open image"), std::string::npos) << e;
}
