#pragma once
// Process helpers of the hardware-in-the-loop tests: relazy and relazy-sim run as child
// processes of the test, each writing its own log, and the simulator's ground truth is read back.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace relazy::hil {

struct TruthSample {
  double t, x, y, yaw;
};

// fork + exec with stdout and stderr to `log`, in `cwd`.
inline pid_t spawn(const std::vector<std::string>& args, const std::string& log,
                   const std::string& cwd) {
  const pid_t pid = fork();
  if (pid == 0) {
    // One open file for both: stdout's buffered writes must not overwrite stderr's lines.
    if (!freopen(log.c_str(), "w", stdout) || dup2(fileno(stdout), STDERR_FILENO) < 0) _exit(126);
    std::vector<char*> argv;
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    if (chdir(cwd.c_str()) != 0) _exit(125);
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

// Runs a command to completion; its stdout and stderr, and the exit status in `status`.
inline std::string run_command(const std::string& cmd, int& status) {
  std::string out;
  FILE* p = ::popen((cmd + " 2>&1").c_str(), "r");
  if (!p) {
    status = -1;
    return out;
  }
  char buf[4096];
  std::size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
  const int st = ::pclose(p);
  status = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return out;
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

}  // namespace relazy::hil
