// kitti: source on the real KITTI 06 frames: count, times, calibration, pixels against OpenCV's own
// PNG decoder, no allocation per frame, and clear errors for broken layouts.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include <filesystem>

#include "hal/camera/stereo_source.hpp"
#include "tests/hal/camera/test_util.hpp"
#include "tests/support/alloc_counter.hpp"
#include "tests/support/shared_data.hpp"

namespace fs = std::filesystem;
using namespace relazy::hal::camera;

namespace {

const char* kSeq = "kitti/seq06_0-50";

std::string error_of(const std::string& uri) {
  try {
    open_stereo_source(uri);
  } catch (const CameraError& e) {
    return e.what();
  }
  return "(no error)";
}

// A copy of the KITTI folder with `n` frames, as symlinks, so layouts can be broken per test.
void link_kitti(const fs::path& src, const fs::path& dst, int n, const char* l = "image_0",
                const char* r = "image_1") {
  fs::create_directories(dst / l);
  fs::create_directories(dst / r);
  for (int i = 0; i < n; ++i) {
    char name[16];
    std::snprintf(name, sizeof name, "%06d.png", i);
    fs::create_symlink(src / "image_l" / name, dst / l / name);
    fs::create_symlink(src / "image_r" / name, dst / r / name);
  }
}

}  // namespace

TEST(KittiSource, ReadsEveryFrameWithCalibrationAndTimes) {
  RELAZY_REQUIRE_DATA(kSeq);
  const std::string dir = relazy::test::shared_data_path(kSeq);
  auto src = open_stereo_source("kitti:" + dir);
  EXPECT_EQ(src->frame_count(), 51);
  const StereoCalibration& c = src->calibration();
  EXPECT_NEAR(c.fx, 707.0912, 1e-9);
  EXPECT_NEAR(c.fy, 707.0912, 1e-9);
  EXPECT_NEAR(c.cx, 601.8873, 1e-9);
  EXPECT_NEAR(c.cy, 183.1104, 1e-9);
  EXPECT_NEAR(c.baseline_m, 379.8145 / 707.0912, 1e-12);
  EXPECT_NEAR(c.baseline_m, 0.537, 0.001);
  EXPECT_EQ(c.width, 1226);
  EXPECT_EQ(c.height, 370);

  relazy::msg::StereoFrame f;
  int n = 0;
  for (;; ++n) {
    ReadStatus s = src->read(f);
    if (s == ReadStatus::end_of_stream) break;
    ASSERT_EQ(s, ReadStatus::ok) << src->last_error();
    EXPECT_EQ(f.sequence, static_cast<std::uint32_t>(n));
    EXPECT_NEAR(f.t_sensor_s, 0.1 * n, 1e-12);  // no times.txt: 10 Hz from 0
    EXPECT_EQ(f.width, 1226);
    EXPECT_EQ(f.height, 370);
    if (n % 10 == 0) {  // pixels equal OpenCV's independent PNG decoder
      char name[16];
      std::snprintf(name, sizeof name, "%06d.png", n);
      cv::Mat l = cv::imread(dir + "/image_l/" + name, cv::IMREAD_GRAYSCALE);
      cv::Mat r = cv::imread(dir + "/image_r/" + name, cv::IMREAD_GRAYSCALE);
      EXPECT_EQ(cv::norm(l, src->pool().left(f.pool_slot), cv::NORM_INF), 0.0) << name;
      EXPECT_EQ(cv::norm(r, src->pool().right(f.pool_slot), cv::NORM_INF), 0.0) << name;
    }
    src->pool().release(f.pool_slot);
  }
  EXPECT_EQ(n, 51);
}

