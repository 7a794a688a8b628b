#include "src/app/odometry_age.hpp"

#include <gtest/gtest.h>

namespace relazy::app {
namespace {

constexpr std::int64_t kMs = 1'000'000;

msg::WheelOdometry odo(msg::MonoNs t, double v = 0.8, bool valid = true) {
  msg::WheelOdometry o;
  o.t_mono = t;
  o.v_mps = v;
  o.valid = valid;
  return o;
}

TEST(OdometryAge, TheBoundIsFivePeriodsAndAtLeast100ms) {
  EXPECT_EQ(odometry_max_age_ns(20 * kMs), 100 * kMs);
  EXPECT_EQ(odometry_max_age_ns(10 * kMs), 100 * kMs);
  EXPECT_EQ(odometry_max_age_ns(50 * kMs), 250 * kMs);
}

// The drives went quiet at t = 1 s: their last twist must not move later frames.
TEST(OdometryAge, OdometryThatStoppedArrivingIsNotUsed) {
  OdometryHistory h(odometry_max_age_ns(20 * kMs));
  EXPECT_EQ(h.at(1000 * kMs), nullptr);
  for (int k = 0; k <= 50; ++k) h.push(odo((500 + 10 * k) * kMs));
  ASSERT_NE(h.at(1050 * kMs), nullptr);
  EXPECT_EQ(h.at(1100 * kMs)->t_mono, 1000 * kMs);
  EXPECT_EQ(h.at(1101 * kMs), nullptr);
  EXPECT_EQ(h.at(9000 * kMs), nullptr);
}

// A frame handled late (its odometry has moved on meanwhile) gets the motion of its own time.
TEST(OdometryAge, AFrameHandledLateGetsTheOdometryOfItsOwnTime) {
  OdometryHistory h(odometry_max_age_ns(20 * kMs));
  for (int k = 0; k < 60; ++k) h.push(odo(k * 20 * kMs, 0.01 * k));
  const msg::WheelOdometry* o = h.at(505 * kMs);  // 675 ms older than the newest sample
  ASSERT_NE(o, nullptr);
  EXPECT_EQ(o->t_mono, 500 * kMs);
  EXPECT_DOUBLE_EQ(o->v_mps, 0.25);
  // Older than what the history holds (64 samples): none rather than a wrong one.
  for (int k = 60; k < 200; ++k) h.push(odo(k * 20 * kMs));
  EXPECT_EQ(h.at(505 * kMs), nullptr);
}

TEST(OdometryAge, InvalidOrUnstampedOdometryIsNotKept) {
  OdometryHistory h(odometry_max_age_ns(20 * kMs));
  h.push(odo(1000 * kMs, 0.8, false));
  h.push(msg::WheelOdometry{});
  EXPECT_TRUE(h.empty());
  EXPECT_EQ(h.at(1000 * kMs), nullptr);
}

}  // namespace
}  // namespace relazy::app
