// The motor side of the hardware-in-the-loop test on a real kernel CAN stack: relazy's
// MotorThread (its real 50 Hz thread, Cia402Master inside) on socketcan:vcan0 drives two
// emulated CiA 402 drives that run in their own thread on another vcan0 socket, in real time.
// Boot and configuration, enable, a velocity profile, a drive fault, a drive's heartbeat lost
// and relazy's heartbeat lost. `make vcan-test` runs this in a qemu VM (software emulation:
// the tolerances on time are for a slow, loaded CPU; the checks on motion are not loosened).
// Skips where the kernel has no CAN, saying so.
#include <gtest/gtest.h>
#include <time.h>

#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <thread>

#include "control/drive/cia402_master.hpp"
#include "hal/can/socketcan_bus.hpp"
#include "src/app/motor_thread.hpp"
#include "tools/sim/drive_emulator.hpp"

namespace relazy {
namespace {

using control::canopen::Cia402State;
constexpr std::int64_t kMs = 1'000'000;
constexpr double kPi = 3.14159265358979323846;

#define RELAZY_REQUIRE_VCAN0()                                                               \
  do {                                                                                       \
    if (hal::can::kernel_can_errno() != 0)                                                   \
      GTEST_SKIP() << "kernel has no AF_CAN (make vcan-test runs this in a VM)";             \
    std::string err_;                                                                        \
    if (!hal::can::SocketCanBus::open("vcan0", &err_)) GTEST_SKIP() << "no vcan0: " << err_; \
  } while (0)

control::Cia402MasterConfig master_config() {
  control::Cia402MasterConfig c;
  c.n_drives = 2;
  c.drives[0] = control::DriveSpec{1, control::WheelSide::left, false};
  c.drives[1] = control::DriveSpec{2, control::WheelSide::right, true};
  c.gear_ratio = 20.0;
  c.wheel_radius_m = 0.165;
  c.velocity_units_per_rps = 4096.0;
  c.effective_track_width_m = 0.55;
  // Heartbeats and the drives' command watchdog with room for the emulated CPU's stalls (in a
  // TCG guest on a loaded 2-core host a thread was seen to stop for 0.5 s): 500 ms heartbeats,
  // missed after three periods, commands stale after 1.5 s. The robot's 100 ms / 1.5 are
  // checked by tests/control/drive in lockstep.
  c.heartbeat_ms = 500;
  c.drive_heartbeat_ms = 500;
  c.consumer_factor = 3.0;
  c.rpdo_deadline_ms = 1500;
  return c;
}

// Wheel surface speed of drive i from its motor velocity (the drive's own units).
double wheel_mps(const control::Cia402MasterConfig& c, std::size_t i, double units) {
  const double motor_rps = units / c.velocity_units_per_rps;
  const double w = motor_rps / c.gear_ratio * 2 * kPi * c.wheel_radius_m;
  return c.drives[i].inverted ? -w : w;
}

// Two emulated drives on their own vcan0 socket, in their own thread (as a real drive is its
// own computer). Requests from the test are applied by that thread; their state is read only
// through the atomics, or after stop().
class Drives {
 public:
  explicit Drives(const control::Cia402MasterConfig& mc) : mc_(mc) {
    std::string err;
    bus_ = hal::can::SocketCanBus::open("vcan0", &err);
    EXPECT_TRUE(bus_) << err;
    net_ = std::make_unique<sim::DriveNetwork>(*bus_);
    for (std::size_t i = 0; i < 2; ++i) {
      sim::DriveEmulatorConfig dc;
      dc.node_id = mc.drives[i].node_id;
      dc.max_accel_units_s2 =
          2.0 / (2 * kPi * mc.wheel_radius_m) * mc.gear_ratio * mc.velocity_units_per_rps;
      drives_[i] = std::make_unique<sim::DriveEmulator>(dc);
      net_->add(*drives_[i]);
    }
  }
  ~Drives() { stop(); }

