// `relazy gnss path-error` end to end: CSV windows of a synthetic drive in, the JSON out, checked
// against the drive's truth (the sign conventions of the issue: [x, y] = C_q0 (p_m − p_q),
// yaw = θ_m − θ_q).
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>

#include "tests/estimator/gnss/synthetic_drive.hpp"

namespace relazy::gnss {
namespace {

const std::string kBinary = std::string(RELAZY_BINARY_DIR) + "/relazy";

struct CliRun {
  int exit_code = -1;
  std::string out;
};

CliRun run(const std::string& args) {
  CliRun r;
  const std::string cmd = kBinary + " gnss path-error " + args + " 2>/dev/null";
  FILE* p = popen(cmd.c_str(), "r");
  if (p == nullptr) return r;
  char buf[4096];
  while (std::fgets(buf, sizeof buf, p) != nullptr) r.out += buf;
  const int status = pclose(p);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

// The value of a top-level JSON number field (or NaN for null / absent).
double json_number(const std::string& json, const std::string& key) {
  const auto k = json.find("\"" + key + "\":");
  if (k == std::string::npos) return NAN;
  const char* v = json.c_str() + k + key.size() + 3;
  if (std::string(v, 4) == "null") return NAN;
  return std::strtod(v, nullptr);
}

std::string temp_dir() {
  char tmpl[] = "/tmp/relazy-path-error-XXXXXX";
  const char* d = mkdtemp(tmpl);
  return d != nullptr ? d : "/tmp";
}

void write_csv(const std::string& path, const std::vector<GnssPoint>& pts, bool with_s) {
  std::ofstream f(path);
  f << (with_s ? "t,x,y,sigma,s\n" : "t,x,y,sigma\n");
  f.precision(12);
  for (const GnssPoint& p : pts) {
    f << p.t << "," << p.x << "," << p.y << "," << p.sigma;
    if (with_s) f << "," << p.s;
    f << "\n";
  }
}

class PathErrorCli : public ::testing::Test {
 protected:
  void SetUp() override {
    if (access(kBinary.c_str(), X_OK) != 0) {
      GTEST_SKIP() << kBinary << " not built (cmake --build build --target relazy)";
    }
    dir_ = temp_dir();
  }
  void TearDown() override {
    if (!dir_.empty()) std::filesystem::remove_all(dir_);
  }
  std::string dir_;
};

TEST_F(PathErrorCli, PrintsTheVehicleFrameErrorWithTheIssueSignConventions) {
  // Teach heading north-east at 1 m/s through the vertex at t = 50; live 0.8 m/s, 5° to the left
  // of it, 0.3 m to the right of the path and 0.2 m behind the vertex, reversing, antenna 1 m
  // ahead.
  test::Drive teach;
  teach.heading0 = M_PI / 4;
  teach.t0 = 50.0;
  test::Drive live = teach;
  const double h = M_PI / 4;
  const Eigen::Vector2d fwd(std::cos(h), std::sin(h)), left(-fwd.y(), fwd.x());
  live.p0 = teach.p0 - 0.2 * fwd - 0.3 * left;
  live.heading0 = h + 5.0 * M_PI / 180.0;
  live.speed = 0.8;
  live.t0 = 80.0;
  live.direction = -1;
  test::FixModel m;
  m.lever = Eigen::Vector3d(1.0, 0.0, 0.5);
  const std::vector<GnssPoint> teach_fixes = test::teach_fixes(teach, 50.0, 0.5, m, nullptr);
  int in_teach_window = 0;
  for (const GnssPoint& p : teach_fixes) in_teach_window += std::abs(p.s) <= 0.5;
  write_csv(dir_ + "/teach.csv", teach_fixes, true);
  write_csv(dir_ + "/live.csv", test::live_fixes(live, 80.0, 1.0, m, nullptr), false);

  const CliRun r = run("--teach " + dir_ + "/teach.csv --live " + dir_ +
                       "/live.csv --t-map 50 --t-live 80 --lever 1,0,0.5 --live-reverse");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const auto t = test::true_path_error(teach.pose(50.0), live.pose(80.0));
  EXPECT_NE(r.out.find("\"valid\":true"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\"reason\":\"ok\""), std::string::npos) << r.out;
  EXPECT_NEAR(json_number(r.out, "x"), t.x, 1e-3) << r.out;
  EXPECT_NEAR(json_number(r.out, "y"), t.y, 1e-3) << r.out;
  EXPECT_NEAR(std::remainder(json_number(r.out, "yaw") - t.yaw, 2 * M_PI), 0.0, 1e-3) << r.out;
  EXPECT_EQ(json_number(r.out, "inliers_teach"), in_teach_window) << r.out;
  EXPECT_GE(json_number(r.out, "inliers_live"), 12.0) << r.out;
  const auto c = r.out.find("\"cov\":[");
  ASSERT_NE(c, std::string::npos) << r.out;
  int commas = 0;
  for (auto i = c; r.out[i] != ']'; ++i) commas += r.out[i] == ',';
  EXPECT_EQ(commas, 8);  // 9 numbers
}

TEST_F(PathErrorCli, NoGnssTermPrintsTheReasonAndExitsOne) {
  test::Drive d;
  d.t0 = 10.0;
  test::FixModel m;
  write_csv(dir_ + "/teach.csv", test::teach_fixes(d, 10.0, 0.5, m, nullptr), true);
  std::vector<GnssPoint> one = test::live_fixes(d, 20.0, 1.0, m, nullptr);
  one.resize(1);
  write_csv(dir_ + "/live.csv", one, false);
  // 10 Hz fixes offset 0.037 s from the vertex: 10 of them within ±0.5 m.
  const CliRun r =
      run("--teach " + dir_ + "/teach.csv --live " + dir_ + "/live.csv --t-map 10 --t-live 20");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.out,
            "{\"valid\":false,\"reason\":\"too_few_points\",\"x\":null,\"y\":null,\"yaw\":null,"
            "\"inliers_teach\":10,\"inliers_live\":0,\"cov\":null}\n");
}

// Without an `s` column the live distance travelled comes from a robust fit, so outliers cannot
// shrink the live window: 20 % gross outliers (1-5 m), 60 windows, every one gives the true error
// (before: fix-to-fix distances, 35 of 60 refused as too_few_points).
TEST_F(PathErrorCli, LiveWindowWithoutSColumnIsNotShrunkByOutliers) {
  test::Drive teach;
  teach.heading0 = 0.3;
  teach.t0 = 50.0;
  test::FixModel clean;
  write_csv(dir_ + "/teach.csv", test::teach_fixes(teach, 50.0, 0.5, clean, nullptr), true);
  test::FixModel m;
  m.noise = 0.0;
  m.outlier_probability = 0.2;
  std::mt19937_64 rng(7);
  int valid = 0, windows_with_outliers = 0;
  double sum2 = 0.0;
  for (int w = 0; w < 60; ++w) {
    test::Drive live = teach;
    live.t0 = 200.0 + 10.0 * w;
    live.p0 = teach.p0 + Eigen::Vector2d(-0.1, 0.2);  // 0.2 m beside the path, behind m
    const double t_q = live.t0;
    std::vector<GnssPoint> fixes = test::live_fixes(live, t_q, 1.0, m, &rng);
    int outliers = 0;
    for (const GnssPoint& p : fixes)
      outliers += (Eigen::Vector2d(p.x, p.y) - live.position(p.t)).norm() > 0.5;
    windows_with_outliers += outliers > 0;
    write_csv(dir_ + "/live.csv", fixes, false);
    const CliRun r = run("--teach " + dir_ + "/teach.csv --live " + dir_ +
                         "/live.csv --t-map 50 --t-live " + std::to_string(t_q));
    const auto t = test::true_path_error(teach.pose(50.0), live.pose(t_q));
    if (r.exit_code != 0) {
      ADD_FAILURE() << "window " << w << ": " << r.out;
      continue;
    }
    ++valid;
    const double ex = json_number(r.out, "x") - t.x, ey = json_number(r.out, "y") - t.y;
    sum2 += ex * ex + ey * ey;
    // About 10 fixes in the last metre, 20 % of them outliers: the inliers are the rest.
    EXPECT_GE(json_number(r.out, "inliers_live"), 5.0) << "window " << w << ": " << r.out;
  }
  EXPECT_GE(windows_with_outliers, 50);  // the outliers are really there
  EXPECT_EQ(valid, 60);
  EXPECT_LT(std::sqrt(sum2 / std::max(valid, 1)), 1e-3);  // noise-free inliers: exact
}

// Live fixes that give no robust fit and no `s`: refused (exit 2), never a made-up distance.
TEST_F(PathErrorCli, LiveWindowWithoutSAndNoConsensusAsksForS) {
  test::Drive d;
  d.t0 = 10.0;
  test::FixModel clean;
  write_csv(dir_ + "/teach.csv", test::teach_fixes(d, 10.0, 0.5, clean, nullptr), true);
  std::vector<GnssPoint> scattered = test::live_fixes(d, 20.0, 1.0, clean, nullptr);
  for (std::size_t i = 0; i < scattered.size(); ++i) {
    scattered[i].x += 2.0 * std::cos(2.4 * static_cast<double>(i));
    scattered[i].y += 2.0 * std::sin(2.4 * static_cast<double>(i));
  }
  write_csv(dir_ + "/live.csv", scattered, false);
  const std::string cmd = kBinary + " gnss path-error --teach " + dir_ + "/teach.csv --live " +
                          dir_ + "/live.csv --t-map 10 --t-live 20 2>&1 >/dev/null";
  FILE* p = popen(cmd.c_str(), "r");
  ASSERT_NE(p, nullptr);
  std::string err;
  char buf[1024];
  while (std::fgets(buf, sizeof buf, p) != nullptr) err += buf;
  const int status = pclose(p);
  EXPECT_EQ(WIFEXITED(status) ? WEXITSTATUS(status) : -1, 2);
  EXPECT_NE(err.find("column 's'"), std::string::npos) << err;
}

TEST_F(PathErrorCli, BadInputExitsTwo) {
  std::ofstream(dir_ + "/bad.csv") << "t,x,y,sigma,s\n1,2,oops,0.1,0\n";
  EXPECT_EQ(run("--teach " + dir_ + "/bad.csv --live " + dir_ + "/bad.csv --t-map 0 --t-live 0")
                .exit_code,
            2);
  std::ofstream(dir_ + "/nos.csv") << "t,x,y,sigma\n1,2,3,0.1\n";
  EXPECT_EQ(run("--teach " + dir_ + "/nos.csv --live " + dir_ + "/nos.csv --t-map 0 --t-live 0")
                .exit_code,
            2);
}

}  // namespace
}  // namespace relazy::gnss
