// The whole simulator in-process, as fast as it runs: a teach run is reproducible byte for byte
// from its seed, follows the route, and loses GNSS in the building.
#include <gtest/gtest.h>

#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>

#include "tools/sim/world/simulator.hpp"

namespace relazy::sim {
namespace {

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

struct RunOutput {
  std::string truth, nmea;
  SimStats stats;
  double max_lateral = 0.0;
};

RunOutput run_teach(std::uint64_t seed, double duration_s, const std::string& tag,
                    const std::string& scenario = "indoor_outdoor.yaml") {
  const Scenario s = load_scenario(RELAZY_SOURCE_DIR "/tools/sim/scenarios/" + scenario);
  SimOptions o;
  o.mode = SimMode::teach;
  o.seed = seed;
  o.realtime_factor = 0.0;
  o.duration_s = duration_s;
  o.can_uri = "none";
  o.gnss_link = "none";
  o.camera_shm = "none";
  const std::string base = "/tmp/relazy-sim-test-" + std::to_string(::getpid()) + "-" + tag;
  o.truth_csv = base + ".csv";
  o.gnss_log = base + ".nmea";
  o.verbose = false;
  RunOutput out;
  {
    Simulator sim(s, o);
    std::atomic<bool> stop{false};
    double s_hint = 0.0;
    while (!sim.done()) {
      sim.step();
      const Pose2& p = sim.plant().pose();
      const RouteProjection pr = sim.route().project(p.x, p.y, s_hint, 2.0);
      s_hint = pr.s;
      out.max_lateral = std::max(out.max_lateral, std::abs(pr.lateral));
    }
    sim.run(stop);  // flushes the logs
    out.stats = sim.stats();
  }
  out.truth = slurp(o.truth_csv);
  out.nmea = slurp(o.gnss_log);
  std::remove(o.truth_csv.c_str());
  std::remove(o.gnss_log.c_str());
  return out;
}

TEST(Simulator, TeachRunIsReproducibleFromItsSeed) {
  const RunOutput a = run_teach(9, 30.0, "a"), b = run_teach(9, 30.0, "b"),
                  c = run_teach(10, 30.0, "c");
  EXPECT_EQ(a.truth, b.truth);
  EXPECT_EQ(a.nmea, b.nmea);
  // The ground slips at random (PlantConfig's random slip, from the run seed): another seed, another
  // drive, which the autopilot still keeps on the route.
  EXPECT_NE(a.truth, c.truth);
  EXPECT_LT(a.max_lateral, 0.1);
  EXPECT_LT(c.max_lateral, 0.1);
  EXPECT_NE(a.nmea, c.nmea);
  EXPECT_EQ(a.stats.steps, 6000u);
  EXPECT_EQ(a.stats.gnss_epochs, 300u);
  // Truth at the plant rate: a header and one line per step plus t = 0.
  EXPECT_EQ(std::count(a.truth.begin(), a.truth.end(), '\n'), 6002);
}

TEST(Simulator, TeachAutopilotDrivesTheWholeRouteAndTheBuildingHasNoGnss) {
  const RunOutput r = run_teach(1, 0.0, "full");
  // 185.7 m at 0.8 m/s plus the ramps and 2 s standing at the end.
  EXPECT_NEAR(r.stats.t_s, 185.7 / 0.8 + 2.0 + 2.0, 3.0);
  EXPECT_NEAR(r.stats.distance_m, 185.7, 0.5);
  EXPECT_LT(r.max_lateral, 0.06);
  // 30 m indoors at 0.8 m/s: ~37 s without a fix, besides the short outages outdoors.
  EXPECT_NEAR(static_cast<double>(r.stats.gnss_no_fix - r.stats.gnss_outage) / 10.0, 30.0 / 0.8,
              1.5);
  EXPECT_GT(r.stats.gnss_fixed, r.stats.gnss_epochs / 2);
}

// The second scenario's route (right turns, a 3 m U-turn, the underpass) is drivable too.
TEST(Simulator, TeachAutopilotDrivesTheUnderpassRouteThroughItsUTurn) {
  const RunOutput r = run_teach(1, 0.0, "south", "underpass_south.yaml");
  const double length = 25 + 20 + 15 + 8 + 14 + M_PI * (6 / 2.0 + 4 / 2.0 + 3 + 5 / 2.0);
  EXPECT_NEAR(r.stats.distance_m, length, 0.5);
  EXPECT_LT(r.max_lateral, 0.08);
  // 8 m under the deck at 0.8 m/s: ~10 s without a fix, besides outdoor outages.
  EXPECT_NEAR(static_cast<double>(r.stats.gnss_no_fix - r.stats.gnss_outage) / 10.0, 8.0 / 0.8,
              1.0);
}

// In the simulator an epoch's bytes appear on the line only after its latency, as a burst at
// the scenario's baud rate: relazy reads the position of time t at t + 30..150 ms + the burst.
TEST(Simulator, GnssEpochsReachTheLineAfterTheirLatency) {
  Scenario s = load_scenario(RELAZY_SOURCE_DIR "/tools/sim/scenarios/indoor_outdoor.yaml");
  // Latencies up to 90 ms: one epoch's burst (~25 ms) is over before the next can start, so
  // each epoch's first byte can be told apart.
  s.gnss.latency_max_s = 0.09;
  SimOptions o;
  o.realtime_factor = 0.0;
  o.can_uri = o.gnss_link = o.camera_shm = "none";
  o.verbose = false;
  Simulator sim(s, o);
  const double dt = 1.0 / s.plant.rate_hz, bt = 10.0 / s.gnss.baud;
  for (int epoch = 0; epoch < 50; ++epoch) {
    const double tag = 0.1 * epoch;
    // Poll up to tag + 25 ms: the earlier epochs are out, this one (>= 30 ms) not yet.
    while (sim.time() < tag + 0.025 - 1e-9) sim.step();
    ASSERT_EQ(sim.stats().gnss_epochs, static_cast<std::uint64_t>(epoch + 1));
    const double latency = sim.gnss().last_truth().latency_s;
    ASSERT_GE(latency, 0.03);
    ASSERT_LE(latency, 0.09);
    const std::uint64_t before = sim.stats().gnss_bytes;
    double first = -1.0;
    while (first < 0.0 && sim.time() < tag + 0.1 - 1e-9) {
      const double polled_at = sim.time();  // the step polls the line at its start time
      sim.step();
      if (sim.stats().gnss_bytes > before) first = polled_at;
    }
    // The first byte is complete at tag + latency + one byte time; the poll after that sees it.
    ASSERT_GE(first, 0.0) << epoch;
    EXPECT_GE(first + 1e-9, tag + latency + bt) << epoch;
    EXPECT_LT(first, tag + latency + bt + dt) << epoch;
  }
}

}  // namespace
}  // namespace relazy::sim
