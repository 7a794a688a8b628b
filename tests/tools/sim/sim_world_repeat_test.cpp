// The simulator's drives against relazy's own CiA 402 master over the cannelloni UDP bus, in
// lockstep with the simulator's clock. Repeat: the vehicle moves only by the wheel speeds the
// master commands. Teach: the autopilot (the person teaching) turns the wheels, and the drives'
// encoders report it to the master as on the robot.
#include <gtest/gtest.h>

#include <unistd.h>

#include <atomic>
#include <cmath>
#include <string>

#include "control/drive/cia402_master.hpp"
#include "hal/can/udp_can_bus.hpp"
#include "tools/sim/world/simulator.hpp"

namespace relazy::sim {
namespace {

control::Cia402MasterConfig sim_yaml_master() {  // config/sim.yaml's can: section
  control::Cia402MasterConfig c;
  c.n_drives = 2;
  c.drives[0] = {1, control::WheelSide::left, false};
  c.drives[1] = {2, control::WheelSide::right, true};
  c.gear_ratio = 20.0;
  c.wheel_radius_m = 0.165;
  c.velocity_units_per_rps = 4096.0;  // as config/sim.yaml
  c.effective_track_width_m = 0.611;
  return c;
}

class Lockstep {
 public:
  explicit Lockstep(SimMode mode = SimMode::repeat) : master(sim_yaml_master()) {
    scenario = load_scenario(RELAZY_SOURCE_DIR "/tools/sim/scenarios/indoor_outdoor.yaml");
    // The deterministic slip only: the tests below check the motion against closed forms.
    scenario.plant.longitudinal_slip_sigma = 0.0;
    scenario.plant.yaw_slip_sigma = 0.0;
    scenario.plant.heading_drift_sigma_rad_per_m = 0.0;
    const int base = 40000 + static_cast<int>(::getpid() % 5000) * 2;
    std::string err;
    bus = hal::can::UdpCanBus::open(static_cast<std::uint16_t>(base), "127.0.0.1",
                                    static_cast<std::uint16_t>(base + 1), &err);
    EXPECT_TRUE(bus) << err;
    SimOptions o;
    o.mode = mode;
    o.realtime_factor = 0.0;
    o.can_uri = "udp:" + std::to_string(base + 1) + ":127.0.0.1:" + std::to_string(base);
    o.gnss_link = "none";
    o.camera_shm = "none";
    o.verbose = false;
    sim = std::make_unique<Simulator>(scenario, o);
  }

  // One simulator step, with the master running on the simulator's clock.
  void step() {
    const msg::MonoNs now = sim->mono_now();
    master.update(now);
    for (const auto& f : master.outbox()) bus->send(f, now);
    master.clear_outbox();
    sim->step();
    msg::CanFrame f;
    while (bus->receive(f, 0) == hal::can::CanStatus::ok) master.handle_frame(f, sim->mono_now());
  }
  void run_for(double s) {
    const double end = sim->time() + s;
    while (sim->time() < end - 1e-9) step();
  }

