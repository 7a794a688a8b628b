// The Python tools a user runs by hand (issue 17 item 7): a missing input or --help gives a
// usage line and an exit code, never a Python traceback.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <filesystem>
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

}  // namespace
