// MotorThread end to end, in lockstep on simulated time: the motor loop (master + tracker +
// safety) on one end of a UDP CAN bus on loopback, emulated drives on the other, a kinematic
// plant moved by the emulated wheel speeds, and "localization" writing the plant's true pose
// into the mailbox every 100 ms. Proves: nothing moves before an explicit resume; the robot
// follows the path; a stale estimate, bus-off or a drive fault ramps it to a stop that holds
// until resumed; the cycle does not allocate.
#include "src/app/motor_thread.hpp"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <cstdio>

#include "hal/can/udp_can_bus.hpp"
#include "tests/control/path_tracker/route.hpp"
#include "tests/support/alloc_counter.hpp"
#include "tools/sim/drive_emulator.hpp"

namespace relazy::app {
namespace {

constexpr std::int64_t kMs = 1'000'000;
constexpr std::int64_t kS = 1'000'000'000;

// Delegates to a UdpCanBus; a non-blocking receive first waits (real time, generous) until
// every frame the other end has sent has arrived, so each cycle sees a complete bus.
class LockstepBus final : public hal::can::CanBus {
 public:
  explicit LockstepBus(hal::can::UdpCanBus& inner) : inner_(inner) {}
  hal::can::CanStatus send(const msg::CanFrame& f, msg::MonoNs deadline) override {
    if (fail_sends) return hal::can::CanStatus::error;  // e.g. ENOBUFS, the interface down
    return inner_.send(f, std::max(deadline, msg::mono_now_ns() + 3 * kS));
  }
  hal::can::CanStatus receive(msg::CanFrame& out, std::int64_t timeout_ns) override {
    if (flood > 0) {  // a babbling node's frames that passed the filters, ahead of the drives'
      --flood;
      out = msg::CanFrame{};
      out.can_id = 0x1AB;
      out.len = 8;
      return hal::can::CanStatus::ok;
    }
    // In 1 ms slices: frames the filters drop arrive without ending a wait.
    const msg::MonoNs give_up = msg::mono_now_ns() + 3 * kS;
    for (;;) {
      const auto s = inner_.stats();
      const bool pending =
          s.rx_frames + s.rx_filtered + s.rx_malformed + s.rx_foreign < expected && !lossy;
      const auto r = inner_.receive(out, pending ? kMs : timeout_ns);
      if (r == hal::can::CanStatus::ok || !pending || msg::mono_now_ns() > give_up) return r;
    }
  }
  bool set_filters(std::span<const hal::can::CanFilter> f) override {
    return inner_.set_filters(f);
  }
  hal::can::BusState state() const override { return inner_.state(); }
  hal::can::CanBusStats stats() const override { return inner_.stats(); }
  int fd() const override { return inner_.fd(); }
  std::uint64_t expected = 0;
  bool fail_sends = false;
  // The OS drops datagrams once the master stops reading (a flood): do not wait for them.
  bool lossy = false;
  std::uint64_t flood = 0;  // synthetic frames still queued

