#pragma once
// run_command(cmd): runs a shell command line (the binaries as an operator types them) and
// returns its exit status (as from pclose/waitpid: WEXITSTATUS for the code) and everything it
// wrote to stdout and stderr.
#include <cstdio>
#include <string>

namespace relazy::test {

struct CommandResult {
  int status = -1;
  std::string out;  // stdout and stderr, interleaved as written
};

inline CommandResult run_command(const std::string& cmd) {
  CommandResult r;
  FILE* p = ::popen((cmd + " 2>&1").c_str(), "r");
  if (!p) return r;
  char buf[4096];
  std::size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) r.out.append(buf, n);
  r.status = ::pclose(p);
  return r;
}

}  // namespace relazy::test
