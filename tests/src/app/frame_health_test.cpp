// FrameHealth (issue 16, item 7): a frozen camera and visual odometry disagreeing with the wheels
// (wheels spinning in mud, a kidnap) are flagged; an honest drive with a few percent of slip and
// a robot standing still in front of an unchanging scene are not.
#include "src/app/frame_health.hpp"

#include <gtest/gtest.h>

#include <opencv2/core.hpp>

#include "tests/support/alloc_counter.hpp"

namespace relazy::app {
namespace {

constexpr msg::MonoNs kMs = 1'000'000;

msg::WheelOdometry wheels(double v) {
  msg::WheelOdometry w;
  w.v_mps = v;
  w.valid = true;
  return w;
}

struct Drive {
  FrameHealth h{FrameHealthConfig{}};
  msg::MonoNs t = 1000 * kMs;
  double vo = 0.0;
  std::uint64_t sig = 1;
  // 20 Hz frames for `s` seconds: VO travels at vo_mps, the wheels report wheel_mps.
  std::uint8_t run(double s, double vo_mps, double wheel_mps, bool new_pixels = true,
                   msg::MonoNs dt = 50 * kMs) {
    std::uint8_t flags = 0;
    const msg::WheelOdometry w = wheels(wheel_mps);
    for (int k = 0; k < static_cast<int>(s * 20); ++k) {
      t += dt;
      vo += vo_mps * 0.05;
      if (new_pixels) ++sig;
      flags = h.update(t, sig, vo, true, &w);
    }
    return flags;
  }
};

TEST(FrameHealth, HonestDrivingAndStandingStillAreHealthy) {
  Drive d;
  EXPECT_EQ(d.run(5.0, 1.0, 1.08), 0) << "8 % wheel slip is normal for skid steer";
  EXPECT_EQ(d.run(5.0, 0.0, 0.0, /*new_pixels=*/false), 0) << "standing still, a static scene";
}

TEST(FrameHealth, WheelsSpinningWhileVisionSeesNoMotion) {
  Drive d;
  EXPECT_EQ(d.run(3.0, 1.0, 1.0), 0);
  int frames = 0;
  std::uint8_t f = 0;
  while (!(f & msg::kHealthOdometryMismatch) && frames < 200) {
    f = d.run(0.05, 0.0, 1.0);  // stuck in mud
    ++frames;
  }
  // 0.5 m over the 2 s window at 1 m/s of spinning wheels, plus the 50 % allowance: ~1 s.
  EXPECT_NEAR(frames, 20, 3);
  EXPECT_FALSE(f & msg::kHealthCameraFrozen);
}

TEST(FrameHealth, KidnapVisionMovesTheWheelsDoNot) {
  Drive d;
  EXPECT_EQ(d.run(3.0, 0.0, 0.0), 0);
  EXPECT_TRUE(d.run(2.5, 0.5, 0.0) & msg::kHealthOdometryMismatch);
}

TEST(FrameHealth, RepeatedFramesAreAFrozenCamera) {
  Drive d;
  EXPECT_EQ(d.run(2.0, 1.0, 1.0), 0);
  // The same pixels again and again while the wheels turn: frozen after freeze_frames = 10.
  EXPECT_EQ(d.run(0.45, 0.0, 1.0, /*new_pixels=*/false) & msg::kHealthCameraFrozen, 0);
  EXPECT_TRUE(d.run(0.05, 0.0, 1.0, false) & msg::kHealthCameraFrozen);
  EXPECT_EQ(d.run(0.05, 1.0, 1.0) & msg::kHealthCameraFrozen, 0) << "a new frame clears it";
  // A time that does not advance, pixels changing or not.
  EXPECT_TRUE(d.run(0.5, 0.0, 0.0, true, /*dt=*/0) & msg::kHealthCameraFrozen);
}

TEST(FrameHealth, SignatureSeesPixelsAndDoesNotAllocate) {
  cv::Mat a(480, 640, CV_8UC1, cv::Scalar(7)), b = a.clone();
  b.at<std::uint8_t>(30, 40) = 8;  // a grid pixel: row 480/16, column 640/16 (gx = gy = 0)
  test::AllocCounter c;
  const std::uint64_t sa = pixel_signature(a), sb = pixel_signature(b);
  FrameHealth h{FrameHealthConfig{}};
  const msg::WheelOdometry w = wheels(1.0);
  for (int k = 0; k < 1000; ++k) h.update(k * 50 * kMs, sa + k, 0.05 * k, true, &w);
  EXPECT_EQ(c.count(), 0u);
  EXPECT_EQ(sa, pixel_signature(a.clone()));
  EXPECT_NE(sa, sb);
}

}  // namespace
}  // namespace relazy::app
