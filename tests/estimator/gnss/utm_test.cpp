// UTM against independent references: GeographicLib's own GeoConvert command-line tool (a
// separate process, its own parsing and formatting) and the NovAtel receiver's BESTUTM logs.
#include "estimator/gnss/utm.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "hal/gnss/gnss_decoder.hpp"
#include "hal/gnss/novatel.hpp"
#include "tests/support/shared_data.hpp"
#include "tests/support/temp_path.hpp"

namespace relazy::gnss {
namespace {

// Runs GeoConvert with `args` on `input` lines; returns its output lines (empty if unavailable).
std::vector<std::string> geoconvert(const std::string& args, const std::string& input) {
  const std::string in_path = relazy::test::temp_path("relazy_geoconvert_in.txt");
  {
    std::ofstream f(in_path);
    f << input;
  }
  const std::string cmd = "GeoConvert " + args + " < " + in_path + " 2>&1";
  std::vector<std::string> lines;
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return lines;
  char buf[512];
  while (std::fgets(buf, sizeof buf, p)) lines.emplace_back(buf);
  if (pclose(p) != 0) lines.clear();
  return lines;
}

bool have_geoconvert() {
  return std::system("GeoConvert --version >/dev/null 2>&1") == 0;
}

struct Ll {
  double lat, lon;
};

// Capture sites of the data set, a southern-hemisphere point, and points at zone edges.
const Ll kPoints[] = {
    {51.15043779228512, -114.03068556683064},  // NovAtel oem7 capture, Calgary (11U)
    {44.0688540, -121.3141350},                // ZED-F9T, Bend OR (10T)
    {47.1290927, 15.2120432},                  // ZED-F9P, Stiwoll AT (33T)
    {45.065771833, 7.659061667},               // ZED-F9R (32T)
    {41.574965910, -93.750571901},             // Trimble (15T)
    {-43.54487700, 172.59142483},              // Christchurch NZ (59G)
    {0.0001, 0.0001},                          // equator, zone 31 edge
    {60.5, 5.5},                               // Norway exception: zone 32V
    {83.9, 20.0},                              // northern UTM limit
};

TEST(UtmProjection, MatchesGeoConvertOnKnownPoints) {
  if (!have_geoconvert()) GTEST_SKIP() << "GeoConvert (Debian geographiclib-tools) not installed";
  std::ostringstream in;
  in.precision(15);
  for (const Ll& p : kPoints) in << p.lat << " " << p.lon << "\n";
  const auto out = geoconvert("-u -p 6", in.str());
  ASSERT_EQ(out.size(), std::size(kPoints));
  for (std::size_t i = 0; i < out.size(); ++i) {
    std::istringstream ss(out[i]);
    std::string zone_hemi;
    double e = 0, n = 0;
    ss >> zone_hemi >> e >> n;
    UtmProjection utm;
    double x = 0, y = 0;
    ASSERT_TRUE(utm.forward(kPoints[i].lat, kPoints[i].lon, x, y)) << out[i];
    EXPECT_EQ(std::to_string(utm.zone()) + (utm.north() ? "n" : "s"), zone_hemi) << out[i];
    EXPECT_NEAR(x, e, 2e-6) << out[i];
    EXPECT_NEAR(y, n, 2e-6) << out[i];
    double lat = 0, lon = 0;
    ASSERT_TRUE(utm.reverse(x, y, lat, lon));
    EXPECT_NEAR(lat, kPoints[i].lat, 1e-11);
    EXPECT_NEAR(std::remainder(lon - kPoints[i].lon, 360.0), 0.0, 1e-11);
  }
}

TEST(UtmProjection, KeepsTheFirstFixZoneAcrossTheBoundary) {
  if (!have_geoconvert()) GTEST_SKIP() << "GeoConvert (Debian geographiclib-tools) not installed";
  // Driving east along 44.06 N across the zone 10/11 boundary at 120 W.
  std::vector<Ll> path;
  for (int i = 0; i <= 20; ++i) path.push_back({44.06, -120.01 + i * 0.001});
  UtmProjection utm;
  std::ostringstream in;
  in.precision(15);
  for (const Ll& p : path) in << p.lat << " " << p.lon << "\n";
  const auto forced = geoconvert("-u -p 6 -z 10n", in.str());  // GeoConvert, zone forced to 10
  ASSERT_EQ(forced.size(), path.size());
  double prev_x = 0;
  for (std::size_t i = 0; i < path.size(); ++i) {
    double x = 0, y = 0;
    ASSERT_TRUE(utm.forward(path[i].lat, path[i].lon, x, y));
    EXPECT_EQ(utm.zone(), 10);
    EXPECT_EQ(UtmProjection::standard_zone(path[i].lat, path[i].lon), path[i].lon < -120 ? 10 : 11);
    std::istringstream ss(forced[i]);
    std::string z;
    double e = 0, n = 0;
    ss >> z >> e >> n;
    EXPECT_NEAR(x, e, 2e-6) << forced[i];
    EXPECT_NEAR(y, n, 2e-6) << forced[i];
    if (i > 0) {
      EXPECT_NEAR(x - prev_x, 80.2, 0.5);  // 0.001 deg at 44 N: continuous, no 600 km jump
    }
    prev_x = x;
  }
  double x = 0, y = 0;
  EXPECT_FALSE(utm.forward(44.06, -100.0, x, y));  // 20 deg east of the zone: refused
  EXPECT_FALSE(utm.forward(NAN, -120.0, x, y));
  EXPECT_FALSE(utm.forward(85.0, -120.0, x, y));  // polar: UPS, not UTM
}

TEST(UtmProjection, KeepsTheMapHemisphereAcrossTheEquator) {
  UtmProjection utm;
  double x = 0, y = 0;
  ASSERT_TRUE(utm.forward(0.0005, 9.0, x, y));
  EXPECT_TRUE(utm.north());
  EXPECT_NEAR(y, 55.3, 0.1);
  ASSERT_TRUE(utm.forward(-0.0005, 9.0, x, y));
  EXPECT_NEAR(y, -55.3, 0.1);  // not 9999944.7
  double lat = 0, lon = 0;
  ASSERT_TRUE(utm.reverse(x, y, lat, lon));
  EXPECT_NEAR(lat, -0.0005, 1e-12);
}

TEST(UtmProjection, BandLettersAndZoneNames) {
  EXPECT_EQ(UtmProjection::latitude_band(51.15), 'U');
  EXPECT_EQ(UtmProjection::latitude_band(-43.5), 'G');
  EXPECT_EQ(UtmProjection::latitude_band(83.9), 'X');
  EXPECT_EQ(UtmProjection::latitude_band(-80.0), 'C');
  EXPECT_EQ(UtmProjection::latitude_band(0.0), 'N');
  EXPECT_EQ(UtmProjection::latitude_band(-0.1), 'M');
  UtmProjection utm(11, true);
  char name[4];
  utm.zone_name(51.15, name);
  EXPECT_STREQ(name, "11U");
}

// The receiver's own projection: BESTUTM and BESTPOS of the same epoch (oem7-bestpos.gps, GPS ms
// 506712000 and 506716000) agree with ours to the receiver's rounding (about a millimetre).
TEST(UtmProjection, AgreesWithTheReceiversBestUtm) {
  RELAZY_REQUIRE_DATA("gnss/novatel/oem7-bestpos.gps");
  std::ifstream f(relazy::test::shared_data_path("gnss/novatel/oem7-bestpos.gps"),
                  std::ios::binary);
  const std::vector<std::uint8_t> in{std::istreambuf_iterator<char>(f), {}};
  hal::gnss::Framer framer;
  hal::gnss::Frame fr;
  std::vector<std::pair<hal::gnss::NovatelHeader, hal::gnss::NovatelSolution>> pos, utm_logs;
  for (std::size_t i = 0; i < in.size();) {
    i += framer.push(in.data() + i, in.size() - i);
    while (framer.next(fr)) {
      hal::gnss::NovatelHeader h;
      hal::gnss::NovatelSolution s;
      if (hal::gnss::decode_novatel(fr.type, fr.data, fr.size, h, s) !=
          hal::gnss::DecodeStatus::decoded)
        continue;
      (h.message_id == 42 ? pos : utm_logs).push_back({h, s});
    }
  }
  ASSERT_EQ(utm_logs.size(), 2u);
  int compared = 0;
  for (const auto& [uh, us] : utm_logs) {
    for (const auto& [ph, ps] : pos) {
      if (ph.ms != uh.ms) continue;
      UtmProjection utm;
      double x = 0, y = 0;
      ASSERT_TRUE(utm.forward(ps.lat_deg, ps.lon_deg, x, y));
      EXPECT_EQ(utm.zone(), us.utm_zone);
      EXPECT_EQ(UtmProjection::latitude_band(ps.lat_deg), us.utm_letter);
      EXPECT_NEAR(x, us.easting, 3e-3);
      EXPECT_NEAR(y, us.northing, 3e-3);
      ++compared;
    }
  }
  EXPECT_EQ(compared, 2);
}

// BESTUTMBIN.GPS: zone 11U, N 5670746.15, E 707662.09. Our reverse projection of it agrees with
// GeoConvert's, and projecting back reproduces the receiver's numbers.
TEST(UtmProjection, RoundTripsTheReceiversBestUtmThroughGeoConvert) {
  RELAZY_REQUIRE_DATA("gnss/novatel/BESTUTMBIN.GPS");
  if (!have_geoconvert()) GTEST_SKIP() << "GeoConvert (Debian geographiclib-tools) not installed";
  std::ifstream f(relazy::test::shared_data_path("gnss/novatel/BESTUTMBIN.GPS"), std::ios::binary);
  const std::vector<std::uint8_t> in{std::istreambuf_iterator<char>(f), {}};
  hal::gnss::GnssDecoder dec;
  std::vector<msg::GnssFix> fixes;
  dec.feed(in.data(), in.size(), 0, [&](const msg::GnssFix& x) { fixes.push_back(x); });
  dec.finish(0, [&](const msg::GnssFix& x) { fixes.push_back(x); });
  ASSERT_EQ(fixes.size(), 2u);
  const msg::GnssFix& fix = fixes[0];  // the binary BESTUTMB
  EXPECT_EQ(fix.message, msg::GnssMessage::bestutm);
  std::ostringstream q;
  q.precision(10);
  q << "11n " << std::fixed << 707662.0877281073 << " " << 5670746.150072786 << "\n";
  const auto ref = geoconvert("-p 9", q.str());
  ASSERT_EQ(ref.size(), 1u);
  double lat = 0, lon = 0;
  std::istringstream(ref[0]) >> lat >> lon;
  EXPECT_NEAR(fix.lat_deg, lat, 1e-11);
  EXPECT_NEAR(fix.lon_deg, lon, 1e-11);
  UtmProjection utm;
  double x = 0, y = 0;
  ASSERT_TRUE(utm.forward(fix.lat_deg, fix.lon_deg, x, y));
  EXPECT_EQ(utm.zone(), 11);
  char name[4];
  utm.zone_name(fix.lat_deg, name);
  EXPECT_STREQ(name, "11U");
  EXPECT_NEAR(y, 5670746.15, 0.005);
  EXPECT_NEAR(x, 707662.09, 0.005);
  EXPECT_NEAR(y, 5670746.150072786, 1e-6);
  EXPECT_NEAR(x, 707662.0877281073, 1e-6);
}

}  // namespace
}  // namespace relazy::gnss