 private:
  hal::can::UdpCanBus& inner_;
};

MotorThreadConfig config(bool start_prior_is_localization = false) {
  MotorThreadConfig c;
  c.start_prior_is_localization = start_prior_is_localization;
  auto& m = c.master;
  m.n_drives = 2;
  m.drives[0] = control::DriveSpec{1, control::WheelSide::left, false};
  m.drives[1] = control::DriveSpec{2, control::WheelSide::right, true};
  m.gear_ratio = 20.0;
  m.wheel_radius_m = 0.165;
  m.velocity_units_per_rps = 4096.0;
  m.effective_track_width_m = 0.55;
  c.safety.stop_decel_mps2 = 1.0;
  return c;
}

Eigen::Matrix4d planar(double x, double y, double yaw) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T(0, 0) = std::cos(yaw);
  T(0, 1) = -std::sin(yaw);
  T(1, 0) = std::sin(yaw);
  T(1, 1) = std::cos(yaw);
  T(0, 3) = x;
  T(1, 3) = y;
  return T;
}

struct Rig {
  explicit Rig(const test::Route& r, bool power_all = true,
               bool start_prior_is_localization = false)
      : route(r), path(4096) {
    const int n = static_cast<int>(route.length() / 0.5);
    for (int i = 0; i <= n; ++i) {
      const auto q = route.at(i * 0.5);
      path.append_pose(q.x, q.y, q.yaw, 1.0);
    }
    std::string err;
    master_udp = hal::can::UdpCanBus::open(0, "127.0.0.1", 9, &err);
    device_bus = hal::can::UdpCanBus::open(0, "127.0.0.1", master_udp->local_port(), &err);
    master_udp->set_peer("127.0.0.1", device_bus->local_port(), &err);
    lock = std::make_unique<LockstepBus>(*master_udp);
    net = std::make_unique<sim::DriveNetwork>(*device_bus);
    const auto c = config(start_prior_is_localization);
    drives.reserve(2);  // the network keeps pointers
    for (std::size_t i = 0; i < 2; ++i) {
      sim::DriveEmulatorConfig dc;
      dc.node_id = c.master.drives[i].node_id;
      dc.max_accel_units_s2 = 2.0 / (2 * M_PI * 0.165) * 20.0 * 4096.0;
      drives.emplace_back(dc);
    }
    for (auto& d : drives) net->add(d);
    motor = std::make_unique<MotorThread>(c, *lock, path, estimates, odometry);
    if (power_all)
      net->power_on(t);
    else
      drives[0].power_on(t, *device_bus);  // drive 1 boots when the test says
    motor->begin(t);
    deliver();
  }

  void deliver() {
    const msg::MonoNs give_up = msg::mono_now_ns() + 3 * kS;
    msg::CanFrame f;
    auto arrived = [&] {
      const auto s = device_bus->stats();
      return s.rx_frames + s.rx_filtered + s.rx_malformed + s.rx_foreign;
    };
    while (arrived() < master_udp->stats().tx_frames && msg::mono_now_ns() < give_up) {
      if (device_bus->receive(f, 5 * kMs) == hal::can::CanStatus::ok) net->handle_frame(f, t);
    }
    while (device_bus->receive(f, 0) == hal::can::CanStatus::ok) net->handle_frame(f, t);
  }

  double wheel_mps(std::size_t i) const {
    double u = drives[i].velocity_units() / 4096.0 / 20.0 * 2 * M_PI * 0.165;
    return i == 1 ? -u : u;
  }

  // 20 ms: plant in 1 ms steps from the emulated wheels, keyframes every 100 ms, one cycle.
  void cycle() {
    for (int k = 0; k < 20; ++k) {
      t += kMs;
      net->step(t);
      const double vl = wheel_mps(0), vr = wheel_mps(1);
      const double v = 0.5 * (vl + vr), w = (vr - vl) / 0.55;
      x += v * std::cos(yaw) * 1e-3;
      y += v * std::sin(yaw) * 1e-3;
      yaw += w * 1e-3;
      if (localize && t % (100 * kMs) == 0) publish();
    }
    msg::CanFrame babble;  // another node on the robot's bus, real frames over the wire
    babble.can_id = 0x1A1;
    babble.len = 8;
    for (std::uint64_t k = 0; k < foreign_per_cycle; ++k)
      device_bus->send(babble, msg::mono_now_ns() + 3 * kS);
    lock->expected = device_bus->stats().tx_frames;
    lock->flood += flood_per_cycle;
    motor->cycle(t);
    deliver();
    msg::WheelOdometry o;
    while (odometry.pop(o)) ++odometry_seen;
  }
  void run_for(std::int64_t ns) {
    for (std::int64_t e = 0; e < ns; e += 20 * kMs) cycle();
  }
  void publish() { publish_estimate(estimates, truth()); }
  msg::LocalizationEstimate truth() const {
    std::size_t m = 0;
    double best = 1e300;
    for (std::size_t i = 0; i < path.size(); ++i) {
      const double d = std::hypot(path.vertex(i).x - x, path.vertex(i).y - y);
      if (d < best) best = d, m = i;
    }
    msg::LocalizationEstimate e;
    e.t_mono = t;
    e.vertex_index = static_cast<std::uint32_t>(m);
    const auto& v = path.vertex(m);
    const Eigen::Matrix4d T_0q = planar(x, y, yaw), T_0m = planar(v.x, v.y, v.yaw);
    e.T_qm = T_0q.inverse() * T_0m;
    e.cov_T_qm = Eigen::Matrix<double, 6, 6>::Identity() * 1e-4;
    e.source = source;
    e.safe = true;
    return e;
  }

