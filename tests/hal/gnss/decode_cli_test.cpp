// `relazy gnss decode` end to end: the binary run on real captures and on stdin; its JSON lines
// checked key by key and against gpsd's reference decode.
#include <gtest/gtest.h>
#include <pty.h>
#include <sys/wait.h>
#include <termios.h>
#include <unistd.h>

#include <csignal>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "tests/hal/gnss/capture_util.hpp"
#include "tests/support/process.hpp"
#include "tests/support/shared_data.hpp"
#include "tests/support/temp_path.hpp"

namespace relazy::hal::gnss {
namespace {

const std::string kBinary = std::string(RELAZY_BINARY_DIR) + "/relazy";

struct CliRun {
  int exit_code = -1;
  std::vector<std::string> lines;
  std::string err;
};

CliRun run(const std::string& args, const std::string& stdin_text = "") {
  CliRun r;
  const std::string in = relazy::test::temp_path("relazy_gnss_decode_in.txt"),
                    err = relazy::test::temp_path("relazy_gnss_decode_err.txt");
  std::ofstream(in) << stdin_text;
  const std::string cmd = kBinary + " gnss decode " + args + " < " + in + " 2> " + err;
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return r;
  char buf[4096];
  while (std::fgets(buf, sizeof buf, p)) {
    std::string l(buf);
    if (!l.empty() && l.back() == '\n') l.pop_back();
    r.lines.push_back(l);
  }
  const int status = pclose(p);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  std::ifstream e(err);
  std::stringstream ss;
  ss << e.rdbuf();
  r.err = ss.str();
  std::filesystem::remove(in);
  std::filesystem::remove(err);
  return r;
}

// The keys of a flat JSON object line, in order.
std::vector<std::string> keys(const std::string& line) {
  std::vector<std::string> out;
  bool in_string = false, is_key = true;
  std::string cur;
  for (std::size_t i = 1; i < line.size(); ++i) {
    const char c = line[i];
    if (in_string) {
      if (c == '"') {
        in_string = false;
        if (is_key) out.push_back(cur);
      } else {
        cur += c;
      }
    } else if (c == '"') {
      in_string = true;
      cur.clear();
    } else if (c == ':') {
      is_key = false;
    } else if (c == ',') {
      is_key = true;
    }
  }
  return out;
}

const std::vector<std::string> kKeys = {"time", "lat",     "lon",    "alt_msl",  "fix",   "sats",
                                        "hdop", "sigma_h", "source", "utm_zone", "utm_e", "utm_n"};

bool have_binary() {
  return std::filesystem::exists(kBinary);
}

TEST(GnssDecodeCli, PrintsOneJsonObjectPerFixWithExactlyTheDocumentedKeys) {
  if (!have_binary()) GTEST_SKIP() << kBinary << " not built";
  RELAZY_REQUIRE_DATA("gnss/gpsd/nmea-rtk.log");
  const std::string path = relazy::test::shared_data_path("gnss/gpsd/nmea-rtk.log");
  const CliRun r = run(path + " --stats");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  ASSERT_EQ(r.lines.size(), 122u);
  for (const auto& l : r.lines) EXPECT_EQ(keys(l), kKeys) << l;
  EXPECT_NE(r.err.find("fixes 122"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("GGA 122 RMC 122"), std::string::npos) << r.err;

  // Against gpsd: its TPV times verbatim, lat/lon within 1e-8 deg, status 2 -> dgps, 3 ->
  // rtk_fixed.
  std::ifstream chk(path + ".chk");
  std::string line;
  std::size_t i = 0, compared = 0;
  while (std::getline(chk, line)) {
    if (line.find("\"class\":\"TPV\"") == std::string::npos || !test::json_field(line, "time"))
      continue;
    const std::string time = *test::json_field(line, "time");
    while (i < r.lines.size() && *test::json_field(r.lines[i], "time") != time) ++i;
    ASSERT_LT(i, r.lines.size()) << "no fix at " << time;
    const std::string& ours = r.lines[i];
    EXPECT_NEAR(std::stod(*test::json_field(ours, "lat")),
                std::stod(*test::json_field(line, "lat")), 1e-8);
    EXPECT_NEAR(std::stod(*test::json_field(ours, "lon")),
                std::stod(*test::json_field(line, "lon")), 1e-8);
    EXPECT_EQ(*test::json_field(ours, "fix"),
              *test::json_field(line, "status") == "3" ? "rtk_fixed" : "dgps");
    EXPECT_EQ(*test::json_field(ours, "source"), "nmea");
    EXPECT_EQ(*test::json_field(ours, "utm_zone"), "15T");
    ++compared;
  }
  EXPECT_EQ(compared, 122u);
  EXPECT_EQ(*test::json_field(r.lines[0], "sigma_h"), "null");  // no GST in this capture
  EXPECT_EQ(*test::json_field(r.lines[0], "sats"), "10");
}

TEST(GnssDecodeCli, ReadsStdinSkipsCommentsAndPrintsNullBeforeTheDateIsKnown) {
  if (!have_binary()) GTEST_SKIP() << kBinary << " not built";
  const std::string in =
      "# a capture comment\n" +
      test::with_checksum("$GPGGA,120000.00,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,") +
      "\r\n" + test::with_checksum("$GPGGA,120001.00,,,,,0,00,,,M,,M,,") + "\r\n" +
      test::with_checksum("$GPGGA,120002.00,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,") +
      "\r\n" + test::with_checksum("$GPRMC,120002.00,A,4807.038,N,01131.000,E,0.1,0.0,010125,,,A") +
      "\r\n" +
      test::with_checksum("$GPGGA,120003.00,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,") +
      "\r\n";
  const CliRun r = run("- --stats", in);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  ASSERT_EQ(r.lines.size(), 4u);
  EXPECT_EQ(*test::json_field(r.lines[0], "time"), "null");
  EXPECT_EQ(*test::json_field(r.lines[0], "fix"), "single");
  EXPECT_EQ(*test::json_field(r.lines[0], "utm_zone"), "32U");
  EXPECT_EQ(*test::json_field(r.lines[1], "fix"), "none");
  for (const char* k : {"lat", "lon", "alt_msl", "hdop", "sigma_h", "utm_zone", "utm_e", "utm_n"})
    EXPECT_EQ(*test::json_field(r.lines[1], k), "null") << k;
  // Two GGA-only epochs taught the assembler that GGA ends an epoch, so epoch 3 left before its
  // RMC; the RMC's date (late) dates every epoch after it.
  EXPECT_EQ(*test::json_field(r.lines[2], "time"), "null");
  EXPECT_EQ(*test::json_field(r.lines[3], "time"), "2025-01-01T12:00:03.000Z");
  EXPECT_NE(r.err.find("late messages 1"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("comment lines 1"), std::string::npos) << r.err;
}

TEST(GnssDecodeCli, DecodesNovatelAndUbxCaptures) {
  if (!have_binary()) GTEST_SKIP() << kBinary << " not built";
  RELAZY_REQUIRE_DATA("gnss/novatel/BESTUTMBIN.GPS");
  const CliRun n = run(relazy::test::shared_data_path("gnss/novatel/BESTUTMBIN.GPS"));
  ASSERT_EQ(n.lines.size(), 2u);
  EXPECT_EQ(*test::json_field(n.lines[0], "source"), "novatel");
  EXPECT_EQ(*test::json_field(n.lines[0], "utm_zone"), "11U");
  EXPECT_EQ(*test::json_field(n.lines[0], "utm_n"), "5670746.150");
  EXPECT_EQ(*test::json_field(n.lines[0], "utm_e"), "707662.088");
  EXPECT_EQ(*test::json_field(n.lines[1], "time"), "2022-11-23T03:09:47.000Z");
  RELAZY_REQUIRE_DATA("gnss/gpsd/ublox-zed-f9p-rtk.log");
  const CliRun u = run(relazy::test::shared_data_path("gnss/gpsd/ublox-zed-f9p-rtk.log"));
  ASSERT_EQ(u.lines.size(), 10u);
  EXPECT_EQ(*test::json_field(u.lines[1], "time"), "2022-10-11T11:04:25.000Z");
  EXPECT_EQ(*test::json_field(u.lines[1], "fix"), "rtk_float");
  EXPECT_EQ(*test::json_field(u.lines[1], "source"), "ubx");
  EXPECT_EQ(*test::json_field(u.lines[1], "sigma_h"), "0.337");
  EXPECT_EQ(*test::json_field(u.lines[1], "lat"), "47.129092700");
}

// Issue 17 item 7: /dev/null is a character device but no terminal: it ends at EOF like an empty
// file (it was "reopened" for ever).
TEST(GnssDecodeCli, AnEmptyNonTerminalDeviceEndsAtItsEndOfFile) {
  if (!have_binary()) GTEST_SKIP() << kBinary << " not built";
  const auto r = relazy::test::run_command("timeout 20 " + kBinary + " gnss decode /dev/null");
  EXPECT_EQ(WEXITSTATUS(r.status), 0) << "124: still running after 20 s\n" << r.out;
  EXPECT_EQ(r.out.find("reopening"), std::string::npos) << r.out;
}

TEST(GnssDecodeCli, MissingInputIsAnErrorWithItsPath) {
  if (!have_binary()) GTEST_SKIP() << kBinary << " not built";
  const CliRun r = run("/nonexistent/capture.log");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(r.lines.empty());
  EXPECT_NE(r.err.find("/nonexistent/capture.log: No such file or directory"), std::string::npos)
      << r.err;
}

}  // namespace
}  // namespace relazy::hal::gnss

namespace relazy::hal::gnss {
namespace {

// True once process `pid` holds `path` open (its /proc/PID/fd links).
bool holds_open(pid_t pid, const std::string& path) {
  std::error_code ec;
  for (const auto& e :
       std::filesystem::directory_iterator("/proc/" + std::to_string(pid) + "/fd", ec)) {
    std::error_code ec2;
    if (std::filesystem::read_symlink(e.path(), ec2).string() == path) return true;
  }
  return false;
}

TEST(GnssDecodeCli, ReadsASerialDeviceUntilInterrupted) {
  if (!have_binary()) GTEST_SKIP() << kBinary << " not built";
  RELAZY_REQUIRE_DATA("gnss/gpsd/nmea-rtk.log");
  int master = -1, slave = -1;
  char name[256] = {};
  ASSERT_EQ(openpty(&master, &slave, name, nullptr, nullptr), 0);
  const std::string out_path = relazy::test::temp_path("relazy_gnss_decode_dev.txt");
  const std::string err_path = relazy::test::temp_path("relazy_gnss_decode_dev.err");
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    if (!freopen(out_path.c_str(), "w", stdout) || !freopen(err_path.c_str(), "w", stderr))
      _exit(126);
    execl(kBinary.c_str(), kBinary.c_str(), "gnss", "decode", name, "--baud", "38400", "--stats",
          static_cast<char*>(nullptr));
    _exit(127);
  }
  for (int i = 0; i < 500 && !holds_open(pid, name); ++i) usleep(10'000);
  ASSERT_TRUE(holds_open(pid, name)) << "relazy never opened " << name;
  // relazy opens the port, makes it raw and then flushes what arrived before: wait until the
  // slave side is raw (ICANON off), then a margin past the flush, however loaded the machine is.
  for (int i = 0; i < 500; ++i) {
    termios tio{};
    if (tcgetattr(slave, &tio) == 0 && !(tio.c_lflag & ICANON)) break;
    usleep(10'000);
  }
  usleep(300'000);
  const auto bytes = test::read_file(relazy::test::shared_data_path("gnss/gpsd/nmea-rtk.log"));
  for (std::size_t i = 0; i < bytes.size();) {
    const ssize_t w =
        ::write(master, bytes.data() + i, std::min<std::size_t>(512, bytes.size() - i));
    ASSERT_GT(w, 0);
    i += static_cast<std::size_t>(w);
  }
  usleep(600'000);  // the receiver goes quiet: the last epoch is flushed
  kill(pid, SIGINT);
  int status = 0;
  waitpid(pid, &status, 0);
  ::close(master);
  ::close(slave);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << status;
  std::ifstream out(out_path);
  std::vector<std::string> lines;
  for (std::string l; std::getline(out, l);) lines.push_back(l);
  // The capture's 9 '#' header lines are garbage on a device (no comment handling there), but the
  // 244 sentences after them give all 122 fixes.
  ASSERT_EQ(lines.size(), 122u);
  EXPECT_EQ(*test::json_field(lines.front(), "time"), "2020-03-18T13:28:19.600Z");
  for (const auto& l : lines) EXPECT_EQ(keys(l), kKeys) << l;
  std::ifstream err(err_path);
  std::stringstream ss;
  ss << err.rdbuf();
  EXPECT_NE(ss.str().find("fixes 122"), std::string::npos) << ss.str();
}

}  // namespace
}  // namespace relazy::hal::gnss
