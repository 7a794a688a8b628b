// MotorThread driven by a joystick (teach), through the JoystickState mailbox a JoystickThread
// writes: the motor thread never reads the device. Two emulated drives sit on an in-process CAN
// bus pair; time is simulated (the joystick's heartbeat is stamped on the same clock). Proves:
// the sticks drive only with their dead-man button held; a reader that stops publishing reads as
// released; safety.deadman_* (a second device) stops the robot with a ramp and holds until an
// explicit resume.
#include <gtest/gtest.h>

#include <cmath>
#include <deque>

#include "src/app/joystick_thread.hpp"
#include "src/app/motor_thread.hpp"
#include "tools/sim/drive_emulator.hpp"

namespace relazy::app {
namespace {

constexpr std::int64_t kMs = 1'000'000;
constexpr std::int64_t kS = 1'000'000'000;

// One end of a lossless in-process CAN bus: send() appends to the peer's inbox.
class PairBus final : public hal::can::CanBus {
 public:
  PairBus* peer = nullptr;
  hal::can::CanStatus send(const msg::CanFrame& f, msg::MonoNs) override {
    peer->inbox_.push_back(f);
    return hal::can::CanStatus::ok;
  }
  hal::can::CanStatus receive(msg::CanFrame& out, std::int64_t) override {
    if (inbox_.empty()) return hal::can::CanStatus::timeout;
    out = inbox_.front();
    inbox_.pop_front();
    return hal::can::CanStatus::ok;
  }
  bool set_filters(std::span<const hal::can::CanFilter>) override { return true; }
  int fd() const override { return -1; }

 private:
  std::deque<msg::CanFrame> inbox_;
};

constexpr double kUnitsPerMps = 4096.0 * 20.0 / (2 * M_PI * 0.165);

struct JoystickRig {
  explicit JoystickRig(bool deadman_device) {
    master_bus.peer = &device_bus;
    device_bus.peer = &master_bus;
    MotorThreadConfig c;
    auto& m = c.master;
    m.n_drives = 2;
    m.drives[0] = control::DriveSpec{1, control::WheelSide::left, false};
    m.drives[1] = control::DriveSpec{2, control::WheelSide::right, true};
    m.gear_ratio = 20.0;
    m.wheel_radius_m = 0.165;
    m.velocity_units_per_rps = 4096.0;
    m.effective_track_width_m = 0.55;
    c.safety.stop_decel_mps2 = 1.0;
    c.joystick.deadzone = 0.0;
    c.joystick.max_speed_mps = 0.5;
    c.deadman.deadman_button = 4;
    c.safety.deadman_required = deadman_device;
    for (std::uint8_t id : {1, 2}) {
      sim::DriveEmulatorConfig dc;
      dc.node_id = id;
      drives.emplace_back(dc);
    }
    net = std::make_unique<sim::DriveNetwork>(device_bus);
    for (auto& d : drives) net->add(d);
    motor = std::make_unique<MotorThread>(c, master_bus, path, estimates, odometry, nullptr,
                                          &stick_box, deadman_device ? &deadman_box : nullptr);
    motor->set_mode(MotorMode::manual);
    net->power_on(t);
    motor->begin(t);
  }
  // 20 ms: the drives in 1 ms steps, the readers' heartbeats (while alive), one motor cycle.
  void cycle() {
    for (int k = 0; k < 20; ++k) {
      t += kMs;
      net->step(t);
    }
    if (stick_alive) {
      stick.t_polled = t;
      stick_box.write(stick);
    }
    deadman.t_polled = t;
    deadman_box.write(deadman);
    motor->cycle(t);
    net->poll(t, 0);
    msg::WheelOdometry o;
    while (odometry.pop(o)) {
    }
  }
  void run_for(std::int64_t ns) {
    for (std::int64_t e = 0; e < ns; e += 20 * kMs) cycle();
  }
  double left_mps() const { return drives[0].velocity_units() / kUnitsPerMps; }
  void full_forward(bool held) {
    stick.connected = true;
    stick.axes[1] = -32767;  // pushed forward
    stick.buttons[0] = held;
  }