TEST(KittiSource, NoHeapAllocationPerFrameAfterWarmUp) {
  RELAZY_REQUIRE_DATA(kSeq);
  auto src = open_stereo_source("kitti:" + relazy::test::shared_data_path(kSeq));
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

TEST(KittiSource, ReportsFullPoolInsteadOfOverwriting) {
  RELAZY_REQUIRE_DATA(kSeq);
  SourceOptions opt;
  opt.pool_slots = 2;
  auto src = open_stereo_source("kitti:" + relazy::test::shared_data_path(kSeq), opt);
  relazy::msg::StereoFrame a, b, c;
  ASSERT_EQ(src->read(a), ReadStatus::ok);
  ASSERT_EQ(src->read(b), ReadStatus::ok);
  EXPECT_NE(a.pool_slot, b.pool_slot);
  EXPECT_EQ(src->read(c), ReadStatus::no_free_slot);
  src->pool().release(a.pool_slot);
  ASSERT_EQ(src->read(c), ReadStatus::ok);
  EXPECT_EQ(c.pool_slot, a.pool_slot);
  EXPECT_EQ(c.sequence, 2u);  // the refused read did not consume a frame
}

TEST(KittiSource, RealtimePlaybackPacesFramesAtTheirRecordedRate) {
  RELAZY_REQUIRE_DATA(kSeq);
  SourceOptions opt;
  opt.realtime_playback = true;
  auto src = open_stereo_source("kitti:" + relazy::test::shared_data_path(kSeq), opt);
  relazy::msg::StereoFrame f;
  relazy::msg::MonoNs t0 = 0;
  for (int i = 0; i < 4; ++i) {
    ASSERT_EQ(src->read(f), ReadStatus::ok);
    if (i == 0) t0 = f.t_mono;
    src->pool().release(f.pool_slot);
  }
  // Frame 3 is due 0.3 s after frame 0 (10 Hz); decoding takes far less than 0.1 s per pair.
  const double dt = relazy::msg::ns_to_s(f.t_mono - t0);
  EXPECT_GE(dt, 0.3);
  EXPECT_LT(dt, 1.0);  // generous: the machine may be loaded
}

TEST(KittiSource, ReadsLabelledCalibrationAndTimesFile) {
  RELAZY_REQUIRE_DATA(kSeq);
  relazy::test::ScratchDir tmp;
  link_kitti(relazy::test::shared_data_path(kSeq), tmp.path(), 3);
  // The original KITTI layout: labelled rows, P2/P3 colour cameras and Tr first; no final newline.
  relazy::test::write_text(
      tmp / "calib.txt",
      "P2: 7.070912e+02 0 6.018873e+02 4.688783e+01 0 7.070912e+02 1.831104e+02 1.178601e-01 0 0 1 "
      "6.203223e-03\n"
      "P0: 7.070912e+02 0 6.018873e+02 0 0 7.070912e+02 1.831104e+02 0 0 0 1 0\n"
      "P1: 7.070912e+02 0 6.018873e+02 -3.798145e+02 0 7.070912e+02 1.831104e+02 0 0 0 1 0\n"
      "Tr: 1 0 0 0 0 1 0 0 0 0 1 0");
  relazy::test::write_text(tmp / "times.txt", "0.000000e+00\n1.036793e-01\n2.073586e-01\n");
  auto src = open_stereo_source("kitti:" + tmp.path().string());
  EXPECT_EQ(src->frame_count(), 3);
  EXPECT_NEAR(src->calibration().baseline_m, 379.8145 / 707.0912, 1e-12);
  relazy::msg::StereoFrame f;
  const double times[] = {0.0, 0.1036793, 0.2073586};
  for (double t : times) {
    ASSERT_EQ(src->read(f), ReadStatus::ok);
    EXPECT_DOUBLE_EQ(f.t_sensor_s, t);
    src->pool().release(f.pool_slot);
  }
  EXPECT_EQ(src->read(f), ReadStatus::end_of_stream);
}

TEST(KittiSource, MissingPartnerImageIsNamed) {
  RELAZY_REQUIRE_DATA(kSeq);
  relazy::test::ScratchDir tmp;
  link_kitti(relazy::test::shared_data_path(kSeq), tmp.path(), 4);
  fs::copy_file(relazy::test::shared_data_path(kSeq) + "/calib.txt", tmp / "calib.txt");
  fs::remove(tmp / "image_1" / "000002.png");
  std::string e = error_of("kitti:" + tmp.path().string());
  EXPECT_NE(e.find((tmp / "image_1" / "000002.png").string()), std::string::npos) << e;
  EXPECT_NE(e.find("missing"), std::string::npos) << e;
}

TEST(KittiSource, MismatchedImageSizeIsNamed) {
  RELAZY_REQUIRE_DATA(kSeq);
  relazy::test::ScratchDir tmp;
  link_kitti(relazy::test::shared_data_path(kSeq), tmp.path(), 3);
  fs::copy_file(relazy::test::shared_data_path(kSeq) + "/calib.txt", tmp / "calib.txt");
  fs::remove(tmp / "image_1" / "000001.png");
  cv::imwrite((tmp / "image_1" / "000001.png").string(), cv::Mat(100, 200, CV_8UC1, cv::Scalar(7)));
  std::string e = error_of("kitti:" + tmp.path().string());
  EXPECT_NE(e.find("image_1/000001.png: image is 200x100"), std::string::npos) << e;
}

TEST(KittiSource, BadCalibrationNamesFileAndLine) {
  RELAZY_REQUIRE_DATA(kSeq);
  relazy::test::ScratchDir tmp;
  link_kitti(relazy::test::shared_data_path(kSeq), tmp.path(), 2);
  relazy::test::write_text(tmp / "calib.txt",
                           "P0: 707 0 601 0 0 707 183 0 0 0 1 0\nP1: 707 0 601\n");
  std::string e = error_of("kitti:" + tmp.path().string());
  EXPECT_NE(e.find((tmp / "calib.txt").string() + ":2: P1 must be 12 numbers"), std::string::npos)
      << e;

  relazy::test::write_text(tmp / "calib.txt",
                           "P0: 707 0 601 0 0 707 183 0 0 0 1 0\n"
                           "P1: 700 0 601 -379 0 707 183 0 0 0 1 0\n");
  e = error_of("kitti:" + tmp.path().string());
  EXPECT_NE(e.find("not rectified"), std::string::npos) << e;

  fs::remove(tmp / "calib.txt");
  e = error_of("kitti:" + tmp.path().string());
  EXPECT_NE(e.find((tmp / "calib.txt").string() + ": cannot open"), std::string::npos) << e;
}

TEST(KittiSource, TimesFileWithWrongCountIsRefused) {
  RELAZY_REQUIRE_DATA(kSeq);
  relazy::test::ScratchDir tmp;
  link_kitti(relazy::test::shared_data_path(kSeq), tmp.path(), 3, "image_l", "image_r");
  fs::copy_file(relazy::test::shared_data_path(kSeq) + "/calib.txt", tmp / "calib.txt");
  relazy::test::write_text(tmp / "times.txt", "0.0\n0.1\n");
  std::string e = error_of("kitti:" + tmp.path().string());
  EXPECT_NE(e.find("times.txt: 2 times for 3 image pairs"), std::string::npos) << e;
}

TEST(StereoSourceUri, UnknownSchemeAndMissingDirAreClear) {
  EXPECT_NE(error_of("foo:/x").find("unknown source 'foo'"), std::string::npos);
  EXPECT_NE(error_of("/just/a/path").find("expected kitti:DIR"), std::string::npos);
  EXPECT_NE(error_of("kitti:/nonexistent/dir").find("/nonexistent/dir: not a directory"),
            std::string::npos);
  EXPECT_NE(error_of("euroc:/nonexistent/dir").find("/nonexistent/dir: no mav0/cam0"),
            std::string::npos);
}
