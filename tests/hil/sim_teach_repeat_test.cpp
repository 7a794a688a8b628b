// Hardware-in-the-loop, end to end: relazy and relazy-sim as separate processes, talking over the
// simulator's pseudo-terminal (GNSS, NMEA), its shared-memory stereo ring (camera) and the UDP CAN
// bus (CiA 402 drives). Teach 30 s of the indoor-outdoor route with the simulator's autopilot,
// then let relazy drive it back from a 0.15 m / 2 degree offset and measure the true lateral
// error from the simulator's ground truth; then once more with the global-frame baseline
// (localization.method: global_filter). The test's own shared-memory ring, pseudo-terminal and
// UDP ports (from its pid) keep it apart from a demo or another build's HIL test on the machine.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "estimator/map/map_store.hpp"
#include "tests/hil/hil_process.hpp"

namespace {

using namespace relazy::hil;

const std::string kBin = RELAZY_BINARY_DIR;
const std::string kSrc = RELAZY_SOURCE_DIR;

TEST(Hil, TeachThenRepeatDrivesTheRouteWithCentimetreError) {
  if (!std::filesystem::exists(kBin + "/relazy-sim") || !std::filesystem::exists(kBin + "/relazy"))
    GTEST_SKIP() << "relazy or relazy-sim not built";
  const Rig rig(kBin, kSrc, "hil");
  const std::string& dir = rig.dir;
  const std::string& config = rig.config;
  const std::string scenario = kSrc + "/tools/sim/scenarios/indoor_outdoor.yaml";
  const std::string map = dir + "/map.db";
  const std::vector<std::string> endpoints = rig.sim_endpoints();
  auto sim_args = [&](std::vector<std::string> args) {
    args.insert(args.end(), endpoints.begin(), endpoints.end());
    return args;
  };

  // Teach.
  pid_t sim = spawn(sim_args({kBin + "/relazy-sim", "--scenario", scenario, "--mode", "teach",
                              "--duration", "34", "--quiet", "--truth", dir + "/teach.csv"}),
                    dir + "/sim-teach.log", kSrc);
  usleep(2'000'000);
  pid_t rel = spawn({kBin + "/relazy", "run", "--config", config, "--mode", "teach", "--no-drive",
                     "--duration", "30", "--map", map},
                    dir + "/relazy-teach.log", kSrc);
  ASSERT_EQ(wait_exit(rel, 90), 0) << "see " << dir << "/relazy-teach.log";
  wait_exit(sim, 30);
  {
    // The map: every vertex, GNSS at the vertices outdoors, and every fix the teach took stored,
    // those received after the last keyframe too (kept with the last vertex rather than lost):
    // the count relazy reports equals the map's, with none dropped.
    relazy::map::MapStore store(map, relazy::map::MapStore::Mode::read_only);
    const std::uint32_t n = store.vertex_count(0);
    ASSERT_GT(n, 20u);
    std::ifstream log(dir + "/relazy-teach.log");
    std::stringstream text;
    text << log.rdbuf();
    const std::size_t at = text.str().find("  teach GNSS: ");
    ASSERT_NE(at, std::string::npos) << "no teach GNSS line in relazy-teach.log";
    unsigned long long taken = 0, stored = 0, dropped = 0;
    ASSERT_EQ(std::sscanf(text.str().c_str() + at,
                          "  teach GNSS: %llu fixes taken, %llu stored with the vertices, %llu "
                          "dropped",
                          &taken, &stored, &dropped),
              3);
    EXPECT_EQ(dropped, 0u);
    EXPECT_EQ(stored, taken) << "fixes lost at the end of the teach";
    EXPECT_EQ(store.summary().gnss_fixes, stored);
    EXPECT_GT(store.summary().gnss_fixes, 240u);
  }

  // Repeat: relazy drives.
  sim = spawn(sim_args({kBin + "/relazy-sim", "--scenario", scenario, "--mode", "repeat",
                        "--duration", "50", "--quiet", "--truth", dir + "/repeat.csv"}),
              dir + "/sim-repeat.log", kSrc);
  usleep(2'000'000);
  rel = spawn({kBin + "/relazy", "run", "--config", config, "--mode", "repeat", "--auto-resume",
               "--duration", "42", "--map", map},
              dir + "/relazy-repeat.log", kSrc);
  // The running executable's threads are DESIGN.md's, each named, and no others (no library
  // worker pool inheriting a real-time priority): read from /proc while it drives.
  usleep(15'000'000);
  std::multiset<std::string> threads;
  for (const auto& t :
       std::filesystem::directory_iterator("/proc/" + std::to_string(rel) + "/task")) {
    std::ifstream comm(t.path() / "comm");
    std::string name;
    std::getline(comm, name);
    threads.insert(name);
  }
  // (No control socket in this configuration, and no recorder: runtime.log_dir is not set.)
  std::multiset<std::string> expected = {"relazy",      "relazy-camera", "relazy-localize",
                                         "relazy-gnss", "relazy-motor",  "relazy-mapio"};
#if defined(__SANITIZE_THREAD__)
  expected.insert("relazy");  // ThreadSanitizer's own background thread (make tsan)
#endif
  EXPECT_EQ(threads, expected) << "the threads of relazy run (repeat, driving)";
  ASSERT_EQ(wait_exit(rel, 120), 0) << "see " << dir << "/relazy-repeat.log";
  kill(sim, SIGINT);
  wait_exit(sim, 30);

  const auto teach = read_truth(dir + "/teach.csv");
  const auto repeat = read_truth(dir + "/repeat.csv");
  ASSERT_GT(teach.size(), 100u);
  ASSERT_GT(repeat.size(), 100u);
  double taught = 0.0, driven = 0.0;
  for (std::size_t i = 1; i < teach.size(); ++i)
    taught += std::hypot(teach[i].x - teach[i - 1].x, teach[i].y - teach[i - 1].y);
  std::vector<double> err;
  for (std::size_t i = 1; i < repeat.size(); ++i) {
    driven += std::hypot(repeat[i].x - repeat[i - 1].x, repeat[i].y - repeat[i - 1].y);
    if (i % 20 == 0) err.push_back(lateral(repeat[i].x, repeat[i].y, teach));
  }
  ASSERT_FALSE(err.empty());
  const std::size_t from = err.size() / 4;  // after the start offset is pulled in
  double ss = 0.0, mx = 0.0;
  for (std::size_t i = from; i < err.size(); ++i) {
    ss += err[i] * err[i];
    mx = std::max(mx, err[i]);
  }
  const double rms = std::sqrt(ss / static_cast<double>(err.size() - from));
  std::printf("HIL: taught %.1f m, repeat drove %.1f m, lateral RMS %.3f m, max %.3f m\n", taught,
              driven, rms, mx);
  EXPECT_GT(driven, 0.7 * taught) << "relazy did not drive the route (see relazy-repeat.log)";
  EXPECT_LT(rms, 0.05);
  EXPECT_LT(mx, 0.15);

  // The global-frame baseline (localization.method: global_filter, issue 11) drives the same
  // route from the same offset through the same tracker: GNSS and VO only, in UTM, following the
  // teach run's UTM track the same filter recorded.
  const std::string gf_config = dir + "/global_filter.yaml";
  {
    std::ifstream in(config);
    std::stringstream yaml;
    yaml << in.rdbuf();
    std::string text = yaml.str();
    const std::size_t at = text.find("  method: lazy\n");
    ASSERT_NE(at, std::string::npos) << config << " has no localization method";
    text.replace(at, 15, "  method: global_filter\n");
    std::ofstream(gf_config) << text;
  }
  sim = spawn(sim_args({kBin + "/relazy-sim", "--scenario", scenario, "--mode", "repeat",
                        "--duration", "50", "--quiet", "--truth", dir + "/repeat-gf.csv"}),
              dir + "/sim-repeat-gf.log", kSrc);
  usleep(2'000'000);
  rel = spawn({kBin + "/relazy", "run", "--config", gf_config, "--mode", "repeat", "--auto-resume",
               "--duration", "42", "--map", map},
              dir + "/relazy-repeat-gf.log", kSrc);
  ASSERT_EQ(wait_exit(rel, 120), 0) << "see " << dir << "/relazy-repeat-gf.log";
  kill(sim, SIGINT);
  wait_exit(sim, 30);
  {
    std::ifstream log(dir + "/relazy-repeat-gf.log");
    std::stringstream text;
    text << log.rdbuf();
    const std::size_t at = text.str().find("; live fixes ");
    ASSERT_NE(at, std::string::npos) << "no global filter line in relazy-repeat-gf.log";
    unsigned long long used = 0;
    ASSERT_EQ(std::sscanf(text.str().c_str() + at, "; live fixes %llu used", &used), 1);
    EXPECT_GT(used, 200u) << "the filter took too few fixes (10 Hz for ~35 s outdoors)";
  }
  const auto gf = read_truth(dir + "/repeat-gf.csv");
  ASSERT_GT(gf.size(), 100u);
  double gf_driven = 0.0;
  std::vector<double> gf_err;
  for (std::size_t i = 1; i < gf.size(); ++i) {
    gf_driven += std::hypot(gf[i].x - gf[i - 1].x, gf[i].y - gf[i - 1].y);
    if (i % 20 == 0) gf_err.push_back(lateral(gf[i].x, gf[i].y, teach));
  }
  ASSERT_FALSE(gf_err.empty());
  double gf_ss = 0.0, gf_mx = 0.0;
  for (std::size_t i = gf_err.size() / 4; i < gf_err.size(); ++i) {
    gf_ss += gf_err[i] * gf_err[i];
    gf_mx = std::max(gf_mx, gf_err[i]);
  }
  const double gf_rms = std::sqrt(gf_ss / static_cast<double>(gf_err.size() - gf_err.size() / 4));
  std::printf("HIL global filter: repeat drove %.1f m, lateral RMS %.3f m, max %.3f m\n", gf_driven,
              gf_rms, gf_mx);
  EXPECT_GT(gf_driven, 0.7 * taught) << "see relazy-repeat-gf.log";
  // Centimetres to a decimetre, as a global-frame filter over RTK is (two runs, 19:20-19:27:
  // 0.020 and 0.041 m RMS, 0.041 and 0.070 m max; relazy 0.002-0.013 m RMS on the same).
  EXPECT_LT(gf_rms, 0.10);
  EXPECT_LT(gf_mx, 0.25);
}

}  // namespace
