// The Python tools a user runs by hand (issue 17 item 7): a missing input or --help gives a
// usage line and an exit code, never a Python traceback.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>

#include "src/app/latency_profile.hpp"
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
  const std::string tracking = kSrc + "/tools/experiment/tracking.py";
  const std::string latency = kSrc + "/tools/latency/report.py";
  const Case cases[] = {
      {report, "--help", 0, "usage:"},
      {report, "/nonexistent/experiment", 2, "no teach-truth.csv"},
      {report, "/tmp --jig nocoordinates", 2, "expected NAME:X,Y"},
      {pte, "--help", 0, "usage:"},
      {pte, "", 2, "usage:"},
      {pte, "/nonexistent/teach.csv /nonexistent/repeat.csv", 2, "cannot read the truth CSVs"},
      {tracking, "--help", 0, "usage:"},
      {tracking, "/nonexistent/experiment", 2, "no teach-truth.csv"},
      {latency, "--help", 0, "usage:"},
      {latency, "", 2, "usage:"},
      {latency, "/nonexistent/profile.json", 2, "no such file"},
      {latency, "/etc/hostname", 2, "no cyclictest histogram"},
  };
  for (const Case& c : cases) {
    const auto r = relazy::test::run_command(kPython + " " + c.script + " " + c.args);
    SCOPED_TRACE(c.script + " " + c.args);
    EXPECT_EQ(WEXITSTATUS(r.status), c.exit_code) << r.out;
    EXPECT_NE(r.out.find(c.expected), std::string::npos) << r.out;
    EXPECT_EQ(r.out.find("Traceback"), std::string::npos) << r.out;
  }
}

