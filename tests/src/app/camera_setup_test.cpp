#include "src/app/camera_setup.hpp"

#include <gtest/gtest.h>

#include "tests/support/shared_data.hpp"

namespace relazy::app {
namespace {

TEST(CameraSetup, OpensKittiWithItsCalibrationAndReadsEveryFrame) {
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50/calib.txt");
  VoCamera cam;
  std::string error;
  ASSERT_TRUE(open_vo_camera("kitti:" + test::shared_data_path("kitti/seq06_0-50"), cam, error))
      << error;
  // calib.txt: P0 fx 707.0912, cx 601.8873, cy 183.1104; P1's tx -379.8145 = -fx * baseline.
  EXPECT_DOUBLE_EQ(cam.camera.fx, 707.0912);
  EXPECT_DOUBLE_EQ(cam.camera.fy, 707.0912);
  EXPECT_DOUBLE_EQ(cam.camera.cx, 601.8873);
  EXPECT_DOUBLE_EQ(cam.camera.cy, 183.1104);
  EXPECT_NEAR(cam.camera.baseline_m, 379.8145 / 707.0912, 1e-12);
  EXPECT_EQ(cam.camera.width, 1226);
  EXPECT_EQ(cam.camera.height, 370);
  msg::StereoFrame f;
  vision::StereoInput in;
  int n = 0;
  FrameStatus st;
  while ((st = next_frame(*cam.source, f, in, error)) == FrameStatus::ok) {
    EXPECT_EQ(in.left, &cam.source->pool().left(f.pool_slot));
    EXPECT_EQ(in.right, &cam.source->pool().right(f.pool_slot));
    EXPECT_NEAR(in.t_s, 0.1 * n, 1e-12);  // no times.txt: 10 Hz from 0
    EXPECT_EQ(in.t_mono, f.t_mono);
    EXPECT_EQ(in.wheel, nullptr);
    cam.source->pool().release(f.pool_slot);
    ++n;
  }
  EXPECT_EQ(st, FrameStatus::end_of_stream);
  EXPECT_EQ(n, 51);
  const vision::VoConfig c = tool_vo_config(9);
  EXPECT_EQ(c.window_keyframes, 9);
  EXPECT_EQ(c.features.max_features, vision::VoConfig{}.features.max_features);
}

TEST(CameraSetup, AnUnopenableSourceIsAnErrorNamingIt) {
  VoCamera cam;
  std::string error;
  EXPECT_FALSE(open_vo_camera("kitti:/nonexistent/seq", cam, error));
  EXPECT_NE(error.find("/nonexistent/seq"), std::string::npos) << error;
  EXPECT_EQ(cam.source, nullptr);
  EXPECT_FALSE(open_vo_camera("nosuchscheme:x", cam, error));
  EXPECT_FALSE(error.empty());
}

}  // namespace
}  // namespace relazy::app
