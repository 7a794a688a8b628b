#include "src/app/gnss_capture.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>

#include "tests/support/temp_path.hpp"

namespace relazy::app {
namespace {

msg::GnssFix tod_fix(double t_of_day, bool position = true) {
  msg::GnssFix f;
  f.t_utc = t_of_day;
  f.time_of_day_valid = true;
  if (position) {
    f.lat_deg = 49.0;
    f.lon_deg = 8.4;
    f.fix = msg::FixType::rtk_fixed;
  }
  return f;
}

TEST(GnssCaptureMerge, SortsByReceiverTimeAcrossMidnightAndKeepsOnlyPositions) {
  std::vector<msg::GnssFix> fixes = {
      tod_fix(86399.5), tod_fix(86399.9),    tod_fix(86399.7), tod_fix(86399.95, false),
      tod_fix(0.3),     tod_fix(0.1, false), tod_fix(0.2)};
  msg::GnssFix no_time = tod_fix(NAN);
  fixes.push_back(no_time);
  GnssCaptureMerge m(fixes);
  ASSERT_EQ(m.size(), 5u);
  const double expect[] = {86399.5, 86399.7, 86399.9, 86400.2, 86400.3};
  for (std::size_t i = 0; i < 5; ++i) EXPECT_DOUBLE_EQ(m.receiver_time(i), expect[i]) << i;
  // Automatic: the first fix at the first frame.
  EXPECT_FALSE(m.aligned());
  EXPECT_DOUBLE_EQ(m.align(12.0), 12.0 - 86399.5);
  EXPECT_TRUE(m.aligned());
  // Given: used as is.
  EXPECT_DOUBLE_EQ(m.align(12.0, -86390.0), -86390.0);
}

TEST(GnssCaptureMerge, UnixTimeOnBothClocksNeedsNoOffset) {
  msg::GnssFix f = tod_fix(1.7e9 + 5.0);
  f.utc_valid = true;
  f.time_of_day_valid = false;
  GnssCaptureMerge m({f});
  EXPECT_DOUBLE_EQ(m.align(1.7e9 + 3.0), 0.0);
  // A camera on another clock: the first fix goes to the first frame.
  EXPECT_DOUBLE_EQ(m.align(3.0), 3.0 - (1.7e9 + 5.0));
}

TEST(GnssCaptureMerge, UndatedFixesBeforeTheDateJoinTheDatedOnes) {
  // GGA-only epochs until the receiver's first RMC gives the date (2020-03-18 = day 18339 of the
  // Unix epoch), then dated fixes; and one capture that started just before midnight.
  const double day = 18339.0 * 86400.0;
  auto dated = [](double t) {
    msg::GnssFix f = tod_fix(t);
    f.utc_valid = true;
    f.time_of_day_valid = false;
    return f;
  };
  GnssCaptureMerge m({tod_fix(48499.8), tod_fix(48499.9), dated(day + 48500.0)});
  ASSERT_EQ(m.size(), 3u);
  EXPECT_DOUBLE_EQ(m.receiver_time(0), day + 48499.8);
  EXPECT_DOUBLE_EQ(m.receiver_time(1), day + 48499.9);
  EXPECT_DOUBLE_EQ(m.receiver_time(2), day + 48500.0);
  GnssCaptureMerge midnight({tod_fix(86399.9), dated(day + 86400.1)});
  EXPECT_DOUBLE_EQ(midnight.receiver_time(0), day + 86399.9);
  EXPECT_DOUBLE_EQ(midnight.receiver_time(1), day + 86400.1);
}

TEST(ReadGnssCapture, DecodesAFileAndNamesAMissingOne) {
  const std::string p = relazy::test::temp_path("relazy_gnss_capture_test.nmea");
  {
    // GGA with its checksum (XOR of the characters between '$' and '*', computed here).
    const std::string body =
        "GPGGA,120000.00,4900.0000,N,00824.0000,E,4,12,0.8,100.0,M,47.0,M,1.0,0001";
    unsigned cs = 0;
    for (char c : body) cs ^= static_cast<unsigned char>(c);
    char tail[8];
    std::snprintf(tail, sizeof tail, "*%02X\r\n", cs);
    std::ofstream f(p);
    f << "# a comment line\n$" << body << tail;
  }
  std::vector<msg::GnssFix> fixes;
  std::string error;
  ASSERT_TRUE(read_gnss_capture(p, fixes, error)) << error;
  ASSERT_EQ(fixes.size(), 1u);
  EXPECT_DOUBLE_EQ(fixes[0].t_utc, 43200.0);
  EXPECT_NEAR(fixes[0].lat_deg, 49.0, 1e-12);
  EXPECT_NEAR(fixes[0].lon_deg, 8.4, 1e-12);
  EXPECT_EQ(fixes[0].fix, msg::FixType::rtk_fixed);
  std::remove(p.c_str());
  EXPECT_FALSE(read_gnss_capture(p, fixes, error));
  EXPECT_NE(error.find(p), std::string::npos) << error;
}

}  // namespace
}  // namespace relazy::app
