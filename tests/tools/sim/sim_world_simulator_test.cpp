// The whole simulator in-process, as fast as it runs: a teach run is reproducible byte for byte
// from its seed, follows the route, and loses GNSS in the building.
#include <gtest/gtest.h>

#include <unistd.h>

#include <array>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "hal/camera/stereo_source.hpp"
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
  std::string truth, nmea, gnss_truth;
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
  o.gnss_truth_csv = base + "-gnss.csv";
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
  out.gnss_truth = slurp(o.gnss_truth_csv);
  std::remove(o.gnss_truth_csv.c_str());
  std::remove(o.truth_csv.c_str());
  std::remove(o.gnss_log.c_str());
  return out;
}

TEST(Simulator, TeachRunIsReproducibleFromItsSeed) {
  const RunOutput a = run_teach(9, 30.0, "a"), b = run_teach(9, 30.0, "b"),
                  c = run_teach(10, 30.0, "c");
  EXPECT_EQ(a.truth, b.truth);
  EXPECT_EQ(a.nmea, b.nmea);
  // The ground slips at random (PlantConfig's random slip, from the run seed): another seed,
  // another drive, which the autopilot still keeps on the route.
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

// --teach-wait: the autopilot stands at the start first, so a relazy started after the
// simulator teaches the route from its start (the experiment's map began ~0.9 m in, and a repeat
// placed at the route's start was that far behind its first vertex).
TEST(Simulator, TeachWaitStandsAtTheStartThenDrivesTheRoute) {
  const Scenario s = load_scenario(RELAZY_SOURCE_DIR "/tools/sim/scenarios/indoor_outdoor.yaml");
  SimOptions o;
  o.mode = SimMode::teach;
  o.realtime_factor = 0.0;
  o.duration_s = 6.0;
  o.teach_wait_s = 3.0;
  o.can_uri = o.gnss_link = o.camera_shm = "none";
  o.verbose = false;
  Simulator sim(s, o);
  double moved_before = 0.0;
  while (!sim.done()) {
    sim.step();
    if (sim.time() <= 3.0) moved_before = std::hypot(sim.plant().pose().x, sim.plant().pose().y);
  }
  EXPECT_LT(moved_before, 1e-9);
  EXPECT_GT(std::hypot(sim.plant().pose().x, sim.plant().pose().y), 0.5);  // ~3 s of driving
}

// --gnss-truth: one row per epoch with the true antenna and what the receiver reported, the
// reference tools/experiment/tracking.py measures the GNSS noise with. The antenna is the lever
// arm (0.35 m ahead, 0.15 m right, 1 m up, tilted by the terrain) from the true pose of --truth;
// RTK fixed epochs report it within centimetres, unless flagged as outliers or wrong fixes.
TEST(Simulator, GnssTruthLogHasEveryEpochsTrueAndReportedAntenna) {
  const RunOutput r = run_teach(9, 30.0, "gt");
  const Scenario scenario =
      load_scenario(RELAZY_SOURCE_DIR "/tools/sim/scenarios/indoor_outdoor.yaml");
  const MultipathField multipath(scenario, scenario.world_seed);
  std::istringstream truth(r.truth), gnss(r.gnss_truth);
  std::string line;
  std::getline(truth, line);
  std::vector<std::array<double, 4>> poses;
  while (std::getline(truth, line)) {
    std::array<double, 4> p{};
    ASSERT_EQ(std::sscanf(line.c_str(), "%lf,%lf,%lf,%lf", &p[0], &p[1], &p[2], &p[3]), 4);
    poses.push_back(p);
  }
  std::getline(gnss, line);
  EXPECT_EQ(line,
            "t,utc,quality,antenna_x,antenna_y,reported_x,reported_y,sigma_reported_m,"
            "sigma_true_m,latency_s,outlier,wrong_fix,outage");
  int rows = 0, fixed = 0;
  double sum_err2 = 0.0;
  while (std::getline(gnss, line)) {
    double t, utc, ax, ay, rx, ry, sr, st, lat;
    int q, outlier, wrong, outage;
    ASSERT_EQ(std::sscanf(line.c_str(), "%lf,%lf,%d,%lf,%lf,%lf,%lf,%lf,%lf,%lf,%d,%d,%d", &t, &utc,
                          &q, &ax, &ay, &rx, &ry, &sr, &st, &lat, &outlier, &wrong, &outage),
              13)
        << line;
    EXPECT_NEAR(t, 0.1 * rows, 1e-6);
    EXPECT_NEAR(utc - t, scenario.start_utc_s, 1e-3);
    const auto& p = poses[static_cast<std::size_t>(std::lround(t / 0.005))];
    ASSERT_NEAR(p[0], t, 1e-6);
    const double c = std::cos(p[3]), s = std::sin(p[3]);
    // The lever arm in the plane; the 1 m mast moves the antenna ~3.5 cm rms with the tilt.
    EXPECT_NEAR(ax, p[1] + 0.35 * c + 0.15 * s, 0.15) << line;
    EXPECT_NEAR(ay, p[2] + 0.35 * s - 0.15 * c, 0.15) << line;
    if (q == 4 && !outlier && !wrong) {
      // Less the multipath of the place and the sky (decimetres, computed independently here):
      // the fixed noise (1.5 cm) and the run's drift remain.
      const Eigen::Vector2d e = Eigen::Vector2d(rx - ax, ry - ay) - multipath.bias(ax, ay, utc);
      EXPECT_LT(e.norm(), 0.12) << line;
      sum_err2 += e.squaredNorm();
      ++fixed;
    }
    ++rows;
  }
  EXPECT_EQ(rows, 300);
  ASSERT_GT(fixed, 200);
  // sigma_fixed 1.5 cm per axis plus a drift of ~1 cm: about 2-4 cm horizontally, not 0.
  const double rms = std::sqrt(sum_err2 / fixed);
  EXPECT_GT(rms, 0.015);
  EXPECT_LT(rms, 0.06);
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

// The experiment's default route, 350 m with 123 m in the hall, is drivable by the teach
// autopilot through its doors and its U-turn, and the hall has no fix.
TEST(Simulator, TeachAutopilotDrivesThePaperProportionedRoute) {
  const RunOutput r = run_teach(1, 0.0, "paper", "indoor_outdoor_paper.yaml");
  const double length = 20 + 56 + 56 + 2 + 72 + 40 + 10 + 5 * 8 * M_PI / 2 + 10 * M_PI;
  EXPECT_NEAR(r.stats.distance_m, length, 0.8);
  EXPECT_NEAR(r.stats.t_s, length / 0.8 + 2.0 + 2.0, 3.0);  // what run.sh's ROUTE_S 445 covers
  EXPECT_LT(r.max_lateral, 0.08);
  const double indoor = 46 + 10 * M_PI + 46;
  EXPECT_NEAR(static_cast<double>(r.stats.gnss_no_fix - r.stats.gnss_outage) / 10.0, indoor / 0.8,
              2.0);
  EXPECT_GT(r.stats.gnss_fixed, r.stats.gnss_epochs / 3);
}

// The simulator's camera sees the world of the run's day (--start-utc): inside a closed hall,
// where no surface is lit by the sun, the same day at another hour gives the same image bytes,
// the next day (a crate that moves every day) another image.
const char* kHall = R"(
origin: {lat_deg: 43.7822, lon_deg: -79.4660}
start_utc_s: 1781884800
route: {start: {x: 5, y: 10, yaw_deg: 0}, segments: [{line: 10}]}
world:
  seed: 4
  changes:
    trolley: {move_prob_per_day: 1.0, shift_m: 0.6, yaw_deg: 20}
  indoor:
    - {area: {min: [0, 0], max: [30, 20]}, ceiling_m: 4}
  boxes:
    - {center: [15, 0], size: [30, 0.3, 4]}
    - {center: [15, 20], size: [30, 0.3, 4]}
    - {center: [0, 10], size: [0.3, 20, 4]}
    - {center: [30, 10], size: [0.3, 20, 4]}
    - {center: [12, 10.5], size: [0.8, 1.2, 1.0], movable: trolley}
)";
std::vector<std::uint8_t> first_left_image(double start_utc_s, const std::string& tag) {
  const Scenario s = parse_scenario(kHall, "hall");
  SimOptions o;
  o.mode = SimMode::teach;
  o.realtime_factor = 0.0;
  o.duration_s = 0.05;
  o.start_utc_s = start_utc_s;
  o.can_uri = o.gnss_link = "none";
  const std::string ring = "relazy-sim-test-" + std::to_string(::getpid()) + "-" + tag;
  o.camera_shm = "shm:" + ring;
  o.verbose = false;
  Simulator sim(s, o);
  hal::camera::SourceOptions so;
  so.timeout_s = 5.0;
  auto src = hal::camera::open_stereo_source("shm:" + ring, so);
  while (!sim.done()) sim.step();
  msg::StereoFrame f;
  EXPECT_EQ(src->read(f), hal::camera::ReadStatus::ok);
  const cv::Mat& left = src->pool().left(f.pool_slot);
  std::vector<std::uint8_t> out(left.datastart, left.dataend);
  src->pool().release(f.pool_slot);
  return out;
}

TEST(Simulator, TheCameraSeesTheWorldOfTheRunsDay) {
  const double teach = 1781884800.0;  // 10:42 local mean solar time
  const auto noon = first_left_image(teach, "a"), evening = first_left_image(teach + 6 * 3600, "b"),
             next_day = first_left_image(teach + 86400, "c");
  ASSERT_EQ(noon.size(), 640u * 480u);
  EXPECT_EQ(noon, evening);
  std::size_t differ = 0;
  for (std::size_t i = 0; i < noon.size(); ++i) differ += noon[i] != next_day[i];
  EXPECT_GT(differ, 1000u);
  EXPECT_LT(differ, noon.size() / 4);  // the trolley's part of the image, not all of it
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