  void start() {
    run_ = true;
    thread_ = std::thread([this] {
      net_->power_on(msg::mono_now_ns());
      while (run_.load()) {
        net_->poll(msg::mono_now_ns(), 1 * kMs);
        const msg::MonoNs now = msg::mono_now_ns();
        const int f = fault_.exchange(-1);
        if (f >= 0) drives_[static_cast<std::size_t>(f)]->inject_fault(0x2310, now, *bus_);
        const int s = silence_.exchange(-1);
        if (s >= 0) drives_[static_cast<std::size_t>(s)]->power_off();
        net_->step(now);
        for (std::size_t i = 0; i < 2; ++i) {
          wheel_[i].store(wheel_mps(mc_, i, drives_[i]->velocity_units()));
          state_[i].store(static_cast<int>(drives_[i]->state()));
        }
      }
    });
  }
  void stop() {
    run_ = false;
    if (thread_.joinable()) thread_.join();
  }
  void inject_fault(int i) { fault_ = i; }  // over-current (EMCY 0x2310)
  void silence(int i) { silence_ = i; }     // powered off: no heartbeat, no TPDO
  double wheel(std::size_t i) const { return wheel_[i].load(); }
  Cia402State state(std::size_t i) const { return static_cast<Cia402State>(state_[i].load()); }
  const sim::DriveEmulator& drive(std::size_t i) const { return *drives_[i]; }  // after stop()

 private:
  control::Cia402MasterConfig mc_;
  std::unique_ptr<hal::can::SocketCanBus> bus_;
  std::unique_ptr<sim::DriveNetwork> net_;
  std::array<std::unique_ptr<sim::DriveEmulator>, 2> drives_;
  std::atomic<bool> run_{false};
  std::atomic<int> fault_{-1}, silence_{-1};
  std::array<std::atomic<double>, 2> wheel_{};
  std::array<std::atomic<int>, 2> state_{};
  std::thread thread_;
};

// relazy's motor thread in manual mode on its own vcan0 socket; the test is the operator
// writing drive commands.
class Robot {
 public:
  Robot() {
    cfg_.master = master_config();
    std::string err;
    bus_ = hal::can::SocketCanBus::open("vcan0", &err);
    EXPECT_TRUE(bus_) << err;
    motor_ =
        std::make_unique<app::MotorThread>(cfg_, *bus_, path_, estimates_, odometry_, &manual_);
    motor_->set_mode(app::MotorMode::manual);
  }
  void start() { motor_->start(); }
  void stop() { motor_->stop(); }

