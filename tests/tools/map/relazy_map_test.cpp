// build/relazy-map on maps written through MapStore: the summary against sums computed here, the
// exported poses against an independent chaining (Eigen's general inverse), lat/lon against
// GeographicLib's GeoConvert tool, GeoJSON validated by Python's json parser.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "tests/estimator/map/map_fixture.hpp"
#include "tests/support/process.hpp"

using namespace relazy;

namespace {

using Proc = relazy::test::CommandResult;
Proc run(const std::string& cmd) {
  return relazy::test::run_command(cmd);
}

const std::string kTool = std::string(RELAZY_BINARY_DIR) + "/relazy-map";

std::vector<std::vector<std::string>> parse_csv(const std::string& text) {
  std::vector<std::vector<std::string>> rows;
  std::istringstream is(text);
  std::string line;
  while (std::getline(is, line)) {
    std::vector<std::string> cells;
    std::string cell;
    std::istringstream ls(line);
    while (std::getline(ls, cell, ',')) cells.push_back(cell);
    if (!line.empty() && line.back() == ',') cells.push_back("");
    rows.push_back(cells);
  }
  return rows;
}

class RelazyMapTool : public ::testing::Test {
 protected:
  void SetUp() override {
    path_ = test::temp_map_path("tool");
    test::remove_map(path_);
    map::MapStore s(path_, map::MapStore::Mode::create);
    test::write_teach_run(s, kN);
  }
  void TearDown() override { test::remove_map(path_); }
  static constexpr std::uint32_t kN = 12;
  std::string path_;
};

}  // namespace

TEST_F(RelazyMapTool, InfoReportsRunsRouteAndGnssCoverage) {
  Proc r = run(kTool + " info " + path_);
  ASSERT_EQ(r.status, 0) << r.out;
  double route = 0.0, gnss_route = 0.0;
  int with_gnss = 0, fixes = 0;
  for (std::uint32_t k = 0; k < kN; ++k) {
    const auto v = test::make_vertex(0, k);
    with_gnss += v.gnss.empty() ? 0 : 1;
    fixes += static_cast<int>(v.gnss.size());
    if (k == 0) continue;
    const double len = test::make_edge(k).T.block<3, 1>(0, 3).norm();
    route += len;
    if (!v.gnss.empty() && !test::make_vertex(0, k - 1).gnss.empty()) gnss_route += len;
  }
  char expect[256];
  std::snprintf(expect, sizeof expect, "run 0 (teach, kitti:/data/seq): %u vertices, route %.2f m",
                kN, route);
  EXPECT_NE(r.out.find(expect), std::string::npos) << r.out << "\nwanted: " << expect;
  std::snprintf(expect, sizeof expect, "GNSS: %d fixes at %d of %u vertices", fixes, with_gnss, kN);
  EXPECT_NE(r.out.find(expect), std::string::npos) << r.out << "\nwanted: " << expect;
  std::snprintf(expect, sizeof expect, "%.2f of %.2f m of route", gnss_route, route);
  EXPECT_NE(r.out.find(expect), std::string::npos) << r.out << "\nwanted: " << expect;
  EXPECT_NE(r.out.find("UTM zone 32N"), std::string::npos) << r.out;
}

// The slip a teach learnt: sums whose moment equations are diagonal, so the scales are closed
// forms: raw ŝ_g = moment_g / part_g (4, 2, 9), shrunk by the default 10 prior stretches over
// n = 90: (90 ŝ + 10) / 100 = 3.70, 1.90, 8.20.
TEST_F(RelazyMapTool, InfoShowsTheSlipATeachLearnt) {
  Proc r = run(kTool + " info " + path_);
  ASSERT_EQ(r.status, 0) << r.out;
  EXPECT_NE(r.out.find("slip: none stored"), std::string::npos) << r.out;
  {
    map::MapStore s(path_, map::MapStore::Mode::read_write);
    map::RunSlip slip;
    slip.configured = {0.03, 0.01, 0.005, 0.03, 0.002, 0.001};
    const double a = 0.09, b = 0.01, c = 0.0004;
    slip.part_sum[0] = {a, 0.0, 0.0};
    slip.part_sum[1] = {0.0, b, 0.0};
    slip.part_sum[2] = {0.0, 0.0, c};
    slip.moment = {4.0 * a, 2.0 * b, 9.0 * c};
    slip.stretches = 90;
    slip.rejected = 2;
    ASSERT_TRUE(s.set_run_slip(0, slip)) << s.last_error();
  }
  r = run(kTool + " info " + path_);
  ASSERT_EQ(r.status, 0) << r.out;
  const std::string expect =
      "slip: 90 stretches of wheels against VO (2 refused as jumps); variances x 3.70 "
      "longitudinal, x 1.90 lateral, x 8.20 yaw";
  EXPECT_NE(r.out.find(expect), std::string::npos) << r.out << "\nwanted: " << expect;
}

