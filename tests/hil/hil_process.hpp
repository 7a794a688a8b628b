#pragma once
// Process helpers of the hardware-in-the-loop tests: relazy and relazy-sim run as child
// processes of the test, each writing its own log, and the simulator's ground truth is read back.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "tests/support/process.hpp"

namespace relazy::hil {

struct TruthSample {
  double t, x, y, yaw;
};

// fork + exec with stdout and stderr to `log`, in `cwd`; `env` ("NAME=value") is added to the
// child's environment.
inline pid_t spawn(const std::vector<std::string>& args, const std::string& log,
                   const std::string& cwd, const std::vector<std::string>& env = {}) {
  std::fflush(nullptr);  // or the child's freopen writes the test's buffered output again
  const pid_t pid = fork();
  if (pid == 0) {
    // One open file for both: stdout's buffered writes must not overwrite stderr's lines.
    if (!freopen(log.c_str(), "w", stdout) || dup2(fileno(stdout), STDERR_FILENO) < 0) _exit(126);
    std::vector<char*> argv;
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    if (chdir(cwd.c_str()) != 0) _exit(125);
    for (const auto& e : env) putenv(const_cast<char*>(e.c_str()));
    execv(argv[0], argv.data());
    _exit(127);
  }
  return pid;
}

// The exit code, 128 for a signal, -1 (after SIGKILL) when it did not end within timeout_s.
inline int wait_exit(pid_t pid, int timeout_s) {
  for (int i = 0; i < timeout_s * 10; ++i) {
    int st = 0;
    if (waitpid(pid, &st, WNOHANG) == pid) return WIFEXITED(st) ? WEXITSTATUS(st) : 128;
    usleep(100'000);
  }
  kill(pid, SIGKILL);
  waitpid(pid, nullptr, 0);
  return -1;
}

// Runs a command to completion (tests/support/process.hpp); its stdout and stderr, and the exit
// code in `status` (-1 when it did not exit).
inline std::string run_command(const std::string& cmd, int& status) {
  const test::CommandResult r = test::run_command(cmd);
  status = WIFEXITED(r.status) ? WEXITSTATUS(r.status) : -1;
  return r.out;
}

// relazy-sim --truth CSV: t,x,y,yaw at the plant rate.
inline std::vector<TruthSample> read_truth(const std::string& path) {
  std::vector<TruthSample> out;
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);  // header
  while (std::getline(in, line)) {
    std::stringstream ss(line);
    TruthSample s;
    char c;
    if (ss >> s.t >> c >> s.x >> c >> s.y >> c >> s.yaw) out.push_back(s);
  }
  return out;
}

// Distance from p to the polyline `path`.
inline double lateral(double px, double py, const std::vector<TruthSample>& path) {
  double best = 1e9;
  for (std::size_t i = 1; i < path.size(); ++i) {
    const double ax = path[i - 1].x, ay = path[i - 1].y;
    const double dx = path[i].x - ax, dy = path[i].y - ay;
    const double L2 = dx * dx + dy * dy;
    if (L2 < 1e-12) continue;
    const double t = std::clamp(((px - ax) * dx + (py - ay) * dy) / L2, 0.0, 1.0);
    best = std::min(best, std::hypot(px - ax - t * dx, py - ay - t * dy));
  }
  return best;
}

// The endpoints of one test process and config/sim.yaml rewritten to use them.
struct Rig {
  std::string dir, shm, pty, relazy_can, sim_can, config;

  // `extra_yaml` is appended to the configuration (keys config/sim.yaml does not set).
  Rig(const std::string& binary_dir, const std::string& source_dir, const std::string& name,
      const std::string& extra_yaml = "") {
    dir = binary_dir + "/" + name;
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    const int port = 21000 + static_cast<int>(getpid() % 4000) * 2;
    shm = "shm:relazy-" + name + "-" + std::to_string(getpid());
    pty = dir + "/gnss-pty";
    relazy_can = "udp:" + std::to_string(port) + ":127.0.0.1:" + std::to_string(port + 1);
    sim_can = "udp:" + std::to_string(port + 1) + ":127.0.0.1:" + std::to_string(port);
    config = dir + "/sim.yaml";
    std::ifstream in(source_dir + "/config/sim.yaml");
    std::stringstream text;
    text << in.rdbuf();
    std::string yaml = text.str();
    auto replace = [&](const std::string& from, const std::string& to) {
      const auto at = yaml.find(from);
      if (at == std::string::npos)
        throw std::runtime_error("config/sim.yaml has no '" + from + "'");
      yaml.replace(at, from.size(), to);
    };
    replace("source: shm:relazy-sim", "source: " + shm);
    replace("device: /tmp/relazy-sim-gnss", "device: " + pty);
    replace("bus: udp:20000:127.0.0.1:20001", "bus: " + relazy_can);
    std::ofstream(config) << yaml << extra_yaml;
  }

  // relazy-sim's arguments for this rig's endpoints.
  std::vector<std::string> sim_endpoints() const {
    return {"--can", sim_can, "--gnss-link", pty, "--camera-shm", shm};
  }
};

}  // namespace relazy::hil
