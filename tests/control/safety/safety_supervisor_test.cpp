// SafetySupervisor: every stop reason latches, ramps down at the configured deceleration, and
// only an explicit resume (with nothing active) lets the robot drive again.
#include "control/safety/safety_supervisor.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "tests/support/alloc_counter.hpp"

namespace relazy::control {
namespace {

constexpr msg::MonoNs kMs = 1'000'000;

SafetyInputs healthy(msg::MonoNs now) {
  SafetyInputs in;
  in.now = now;
  in.estimate_t = now - 50 * kMs;
  in.estimate_safe = true;
  in.estimate_valid = true;
  in.position_sigma_m = 0.05;
  in.drives_ready = true;
  in.localized = true;
  in.deadman_pressed = true;
  return in;
}

msg::DriveCommand drive(double v, double w) {
  msg::DriveCommand c;
  c.v_mps = v;
  c.omega_rps = w;
  c.source = msg::CommandSource::tracker;
  return c;
}

SafetyConfig config() {
  SafetyConfig c;
  c.stop_decel_mps2 = 1.0;
  c.deadman_required = true;
  c.start_latched = false;
  return c;
}

TEST(SafetySupervisor, PassesCommandsWhenHealthyAndStartsLatchedByDefault) {
  SafetySupervisor s(config());
  const auto out = s.apply(drive(0.8, 0.1), healthy(1000 * kMs), 0.02);
  EXPECT_EQ(out.v_mps, 0.8);
  EXPECT_EQ(out.omega_rps, 0.1);
  SafetySupervisor fresh{SafetyConfig{}};
  EXPECT_EQ(fresh.apply(drive(0.8, 0.1), healthy(1000 * kMs), 0.02).v_mps, 0.0);
  EXPECT_TRUE(fresh.resume());
}

struct Case {
  const char* name;
  std::uint32_t reason;
  void (*breaks)(SafetyInputs&);
};

class EveryReason : public ::testing::TestWithParam<Case> {};

TEST_P(EveryReason, RampsDownLatchesAndResumesOnlyOnCommand) {
  const Case& c = GetParam();
  SafetySupervisor s(config());
  msg::MonoNs t = 1000 * kMs;
  s.apply(drive(1.0, 0.2), healthy(t), 0.02);
  // The fault appears for one cycle only, then goes away.
  SafetyInputs bad = healthy(t += 20 * kMs);
  c.breaks(bad);
  auto out = s.apply(drive(1.0, 0.2), bad, 0.02);
  EXPECT_TRUE(s.active() & c.reason) << c.name;
  EXPECT_EQ(out.source, msg::CommandSource::safety_stop);
  EXPECT_NEAR(out.v_mps, 1.0 - 0.02, 1e-12);           // 1 m/s^2 ramp
  EXPECT_NEAR(out.omega_rps / out.v_mps, 0.2, 1e-12);  // same curvature while stopping
  int cycles = 1;
  while (out.v_mps > 0.0 && cycles < 1000) {
    out = s.apply(drive(1.0, 0.2), healthy(t += 20 * kMs), 0.02);
    ++cycles;
  }
  EXPECT_EQ(cycles, 50) << "1 m/s at 1 m/s^2 in 20 ms cycles";
  EXPECT_EQ(out.omega_rps, 0.0);
  EXPECT_TRUE(s.latched() & c.reason);
  EXPECT_EQ(s.active(), 0u);
  // Still latched although everything is healthy again.
  for (int i = 0; i < 100; ++i) out = s.apply(drive(1.0, 0.2), healthy(t += 20 * kMs), 0.02);
  EXPECT_EQ(out.v_mps, 0.0);
  EXPECT_TRUE(s.resume());
  // Ramps up from zero at resume_accel (0.5 m/s^2), keeping the curvature, then follows.
  for (int k = 1; k <= 100; ++k) {
    out = s.apply(drive(1.0, 0.2), healthy(t += 20 * kMs), 0.02);
    ASSERT_NEAR(out.v_mps, 0.01 * k, 1e-9) << k;
    ASSERT_NEAR(out.omega_rps, 0.2 * out.v_mps, 1e-9);
  }
  out = s.apply(drive(0.7, -0.1), healthy(t += 20 * kMs), 0.02);
  EXPECT_EQ(out.v_mps, 0.7);
  EXPECT_EQ(out.omega_rps, -0.1);
}

INSTANTIATE_TEST_SUITE_P(
    SafetySupervisor, EveryReason,
    ::testing::Values(
        Case{"stale", stop_reason::kEstimateStale,
             [](SafetyInputs& i) { i.estimate_t = i.now - 1500 * kMs; }},
        Case{"no estimate", stop_reason::kEstimateStale, [](SafetyInputs& i) { i.estimate_t = 0; }},
        Case{"unsafe", stop_reason::kEstimateUnsafe,
             [](SafetyInputs& i) { i.estimate_safe = false; }},
        Case{"sigma", stop_reason::kEstimateUnsafe,
             [](SafetyInputs& i) { i.position_sigma_m = 0.6; }},
        Case{"fault", stop_reason::kDriveFault, [](SafetyInputs& i) { i.drive_fault = true; }},
        Case{"heartbeat", stop_reason::kHeartbeatLost,
             [](SafetyInputs& i) { i.drive_heartbeat_lost = true; }},
        Case{"bus-off", stop_reason::kBusOff, [](SafetyInputs& i) { i.bus_off = true; }},
        Case{"deadman", stop_reason::kDeadmanReleased,
             [](SafetyInputs& i) { i.deadman_pressed = false; }},
        Case{"tracker", stop_reason::kTrackerFault,
             [](SafetyInputs& i) { i.tracker_fault = true; }},
        Case{"invalid", stop_reason::kEstimateInvalid,
             [](SafetyInputs& i) { i.estimate_valid = false; }},
        Case{"NaN sigma", stop_reason::kEstimateUnsafe,
             [](SafetyInputs& i) { i.position_sigma_m = std::nan(""); }},
        Case{"not localized", stop_reason::kNotLocalized,
             [](SafetyInputs& i) { i.localized = false; }},
        Case{"send failures", stop_reason::kCanSendFailed,
             [](SafetyInputs& i) { i.can_send_failed = true; }},
        Case{"flood", stop_reason::kCanFlood, [](SafetyInputs& i) { i.can_flood = true; }},
        Case{"feedback lost", stop_reason::kFeedbackLost,
             [](SafetyInputs& i) { i.drive_feedback_lost = true; }},
        Case{"camera frozen", stop_reason::kCameraFrozen,
             [](SafetyInputs& i) { i.camera_frozen = true; }},
        Case{"odometry mismatch", stop_reason::kOdometryMismatch,
             [](SafetyInputs& i) { i.odometry_mismatch = true; }},
        Case{"drives not ready", stop_reason::kDrivesNotReady,
             [](SafetyInputs& i) { i.drives_ready = false; }},
        Case{"arrived in the future", stop_reason::kEstimateStale,
             [](SafetyInputs& i) { i.estimate_t = i.now + 5000 * kMs; }}),
    [](const auto& info) {
      std::string n = info.param.name;
      for (auto& ch : n)
        if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
      return n;
    });

TEST(SafetySupervisor, RefusesToResumeWhileAReasonIsActive) {
  SafetySupervisor s(config());
  SafetyInputs in = healthy(1000 * kMs);
  in.bus_off = true;
  s.apply(drive(0.5, 0), in, 0.02);
  EXPECT_FALSE(s.resume());
  s.apply(drive(0.5, 0), in, 0.02);
  EXPECT_FALSE(s.resume());
  EXPECT_TRUE(s.stopping());
}

TEST(SafetySupervisor, OperatorStopAndSpinInPlaceRamp) {
  SafetySupervisor s(config());
  msg::MonoNs t = 1000 * kMs;
  s.apply(drive(0.0, 1.0), healthy(t), 0.02);
  s.stop();
  auto out = s.apply(drive(0.0, 1.0), healthy(t += 20 * kMs), 0.02);
  EXPECT_NEAR(out.omega_rps, 1.0 - 2.0 * 0.02, 1e-12);  // yaw ramp 2 rad/s^2
  EXPECT_TRUE(s.latched() & stop_reason::kOperatorStop);
}

TEST(SafetySupervisor, ManualDrivingDoesNotNeedAnEstimate) {
  SafetySupervisor s(config());
  SafetyInputs in = healthy(1000 * kMs);
  in.estimate_t = 0;
  in.estimate_valid = false;
  in.localized = false;
  in.need_estimate = false;
  EXPECT_EQ(s.apply(drive(0.3, 0), in, 0.02).v_mps, 0.3);
  in.drives_ready = false;  // but every drive enabled, always
  EXPECT_LT(s.apply(drive(0.3, 0), in, 0.02).v_mps, 0.3);
  EXPECT_TRUE(s.active() & stop_reason::kDrivesNotReady);
}

TEST(SafetySupervisor, EveryReasonHasAName) {
  char buf[512];
  const std::uint32_t all = (1u << stop_reason::kCount) - 1;
  format_stop_reasons(all, buf, sizeof buf);
  int names = 1;
  for (const char* c = buf; *c; ++c) names += *c == '|';
  EXPECT_EQ(names, static_cast<int>(stop_reason::kCount)) << buf;
  EXPECT_NE(std::strstr(buf, "estimate-invalid"), nullptr) << buf;
  EXPECT_NE(std::strstr(buf, "drives-not-ready"), nullptr) << buf;
}

TEST(SafetySupervisor, ShutdownStaysActiveSoNoResumeRestartsTheRobot) {
  SafetySupervisor s(config());
  msg::MonoNs t = 1000 * kMs;
  s.apply(drive(0.5, 0), healthy(t), 0.02);
  s.shutdown();
  auto out = s.apply(drive(0.5, 0), healthy(t += 20 * kMs), 0.02);
  EXPECT_NEAR(out.v_mps, 0.5 - 0.02, 1e-12);
  EXPECT_TRUE(s.active() & stop_reason::kShutdown);
  EXPECT_FALSE(s.resume());
  for (int i = 0; i < 100; ++i) out = s.apply(drive(0.5, 0), healthy(t += 20 * kMs), 0.02);
  EXPECT_EQ(out.v_mps, 0.0);
  EXPECT_FALSE(s.resume());
}

TEST(SafetySupervisor, FormatsReasonsWithoutAllocating) {
  char buf[96];
  test::AllocCounter c;
  format_stop_reasons(stop_reason::kEstimateStale | stop_reason::kBusOff, buf, sizeof buf);
  SafetySupervisor s(config());
  for (int i = 0; i < 100; ++i) s.apply(drive(1, 0), healthy(1000 * kMs + i * 20 * kMs), 0.02);
  EXPECT_EQ(c.count(), 0u);
  EXPECT_STREQ(buf, "estimate-stale|bus-off");
}

}  // namespace
}  // namespace relazy::control
