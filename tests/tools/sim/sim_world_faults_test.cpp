// relazy-sim's fault injection (tools/sim/world/faults.hpp): the --fault grammar, its windows,
// and the faults as the simulator applies them to what relazy would see.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <poll.h>
#include <unistd.h>

#include <time.h>

#include <atomic>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <utility>
#include <vector>

#include <string>

#include "tools/sim/world/faults.hpp"
#include "tools/sim/world/simulator.hpp"

namespace relazy::sim {
namespace {

TEST(FaultSchedule, ParsesEveryKindWithItsArgument) {
  FaultSchedule s;
  std::string err;
  ASSERT_TRUE(s.add("drive-boot-late@4:1", &err)) << err;
  ASSERT_TRUE(s.add("drive-fault@12.5:0", &err)) << err;
  ASSERT_TRUE(s.add("tpdo-loss@20+1.5:1", &err)) << err;
  ASSERT_TRUE(s.add("can-flood@30+2", &err)) << err;
  ASSERT_TRUE(s.add("can-flood@40+1:50", &err)) << err;
  ASSERT_TRUE(s.add("gnss-unplug@50+10", &err)) << err;
  ASSERT_TRUE(s.add("camera-freeze@60+3", &err)) << err;
  ASSERT_TRUE(s.add("camera-future@70", &err)) << err;
  ASSERT_TRUE(s.add("camera-blind@80+30", &err)) << err;
  ASSERT_TRUE(s.add("host-stall@120+0.2", &err)) << err;
  EXPECT_FALSE(s.add("host-stall@120", &err)) << "a stall needs its duration";
  ASSERT_EQ(s.faults().size(), 10u);
  EXPECT_EQ(s.faults()[9].kind, FaultKind::host_stall);
  EXPECT_DOUBLE_EQ(s.faults()[9].duration_s, 0.2);
  EXPECT_TRUE(s.active(FaultKind::camera_blind, 109.9));
  EXPECT_FALSE(s.active(FaultKind::camera_blind, 110.0));
  EXPECT_EQ(s.faults()[0].kind, FaultKind::drive_boot_late);
  EXPECT_DOUBLE_EQ(s.boot_time(1), 4.0);
  EXPECT_DOUBLE_EQ(s.boot_time(0), 0.0);
  EXPECT_DOUBLE_EQ(s.faults()[1].start_s, 12.5);
  EXPECT_DOUBLE_EQ(s.faults()[1].arg, 0.0);
  EXPECT_DOUBLE_EQ(s.faults()[2].duration_s, 1.5);
  EXPECT_DOUBLE_EQ(s.faults()[3].arg, 35.0);  // default: a saturated 1 Mbit/s bus
  EXPECT_DOUBLE_EQ(s.faults()[4].arg, 50.0);
  EXPECT_DOUBLE_EQ(s.faults()[7].arg, 30.0);  // default seconds into the future
  EXPECT_STREQ(to_string(s.faults()[5].kind), "gnss-unplug");
}

TEST(FaultSchedule, RefusesWhatItCannotMean) {
  FaultSchedule s;
  std::string err;
  EXPECT_FALSE(s.add("drive-fault", &err));
  EXPECT_NE(err.find("KIND@START"), std::string::npos) << err;
  EXPECT_FALSE(s.add("brake-fault@3", &err));
  EXPECT_NE(err.find("unknown fault kind 'brake-fault'"), std::string::npos) << err;
  EXPECT_FALSE(s.add("tpdo-loss@3:0", &err));  // a window needs its duration
  EXPECT_NE(err.find("+DURATION"), std::string::npos) << err;
  EXPECT_FALSE(s.add("drive-fault@3+2:0", &err));  // an event takes none
  EXPECT_FALSE(s.add("drive-fault@3:2", &err));    // drives are 0 and 1
  EXPECT_FALSE(s.add("drive-fault@3", &err));
  EXPECT_FALSE(s.add("can-flood@-1+2", &err));
  EXPECT_FALSE(s.add("can-flood@1+2:0", &err));
  EXPECT_FALSE(s.add("gnss-unplug@x+2", &err));
  EXPECT_TRUE(s.faults().empty());
}

TEST(FaultSchedule, WindowsAreHalfOpenAndPerDrive) {
  FaultSchedule s;
  ASSERT_TRUE(s.add("tpdo-loss@10+2:1", nullptr));
  ASSERT_TRUE(s.add("can-flood@5+1:7", nullptr));
  ASSERT_TRUE(s.add("can-flood@5.5+1:3", nullptr));
  EXPECT_FALSE(s.active(FaultKind::tpdo_loss, 9.999, 1));
  EXPECT_TRUE(s.active(FaultKind::tpdo_loss, 10.0, 1));
  EXPECT_TRUE(s.active(FaultKind::tpdo_loss, 11.999, 1));
  EXPECT_FALSE(s.active(FaultKind::tpdo_loss, 12.0, 1));
  EXPECT_FALSE(s.active(FaultKind::tpdo_loss, 11.0, 0));  // the other drive is fine
  EXPECT_EQ(s.flood_frames(4.9), 0);
  EXPECT_EQ(s.flood_frames(5.2), 7);
  EXPECT_EQ(s.flood_frames(5.7), 10);  // overlapping floods add up
  EXPECT_EQ(s.flood_frames(6.2), 3);
}

// The simulator as fast as it runs: an unplugged receiver puts no byte on the line for its
// window, and the line carries epochs again afterwards.
TEST(SimulatorFaults, SilentReceiverSendsNothingForItsWindow) {
  const Scenario sc = load_scenario(RELAZY_SOURCE_DIR "/tools/sim/scenarios/indoor_outdoor.yaml");
  SimOptions o;
  o.mode = SimMode::teach;
  o.realtime_factor = 0.0;
  o.duration_s = 9.0;
  o.can_uri = "none";
  o.gnss_link = "none";
  o.camera_shm = "none";
  o.verbose = false;
  ASSERT_TRUE(o.faults.add("gnss-silent@3+4", nullptr));
  Simulator sim(sc, o);
  std::uint64_t at_3_5 = 0, at_6_9 = 0;
  while (!sim.done()) {
    sim.step();
    if (at_3_5 == 0 && sim.time() >= 3.5) at_3_5 = sim.stats().gnss_bytes;
    if (at_6_9 == 0 && sim.time() >= 6.9) at_6_9 = sim.stats().gnss_bytes;
  }
  const std::uint64_t at_end = sim.stats().gnss_bytes;
  EXPECT_GT(at_3_5, 0u);
  // Epochs tagged before t = 3 may still leave the line up to 150 ms later (latency); none
  // after that until the window ends.
  EXPECT_EQ(at_6_9, at_3_5);
  EXPECT_GT(at_end, at_6_9 + 500) << "the receiver did not come back after its window";
  EXPECT_GT(sim.stats().gnss_epochs, 80u);  // it kept computing epochs: only the line was cut
}

// A pulled USB cable: the reader's open port hangs up and the device path goes away; plugged
// back, a new pty appears at the same path and carries fixes again.
TEST(SimulatorFaults, UnpluggedReceiverHangsUpItsPortAndComesBackAtTheSamePath) {
  const Scenario sc = load_scenario(RELAZY_SOURCE_DIR "/tools/sim/scenarios/indoor_outdoor.yaml");
  char dir[] = "/tmp/relazy-unplug-XXXXXX";
  ASSERT_NE(mkdtemp(dir), nullptr);
  const std::string link = std::string(dir) + "/gnss";
  SimOptions o;
  o.mode = SimMode::teach;
  o.realtime_factor = 0.0;
  o.duration_s = 9.0;
  o.can_uri = "none";
  o.gnss_link = link;
  o.camera_shm = "none";
  o.verbose = false;
  ASSERT_TRUE(o.faults.add("gnss-unplug@3+4", nullptr));
  Simulator sim(sc, o);
  while (sim.time() < 2.0) sim.step();
  const int fd = open(link.c_str(), O_RDONLY | O_NOCTTY | O_NONBLOCK);
  ASSERT_GE(fd, 0);
  while (sim.time() < 3.5) sim.step();
  EXPECT_FALSE(std::filesystem::exists(std::filesystem::symlink_status(link)))
      << "the device path stayed while unplugged";
  pollfd p{fd, POLLIN, 0};
  ASSERT_EQ(poll(&p, 1, 0), 1);
  EXPECT_TRUE(p.revents & POLLHUP) << "the open port did not hang up";
  close(fd);
  while (sim.time() < 7.5) sim.step();
  ASSERT_TRUE(std::filesystem::is_symlink(link)) << "not plugged back";
  const int fd2 = open(link.c_str(), O_RDONLY | O_NOCTTY | O_NONBLOCK);
  ASSERT_GE(fd2, 0);
  while (sim.time() < 8.9) sim.step();
  char buf[4096];
  EXPECT_GT(read(fd2, buf, sizeof buf), 0) << "no fixes after plugging back";
  close(fd2);
  EXPECT_EQ(sim.stats().gnss_unplugs, 1u);
  std::filesystem::remove_all(dir);
}

// The simulator's host stalls (host-stall: the stepping thread sleeps 0.25 s at t = 0.5 s, as a
// busy machine does to it): in real time the clock slips by the stall instead of catching up in
// a burst of steps, so the emulated drives never see a CAN gap relazy did not leave. The truth
// says when on relazy's clock each sample was (mono_s = t + the slips).
TEST(SimulatorFaults, AHostStallSlipsTheClockInsteadOfCatchingUpInABurst) {
  const Scenario sc = load_scenario(RELAZY_SOURCE_DIR "/tools/sim/scenarios/indoor_outdoor.yaml");
  SimOptions o;
  o.mode = SimMode::teach;
  o.realtime_factor = 1.0;
  o.duration_s = 1.2;
  o.can_uri = "none";
  o.gnss_link = "none";
  o.camera_shm = "none";
  o.verbose = false;
  o.truth_csv = "/tmp/relazy-sim-stall-" + std::to_string(::getpid()) + ".csv";
  ASSERT_TRUE(o.faults.add("host-stall@0.5+0.25", nullptr));
  SimStats st;
  std::int64_t wall_start = 0, wall_end = 0;
  {
    Simulator sim(sc, o);
    std::atomic<bool> stop{false};
    timespec ts{};
    clock_gettime(CLOCK_MONOTONIC, &ts);
    wall_start = ts.tv_sec * 1'000'000'000LL + ts.tv_nsec;
    sim.run(stop);
    clock_gettime(CLOCK_MONOTONIC, &ts);
    wall_end = ts.tv_sec * 1'000'000'000LL + ts.tv_nsec;
    st = sim.stats();
  }
  // 1.2 s of run time took 1.2 s + the stall of wall time: the 0.25 s were not caught up.
  EXPECT_GE(static_cast<double>(wall_end - wall_start) * 1e-9, 1.2 + 0.25 - 0.01);
  ASSERT_GE(st.slips, 1u);
  EXPECT_GE(st.slipped_s, 0.24);
  EXPECT_LT(st.slipped_s, 0.25 + 0.2 * static_cast<double>(st.slips));  // a loaded machine adds
  // The truth's relazy-clock column jumps by the stall at t = 0.5 s, and ends at t + the slips.
  std::ifstream in(o.truth_csv);
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line, "t,x,y,yaw,mono_s");
  double before = 0.0, after = 0.0, last_t = 0.0, last_mono = 0.0;
  while (std::getline(in, line)) {
    double t, x, y, yaw, mono;
    ASSERT_EQ(std::sscanf(line.c_str(), "%lf,%lf,%lf,%lf,%lf", &t, &x, &y, &yaw, &mono), 5);
    if (t <= 0.45) before = mono - t;
    if (t >= 0.55 && after == 0.0) after = mono - t;
    last_t = t;
    last_mono = mono;
  }
  std::remove(o.truth_csv.c_str());
  EXPECT_GE(after - before, 0.24);
  EXPECT_NEAR(last_mono - last_t, st.slipped_s, 1e-3);
}

}  // namespace
}  // namespace relazy::sim