  // Commands (v, omega) every 10 ms until pred() holds or timeout_ns passed.
  template <class Pred>
  bool drive_until(double v, double omega, std::int64_t timeout_ns, Pred&& pred) {
    const msg::MonoNs end = msg::mono_now_ns() + timeout_ns;
    for (;;) {
      command(v, omega);
      if (pred()) return true;
      if (msg::mono_now_ns() > end) return false;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  }
  void drive_for(double v, double omega, std::int64_t ns) {
    drive_until(v, omega, ns, [] { return false; });
  }
  void command(double v, double omega) {
    msg::DriveCommand c;
    c.t_mono = msg::mono_now_ns();
    c.v_mps = v;
    c.omega_rps = omega;
    c.source = msg::CommandSource::joystick;
    manual_.write(c);
    msg::WheelOdometry o;
    while (odometry_.pop(o)) odo_ = o;
  }
  bool enabled() const { return motor_->stats().drives_enabled.load(); }
  bool fault() const { return motor_->stats().drive_fault.load(); }
  // For failure messages, from any thread.
  std::string describe(const Drives& d) const {
    const auto& st = motor_->stats();
    char reasons[128];
    control::format_stop_reasons(st.stop_reasons.load(), reasons, sizeof reasons);
    char buf[320];
    std::snprintf(buf, sizeof buf,
                  "enabled=%d fault=%d stop=[%s] wheels %.3f %.3f m/s, drive states %d %d, "
                  "cycles %llu overruns %llu rx %llu tx %llu tx_failures %llu",
                  enabled(), fault(), reasons, d.wheel(0), d.wheel(1), static_cast<int>(d.state(0)),
                  static_cast<int>(d.state(1)), static_cast<unsigned long long>(st.cycles.load()),
                  static_cast<unsigned long long>(st.overruns.load()),
                  static_cast<unsigned long long>(st.frames_rx.load()),
                  static_cast<unsigned long long>(st.frames_tx.load()),
                  static_cast<unsigned long long>(st.tx_failures.load()));
    return buf;
  }
  const app::MotorThread& motor() const { return *motor_; }
  app::MotorThread& motor() { return *motor_; }
  const msg::WheelOdometry& odometry() const { return odo_; }
  const hal::can::SocketCanBus& bus() const { return *bus_; }

 private:
  app::MotorThreadConfig cfg_;
  std::unique_ptr<hal::can::SocketCanBus> bus_;
  control::TaughtPath path_{16};
  app::EstimateMailbox estimates_;
  app::OdometryQueue odometry_;
  app::Mailbox<msg::DriveCommand> manual_;
  std::unique_ptr<app::MotorThread> motor_;
  msg::WheelOdometry odo_{};
};

constexpr std::int64_t kBootNs = 30'000 * kMs;  // SDO configuration on an emulated, loaded CPU
constexpr std::int64_t kSettleNs = 4'000 * kMs;
constexpr double kTolMps = 0.02;

bool near(double a, double b, double tol) {
  return std::abs(a - b) <= tol;
}

void boot_and_resume(Robot& robot, const Drives& drives) {
  robot.start();
  ASSERT_TRUE(robot.drive_until(0, 0, kBootNs, [&] { return robot.enabled(); }))
      << "drives not enabled over vcan0: " << robot.describe(drives);
  robot.motor().request_resume();  // the supervisor starts latched, like after power-up
  robot.drive_for(0, 0, 300 * kMs);
}

TEST(Cia402OverVcan, BootsEnablesFollowsAVelocityProfileAndShutsDown) {
  RELAZY_REQUIRE_VCAN0();
  const auto mc = master_config();
  Drives drives(mc);
  Robot robot;
  drives.start();
  boot_and_resume(robot, drives);
  for (std::size_t i = 0; i < 2; ++i) EXPECT_EQ(drives.state(i), Cia402State::operation_enabled);

  // The profile: straight at 0.5 m/s, a left curve (0.3 m/s, 0.6 rad/s), slower straight, stop.
  struct Segment {
    double v, omega;
  };
  const Segment profile[] = {{0.5, 0.0}, {0.3, 0.6}, {0.2, 0.0}, {0.0, 0.0}};
  for (const Segment& s : profile) {
    const double left = s.v - s.omega * mc.effective_track_width_m / 2;
    const double right = s.v + s.omega * mc.effective_track_width_m / 2;
    const bool reached = robot.drive_until(s.v, s.omega, kSettleNs, [&] {
      return near(drives.wheel(0), left, kTolMps) && near(drives.wheel(1), right, kTolMps);
    });
    EXPECT_TRUE(reached) << "v " << s.v << " omega " << s.omega << ": wanted " << left << ", "
                         << right << " m/s; " << robot.describe(drives);
    robot.drive_for(s.v, s.omega, 500 * kMs);  // and they stay there
    EXPECT_NEAR(drives.wheel(0), left, kTolMps);
    EXPECT_NEAR(drives.wheel(1), right, kTolMps);
    // Odometry comes back over the bus (TPDO1) and matches.
    EXPECT_TRUE(robot.odometry().valid);
    EXPECT_NEAR(robot.odometry().left_mps, left, kTolMps);
    EXPECT_NEAR(robot.odometry().right_mps, right, kTolMps);
    EXPECT_NEAR(robot.odometry().v_mps, s.v, kTolMps);
    EXPECT_NEAR(robot.odometry().omega_rps, s.omega, 2 * kTolMps / mc.effective_track_width_m);
  }
  EXPECT_FALSE(robot.fault());
  robot.stop();  // orderly shutdown: targets 0, disable, NMT stop, heartbeat off
  drives.stop();
  EXPECT_TRUE(robot.motor().shutdown_complete());
  EXPECT_FALSE(robot.motor().master().any_fault());
  EXPECT_EQ(robot.motor().stats().tx_failures.load(), 0u);
  EXPECT_EQ(robot.motor().master().counters().unknown_frames, 0u);
  EXPECT_EQ(robot.motor().master().counters().malformed_frames, 0u);
  EXPECT_EQ(robot.bus().state(), hal::can::BusState::error_active);
  for (std::size_t i = 0; i < 2; ++i) {
    EXPECT_NE(drives.drive(i).state(), Cia402State::operation_enabled) << i;
    EXPECT_EQ(drives.drive(i).sdo_aborts(), 0u) << i;
    std::uint32_t v = 0;
    ASSERT_TRUE(drives.drive(i).read_object(control::canopen::od::kProducerHeartbeat, 0, v));
    EXPECT_EQ(v, mc.drive_heartbeat_ms);  // configured by the master over SDO
  }
}

TEST(Cia402OverVcan, DriveFaultStopsTheOtherDriveUntilAnExplicitResume) {
  RELAZY_REQUIRE_VCAN0();
  Drives drives(master_config());
  Robot robot;
  drives.start();
  boot_and_resume(robot, drives);
  ASSERT_TRUE(robot.drive_until(0.4, 0, kSettleNs, [&] {
    return near(drives.wheel(0), 0.4, kTolMps) && near(drives.wheel(1), 0.4, kTolMps);
  })) << robot.describe(drives);

  drives.inject_fault(0);  // over-current on node 1
  EXPECT_TRUE(robot.drive_until(0.4, 0, 2'000 * kMs, [&] { return robot.fault(); }))
      << robot.describe(drives);
  // Node 2 is stopped by the master although the operator still asks for 0.4 m/s...
  EXPECT_TRUE(robot.drive_until(0.4, 0, 2'000 * kMs, [&] {
    return std::abs(drives.wheel(0)) < 0.005 && std::abs(drives.wheel(1)) < 0.005;
  })) << robot.describe(drives);
  EXPECT_EQ(drives.state(0), Cia402State::fault);
  EXPECT_EQ(drives.state(1), Cia402State::operation_enabled);  // held at zero
  // ...and stays stopped: no automatic recovery.
  robot.drive_for(0.4, 0, 1'000 * kMs);
  EXPECT_TRUE(robot.fault());
  EXPECT_LT(std::abs(drives.wheel(1)), 0.005);

  robot.motor().request_resume();  // the explicit operator command
  EXPECT_TRUE(robot.drive_until(0.4, 0, 10'000 * kMs, [&] {
    return !robot.fault() && robot.enabled();
  })) << robot.describe(drives);
  EXPECT_TRUE(robot.drive_until(0.4, 0, kSettleNs, [&] {
    return near(drives.wheel(0), 0.4, kTolMps) && near(drives.wheel(1), 0.4, kTolMps);
  })) << robot.describe(drives);
  robot.stop();
  drives.stop();
  EXPECT_GE(robot.motor().master().drive(0).emcy_count, 1u);
  EXPECT_GE(drives.drive(0).emcy_sent(), 1u);
}

TEST(Cia402OverVcan, ADrivesLostHeartbeatIsAFaultAndStopsTheOthers) {
  RELAZY_REQUIRE_VCAN0();
  Drives drives(master_config());
  Robot robot;
  drives.start();
  boot_and_resume(robot, drives);
  ASSERT_TRUE(robot.drive_until(0.3, 0, kSettleNs, [&] {
    return near(drives.wheel(0), 0.3, kTolMps) && near(drives.wheel(1), 0.3, kTolMps);
  })) << robot.describe(drives);
  drives.silence(1);  // node 2 loses power: its heartbeat stops
  const msg::MonoNs t_silent = msg::mono_now_ns();
  EXPECT_TRUE(robot.drive_until(0.3, 0, 5'000 * kMs, [&] { return robot.fault(); }))
      << robot.describe(drives);
  const double detect_s = static_cast<double>(msg::mono_now_ns() - t_silent) * 1e-9;
  EXPECT_TRUE(robot.drive_until(0.3, 0, 2'000 * kMs, [&] {
    return std::abs(drives.wheel(0)) < 0.005;
  })) << robot.describe(drives);
  robot.stop();
  drives.stop();
  // A drive that loses power goes silent: its TPDO stops too, so feedback-lost (no TPDO1 for
  // feedback_timeout while enabled) comes before the missed heartbeat (consumer_factor
  // periods); either is the fault. Plus up to one period of ours and the emulated CPU's stalls
  // (up to a second allowed).
  const auto fault = robot.motor().master().drive(1).fault;
  EXPECT_TRUE(fault == control::DriveFault::feedback_lost ||
              fault == control::DriveFault::heartbeat_lost)
      << control::to_string(fault);
  const auto mc = master_config();
  const double missed_s = mc.consumer_factor * mc.drive_heartbeat_ms * 1e-3;
  const double first_s = fault == control::DriveFault::feedback_lost
                             ? static_cast<double>(mc.feedback_timeout_ns) * 1e-9
                             : missed_s - mc.drive_heartbeat_ms * 1e-3;
  EXPECT_GE(detect_s, first_s - static_cast<double>(mc.period_ns) * 1e-9);
  EXPECT_LT(detect_s, missed_s + 1.0);
  EXPECT_EQ(drives.drive(0).target_units(), 0);
}

TEST(Cia402OverVcan, RelazysLostHeartbeatStopsTheDrives) {
  RELAZY_REQUIRE_VCAN0();
  // The master alone, in a 50 Hz loop here, so it can die without an orderly shutdown. The
  // drives' command watchdog is off: only their heartbeat consumer (0x1016) can stop them.
  auto mc = master_config();
  mc.rpdo_deadline_ms = 0;
  Drives drives(mc);
  std::string err;
  auto bus = hal::can::SocketCanBus::open("vcan0", &err);
  ASSERT_TRUE(bus) << err;
  control::Cia402Master master(mc);
  drives.start();
  msg::MonoNs next = msg::mono_now_ns();
  master.start(next);
  auto cycle = [&](msg::MonoNs now) {
    msg::CanFrame f;
    while (bus->receive(f, 0) == hal::can::CanStatus::ok) master.handle_frame(f, now);
    master.update(now);
    for (const auto& o : master.outbox()) bus->send(o, now + 5 * kMs);
    master.clear_outbox();
  };
  auto run_until = [&](std::int64_t ns, auto&& pred) {
    const msg::MonoNs end = msg::mono_now_ns() + ns;
    while (msg::mono_now_ns() < end) {
      next += mc.period_ns;
      timespec ts{static_cast<time_t>(next / 1'000'000'000),
                  static_cast<long>(next % 1'000'000'000)};
      ::clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr);
      const msg::MonoNs now = msg::mono_now_ns();
      if (now - next > mc.period_ns) next = now;
      cycle(now);
      if (pred()) return true;
    }
    return false;
  };
  ASSERT_TRUE(run_until(kBootNs, [&] { return master.all_enabled(); }));
  master.set_wheel_speeds({0.5, 0.5});
  ASSERT_TRUE(run_until(kSettleNs, [&] {
    return near(drives.wheel(0), 0.5, kTolMps) && near(drives.wheel(1), 0.5, kTolMps);
  }));
  // relazy dies right after a heartbeat (nothing more goes out: no RPDO, no SYNC).
  ASSERT_TRUE(run_until(1'000 * kMs, [&] { return master.last_heartbeat_sent() != 0; }));
  const msg::MonoNs hb0 = master.last_heartbeat_sent();
  ASSERT_TRUE(run_until(1'000 * kMs, [&] { return master.last_heartbeat_sent() != hb0; }));
  const msg::MonoNs last_hb = master.last_heartbeat_sent();
  const msg::MonoNs give_up = msg::mono_now_ns() + 8'000 * kMs;
  while (msg::mono_now_ns() < give_up &&
         !(std::abs(drives.wheel(0)) < 0.005 && std::abs(drives.wheel(1)) < 0.005)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  drives.stop();
  for (std::size_t i = 0; i < 2; ++i) {
    const auto& d = drives.drive(i);
    EXPECT_EQ(d.heartbeat_timeouts(), 1u) << i;
    EXPECT_EQ(d.rpdo_timeouts(), 0u) << i;
    EXPECT_NE(d.state(), Cia402State::operation_enabled) << i;  // quick stop (0x6007 = 3)
    EXPECT_LT(std::abs(d.velocity_units()), 1.0) << i;
    // The consumer fires consumer_factor periods (1.5 s) after the last heartbeat: never
    // earlier, and later only by the drive thread's 1 ms poll and the emulated CPU's stalls
    // (up to a second allowed).
    const double period_s = mc.heartbeat_ms * 1e-3;
    const double fired_s = static_cast<double>(d.heartbeat_timeout_at() - last_hb) * 1e-9;
    EXPECT_GE(fired_s, mc.consumer_factor * period_s - 0.005) << i;
    EXPECT_LT(fired_s, mc.consumer_factor * period_s + 1.0) << i;
  }
}

}  // namespace
}  // namespace relazy