  PairBus master_bus, device_bus;
  std::vector<sim::DriveEmulator> drives;
  std::unique_ptr<sim::DriveNetwork> net;
  control::TaughtPath path{1};
  EstimateMailbox estimates;
  OdometryQueue odometry;
  JoystickMailbox stick_box, deadman_box;
  hal::JoystickState stick{}, deadman{};
  bool stick_alive = true;
  std::unique_ptr<MotorThread> motor;
  msg::MonoNs t = 10 * kS;
};

// After a resume the supervisor ramps the command up from zero at tracker.max_accel_mps2
// (0.5 m/s^2): 0.5 m/s is reached after 1 s; a little more so the last step is in.
constexpr msg::MonoNs kRampUp = 1200 * kMs;

TEST(MotorThreadJoystick, SticksDriveOnlyWithTheirDeadmanButtonHeld) {
  JoystickRig rig(false);
  rig.full_forward(false);
  rig.run_for(1 * kS);
  rig.motor->request_resume();
  rig.run_for(1 * kS);
  ASSERT_TRUE(rig.motor->stats().drives_enabled.load());
  EXPECT_EQ(rig.motor->stats().stop_reasons.load(), 0u);
  EXPECT_EQ(rig.motor->last_command().v_mps, 0.0) << "moved without the button held";
  rig.full_forward(true);
  rig.run_for(1 * kS);
  EXPECT_NEAR(rig.motor->last_command().v_mps, 0.5, 1e-9);
  EXPECT_NEAR(rig.left_mps(), 0.5, 0.01);
  rig.full_forward(false);
  rig.run_for(500 * kMs);
  EXPECT_EQ(rig.motor->last_command().v_mps, 0.0);
  EXPECT_LT(std::abs(rig.left_mps()), 0.01);
}

TEST(MotorThreadJoystick, AReaderThatStopsPublishingReadsAsReleased) {
  JoystickRig rig(false);
  rig.full_forward(true);
  rig.run_for(1 * kS);
  rig.motor->request_resume();
  rig.run_for(kRampUp);
  ASSERT_NEAR(rig.motor->last_command().v_mps, 0.5, 1e-9);
  rig.stick_alive = false;  // the joystick thread hangs: its last state says "full forward"
  int cycles = 0;
  while (rig.motor->last_command().v_mps > 0 && cycles < 100) {
    rig.cycle();
    ++cycles;
  }
  // hal::JoystickMapping::stale_ns = 0.5 s: the first cycle after it reads zero.
  EXPECT_NEAR(cycles * 20.0, 500.0, 21.0);
}

TEST(MotorThreadJoystick, DeadmanDeviceReleasedStopsWithARampAndHoldsUntilResumed) {
  JoystickRig rig(true);
  rig.full_forward(true);
  rig.deadman.connected = true;
  rig.deadman.buttons[4] = true;
  rig.run_for(1 * kS);
  rig.motor->request_resume();
  rig.run_for(kRampUp);
  ASSERT_NEAR(rig.motor->last_command().v_mps, 0.5, 1e-9);
  rig.deadman.buttons[4] = false;
  int cycles = 0;
  while (rig.motor->last_command().v_mps > 0 && cycles < 100) {
    rig.cycle();
    ++cycles;
  }
  EXPECT_TRUE(rig.motor->stats().stop_reasons.load() & control::stop_reason::kDeadmanReleased);
  EXPECT_NEAR(cycles, 25, 2) << "0.5 m/s at 1 m/s^2 is 0.5 s: a ramp, not a jump";
  rig.deadman.buttons[4] = true;
  rig.run_for(1 * kS);
  EXPECT_EQ(rig.motor->last_command().v_mps, 0.0) << "must not restart by itself";
  rig.motor->request_resume();
  rig.run_for(kRampUp + 300 * kMs);  // the ramp, then the drive's velocity loop
  EXPECT_NEAR(rig.left_mps(), 0.5, 0.02);
  // The dead-man's device unplugged reads as released too.
  rig.deadman.connected = false;
  rig.run_for(1 * kS);
  EXPECT_TRUE(rig.motor->stats().stop_reasons.load() & control::stop_reason::kDeadmanReleased);
  EXPECT_EQ(rig.motor->last_command().v_mps, 0.0);
}

// Repeat, held (no estimate: estimate-stale): the operator holds the joystick's dead-man to move
// the robot by hand, resumes, drives; letting go stops it (latched) and hands it back.
TEST(MotorThreadJoystick, RepeatHeldAtAStopTakesManualMovesWhileTheStickIsHeld) {
  JoystickRig rig(false);
  rig.motor->set_mode(MotorMode::repeat);
  rig.full_forward(false);
  rig.run_for(1 * kS);
  rig.motor->request_resume();  // refused: no estimate
  rig.run_for(3500 * kMs);      // past the 3 s a refused resume is retried
  ASSERT_TRUE(rig.motor->stats().stop_reasons.load() & control::stop_reason::kEstimateStale);
  EXPECT_EQ(rig.motor->last_command().v_mps, 0.0);
  rig.full_forward(true);
  rig.run_for(500 * kMs);
  EXPECT_EQ(rig.motor->stats().manual_overrides.load(), 1u);
  EXPECT_EQ(rig.motor->last_command().v_mps, 0.0) << "manual moves also wait for a resume";
  rig.motor->request_resume();
  rig.run_for(kRampUp);
  EXPECT_EQ(rig.motor->stats().stop_reasons.load(), 0u);
  EXPECT_NEAR(rig.motor->last_command().v_mps, 0.5, 1e-9);
  EXPECT_NEAR(rig.left_mps(), 0.5, 0.02);
  rig.full_forward(false);  // let go: ramp down, latched, back to the tracker
  int cycles = 0;
  while (rig.motor->last_command().v_mps > 0 && cycles < 100) {
    rig.cycle();
    ++cycles;
  }
  EXPECT_NEAR(cycles, 25, 2) << "0.5 m/s at 1 m/s^2";
  EXPECT_TRUE(rig.motor->stats().stop_reasons.load() & control::stop_reason::kOperatorStop);
  rig.run_for(500 * kMs);
  EXPECT_TRUE(rig.motor->stats().stop_reasons.load() & control::stop_reason::kEstimateStale);
  rig.motor->request_resume();  // still no estimate: the tracker may not drive
  rig.run_for(1 * kS);
  EXPECT_EQ(rig.motor->last_command().v_mps, 0.0);
}

}  // namespace
}  // namespace relazy::app
