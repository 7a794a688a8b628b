// Hardware-in-the-loop, end to end: relazy and relazy-sim as separate processes, talking over the
// simulator's pseudo-terminal (GNSS, NMEA), its shared-memory stereo ring (camera) and the UDP CAN
// bus (CiA 402 drives). Teach 30 s of the indoor-outdoor route with the simulator's autopilot,
// then let relazy drive it back from a 0.15 m / 2 degree offset and measure the true lateral
// error from the simulator's ground truth. The test's own shared-memory ring, pseudo-terminal and
// UDP ports (from its pid) keep it apart from a demo or another build's HIL test on the machine.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "estimator/map/map_store.hpp"

namespace {

const std::string kBin = RELAZY_BINARY_DIR;
const std::string kSrc = RELAZY_SOURCE_DIR;

pid_t spawn(const std::vector<std::string>& args, const std::string& log) {
  const pid_t pid = fork();
  if (pid == 0) {
    if (!freopen(log.c_str(), "w", stdout) || !freopen(log.c_str(), "a", stderr)) _exit(126);
    std::vector<char*> argv;
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    if (chdir(kSrc.c_str()) != 0) _exit(125);
    execv(argv[0], argv.data());
    _exit(127);
  }
  return pid;
}

int wait_exit(pid_t pid, int timeout_s) {
  for (int i = 0; i < timeout_s * 10; ++i) {
    int st = 0;
    if (waitpid(pid, &st, WNOHANG) == pid) return WIFEXITED(st) ? WEXITSTATUS(st) : 128;
    usleep(100'000);
  }
  kill(pid, SIGKILL);
  waitpid(pid, nullptr, 0);
  return -1;
}

std::vector<std::pair<double, double>> read_truth(const std::string& path) {
  std::vector<std::pair<double, double>> xy;
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);  // header t,x,y,yaw
  while (std::getline(in, line)) {
    std::stringstream ss(line);
    double t, x, y;
    char c;
    if (ss >> t >> c >> x >> c >> y) xy.emplace_back(x, y);
  }
  return xy;
}

double lateral(const std::pair<double, double>& p,
               const std::vector<std::pair<double, double>>& path) {
  double best = 1e9;
  for (std::size_t i = 1; i < path.size(); ++i) {
    const double ax = path[i - 1].first, ay = path[i - 1].second;
    const double dx = path[i].first - ax, dy = path[i].second - ay;
    const double L2 = dx * dx + dy * dy;
    if (L2 < 1e-12) continue;
    const double t = std::clamp(((p.first - ax) * dx + (p.second - ay) * dy) / L2, 0.0, 1.0);
    best = std::min(best, std::hypot(p.first - ax - t * dx, p.second - ay - t * dy));
  }
  return best;
}

TEST(Hil, TeachThenRepeatDrivesTheRouteWithCentimetreError) {
  if (!std::filesystem::exists(kBin + "/relazy-sim") || !std::filesystem::exists(kBin + "/relazy"))
    GTEST_SKIP() << "relazy or relazy-sim not built";
  const std::string dir = kBin + "/hil";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const std::string scenario = kSrc + "/tools/sim/scenarios/indoor_outdoor.yaml";
  const std::string map = dir + "/map.db";
  // config/sim.yaml with this test's endpoints.
  const int port = 21000 + static_cast<int>(getpid() % 4000) * 2;
  const std::string shm = "shm:relazy-hil-" + std::to_string(getpid());
  const std::string pty = dir + "/gnss-pty";
  const std::string relazy_can =
      "udp:" + std::to_string(port) + ":127.0.0.1:" + std::to_string(port + 1);
  const std::string sim_can =
      "udp:" + std::to_string(port + 1) + ":127.0.0.1:" + std::to_string(port);
  const std::string config = dir + "/sim.yaml";
  {
    std::ifstream in(kSrc + "/config/sim.yaml");
    std::stringstream text;
    text << in.rdbuf();
    std::string yaml = text.str();
    auto replace = [&](const std::string& from, const std::string& to) {
      const auto at = yaml.find(from);
      ASSERT_NE(at, std::string::npos) << "config/sim.yaml has no '" << from << "'";
      yaml.replace(at, from.size(), to);
    };
    replace("source: shm:relazy-sim", "source: " + shm);
    replace("device: /tmp/relazy-sim-gnss", "device: " + pty);
    replace("bus: udp:20000:127.0.0.1:20001", "bus: " + relazy_can);
    std::ofstream(config) << yaml;
  }
  const std::vector<std::string> endpoints = {"--can", sim_can,        "--gnss-link",
                                              pty,     "--camera-shm", shm};
  auto sim_args = [&](std::vector<std::string> args) {
    args.insert(args.end(), endpoints.begin(), endpoints.end());
    return args;
  };

  // Teach.
  pid_t sim = spawn(sim_args({kBin + "/relazy-sim", "--scenario", scenario, "--mode", "teach",
                              "--duration", "34", "--quiet", "--truth", dir + "/teach.csv"}),
                    dir + "/sim-teach.log");
  usleep(2'000'000);
  pid_t rel = spawn({kBin + "/relazy", "run", "--config", config, "--mode", "teach", "--no-drive",
                     "--duration", "30", "--map", map},
                    dir + "/relazy-teach.log");
  ASSERT_EQ(wait_exit(rel, 90), 0) << "see " << dir << "/relazy-teach.log";
  wait_exit(sim, 30);
  {
    // The map: every vertex, GNSS at the vertices outdoors, and the fixes received after the
    // last keyframe kept with the last vertex rather than lost.
    relazy::map::MapStore store(map, relazy::map::MapStore::Mode::read_only);
    const std::uint32_t n = store.vertex_count(0);
    ASSERT_GT(n, 20u);
    relazy::map::Vertex last;
    ASSERT_TRUE(store.load_vertex({0, n - 1}, last)) << store.last_error();
    std::size_t after = 0;
    for (const auto& g : last.gnss) after += g.t_s > last.t_s;
    EXPECT_GT(after, 0u) << "no fix after the last keyframe's time on the last vertex";
    // The simulated receiver gives 10 fixes a second outdoors; relazy taught for 30 s outdoors.
    EXPECT_GT(store.summary().gnss_fixes, 240u);
  }

  // Repeat: relazy drives.
  sim = spawn(sim_args({kBin + "/relazy-sim", "--scenario", scenario, "--mode", "repeat",
                        "--duration", "50", "--quiet", "--truth", dir + "/repeat.csv"}),
              dir + "/sim-repeat.log");
  usleep(2'000'000);
  rel = spawn({kBin + "/relazy", "run", "--config", config, "--mode", "repeat", "--auto-resume",
               "--duration", "42", "--map", map},
              dir + "/relazy-repeat.log");
  ASSERT_EQ(wait_exit(rel, 120), 0) << "see " << dir << "/relazy-repeat.log";
  kill(sim, SIGINT);
  wait_exit(sim, 30);

  const auto teach = read_truth(dir + "/teach.csv");
  const auto repeat = read_truth(dir + "/repeat.csv");
  ASSERT_GT(teach.size(), 100u);
  ASSERT_GT(repeat.size(), 100u);
  double taught = 0.0, driven = 0.0;
  for (std::size_t i = 1; i < teach.size(); ++i)
    taught +=
        std::hypot(teach[i].first - teach[i - 1].first, teach[i].second - teach[i - 1].second);
  std::vector<double> err;
  for (std::size_t i = 1; i < repeat.size(); ++i) {
    driven +=
        std::hypot(repeat[i].first - repeat[i - 1].first, repeat[i].second - repeat[i - 1].second);
    if (i % 20 == 0) err.push_back(lateral(repeat[i], teach));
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
}

}  // namespace