TEST_F(RelazyMapTool, CsvPosesChainPrivilegedEdgesAndGnssMatchesGeoConvert) {
  Proc r = run(kTool + " export " + path_ + " --format csv");
  ASSERT_EQ(r.status, 0) << r.out;
  auto rows = parse_csv(r.out);
  ASSERT_EQ(rows.size(), kN + 1);
  EXPECT_EQ(rows[0][0], "run");
  ASSERT_EQ(rows[0].size(), 14u);
  // Independent chaining: T_{k,0} = T_{k,k-1} ... T_{1,0}; vertex k sits at the translation of
  // T_{k,0}^{-1} (Eigen's general LU inverse, not the Lie library's closed form).
  Eigen::Matrix4d T_k0 = Eigen::Matrix4d::Identity();
  int checked_gnss = 0;
  for (std::uint32_t k = 0; k < kN; ++k) {
    if (k > 0) T_k0 = test::make_edge(k).T * T_k0;
    const Eigen::Matrix4d T_0k = T_k0.inverse();
    const auto& row = rows[k + 1];
    ASSERT_EQ(row.size(), 14u) << r.out;
    EXPECT_EQ(std::stoul(row[1]), k);
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(std::stod(row[3 + i]), T_0k(i, 3), 1e-6) << k;
    const auto v = test::make_vertex(0, k);
    EXPECT_EQ(std::stoul(row[6]), v.landmarks.size());
    if (v.gnss.empty()) {
      EXPECT_TRUE(row[10].empty()) << k;
      continue;
    }
    double e = 0, n = 0;
    for (const auto& g : v.gnss) e += g.x_m / v.gnss.size(), n += g.y_m / v.gnss.size();
    char cmd[160];
    std::snprintf(cmd, sizeof cmd, "echo '32n %.4f %.4f' | GeoConvert -g -p 9", e, n);
    Proc geo = run(cmd);
    if (geo.status != 0) GTEST_SKIP() << "GeoConvert (geographiclib-tools) not available";
    double lat = 0, lon = 0;
    ASSERT_EQ(std::sscanf(geo.out.c_str(), "%lf %lf", &lat, &lon), 2) << geo.out;
    EXPECT_NEAR(std::stod(row[10]), lat, 1e-8) << k;
    EXPECT_NEAR(std::stod(row[11]), lon, 1e-8) << k;
    EXPECT_EQ(row[13], "rtk_fixed");
    ++checked_gnss;
  }
  EXPECT_GT(checked_gnss, 5);
}

TEST_F(RelazyMapTool, GeoJsonIsValidWithLonLatPoints) {
  const std::string out = path_ + ".geojson";
  Proc r = run(kTool + " export " + path_ + " --format geojson -o " + out);
  ASSERT_EQ(r.status, 0) << r.out;
  // Python's json module as the independent parser; print the feature count and the first point.
  Proc py = run("python3 -c \"import json,sys; d=json.load(open('" + out +
                "')); f=d['features']; p=[x for x in f if x['geometry'] and "
                "x['geometry']['type']=='Point']; print(len(f), len(p), "
                "'%.9f %.9f' % tuple(p[0]['geometry']['coordinates']))\"");
  ASSERT_EQ(py.status, 0) << py.out;
  int features = 0, points = 0;
  double lon = 0, lat = 0;
  ASSERT_EQ(std::sscanf(py.out.c_str(), "%d %d %lf %lf", &features, &points, &lon, &lat), 4)
      << py.out;
  EXPECT_EQ(features, static_cast<int>(kN) + 1);  // every vertex + the GNSS track
  EXPECT_EQ(points, 8);                           // vertices 0,1,3,4,6,7,9,10 carry GNSS
  Proc geo = run("echo '32n 500000.05 4800000' | GeoConvert -g -p 9");
  if (geo.status == 0) {
    double glat = 0, glon = 0;
    ASSERT_EQ(std::sscanf(geo.out.c_str(), "%lf %lf", &glat, &glon), 2);
    EXPECT_NEAR(lat, glat, 1e-8);
    EXPECT_NEAR(lon, glon, 1e-8);  // [lon, lat] order, RFC 7946
  }
  std::remove(out.c_str());
}

TEST_F(RelazyMapTool, DamagedMapIsRefusedWithMessage) {
  {
    std::fstream f(path_, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(0);
    f.write("Not SQLite", 10);
  }
  Proc r = run(kTool + " info " + path_);
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.out.find(path_ + ": not a relazy map"), std::string::npos) << r.out;
  r = run(kTool + " export /nonexistent/map.db --format csv");
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.out.find("/nonexistent/map.db: no such map file"), std::string::npos) << r.out;
  r = run(kTool + " export " + path_ + " --format kml");
  EXPECT_NE(r.status, 0);
}