  test::Route route;
  control::TaughtPath path;
  std::unique_ptr<hal::can::UdpCanBus> master_udp, device_bus;
  std::unique_ptr<LockstepBus> lock;
  std::unique_ptr<sim::DriveNetwork> net;
  std::vector<sim::DriveEmulator> drives;
  EstimateMailbox estimates;
  OdometryQueue odometry;
  std::unique_ptr<MotorThread> motor;
  msg::MonoNs t = 10 * kS;
  double x = 0.05, y = 0.0, yaw = 0.0;
  bool localize = true;
  std::uint64_t flood_per_cycle = 0;    // injected past the acceptance filters
  std::uint64_t foreign_per_cycle = 0;  // sent by a foreign node, met by the filters
  msg::LocalizationSource source = msg::LocalizationSource::vision;
  std::uint64_t odometry_seen = 0;
};

TEST(MotorThread, DrivesTheTaughtPathOnlyAfterAnExplicitResume) {
  Rig rig(test::Route({{12, 0}, {5 * M_PI / 2, 0.2}, {10, 0}}));
  rig.run_for(2 * kS);
  EXPECT_TRUE(rig.motor->master().all_enabled());
  EXPECT_NEAR(rig.x, 0.05, 1e-6) << "moved before resume";
  EXPECT_TRUE(rig.motor->safety().latched() & control::stop_reason::kOperatorStop);
  rig.motor->request_resume();
  double worst = 0;
  for (int k = 0;
       k < 3000 && rig.motor->tracker().status().mode != control::TrackerStatus::Mode::finished;
       ++k) {
    rig.cycle();
    if (rig.motor->tracker().status().s_m > 4.0)
      worst = std::max(worst, std::abs(rig.route.signed_distance(rig.x, rig.y)));
  }
  EXPECT_EQ(rig.motor->tracker().status().mode, control::TrackerStatus::Mode::finished);
  EXPECT_LT(worst, 0.05) << "lateral error vs the analytic route";
  std::printf("motor loop end to end: worst lateral %.4f m after 4 m\n", worst);
  const auto& end = rig.path.vertex(rig.path.size() - 1);  // stops at the last vertex
  EXPECT_LT(std::hypot(rig.x - end.x, rig.y - end.y), 0.10);
  EXPECT_GT(rig.odometry_seen, 1000u);
  EXPECT_EQ(rig.motor->stats().tx_failures.load(), 0u);
}

TEST(MotorThread, StaleEstimateStopsWithARampAndHoldsUntilResumed) {
  Rig rig(test::Route({{60, 0}}));
  rig.run_for(1 * kS);
  rig.motor->request_resume();
  rig.run_for(4 * kS);
  ASSERT_NEAR(rig.motor->last_command().v_mps, 1.0, 1e-6);
  rig.localize = false;
  int cycles_to_stop = 0;
  rig.run_for(1 * kS);  // estimate_timeout_s = 1.0
  while (rig.motor->last_command().v_mps > 0 && cycles_to_stop < 500) {
    rig.cycle();
    ++cycles_to_stop;
  }
  EXPECT_TRUE(rig.motor->safety().latched() & control::stop_reason::kEstimateStale);
  EXPECT_NEAR(cycles_to_stop, 50, 3) << "1 m/s at 1 m/s^2";
  rig.run_for(500 * kMs);
  EXPECT_LT(std::abs(rig.wheel_mps(0)), 1e-3);
  rig.localize = true;
  rig.run_for(2 * kS);
  EXPECT_EQ(rig.motor->last_command().v_mps, 0.0) << "must not restart by itself";
  rig.motor->request_resume();
  rig.run_for(3 * kS);
  EXPECT_GT(rig.wheel_mps(0), 0.5);
}

TEST(MotorThread, BusOffAndDriveFaultStopTheRobot) {
  Rig rig(test::Route({{60, 0}}));
  rig.run_for(1 * kS);
  rig.motor->request_resume();
  rig.run_for(3 * kS);
  ASSERT_GT(rig.wheel_mps(0), 0.5);
  // A cannelloni bridge forwards the controller's bus-off error frame.
  msg::CanFrame busoff;
  busoff.can_id = msg::CanFrame::kErrFlag | 0x40;
  busoff.len = 8;
  ASSERT_EQ(rig.device_bus->send(busoff, msg::mono_now_ns() + 3 * kS), hal::can::CanStatus::ok);
  rig.run_for(2 * kS);
  EXPECT_TRUE(rig.motor->safety().latched() & control::stop_reason::kBusOff);
  EXPECT_LT(std::abs(rig.wheel_mps(0)), 1e-3);
  msg::CanFrame restarted;
  restarted.can_id = msg::CanFrame::kErrFlag | 0x100;
  restarted.len = 8;
  ASSERT_EQ(rig.device_bus->send(restarted, msg::mono_now_ns() + 3 * kS), hal::can::CanStatus::ok);
  rig.run_for(100 * kMs);
  rig.motor->request_resume();
  rig.run_for(3 * kS);
  ASSERT_GT(rig.wheel_mps(0), 0.5);

  rig.drives[1].inject_fault(0x2310, rig.t, *rig.device_bus);
  rig.run_for(2 * kS);
  EXPECT_TRUE(rig.motor->safety().latched() & control::stop_reason::kDriveFault);
  EXPECT_LT(std::abs(rig.wheel_mps(0)), 1e-3);
  rig.motor->request_resume();  // clears the drive fault, re-enables, then releases
  rig.run_for(4 * kS);
  EXPECT_EQ(rig.motor->stats().resume_refused.load(), 0u) << "it waited for the re-enable";
  EXPECT_FALSE(rig.motor->master().any_fault());
  EXPECT_GT(rig.wheel_mps(0), 0.5);
  EXPECT_GT(rig.wheel_mps(1), 0.5);
}

// Issue 16 item 1: a NaN estimate (once, mid-route) stops the robot with a ramp, although the
// localizer calls it safe and its sigma looks like 0; the next finite estimates are tracked again
// after the operator's resume.
TEST(MotorThread, NonFiniteEstimateStopsAndTheTrackerRecovers) {
  Rig rig(test::Route({{60, 0}}));
  rig.run_for(1 * kS);
  rig.motor->request_resume();
  rig.run_for(4 * kS);
  ASSERT_NEAR(rig.motor->last_command().v_mps, 1.0, 1e-6);
  rig.localize = false;
  msg::LocalizationEstimate bad = rig.truth();
  bad.cov_T_qm(0, 0) = std::nan("");
  bad.T_qm(1, 3) = std::nan("");
  publish_estimate(rig.estimates, bad);
  rig.cycle();
  EXPECT_TRUE(rig.motor->safety().latched() & control::stop_reason::kEstimateInvalid);
  EXPECT_EQ(rig.motor->stats().estimates_invalid.load(), 1u);
  EXPECT_NEAR(rig.motor->last_command().v_mps, 1.0 - 0.02, 1e-9) << "ramps at stop_decel";
  rig.localize = true;
  rig.run_for(2 * kS);
  EXPECT_EQ(rig.motor->last_command().v_mps, 0.0);
  EXPECT_LT(std::abs(rig.wheel_mps(0)), 1e-3);
  EXPECT_TRUE(rig.motor->safety().latched() & control::stop_reason::kEstimateInvalid);
  rig.motor->request_resume();
  rig.run_for(4 * kS);
  EXPECT_EQ(rig.motor->safety().latched(), 0u);
  EXPECT_EQ(rig.motor->tracker().status().mode, control::TrackerStatus::Mode::tracking);
  EXPECT_LT(std::abs(rig.motor->tracker().status().lateral_m), 0.05);
  EXPECT_GT(rig.wheel_mps(0), 0.5);
  EXPECT_LT(std::abs(rig.route.signed_distance(rig.x, rig.y)), 0.05);
}

// Issue 16 item 2: the writer's stamp is not trusted. A future-stamped estimate is refused and
// does not stop the tracker from taking the honest ones after it; if only future-stamped (or
// too old) estimates arrive, the robot stops as for no estimate at all.
TEST(MotorThread, EstimatesAgeOnTheMotorClockAndOutOfRangeStampsAreRefused) {
  Rig rig(test::Route({{80, 0}}));
  rig.run_for(1 * kS);
  rig.motor->request_resume();
  rig.run_for(3 * kS);
  ASSERT_NEAR(rig.motor->last_command().v_mps, 1.0, 1e-6);
  msg::LocalizationEstimate future = rig.truth();
  future.t_mono = rig.t + 5 * kS;
  publish_estimate(rig.estimates, future);
  const std::uint64_t taken = rig.motor->stats().estimates.load();
  rig.run_for(2 * kS);  // honest estimates keep coming
  EXPECT_EQ(rig.motor->stats().estimates_refused.load(), 1u);
  EXPECT_GE(rig.motor->stats().estimates.load(), taken + 19) << "the tracker froze";
  EXPECT_EQ(rig.motor->safety().latched(), 0u);
  EXPECT_NEAR(rig.motor->last_command().v_mps, 1.0, 1e-6);

  // Only future-stamped estimates from now on (a writer whose clock jumped): stale after 1 s.
  rig.localize = false;
  int cycles = 0;
  while (rig.motor->last_command().v_mps >= 1.0 - 1e-9 && cycles < 500) {
    if (cycles % 5 == 0) {
      msg::LocalizationEstimate e = rig.truth();
      e.t_mono = rig.t + 3 * kS;
      publish_estimate(rig.estimates, e);
    }
    rig.cycle();
    ++cycles;
  }
  EXPECT_TRUE(rig.motor->safety().latched() & control::stop_reason::kEstimateStale);
  EXPECT_NEAR(cycles, 50, 6) << "estimate_timeout_s = 1 after the last accepted estimate";
  EXPECT_GE(rig.motor->stats().estimates_refused.load(), 10u);

  // Too old to carry forward: refused as well.
  const std::uint64_t refused = rig.motor->stats().estimates_refused.load();
  msg::LocalizationEstimate old = rig.truth();
  old.t_mono = rig.t - 2 * kS;
  publish_estimate(rig.estimates, old);
  rig.cycle();
  EXPECT_EQ(rig.motor->stats().estimates_refused.load(), refused + 1);
  rig.run_for(2 * kS);
  EXPECT_LT(std::abs(rig.wheel_mps(0)), 1e-3);
}

// Issue 16 item 3: one drive booting late holds both at zero (drives-not-ready), a resume asked
// for meanwhile does not start the robot, and once all are enabled an explicit resume does.
TEST(MotorThread, OneDriveBootingLateHoldsTheRobot) {
  Rig rig(test::Route({{60, 0}}), /*power_all=*/false);
  rig.run_for(1 * kS);
  EXPECT_EQ(rig.motor->master().drive(0).link, control::DriveLink::enabled);
  EXPECT_FALSE(rig.motor->master().all_enabled());
  rig.motor->request_resume();
  rig.run_for(3500 * kMs);  // longer than the resume window (3 s)
  EXPECT_TRUE(rig.motor->safety().active() & control::stop_reason::kDrivesNotReady);
  EXPECT_TRUE(rig.motor->safety().stopping());
  EXPECT_EQ(rig.motor->master().drive(0).target_units, 0);
  EXPECT_NEAR(rig.x, 0.05, 1e-6) << "one track drove while the other booted";
  rig.drives[1].power_on(rig.t, *rig.device_bus);
  rig.run_for(2 * kS);
  ASSERT_TRUE(rig.motor->master().all_enabled());
  EXPECT_NEAR(rig.x, 0.05, 1e-6) << "must not start without a new resume";
  EXPECT_TRUE(rig.motor->safety().latched() & control::stop_reason::kDrivesNotReady);
  rig.motor->request_resume();
  rig.run_for(3 * kS);
  EXPECT_EQ(rig.motor->safety().latched(), 0u);
  EXPECT_GT(rig.wheel_mps(0), 0.5);
  EXPECT_GT(rig.wheel_mps(1), 0.5);
}

// Issue 16 item 8: shutdown stops the motors first. The command ramps to zero at stop_decel
// (the drives are not simply told 0), then the CANopen phases run to completion; no resume.
TEST(MotorThread, ShutdownRampsToZeroThenDisablesTheDrives) {
  Rig rig(test::Route({{60, 0}}));
  rig.run_for(1 * kS);
  rig.motor->request_resume();
  rig.run_for(4 * kS);
  ASSERT_NEAR(rig.motor->last_command().v_mps, 1.0, 1e-6);
  rig.motor->request_shutdown();
  rig.cycle();
  EXPECT_TRUE(rig.motor->safety().latched() & control::stop_reason::kShutdown);
  EXPECT_NEAR(rig.motor->last_command().v_mps, 1.0 - 0.02, 1e-9);
  EXPECT_NE(rig.motor->master().drive(0).target_units, 0) << "drives stopped without a ramp";
  rig.motor->request_resume();  // refused: shutdown stays active
  double prev = rig.wheel_mps(0), worst_decel = 0;
  int cycles = 1;
  while (!rig.motor->shutdown_complete() && cycles < 500) {
    rig.cycle();
    ++cycles;
    worst_decel = std::max(worst_decel, (prev - rig.wheel_mps(0)) / 0.02);
    prev = rig.wheel_mps(0);
    EXPECT_LE(rig.motor->last_command().v_mps, std::max(0.0, 1.0 - 0.02 * cycles) + 1e-9);
  }
  ASSERT_TRUE(rig.motor->shutdown_complete());
  EXPECT_LT(cycles * 20 * kMs, rig.motor->shutdown_bound_ns());
  EXPECT_LT(worst_decel, 1.2) << "m/s^2 at the wheel; stop_decel is 1";
  EXPECT_GE(cycles, 50) << "1 m/s at 1 m/s^2";
  for (std::size_t i = 0; i < 2; ++i) {
    EXPECT_LT(std::abs(rig.wheel_mps(i)), 1e-3);
    EXPECT_NE(rig.drives[i].state(), sim::DriveEmulator::State::operation_enabled);
    EXPECT_EQ(rig.drives[i].nmt(), sim::DriveEmulator::Nmt::stopped);
  }
  EXPECT_TRUE(rig.motor->safety().stopping());
}

// Issue 16 item 9: persistent send failures used to be only counted.
TEST(MotorThread, PersistentSendFailuresStopTheRobot) {
  Rig rig(test::Route({{60, 0}}));
  rig.run_for(1 * kS);
  rig.motor->request_resume();
  rig.run_for(3 * kS);
  ASSERT_GT(rig.wheel_mps(0), 0.5);
  rig.lock->fail_sends = true;
  int cycles = 0;
  while (!(rig.motor->safety().latched() & control::stop_reason::kCanSendFailed) && cycles < 50) {
    rig.cycle();
    ++cycles;
  }
  EXPECT_TRUE(rig.motor->safety().latched() & control::stop_reason::kCanSendFailed);
  EXPECT_LE(cycles, 5) << "10 failed frames at ~3 frames per cycle, plus one cycle";
  EXPECT_GE(rig.motor->stats().tx_failures.load(), 10u);
  rig.run_for(1 * kS);
  rig.lock->fail_sends = false;  // the interface comes back
  rig.run_for(2 * kS);
  EXPECT_LT(std::abs(rig.wheel_mps(0)), 1e-3) << "the drives stopped (their watchdogs)";
  EXPECT_EQ(rig.motor->last_command().v_mps, 0.0) << "held until resumed";
  rig.motor->request_resume();  // also clears the drives' heartbeat faults
  rig.run_for(4 * kS);
  EXPECT_EQ(rig.motor->safety().latched(), 0u);
  EXPECT_GT(rig.wheel_mps(0), 0.5);
}

// A foreign node babbling on the robot's bus, more frames every cycle than max_rx_frames: the
// acceptance filters (the drives' node IDs) keep it out of the receive queue, so the drives'
// feedback neither waits behind it nor loses the per-cycle bound to it, and nothing stops.
// (Without them every cycle hit the bound: a can-flood stop after 25 cycles, or a feedback-lost
// one first when the TPDOs waited more than 200 ms behind the flood.)
TEST(MotorThread, AForeignNodeBabblingOnTheBusNeverReachesTheCycle) {
  Rig rig(test::Route({{60, 0}}));
  EXPECT_EQ(rig.motor->stats().rx_filters.load(), 2u);
  rig.run_for(1 * kS);
  rig.motor->request_resume();
  rig.run_for(3 * kS);
  ASSERT_GT(rig.wheel_mps(0), 0.5);
  const std::uint64_t rx0 = rig.motor->stats().frames_rx.load();
  rig.foreign_per_cycle = 100;
  rig.run_for(2 * kS);
  EXPECT_EQ(rig.motor->safety().latched(), 0u);
  EXPECT_EQ(rig.motor->stats().rx_limited_cycles.load(), 0u);
  EXPECT_EQ(rig.motor->stats().rx_filtered.load(), 100u * 100u) << "every foreign frame, no other";
  EXPECT_LT(rig.motor->stats().frames_rx.load() - rx0, 100u * 10u) << "the drives' frames only";
  EXPECT_GT(rig.wheel_mps(0), 0.5);
}

// Issue 16 item 9 / "UDP CAN": frames handled per cycle are bounded; a flood that persists stops
// (a babbling node on an accepted COB-ID, or a bus whose filters were refused).
TEST(MotorThread, ACanFloodIsBoundedPerCycleAndStopsTheRobot) {
  Rig rig(test::Route({{60, 0}}));
  rig.run_for(1 * kS);
  rig.motor->request_resume();
  rig.run_for(3 * kS);
  ASSERT_GT(rig.wheel_mps(0), 0.5);
  // A short burst (two cycles at the bound; flood_cycles is 25) is only counted.
  rig.lock->flood = 64 * 2;
  rig.run_for(400 * kMs);
  EXPECT_EQ(rig.motor->stats().rx_limited_cycles.load(), 2u);
  EXPECT_EQ(rig.motor->safety().latched(), 0u);
  EXPECT_FALSE(rig.motor->safety().latched() & control::stop_reason::kCanFlood);
  // A babbling node: 200 frames every cycle.
  rig.flood_per_cycle = 200;
  rig.lock->lossy = true;
  const std::uint64_t rx0 = rig.motor->stats().frames_rx.load();
  rig.run_for(600 * kMs);
  EXPECT_TRUE(rig.motor->safety().latched() & control::stop_reason::kCanFlood);
  EXPECT_LE(rig.motor->stats().frames_rx.load() - rx0, 30u * 64u) << "at most 64 per cycle";
  rig.run_for(2 * kS);
  EXPECT_LT(std::abs(rig.wheel_mps(0)), 1e-3);
  rig.flood_per_cycle = 0;
  rig.lock->flood = 0;
  rig.run_for(500 * kMs);
  rig.motor->request_resume();
  rig.run_for(4 * kS);
  EXPECT_EQ(rig.motor->safety().latched(), 0u);
  EXPECT_GT(rig.wheel_mps(0), 0.5);
}

// Issue 16 item 6: the vertex-0 prior (dead reckoning, however certain it claims to be) is not a
// localization; a repeat starts only after vision or GNSS has matched once.
TEST(MotorThread, ARepeatDoesNotStartBeforeVisionOrGnssMatched) {
  Rig rig(test::Route({{60, 0}}));
  rig.source = msg::LocalizationSource::dead_reckoning;
  rig.run_for(1 * kS);
  rig.motor->request_resume();
  rig.run_for(4 * kS);
  EXPECT_TRUE(rig.motor->safety().active() & control::stop_reason::kNotLocalized);
  EXPECT_NEAR(rig.x, 0.05, 1e-6) << "drove on the prior alone";
  rig.source = msg::LocalizationSource::gnss;
  rig.run_for(500 * kMs);
  EXPECT_FALSE(rig.motor->safety().active() & control::stop_reason::kNotLocalized);
  rig.source = msg::LocalizationSource::dead_reckoning;  // matched once: dead reckoning is fine
  rig.motor->request_resume();
  rig.run_for(3 * kS);
  EXPECT_EQ(rig.motor->safety().latched(), 0u);
  EXPECT_GT(rig.wheel_mps(0), 0.5);
}

// The vo_only baseline (localization.method): the start is its only localization, so it drives on
// dead reckoning from the start; the other limits (σ) still stop it.
TEST(MotorThread, TheVoOnlyBaselineDrivesOnItsStartPrior) {
  Rig rig(test::Route({{60, 0}}), true, /*start_prior_is_localization=*/true);
  rig.source = msg::LocalizationSource::dead_reckoning;
  rig.run_for(1 * kS);
  rig.motor->request_resume();
  rig.run_for(4 * kS);
  EXPECT_FALSE(rig.motor->safety().active() & control::stop_reason::kNotLocalized);
  EXPECT_EQ(rig.motor->safety().latched(), 0u);
  EXPECT_GT(rig.wheel_mps(0), 0.5);
  EXPECT_GT(rig.x, 1.0);
}

// A resume refused while a reason was active (here: not localized) used to take effect when the
// reason cleared within the 3 s resume window, after the operator had been told it failed.
TEST(MotorThread, ARefusedResumeDoesNotTakeEffectWhenTheReasonClearsLater) {
  Rig rig(test::Route({{60, 0}}));
  rig.source = msg::LocalizationSource::dead_reckoning;
  rig.run_for(1 * kS);
  const auto& stats = rig.motor->stats();
  rig.motor->request_resume();
  rig.run_for(100 * kMs);
  ASSERT_EQ(stats.resume_decisions.load(), 1u) << "decided in the cycle it arrived";
  EXPECT_TRUE(stats.resume_refused.load() & control::stop_reason::kNotLocalized);
  rig.source = msg::LocalizationSource::vision;  // localized 0.1 s later, inside the old window
  rig.run_for(4 * kS);
  EXPECT_NE(rig.motor->safety().latched(), 0u) << "the refused resume took effect later";
  EXPECT_NEAR(rig.x, 0.05, 1e-6);
  rig.motor->request_resume();  // asked again, now with nothing active
  rig.run_for(3 * kS);
  EXPECT_EQ(stats.resume_decisions.load(), 2u);
  EXPECT_EQ(stats.resume_refused.load(), 0u);
  EXPECT_EQ(rig.motor->safety().latched(), 0u);
  EXPECT_GT(rig.wheel_mps(0), 0.5);
}

// Issue 16 item 5: the tracker kept ramping while held, so a resume jumped to full speed.
TEST(MotorThread, AfterAStopTheResumeRampsFromZero) {
  Rig rig(test::Route({{60, 0}}));
  rig.run_for(1 * kS);
  rig.motor->request_resume();
  rig.run_for(3 * kS);
  rig.motor->request_stop();
  rig.run_for(5 * kS);  // ramped down, then held for seconds
  ASSERT_EQ(rig.motor->last_command().v_mps, 0.0);
  rig.motor->request_resume();
  double prev = 0.0;
  for (int k = 0; k < 150; ++k) {
    rig.cycle();
    const double v = rig.motor->last_command().v_mps;
    ASSERT_LE(v - prev, 0.5 * 0.02 + 1e-9) << "cycle " << k << ": tracker.max_accel_mps2 = 0.5";
    prev = v;
  }
  EXPECT_GT(prev, 0.9);
  // The drives were configured with their own ramps (0x6083/0x6084, 2 and 4 m/s^2).
  std::uint32_t accel = 0, decel = 0;
  ASSERT_TRUE(rig.drives[0].read_object(0x6083, 0, accel));
  ASSERT_TRUE(rig.drives[0].read_object(0x6084, 0, decel));
  const double units_per_mps2 = 20.0 * 4096.0 / (2 * M_PI * 0.165);
  EXPECT_NEAR(accel, 2.0 * units_per_mps2, 1.0);
  EXPECT_NEAR(decel, 4.0 * units_per_mps2, 1.0);
}

TEST(MotorThread, CycleDoesNotAllocate) {
  Rig rig(test::Route({{60, 0}}));
  rig.run_for(1 * kS);
  rig.motor->request_resume();
  rig.run_for(1 * kS);
  // Count only the motor cycle (the rig's plant and localization live outside it).
  std::uint64_t allocations = 0;
  for (int k = 0; k < 200; ++k) {
    for (int i = 0; i < 20; ++i) {
      rig.t += kMs;
      rig.net->step(rig.t);
    }
    if (k % 5 == 0) rig.publish();
    rig.lock->expected = rig.device_bus->stats().tx_frames;
    test::AllocCounter c;
    rig.motor->cycle(rig.t);
    allocations += c.count();
    rig.deliver();
  }
  EXPECT_EQ(allocations, 0u);
  EXPECT_TRUE(rig.motor->master().all_enabled());
}

}  // namespace
}  // namespace relazy::app
