// tools/systemd/relazy.service: `systemd-analyze verify` accepts it and `systemd-analyze security
// --offline=true` rates its exposure 4.0 or lower ("OK"), so the hardening the README promises is
// the unit that `make install` ships.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>

#include "tests/support/process.hpp"

namespace {

const std::string kSrc = RELAZY_SOURCE_DIR;
const std::string kBin = RELAZY_BINARY_DIR;
const std::string kUnit = kSrc + "/tools/systemd/relazy.service";

bool have_systemd_analyze() {
  return std::system("command -v systemd-analyze >/dev/null 2>&1") == 0;
}

std::string run(const std::string& cmd, int& status) {
  const relazy::test::CommandResult r = relazy::test::run_command(cmd);
  status = WIFEXITED(r.status) ? WEXITSTATUS(r.status) : -1;
  return r.out;
}

TEST(RelazyService, VerifyPasses) {
  if (!have_systemd_analyze()) GTEST_SKIP() << "systemd-analyze is not installed";
  if (!std::filesystem::exists(kBin + "/relazy")) GTEST_SKIP() << "relazy not built";
  // verify also checks that ExecStart= is executable: point it at this build's binary (the only
  // change), since /usr/local/bin/relazy exists only after `make install`.
  std::ifstream in(kUnit);
  std::stringstream ss;
  ss << in.rdbuf();
  std::string unit = ss.str();
  const std::string from = "ExecStart=/usr/local/bin/relazy ";
  const auto at = unit.find(from);
  ASSERT_NE(at, std::string::npos) << "no ExecStart=/usr/local/bin/relazy in " << kUnit;
  unit.replace(at, from.size(), "ExecStart=" + kBin + "/relazy ");
  const std::string dir = kBin + "/systemd-verify-" + std::to_string(::getpid());
  std::filesystem::create_directories(dir);
  std::ofstream(dir + "/relazy.service") << unit;
  int status = 0;
  const std::string out = run("systemd-analyze verify " + dir + "/relazy.service", status);
  std::filesystem::remove_all(dir);
  EXPECT_EQ(status, 0) << out;
  EXPECT_EQ(out.find("relazy.service"), std::string::npos) << "warnings about the unit:\n" << out;
}

TEST(RelazyService, SecurityExposureIsAtMostFour) {
  if (!have_systemd_analyze()) GTEST_SKIP() << "systemd-analyze is not installed";
  int status = 0;
  const std::string out = run("systemd-analyze security --offline=true " + kUnit, status);
  std::smatch m;
  ASSERT_TRUE(
      std::regex_search(out, m, std::regex(R"(Overall exposure level for [^:]+: ([0-9.]+))")))
      << out;
  const double exposure = std::stod(m[1]);
  std::printf("systemd-analyze security --offline=true: exposure %.1f\n", exposure);
  EXPECT_LE(exposure, 4.0) << out;
}

TEST(RelazyService, RunsAsItsOwnUserWithoutCapabilities) {
  std::ifstream in(kUnit);
  ASSERT_TRUE(in) << kUnit;
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string u = ss.str();
  for (const char* line :
       {"Type=notify\n", "User=relazy\n", "NoNewPrivileges=yes\n", "CapabilityBoundingSet=\n",
        "ProtectSystem=strict\n", "ProtectHome=yes\n", "PrivateTmp=yes\n", "LimitRTPRIO=99\n",
        "LimitMEMLOCK=infinity\n", "RuntimeDirectory=relazy\n", "UMask=0027\n"}) {
    EXPECT_NE(u.find(std::string("\n") + line), std::string::npos) << "missing " << line;
  }
  EXPECT_NE(u.find("\nWatchdogSec="), std::string::npos);
  EXPECT_NE(u.find("\nRestrictAddressFamilies=AF_UNIX AF_CAN AF_INET"), std::string::npos);
  EXPECT_NE(u.find("\nSupplementaryGroups=dialout video"), std::string::npos);
}

}  // namespace
