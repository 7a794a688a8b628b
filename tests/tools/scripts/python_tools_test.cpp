// The Python tools a user runs by hand (issue 17 item 7): a missing input or --help gives a
// usage line and an exit code, never a Python traceback.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "tests/support/process.hpp"

namespace {

const std::string kSrc = RELAZY_SOURCE_DIR;
const std::string kPython = "/usr/bin/python3";  // Debian's, with the python3-* packages

struct Case {
  std::string script, args;
  int exit_code;         // argparse: 0 for --help, 2 for a usage error
  std::string expected;  // in the output
};

TEST(PythonTools, AnswerBadInputsWithUsageNotATraceback) {
  if (!std::filesystem::exists(kPython)) GTEST_SKIP() << kPython << " is not installed";
  const std::string report = kSrc + "/tools/experiment/report.py";
  const std::string pte = kSrc + "/tools/path_tracking_error.py";
  const Case cases[] = {
      {report, "--help", 0, "usage:"},
      {report, "/nonexistent/experiment", 2, "no teach-truth.csv"},
      {report, "/tmp --jig nocoordinates", 2, "expected NAME:X,Y"},
      {pte, "--help", 0, "usage:"},
      {pte, "", 2, "usage:"},
      {pte, "/nonexistent/teach.csv /nonexistent/repeat.csv", 2, "cannot read the truth CSVs"},
  };
  for (const Case& c : cases) {
    const auto r = relazy::test::run_command(kPython + " " + c.script + " " + c.args);
    SCOPED_TRACE(c.script + " " + c.args);
    EXPECT_EQ(WEXITSTATUS(r.status), c.exit_code) << r.out;
    EXPECT_NE(r.out.find(c.expected), std::string::npos) << r.out;
    EXPECT_EQ(r.out.find("Traceback"), std::string::npos) << r.out;
  }
}

// report.py on a synthetic experiment directory: relazy's repeat completes the 50 m route, a
// global-filter baseline stops at 20 m; the report names each repeat's method, the outcome with
// where and why, the per-method jig errors and the estimate's jump at the GNSS handoff.
TEST(PythonTools, ReportShowsEachMethodsOutcomeAndHandoffJump) {
  if (!std::filesystem::exists(kPython)) GTEST_SKIP() << kPython << " is not installed";
  const std::string d = std::string(RELAZY_BINARY_DIR) + "/python_tools_test/report";
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  auto straight = [&](const std::string& name, int n, double y) {
    std::ofstream f(d + "/" + name);
    f << "t,x,y,yaw\n";
    for (int i = 0; i <= n; ++i) f << i * 0.1 << "," << i * 0.1 << "," << y << ",0\n";
  };
  straight("teach-truth.csv", 500, 0.0);
  straight("repeat-1-truth.csv", 500, 0.02);
  straight("repeat-2-truth.csv", 200, -0.1);
  std::ofstream(d + "/repeats.csv") << "N,label,lighting,gnss,seed,start_utc,method\n"
                                       "1,vision+gnss,1.0,on,101,0,lazy\n"
                                       "2,global filter,1.0,on,101,0,global_filter\n";
  {
    // Dead reckoning (source 1) at y = 0.05, then GNSS (3) at 0.35: a 0.3 m handoff jump; the
    // last five estimates unsafe at sigma 0.62 m.
    std::ofstream f(d + "/repeat-2-estimates.csv");
    f << "t_mono_ns,keyframe,vertex,x,y,z,yaw,sigma_xy,source,safe\n";
    for (int i = 0; i < 30; ++i)
      f << i << ",1," << i << ",0.0," << (i < 15 ? 0.05 : 0.35) << ",0,0," << (i < 25 ? 0.1 : 0.62)
        << "," << (i < 15 ? 1 : 3) << "," << (i < 25 ? 1 : 0) << "\n";
  }
  std::ofstream(d + "/relazy-repeat-2.log")
      << "motor: cycles=1 enabled=1 fault=0 stop=[estimate-unsafe|estimate-stale]\n";
  const auto r = relazy::test::run_command(kPython + " " + kSrc + "/tools/experiment/report.py " +
                                           d + " --jig a:10,0 --jig b:30,0");
  ASSERT_EQ(WEXITSTATUS(r.status), 0) << r.out;
  for (const char* expected :
       {"1 vision+gnss                     lazy   50.0m      +0.020 /  +0.0    +0.020 /  +0.0",
        "2 global filter          global_filter   20.0m      -0.100 /  +0.0                --",
        "of relazy (lazy): 0.020 m lateral", "global_filter    1 crossings  0.100 / 0.100 m",
        "lazy        no estimates  completed",
        "0.300 / 0.300 m  stopped at 20.0 of 50.0 m: stop=[estimate-unsafe|estimate-stale], first "
        "unsafe estimate sigma 0.62 m"})
    EXPECT_NE(r.out.find(expected), std::string::npos) << expected << "\n" << r.out;
}

}  // namespace