// tools/latency/report.py on a profile written by LatencyProfile and a cyclictest histogram of
// known samples: its table gives each one's count and quantiles (the profile's as the C++
// histogram computes them, cyclictest's counted here, overflows included), and it draws both.
TEST(PythonTools, LatencyReportReadsProfilesAndCyclictest) {
  if (!std::filesystem::exists(kPython)) GTEST_SKIP() << kPython << " is not installed";
  const std::string d = std::string(RELAZY_BINARY_DIR) + "/python_tools_test/latency";
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  relazy::msg::LatencyHistogram h;
  for (int us = 1; us <= 1000; ++us) h.record_ns(us * 1000);
  relazy::app::LatencyProfile profile;
  profile.add("motor.wakeup_latency", "1..1000 us", h);
  std::string err;
  ASSERT_TRUE(profile.write(d + "/run.json", {"repeat", "exit", 1.0}, err)) << err;
  // cyclictest -h 100: 900 loops at 10 us, 90 at 50 us, 10 past the histogram (max 200 us).
  {
    std::ofstream f(d + "/ct.txt");
    f << "# Histogram\n";
    for (int us = 0; us < 100; ++us) f << us << " " << (us == 10 ? 900 : us == 50 ? 90 : 0) << "\n";
    f << "# Total: 000000990\n# Min Latencies: 00010\n# Avg Latencies: 00014\n"
         "# Max Latencies: 00200\n# Histogram Overflows: 00010\n";
  }
  const auto r = relazy::test::run_command(kPython + " " + kSrc + "/tools/latency/report.py " + d +
                                           "/run.json " + d + "/ct.txt -o " + d + "/out.png");
  ASSERT_EQ(WEXITSTATUS(r.status), 0) << r.out;
  char line[200];
  std::snprintf(line, sizeof line, "%-34s %-24s %8d %9.3f %9.3f %9.3f %9.3f",
                "motor.wakeup_latency", "run", 1000, h.quantile_ns(0.5) * 1e-6,
                h.quantile_ns(0.9) * 1e-6, h.quantile_ns(0.99) * 1e-6, 1.0);
  EXPECT_NE(r.out.find(line), std::string::npos) << line << "\n" << r.out;
  // Row i holds latencies of i us, i.e. up to i + 1: p50 and p90 at 11 us, p99 (the 990th
  // loop) at 51 us, the overflows at the maximum.
  EXPECT_NE(r.out.find("cyclictest                         ct (cyclictest)              1000     "
                       "0.011     0.011     0.051     0.200"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("(1 panels)"), std::string::npos) << r.out;  // cyclictest joins wake-up
  EXPECT_GT(std::filesystem::file_size(d + "/out.png"), 5'000u);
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

// tools/experiment/tracking.py against an experiment directory written here with known errors:
// a taught 120 m line (turning through a 20 m arc), repeat 1 weaving by a sinusoid of 5 m
// wavelength and 4 cm amplitude (the limit cycle of issue 10), repeat 2 off the path by smooth
// random noise of about the same RMS. Over both repeats relazy "localized" by GNSS for the first
// 100 m and by vision after it. The script must give each stretch's RMS, find the 5 m peak in
// repeat 1 and none in repeat 2, and put the route's metres under the right sensor sets.
TEST(TrackingScript, FindsTheWeaveOfALimitCycleAndNoPeakInNoise) {
  if (!std::filesystem::exists(kPython)) GTEST_SKIP() << kPython << " is not installed";
  const auto numpy = relazy::test::run_command(kPython + " -c 'import numpy'");
  if (WEXITSTATUS(numpy.status) != 0) GTEST_SKIP() << "no python3-numpy";
  const std::string dir =
      (std::filesystem::temp_directory_path() / ("relazy-tracking-" + std::to_string(::getpid())))
          .string();
  std::filesystem::create_directories(dir);
  const double v = 0.8, rate = 200.0, length = 120.0, R = 20.0, arc_start = 60.0;
  // The taught path: along x to arc_start, then a left arc of radius R; s -> (x, y, yaw).
  auto taught = [&](double s, double& x, double& y, double& yaw) {
    if (s <= arc_start) {
      x = s, y = 0.0, yaw = 0.0;
    } else {
      const double a = (s - arc_start) / R;
      x = arc_start + R * std::sin(a), y = R * (1.0 - std::cos(a)), yaw = a;
    }
  };
  const int n = static_cast<int>(length / v * rate);
  {
    std::ofstream teach(dir + "/teach-truth.csv");
    teach << "t,x,y,yaw\n";
    for (int i = 0; i <= n; ++i) {
      double x, y, yaw;
      taught(v * i / rate, x, y, yaw);
      teach << i / rate << "," << x << "," << y << "," << yaw << "\n";
    }
  }
  std::mt19937_64 rng(7);
  std::normal_distribution<double> gauss(0.0, 1.0);
  const double t0_ns = 5e9;
  for (int run = 1; run <= 2; ++run) {
    std::ofstream truth(dir + "/repeat-" + std::to_string(run) + "-truth.csv");
    std::ofstream est(dir + "/repeat-" + std::to_string(run) + "-estimates.csv");
    std::ofstream log(dir + "/sim-repeat-" + std::to_string(run) + ".log");
    log << "relazy-sim: t0_mono_ns " << static_cast<long long>(t0_ns) << "\n";
    truth << "t,x,y,yaw\n";
    truth.precision(9);
    est << "t_mono_ns,keyframe,vertex,x,y,z,yaw,sigma_xy,source,safe\n";
    double ar = 0.0;  // repeat 2: first-order Gauss-Markov over ~1 m, rms ~2.8 cm
    const double phi = std::exp(-v / rate / 1.0);
    for (int i = 0; i <= n; ++i) {
      const double s = v * i / rate;
      ar = phi * ar + std::sqrt(1.0 - phi * phi) * 0.028 * gauss(rng);
      const double off = run == 1 ? 0.04 * std::sin(2.0 * M_PI * s / 5.0) + 0.002 * gauss(rng) : ar;
      double x, y, yaw;
      taught(s, x, y, yaw);
      truth << i / rate << "," << x - off * std::sin(yaw) << "," << y + off * std::cos(yaw) << ","
            << yaw << "\n";
      if (i % 20 == 0)  // estimates at 10 Hz: T_qm = identity, the source by the stretch
        est << static_cast<long long>(t0_ns + i / rate * 1e9) << ",1," << i / 20 << ",0,0,0,0,0.02,"
            << (s < 100.0 ? 3 : 2) << ",1\n";
    }
  }
  {
    std::ofstream repeats(dir + "/repeats.csv");
    repeats << "N,label,lighting,gnss,seed,start_utc\n1,weave,0.1,on,1,0\n2,noise,0.1,on,2,0\n";
  }
  const auto r =
      relazy::test::run_command(kPython + " " + kSrc + "/tools/experiment/tracking.py " + dir);
  SCOPED_TRACE(r.out);
  ASSERT_EQ(WEXITSTATUS(r.status), 0);
  // The GNSS-only stretch lines (one per repeat): "N label (0.1) s S0-S1 m: RMS ...".
  std::string weave, noise;
  std::size_t at = 0;
  while ((at = r.out.find('\n', at)) != std::string::npos) {
    const std::string line = r.out.substr(at + 1, r.out.find('\n', at + 1) - at - 1);
    if (line.find(": RMS ") != std::string::npos) (line[0] == '1' ? weave : noise) = line;
    ++at;
  }
  ASSERT_FALSE(weave.empty());
  ASSERT_FALSE(noise.empty());
  double rms_w = 0, max_w = 0, rms_n = 0, max_n = 0;
  ASSERT_EQ(std::sscanf(weave.c_str() + weave.find("RMS"), "RMS %lf m, max %lf", &rms_w, &max_w),
            2);
  ASSERT_EQ(std::sscanf(noise.c_str() + noise.find("RMS"), "RMS %lf m, max %lf", &rms_n, &max_n),
            2);
  EXPECT_NEAR(rms_w, 0.04 / std::sqrt(2.0), 0.002);  // a sinusoid's RMS, amplitude over sqrt 2
  EXPECT_NEAR(max_w, 0.04, 0.006);
  EXPECT_NEAR(rms_n, 0.028, 0.008);
  // The weave's peak at 5 m (bins at 25.6 / k m: 5.1 m), none in the noise.
  EXPECT_NE(weave.find(" 5.1 m x"), std::string::npos);
  EXPECT_NE(noise.find("no peak"), std::string::npos);
  // Per sensor set: 100 m of GNSS, the last 20 m vision, for both repeats.
  EXPECT_NE(r.out.find("100.0 m: 0.028"), std::string::npos);
  std::filesystem::remove_all(dir);
}

}  // namespace