  Scenario scenario;
  control::Cia402Master master;
  std::unique_ptr<hal::can::UdpCanBus> bus;
  std::unique_ptr<Simulator> sim;
};

TEST(SimulatorRepeat, MovesOnlyByTheWheelSpeedsRelazyCommands) {
  Lockstep rig;
  ASSERT_TRUE(rig.bus);
  const Pose2 p0 = rig.sim->plant().pose();
  // The repeat start is the teach start offset by repeat_start_offset (0, 0.15 m, 2 deg).
  EXPECT_NEAR(p0.y, 0.15, 1e-12);
  EXPECT_NEAR(p0.yaw, 2.0 * M_PI / 180.0, 1e-12);
  rig.master.start(rig.sim->mono_now());
  rig.run_for(3.0);
  ASSERT_TRUE(rig.master.all_enabled())
      << "drives not enabled: link " << control::to_string(rig.master.drive(0).link);
  // Enabled but commanded to stand still: the vehicle has not moved.
  EXPECT_NEAR(rig.sim->plant().pose().x, p0.x, 1e-12);
  EXPECT_NEAR(rig.sim->plant().pose().y, p0.y, 1e-12);

  // Straight at 0.5 m/s for 10 s. 0x60FF carries encoder counts/s (config/sim.yaml), an integer,
  // so the wheels run at the quantised speed the master computes.
  rig.master.set_wheel_speeds({0.5, 0.5});
  const double v_q = rig.master.to_wheel_mps(0, rig.master.to_units(0, 0.5));
  rig.run_for(1.0);  // accelerate (drive time constant 0.05 s)
  const Pose2 a = rig.sim->plant().pose();
  rig.run_for(10.0);
  const Pose2 b = rig.sim->plant().pose();
  EXPECT_NEAR(std::hypot(b.x - a.x, b.y - a.y), 10.0 * v_q, 1e-3);
  EXPECT_NEAR(std::atan2(b.y - a.y, b.x - a.x), p0.yaw, 1e-6);
  EXPECT_NEAR(rig.sim->plant().velocity().v_x, v_q, 1e-6);
  // relazy's odometry from TPDO1 reports the same wheel speeds.
  const msg::WheelOdometry odo = rig.master.wheel_odometry(rig.sim->mono_now());
  EXPECT_TRUE(odo.valid);
  const double unit_mps = rig.master.to_wheel_mps(0, 1);  // 0x606C is an integer: 1.3e-5 m/s
  EXPECT_NEAR(odo.left_mps, v_q, 1.5 * unit_mps);
  EXPECT_NEAR(odo.right_mps, v_q, 1.5 * unit_mps);

  // A turn: the plant yaws at yaw_slip times the kinematic rate of the quantised wheel speeds.
  rig.master.set_wheel_speeds({0.3, 0.7});
  const double vl = rig.master.to_wheel_mps(0, rig.master.to_units(0, 0.3));
  const double vr = rig.master.to_wheel_mps(1, rig.master.to_units(1, 0.7));
  rig.run_for(1.0);
  const double yaw0 = rig.sim->plant().pose().yaw;
  rig.run_for(2.0);
  const double dyaw = std::remainder(rig.sim->plant().pose().yaw - yaw0, 2 * M_PI);
  EXPECT_NEAR(dyaw / 2.0,
              rig.scenario.plant.yaw_slip * (vr - vl) / rig.scenario.plant.track_width_m, 1e-6);

  // Stop: the vehicle comes to rest.
  rig.master.set_wheel_speeds({0.0, 0.0});
  rig.run_for(1.0);
  EXPECT_NEAR(rig.sim->plant().velocity().v_x, 0.0, 1e-6);
}

TEST(SimulatorTeach, TheDrivesReportTheWheelsTheTeacherTurns) {
  Lockstep rig(SimMode::teach);
  ASSERT_TRUE(rig.bus);
  rig.master.start(rig.sim->mono_now());
  rig.run_for(3.0);
  ASSERT_TRUE(rig.master.all_enabled())
      << "drives not enabled: link " << control::to_string(rig.master.drive(0).link);
  // The master commands nothing; the autopilot drives. Sample the odometry along the route.
  const double unit_mps = rig.master.to_wheel_mps(0, 1);
  int samples = 0;
  double max_speed = 0.0;
  for (int i = 0; i < 40; ++i) {
    rig.run_for(0.5);
    const msg::WheelOdometry odo = rig.master.wheel_odometry(rig.sim->mono_now());
    ASSERT_TRUE(odo.valid);
    // The plant's body velocity from those wheel speeds (its own slip model) is what it does.
    const BodyVelocity from_odo = rig.sim->plant().body_velocity(odo.left_mps, odo.right_mps);
    const BodyVelocity truth = rig.sim->plant().velocity();
    // One 5 ms step of autopilot lag and the TPDO's integer units.
    EXPECT_NEAR(from_odo.v_x, truth.v_x, 0.01 + 2.0 * unit_mps) << "at t=" << rig.sim->time();
    EXPECT_NEAR(from_odo.omega, truth.omega, 0.02) << "at t=" << rig.sim->time();
    max_speed = std::max(max_speed, 0.5 * (odo.left_mps + odo.right_mps));
    ++samples;
  }
  EXPECT_EQ(samples, 40);
  EXPECT_GT(max_speed, 0.5 * rig.scenario.teach_speed_mps) << "the wheels were reported moving";
}

}  // namespace
}  // namespace relazy::sim
