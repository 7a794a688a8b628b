// Cia402Master against emulated CiA 402 drives over the UDP CAN backend on loopback
// (tests/control/drive/drive_rig.hpp): boot to Operation Enabled, commands followed, odometry
// consistent with the emulated motion, heartbeat loss, drive faults, garbage on the bus, SDO
// aborts and timeouts, orderly shutdown, and no allocation in the cyclic loop.
#include "control/drive/cia402_master.hpp"

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <sys/socket.h>

#include <cmath>

#include "tests/control/drive/drive_rig.hpp"
#include "tests/support/alloc_counter.hpp"

namespace relazy::control {
namespace {

using canopen::Cia402State;
using test::DriveRig;
using test::rig_master_config;
namespace od = canopen::od;

constexpr std::int64_t kMs = 1'000'000;
constexpr std::int64_t kS = 1'000'000'000;

void boot(DriveRig& rig) {
  rig.power_on();
  rig.start();
  ASSERT_TRUE(rig.run_until([&] { return rig.master.all_enabled(); }, 3 * kS))
      << "drive 0: " << to_string(rig.master.drive(0).link) << " / "
      << to_string(rig.master.drive(0).fault) << " abort 0x" << std::hex
      << rig.master.drive(0).sdo_abort;
}

TEST(Cia402Master, BootsDrivesToOperationEnabledAndConfiguresThem) {
  DriveRig rig(rig_master_config(2));
  boot(rig);
  for (std::size_t i = 0; i < 2; ++i) {
    const auto& d = rig.drives[i];
    EXPECT_EQ(d.state(), Cia402State::operation_enabled);
    EXPECT_EQ(d.nmt(), canopen::NmtState::operational);
    std::uint32_t v = 0;
    ASSERT_TRUE(d.read_object(od::kProducerHeartbeat, 0, v));
    EXPECT_EQ(v, 100u);
    ASSERT_TRUE(d.read_object(od::kConsumerHeartbeat, 1, v));
    EXPECT_EQ(v, (0x7Fu << 16) | 150u);  // relazy's node 0x7F, 1.5 x 100 ms
    ASSERT_TRUE(d.read_object(od::kModesOfOperation, 0, v));
    EXPECT_EQ(v, 3u);
    ASSERT_TRUE(d.read_object(od::kAbortConnection, 0, v));
    EXPECT_EQ(v, 3u);
    ASSERT_TRUE(d.read_object(od::kTpdo1Map, 2, v));
    EXPECT_EQ(v, 0x606C0020u);
    ASSERT_TRUE(d.read_object(od::kTpdo1Comm, 2, v));
    EXPECT_EQ(v, 1u);
    ASSERT_TRUE(d.read_object(od::kRpdo1Comm, 5, v));
    EXPECT_EQ(v, 100u);
    EXPECT_EQ(rig.master.drive(i).device_type, 0x00020192u);
    EXPECT_EQ(d.sdo_aborts(), 0u);
  }
  EXPECT_FALSE(rig.master.any_fault());
  EXPECT_EQ(rig.master.counters().unknown_frames, 0u);
  EXPECT_EQ(rig.master.counters().malformed_frames, 0u);
}

TEST(Cia402Master, FollowsCommandsAndOdometryMatchesTheEmulatedMotion) {
  DriveRig rig(rig_master_config(2));
  boot(rig);
  const WheelSpeeds cmd{0.5, 0.7};
  rig.master.set_wheel_speeds(cmd);
  double integrated_left = 0.0, integrated_right = 0.0;
  const double pos0_left = rig.drives[0].position_units(),
               pos0_right = rig.drives[1].position_units();
  const std::int64_t dt = 5 * kMs;
  for (int k = 0; k < 600; ++k) {  // 3 s
    rig.tick(dt);
    const auto odo = rig.master.wheel_odometry(rig.t);
    integrated_left += odo.left_mps * 1e-9 * static_cast<double>(dt);
    integrated_right += odo.right_mps * 1e-9 * static_cast<double>(dt);
  }
  // Targets in drive units: 0.5 m/s / (2 pi 0.165 m) * 20 * 4096 = 39509.0; the right motor is
  // mounted mirrored (inverted), so its units are negative.
  EXPECT_EQ(rig.master.drive(0).target_units, 39509);
  EXPECT_EQ(rig.master.drive(1).target_units, -55313);
  EXPECT_NEAR(rig.drives[0].velocity_units(), 39509, 1.0);
  EXPECT_NEAR(rig.drives[1].velocity_units(), -55313, 1.0);
  const auto odo = rig.master.wheel_odometry(rig.t);
  ASSERT_TRUE(odo.valid);
  EXPECT_NEAR(odo.left_mps, 0.5, 1e-4);
  EXPECT_NEAR(odo.right_mps, 0.7, 1e-4);
  EXPECT_NEAR(odo.v_mps, 0.6, 1e-4);
  EXPECT_NEAR(odo.omega_rps, 0.2 / 0.55, 1e-3);
  // Distance from odometry vs the emulated motor's position: equal within the one-period
  // feedback lag (0.7 m/s * 20 ms = 1.4 cm) plus 1 %.
  const double units_per_m = 20.0 * 4096.0 / (2 * M_PI * 0.165);
  const double moved_left = (rig.drives[0].position_units() - pos0_left) / units_per_m;
  const double moved_right = -(rig.drives[1].position_units() - pos0_right) / units_per_m;
  EXPECT_NEAR(integrated_left, moved_left, 0.014 + 0.01 * moved_left);
  EXPECT_NEAR(integrated_right, moved_right, 0.014 + 0.01 * moved_right);
  EXPECT_GT(moved_left, 1.3);  // really moved: ~1.5 m minus the acceleration phase
}

// Issue 15: odometry was stamped with the motor cycle that read the velocities, up to one period
// after they arrived. It is stamped with their receive time (the mean over the drives); a
// receive time that is not within the last two periods is not trusted.
TEST(Cia402Master, OdometryIsStampedWhenTheVelocitiesArrived) {
  control::Cia402Master master(rig_master_config(2));
  constexpr std::int64_t kMs = 1'000'000;
  const msg::MonoNs now = 50'000 * kMs;
  auto tpdo = [&](std::uint8_t node, msg::MonoNs t_rx) {
    msg::CanFrame f;
    f.can_id = 0x180u + node;
    f.len = 6;
    f.data = {0x37, 0x06, 0x00, 0x10, 0x00, 0x00};  // Operation Enabled, 4096 units/s
    f.t_mono = t_rx;
    master.handle_frame(f, now);
  };
  tpdo(1, now - 8 * kMs);
  tpdo(2, now - 4 * kMs);
  msg::WheelOdometry odo = master.wheel_odometry(now);
  ASSERT_TRUE(odo.valid);
  EXPECT_EQ(odo.t_mono, now - 6 * kMs);
  // A stamp from another clock (here: 10 s old) or none: the cycle's own time.
  tpdo(1, now - 10'000 * kMs);
  tpdo(2, 0);
  odo = master.wheel_odometry(now);
  ASSERT_TRUE(odo.valid);
  EXPECT_EQ(odo.t_mono, now);
}

double stop_time_after_master_dies(DriveRig& rig, std::size_t i, msg::MonoNs last_hb) {
  rig.master_alive = false;
  msg::MonoNs stopped = 0;
  rig.run_until(
      [&] {
        if (!stopped && std::abs(rig.drives[i].velocity_units()) < 0.5) stopped = rig.t;
        return stopped != 0;
      },
      2 * kS, 1 * kMs);
  return stopped ? static_cast<double>(stopped - last_hb) * 1e-9 : 1e9;
}

TEST(Cia402Master, DrivesStopWithinThreeHeartbeatPeriodsWhenTheMasterDies) {
  // RPDO deadline off, so only the heartbeat consumer (0x1016) can stop the drives.
  auto mc = rig_master_config(2);
  mc.rpdo_deadline_ms = 0;
  DriveRig rig(mc);
  boot(rig);
  rig.master.set_wheel_speeds({0.4, 0.4});
  rig.run_for(1 * kS);
  ASSERT_NEAR(rig.drive_wheel_mps(0), 0.4, 1e-3);
  const msg::MonoNs last_hb = rig.master.last_heartbeat_sent();
  for (std::size_t i = 0; i < 2; ++i) {
    const double t_stop = stop_time_after_master_dies(rig, i, last_hb);
    EXPECT_LE(t_stop, 3 * 0.100) << "drive " << i << " stopped " << t_stop
                                 << " s after the last heartbeat";
    EXPECT_EQ(rig.drives[i].heartbeat_timeouts(), 1u);
    EXPECT_EQ(rig.drives[i].rpdo_timeouts(), 0u);
    // Detection at 1.5 periods, then the 4 m/s^2 quick-stop ramp from 0.4 m/s (0.1 s).
    EXPECT_NEAR(static_cast<double>(rig.drives[i].heartbeat_timeout_at() - last_hb) * 1e-9, 0.150,
                0.002);
  }
  rig.run_for(200 * kMs);
  for (auto& d : rig.drives) EXPECT_EQ(d.state(), Cia402State::switch_on_disabled);  // 0x605A = 2
}

TEST(Cia402Master, CommandWatchdogStopsDrivesToo) {
  // Default configuration: the drive's RPDO deadline (100 ms) fires before the heartbeat
  // consumer; either way the drive is still within three heartbeat periods.
  DriveRig rig(rig_master_config(2));
  boot(rig);
  rig.master.set_wheel_speeds({0.4, 0.4});
  rig.run_for(1 * kS);
  // Die right after a heartbeat, so the RPDO deadline is the first to notice.
  ASSERT_TRUE(rig.run_until([&] { return rig.master.last_heartbeat_sent() == rig.t; }, 1 * kS));
  const msg::MonoNs last_hb = rig.master.last_heartbeat_sent();
  const double t_stop = stop_time_after_master_dies(rig, 0, last_hb);
  EXPECT_LE(t_stop, 3 * 0.100);
  EXPECT_EQ(rig.drives[0].rpdo_timeouts(), 1u);
}

TEST(Cia402Master, DriveFaultIsSeenAndTheOtherDrivesStopUntilAnExplicitReset) {
  DriveRig rig(rig_master_config(4));  // two drives per side
  boot(rig);
  rig.master.set_wheel_speeds({0.5, 0.5});
  rig.run_for(1 * kS);
  for (std::size_t i = 0; i < 4; ++i) ASSERT_NEAR(std::abs(rig.drive_wheel_mps(i)), 0.5, 1e-3);

  rig.drives[2].inject_fault(0x2310, rig.t, *rig.device_bus);  // over-current on node 3
  rig.run_for(1 * kS);
  EXPECT_TRUE(rig.master.any_fault());
  EXPECT_EQ(rig.master.drive(2).link, DriveLink::fault);
  EXPECT_EQ(rig.master.drive(2).fault, DriveFault::emcy);
  EXPECT_EQ(rig.master.drive(2).emcy_code, 0x2310);
  EXPECT_EQ(rig.drives[2].state(), Cia402State::fault);
  for (std::size_t i : {0u, 1u, 3u}) {
    EXPECT_EQ(rig.master.drive(i).target_units, 0) << i;
    EXPECT_LT(std::abs(rig.drive_wheel_mps(i)), 1e-3) << i;
    EXPECT_EQ(rig.drives[i].state(), Cia402State::operation_enabled) << i;  // held at zero
  }
  // No automatic recovery.
  rig.run_for(2 * kS);
  EXPECT_TRUE(rig.master.any_fault());
  EXPECT_EQ(rig.drives[2].state(), Cia402State::fault);
  EXPECT_EQ(rig.master.drive(0).target_units, 0);

  rig.master.reset_faults(rig.t);
  ASSERT_TRUE(rig.run_until([&] { return rig.master.all_enabled(); }, 2 * kS));
  EXPECT_FALSE(rig.master.any_fault());
  rig.run_for(1 * kS);
  for (std::size_t i = 0; i < 4; ++i) EXPECT_NEAR(std::abs(rig.drive_wheel_mps(i)), 0.5, 1e-3) << i;
}

TEST(Cia402Master, DriveHeartbeatLossIsAFault) {
  DriveRig rig(rig_master_config(2));
  boot(rig);
  rig.master.set_wheel_speeds({0.3, 0.3});
  rig.run_for(500 * kMs);
  rig.drives[1].power_off();  // silent from now on
  rig.run_for(300 * kMs);
  EXPECT_EQ(rig.master.drive(1).fault, DriveFault::heartbeat_lost);
  EXPECT_EQ(rig.master.drive(0).target_units, 0);
}

void send_raw(DriveRig& rig, const std::vector<std::uint8_t>& bytes) {
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  to.sin_port = htons(rig.master_bus->local_port());
  ASSERT_EQ(::sendto(rig.device_bus->fd(), bytes.data(), bytes.size(), 0,
                     reinterpret_cast<sockaddr*>(&to), sizeof to),
            static_cast<ssize_t>(bytes.size()));
}

// Issue 16 item 7: heartbeats still come but the TPDO (statusword, velocity actual) stopped.
TEST(Cia402Master, LostVelocityFeedbackWhileEnabledIsAFault) {
  auto mc = rig_master_config(2);
  mc.feedback_timeout_ns = 100 * kMs;
  DriveRig rig(mc);
  boot(rig);
  rig.master.set_wheel_speeds({0.3, 0.3});
  rig.run_for(1 * kS);
  ASSERT_FALSE(rig.master.any_fault());
  rig.drop_to_master = canopen::kTpdo1 + 2;
  const msg::MonoNs lost = rig.t;
  ASSERT_TRUE(rig.run_until([&] { return rig.master.any_fault(); }, 1 * kS));
  EXPECT_EQ(rig.master.drive(1).fault, DriveFault::feedback_lost);
  EXPECT_EQ(rig.master.drive(0).fault, DriveFault::none);
  EXPECT_LE(rig.t - lost, 100 * kMs + 2 * 20 * kMs) << "feedback_timeout 100 ms";
  rig.run_for(50 * kMs);
  EXPECT_EQ(rig.master.drive(0).target_units, 0);
  rig.drop_to_master = 0xFFFFFFFFu;
  rig.run_for(500 * kMs);
  EXPECT_TRUE(rig.master.any_fault()) << "latched until reset_faults()";
  rig.master.reset_faults(rig.t);
  EXPECT_TRUE(rig.run_until([&] { return rig.master.all_enabled(); }, 3 * kS));
}

TEST(Cia402Master, GarbageAndUnknownFramesAreCountedAndIgnored) {
  DriveRig rig(rig_master_config(2));
  boot(rig);
  rig.master.set_wheel_speeds({0.4, 0.4});
  rig.run_for(500 * kMs);
  const auto before = rig.master.counters();
  auto frame = [](std::uint32_t id, std::initializer_list<std::uint8_t> b) {
    msg::CanFrame f;
    f.can_id = id;
    for (auto x : b) f.data[f.len++] = x;
    return f;
  };
  // Unknown: another node's heartbeat, a J1939-style extended frame, an RTR, our own RPDO id
  // (another master?), an SDO request id.
  const std::vector<msg::CanFrame> unknown = {
      frame(0x705, {0x05}),
      frame(0x18FEF100 | msg::CanFrame::kEffFlag, {1, 2, 3}),
      frame(0x181 | msg::CanFrame::kRtrFlag, {}),
      frame(0x201, {0x0F, 0, 0, 0, 0, 0}),
      frame(0x601, {0x40, 0, 0x10, 0, 0, 0, 0, 0}),
      frame(0x123, {0xde, 0xad})};
  // Malformed: our ids with wrong payloads.
  const std::vector<msg::CanFrame> malformed = {
      frame(0x181, {0x27, 0x02, 0x00}),           // short TPDO
      frame(0x701, {0x42}),                       // no such NMT state
      frame(0x581, {0x99, 0, 0, 0, 0, 0, 0, 0}),  // not an SDO response
      frame(0x082, {0x10, 0x23})};                // short EMCY
  for (const auto& f : unknown)
    ASSERT_EQ(rig.device_bus->send(f, msg::mono_now_ns() + DriveRig::kRealWaitNs),
              hal::can::CanStatus::ok);
  for (const auto& f : malformed)
    ASSERT_EQ(rig.device_bus->send(f, msg::mono_now_ns() + DriveRig::kRealWaitNs),
              hal::can::CanStatus::ok);
  // And two undecodable datagrams on the master's UDP port.
  send_raw(rig, {0xff, 0xff, 0xff});
  send_raw(rig, {0x02, 0x00, 0x01, 0x00, 0x05, 0x00});  // announces 5 frames, has none
  rig.injected_to_master += 2;
  // Garbage towards the drives too.
  const auto to_devices = frame(0x601, {0x23});  // SDO of the wrong length
  ASSERT_EQ(rig.master_bus->send(to_devices, msg::mono_now_ns() + DriveRig::kRealWaitNs),
            hal::can::CanStatus::ok);
  rig.run_for(500 * kMs);
  const auto after = rig.master.counters();
  EXPECT_EQ(after.unknown_frames - before.unknown_frames, unknown.size());
  EXPECT_EQ(after.malformed_frames - before.malformed_frames, malformed.size());
  EXPECT_GE(rig.master_bus->stats().rx_malformed, 2u);
  EXPECT_GE(rig.drives[0].ignored_frames(), 1u);
  EXPECT_TRUE(rig.master.all_enabled());
  EXPECT_FALSE(rig.master.any_fault());
  EXPECT_NEAR(rig.drive_wheel_mps(0), 0.4, 1e-3);
}

TEST(Cia402Master, SdoAbortEndsConfigurationWithTheCode) {
  auto mc = rig_master_config(2);
  mc.abort_connection_option = 7;  // out of range for 0x6007: the drive aborts 0x06090030
  DriveRig rig(mc);
  rig.power_on();
  rig.start();
  rig.run_for(1 * kS);
  for (std::size_t i = 0; i < 2; ++i) {
    EXPECT_EQ(rig.master.drive(i).link, DriveLink::failed);
    EXPECT_EQ(rig.master.drive(i).fault, DriveFault::config_failed);
    EXPECT_EQ(rig.master.drive(i).sdo_abort, canopen::abort_code::kValueRange);
    EXPECT_EQ(rig.master.drive(i).sdo_index, od::kAbortConnection);
    EXPECT_STREQ(canopen::abort_code_text(rig.master.drive(i).sdo_abort),
                 "invalid value for parameter");
  }
  EXPECT_TRUE(rig.master.any_fault());
  EXPECT_EQ(rig.drives[0].state(), Cia402State::switch_on_disabled);
}

TEST(Cia402Master, RefusesADeviceThatIsNotCia402) {
  sim::DriveEmulatorConfig proto;
  proto.device_type = 0x00000191;  // CiA 401 I/O module
  DriveRig rig(rig_master_config(2), proto);
  rig.power_on();
  rig.start();
  rig.run_for(1 * kS);
  EXPECT_EQ(rig.master.drive(0).link, DriveLink::failed);
  EXPECT_EQ(rig.master.drive(0).device_type, 0x00000191u);
  EXPECT_EQ(rig.drives[0].nmt(), canopen::NmtState::pre_operational);  // never started
}

TEST(Cia402Master, SdoTimeoutRetriesThenAborts) {
  DriveRig rig(rig_master_config(2));
  rig.power_on();
  rig.start();
  rig.tick(5 * kMs);  // boot-ups arrive
  rig.drives[1].power_off();
  rig.run_for(1 * kS);
  EXPECT_EQ(rig.master.drive(1).link, DriveLink::failed);
  EXPECT_EQ(rig.master.drive(1).sdo_abort, canopen::abort_code::kTimeout);
  EXPECT_EQ(rig.master.counters().sdo_retries, 2u);
  EXPECT_TRUE(rig.master.any_fault());
}

TEST(Cia402Master, WaitsForBootUpAndGivesUpAfterTheAttempts) {
  auto mc = rig_master_config(2);
  mc.boot_timeout_ns = 500 * kMs;
  DriveRig rig(mc);
  rig.drives[0].power_on(rig.t, *rig.device_bus);  // node 2 never powers up
  rig.start();
  rig.master.set_wheel_speeds({0.3, 0.3});
  rig.run_for(2 * kS);
  EXPECT_EQ(rig.master.drive(1).link, DriveLink::failed);
  EXPECT_EQ(rig.master.drive(1).fault, DriveFault::boot_timeout);
  // Node 1 comes up but is held at zero: a robot with one dead side must not drive.
  EXPECT_EQ(rig.master.drive(0).link, DriveLink::enabled);
  EXPECT_TRUE(rig.master.any_fault());
  EXPECT_EQ(rig.master.drive(0).target_units, 0);
}

// Issue 16 item 3: only faults used to hold the set-points, so node 1 drove while node 2 was
// still booting (or re-enabling after a reset).
TEST(Cia402Master, HoldsEveryDriveAtZeroUntilAllAreEnabled) {
  DriveRig rig(rig_master_config(2));
  rig.drives[0].power_on(rig.t, *rig.device_bus);
  rig.start();
  rig.master.set_wheel_speeds({0.3, 0.3});
  ASSERT_TRUE(
      rig.run_until([&] { return rig.master.drive(0).link == DriveLink::enabled; }, 2 * kS));
  rig.run_for(500 * kMs);
  EXPECT_FALSE(rig.master.any_fault()) << "node 2 is only late, within boot_timeout";
  EXPECT_FALSE(rig.master.all_enabled());
  EXPECT_EQ(rig.master.drive(0).target_units, 0);
  EXPECT_LT(std::abs(rig.drive_wheel_mps(0)), 1e-3);
  rig.drives[1].power_on(rig.t, *rig.device_bus);  // boots late
  ASSERT_TRUE(rig.run_until([&] { return rig.master.all_enabled(); }, 2 * kS));
  rig.run_for(500 * kMs);
  EXPECT_NEAR(rig.drive_wheel_mps(0), 0.3, 0.01);
  EXPECT_NEAR(rig.drive_wheel_mps(1), 0.3, 0.01);
  // Node 2 faults; after the reset node 1 waits while node 2 re-enables.
  rig.drives[1].inject_fault(0x2310, rig.t, *rig.device_bus);
  ASSERT_TRUE(rig.run_until([&] { return rig.master.any_fault(); }, 1 * kS));
  rig.run_for(500 * kMs);
  rig.master.reset_faults(rig.t);
  bool moved_early = false;
  ASSERT_TRUE(rig.run_until(
      [&] {
        if (!rig.master.all_enabled() && rig.master.drive(0).target_units != 0) moved_early = true;
        return rig.master.all_enabled();
      },
      3 * kS));
  EXPECT_FALSE(moved_early);
}

// Issue 16 item 5: the drives' own ramps are configured (0x6083/0x6084) and the emulated drive
// honours them: a set-point step reaches the wheel as a ramp.
TEST(Cia402Master, ConfiguresTheDrivesProfileRamps) {
  auto mc = rig_master_config(2);
  mc.profile_accel_mps2 = 0.5;
  mc.profile_decel_mps2 = 1.0;
  DriveRig rig(mc);
  boot(rig);
  const double units_per_mps2 = 20.0 * 4096.0 / (2 * M_PI * 0.165);
  for (std::size_t i = 0; i < 2; ++i) {
    std::uint32_t v = 0;
    ASSERT_TRUE(rig.drives[i].read_object(0x6083, 0, v));
    EXPECT_NEAR(v, 0.5 * units_per_mps2, 1.0);
    ASSERT_TRUE(rig.drives[i].read_object(0x6084, 0, v));
    EXPECT_NEAR(v, 1.0 * units_per_mps2, 1.0);
  }
  rig.master.set_wheel_speeds({1.0, 1.0});
  rig.run_for(1 * kS);
  EXPECT_NEAR(rig.drive_wheel_mps(0), 0.5, 0.03) << "0.5 m/s^2 for 1 s";
  rig.run_for(2 * kS);
  EXPECT_NEAR(rig.drive_wheel_mps(0), 1.0, 0.01);
  rig.master.set_wheel_speeds({0.0, 0.0});
  rig.run_for(500 * kMs);
  EXPECT_NEAR(rig.drive_wheel_mps(0), 0.5, 0.03) << "1 m/s^2 for 0.5 s";
}

TEST(Cia402Master, ResetsAFaultedDriveDuringStartUp) {
  DriveRig rig(rig_master_config(2));
  rig.power_on();
  rig.drives[0].inject_fault(0x3210, rig.t, *rig.device_bus);  // over-voltage before relazy starts
  rig.net->step(rig.t + kMs);
  rig.start();
  ASSERT_TRUE(rig.run_until([&] { return rig.master.all_enabled(); }, 3 * kS));
  EXPECT_EQ(rig.drives[0].state(), Cia402State::operation_enabled);
}

TEST(Cia402Master, OrderlyShutdown) {
  DriveRig rig(rig_master_config(2));
  boot(rig);
  rig.master.set_wheel_speeds({0.5, 0.5});
  rig.run_for(1 * kS);
  rig.master.request_shutdown(rig.t);
  ASSERT_TRUE(rig.run_until([&] { return rig.master.shutdown_complete(); }, 3 * kS));
  EXPECT_FALSE(rig.master.any_fault()) << to_string(rig.master.drive(0).fault);
  rig.tick(5 * kMs);
  rig.master_alive = false;
  rig.run_for(1 * kS);  // heartbeat gone now: must not matter
  for (auto& d : rig.drives) {
    EXPECT_LT(std::abs(d.velocity_units()), 0.5);
    EXPECT_EQ(d.state(), Cia402State::ready_to_switch_on);
    EXPECT_EQ(d.nmt(), canopen::NmtState::stopped);
  }
}

TEST(Cia402Master, CyclicLoopDoesNotAllocate) {
  DriveRig rig(rig_master_config(2));
  boot(rig);
  rig.master.set_wheel_speeds({0.3, -0.3});
  rig.run_for(200 * kMs);
  test::AllocCounter c;
  for (int k = 0; k < 200; ++k) {
    rig.master.update(rig.t += 20 * kMs);
    rig.flush_master();
    rig.pump(*rig.device_bus, rig.master_bus->stats().tx_frames,
             [&](const msg::CanFrame& f) { rig.net->handle_frame(f, rig.t); });
    rig.net->step(rig.t);
    rig.pump(*rig.master_bus, rig.device_bus->stats().tx_frames,
             [&](const msg::CanFrame& f) { rig.master.handle_frame(f, rig.t); });
    (void)rig.master.wheel_odometry(rig.t);
  }
  EXPECT_EQ(c.count(), 0u);
  EXPECT_TRUE(rig.master.all_enabled());
}

}  // namespace
}  // namespace relazy::control
