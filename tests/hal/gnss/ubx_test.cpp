#include "hal/gnss/ubx.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <vector>

#include "hal/gnss/framer.hpp"
#include "tests/hal/gnss/capture_util.hpp"
#include "tests/support/shared_data.hpp"

namespace relazy::hal::gnss {
namespace {

using Bytes = std::vector<std::uint8_t>;
using msg::FixType;

template <class T>
void put(Bytes& p, std::size_t at, T v) {
  std::memcpy(p.data() + at, &v, sizeof v);
}

Bytes frame(std::uint8_t cls, std::uint8_t id, const Bytes& payload) {
  Bytes f(payload.size() + 6);
  f[0] = 0xB5, f[1] = 0x62, f[2] = cls, f[3] = id;
  f[4] = static_cast<std::uint8_t>(payload.size());
  f[5] = static_cast<std::uint8_t>(payload.size() >> 8);
  for (std::size_t i = 0; i < payload.size(); ++i) f[6 + i] = payload[i];
  std::uint8_t a = 0, b = 0;
  for (std::size_t i = 2; i < f.size(); ++i) {
    a = static_cast<std::uint8_t>(a + f[i]);
    b = static_cast<std::uint8_t>(b + a);
  }
  f.push_back(a);
  f.push_back(b);
  return f;
}

struct Pvt {
  std::uint32_t itow = 0;
  std::uint16_t year = 2020;
  std::uint8_t month = 1, day = 1, hour = 0, min = 0, sec = 0, valid = 0x07;
  std::int32_t nano = 0;
  std::uint8_t fix_type = 3, flags = 0x01, num_sv = 20;
  std::int32_t lon = 0, lat = 0, hmsl = 0;
  std::uint32_t hacc = 1500, vacc = 2500;  // mm: a single-point fix
  std::uint8_t flags3 = 0;
};

Bytes nav_pvt(const Pvt& v) {
  Bytes p(92, 0);
  put(p, 0, v.itow);
  put(p, 4, v.year);
  p[6] = v.month, p[7] = v.day, p[8] = v.hour, p[9] = v.min, p[10] = v.sec, p[11] = v.valid;
  put(p, 16, v.nano);
  p[20] = v.fix_type, p[21] = v.flags, p[23] = v.num_sv;
  put(p, 24, v.lon);
  put(p, 28, v.lat);
  put(p, 36, v.hmsl);
  put(p, 40, v.hacc);
  put(p, 44, v.vacc);
  p[78] = v.flags3;
  return frame(0x01, 0x07, p);
}

Observation decoded(const Bytes& f) {
  Observation o;
  EXPECT_EQ(decode_ubx(f.data(), f.size(), o), DecodeStatus::decoded);
  return o;
}

TEST(Ubx, NavPvtCarrierSolutionDifferentialAndValidity) {
  Pvt v;
  v.lat = 471290927;
  v.lon = 152120432;
  v.hmsl = 826560;
  v.hacc = 337;
  v.vacc = 512;
  struct Case {
    std::uint8_t fix_type, flags;
    FixType expected;
  } cases[] = {
      {3, 0x01, FixType::single},         {3, 0x03, FixType::dgps},
      {3, 0x43, FixType::rtk_float},      {3, 0x83, FixType::rtk_fixed},
      {2, 0x41, FixType::rtk_float},      {4, 0x01, FixType::single},
      {1, 0x01, FixType::dead_reckoning}, {3, 0x00, FixType::none},  // gnssFixOK clear
      {0, 0x01, FixType::none},           {5, 0x01, FixType::none},  // time only
  };
  for (const Case& c : cases) {
    v.fix_type = c.fix_type;
    v.flags = c.flags;
    const Observation o = decoded(nav_pvt(v));
    EXPECT_EQ(o.fix, c.expected) << int(c.fix_type) << " " << int(c.flags);
    if (c.expected != FixType::none) {
      EXPECT_NEAR(o.lat_deg, 47.1290927, 1e-12);
      EXPECT_NEAR(o.lon_deg, 15.2120432, 1e-12);
      EXPECT_NEAR(o.alt_msl_m, 826.560, 1e-9);
      EXPECT_NEAR(o.sigma_h_m, 0.337, 1e-12);
      EXPECT_NEAR(o.sigma_v_m, 0.512, 1e-12);
    } else {
      EXPECT_FALSE(o.has_position());
    }
  }
  v.fix_type = 3;
  v.flags = 0x83;
  v.flags3 = 0x01;  // invalidLlh
  EXPECT_FALSE(decoded(nav_pvt(v)).has_position());
}

TEST(Ubx, NavPvtNormalisesTheSignedNanoIntoTheSecondAndTheDay) {
  Pvt v;  // 2020-01-01 00:00:00 - 5 us  ->  2019-12-31 23:59:59.999995
  v.itow = 259218000;
  v.nano = -5000;
  const Observation o = decoded(nav_pvt(v));
  EXPECT_TRUE(o.has_date);
  EXPECT_EQ(o.days, days_from_civil(2019, 12, 31));
  EXPECT_NEAR(o.tod_s, 86400.0 - 5e-6, 1e-9);
  EXPECT_EQ(o.tod_ms, 0);  // the epoch's key: midnight, as NMEA prints it
  EXPECT_EQ(o.tow_ms, 259218000);
  v.valid = 0x01;  // date without time: no UTC at all
  const Observation no_time = decoded(nav_pvt(v));
  EXPECT_FALSE(no_time.has_tod);
  EXPECT_FALSE(no_time.has_date);
}

TEST(Ubx, NavPvtOfARealZedF9t) {
  RELAZY_REQUIRE_DATA("gnss/gpsd/ublox-zed-f9t-ubx_nmea_l5.log");
  const auto in =
      test::read_file(relazy::test::shared_data_path("gnss/gpsd/ublox-zed-f9t-ubx_nmea_l5.log"));
  Framer f(/*capture_comments=*/true);
  std::size_t i = 0;
  Frame fr;
  Observation o;
  bool found = false;
  while (!found && i < in.size()) {
    i += f.push(in.data() + i, in.size() - i);
    while (!found && f.next(fr))
      found = fr.type == FrameType::ubx && fr.data[3] == 0x07 &&
              decode_ubx(fr.data, fr.size, o) == DecodeStatus::decoded;
  }
  ASSERT_TRUE(found);
  // First NAV-PVT of the capture, fields read by hand from its bytes.
  EXPECT_EQ(o.tow_ms, 416032000);
  EXPECT_EQ(o.days, days_from_civil(2025, 7, 31));
  EXPECT_NEAR(o.tod_s, 19 * 3600 + 33 * 60 + 34 - 119216e-9, 1e-9);
  EXPECT_EQ(o.fix, FixType::single);
  EXPECT_EQ(o.satellites, 23);
  EXPECT_NEAR(o.lat_deg, 44.0688540, 1e-12);
  EXPECT_NEAR(o.lon_deg, -121.3141350, 1e-12);
  EXPECT_NEAR(o.alt_msl_m, 1139.862, 1e-9);
  EXPECT_NEAR(o.sigma_h_m, 1.549, 1e-12);
}

TEST(Ubx, NavHpposllhAddsTheHighPrecisionParts) {
  Bytes p(36, 0);
  put<std::uint32_t>(p, 4, 212683000);
  put<std::int32_t>(p, 8, 152120432);
  put<std::int32_t>(p, 12, -471290927);
  put<std::int32_t>(p, 20, 826560);
  p[24] = static_cast<std::uint8_t>(std::int8_t{-37});
  p[25] = static_cast<std::uint8_t>(std::int8_t{42});
  p[27] = 7;
  put<std::uint32_t>(p, 28, 1234);
  put<std::uint32_t>(p, 32, 2345);
  const Observation o = decoded(frame(0x01, 0x14, p));
  EXPECT_EQ(o.id, MessageId::ubx_nav_hpposllh);
  EXPECT_NEAR(o.lon_deg, 15.2120432 - 37e-9, 1e-13);
  EXPECT_NEAR(o.lat_deg, -47.1290927 + 42e-9, 1e-13);
  EXPECT_NEAR(o.alt_msl_m, 826.5607, 1e-9);
  EXPECT_NEAR(o.sigma_h_m, 0.1234, 1e-12);
  EXPECT_NEAR(o.sigma_v_m, 0.2345, 1e-12);
  EXPECT_EQ(o.fix_rank, FixRank::none);
  p[3] = 0x01;  // invalidLlh
  EXPECT_FALSE(decoded(frame(0x01, 0x14, p)).has_position());
}

TEST(Ubx, EoeEndsTheEpochAndOtherClassesAreUnsupported) {
  const Bytes eoe = {0xB5, 0x62, 0x01, 0x61, 0x04, 0x00, 0x10, 0x45, 0xAD, 0x0C, 0x74, 0x3C};
  const Observation o = decoded(eoe);
  EXPECT_TRUE(o.ends_epoch);
  EXPECT_EQ(o.tow_ms, 0x0CAD4510);
  Observation x;
  const Bytes mon = frame(0x0A, 0x38, Bytes(52, 0));
  EXPECT_EQ(decode_ubx(mon.data(), mon.size(), x), DecodeStatus::unsupported);
  const Bytes short_pvt = frame(0x01, 0x07, Bytes(40, 0));
  EXPECT_EQ(decode_ubx(short_pvt.data(), short_pvt.size(), x), DecodeStatus::invalid);
}

// Checksum-valid frames whose content no receiver sends: each is refused (invalid), never a fix.
TEST(Ubx, NavPvtWithAnImplausiblePositionIsInvalid) {
  Pvt good;
  good.lat = 471290927;
  good.lon = 152120432;
  good.hmsl = 826560;
  good.hacc = 337;
  good.vacc = 512;
  ASSERT_TRUE(decoded(nav_pvt(good)).has_position());
  struct Case {
    const char* what;
    Pvt v;
  };
  std::vector<Case> cases;
  auto with = [&](const char* what, auto change) {
    Pvt v = good;
    change(v);
    cases.push_back({what, v});
  };
  with("latitude 214.7 deg", [](Pvt& v) { v.lat = 0x7FFFFFFF; });
  with("latitude -90.0000001 deg", [](Pvt& v) { v.lat = -900000001; });
  with("longitude 180.0000001 deg", [](Pvt& v) { v.lon = 1800000001; });
  with("height -2147 km", [](Pvt& v) { v.hmsl = -2147483647; });
  with("height 50.001 km", [](Pvt& v) { v.hmsl = 50'001'000; });
  with("hAcc 0", [](Pvt& v) { v.hacc = 0; });
  with("vAcc 0", [](Pvt& v) { v.vacc = 0; });
  for (const Case& c : cases) {
    const Bytes f = nav_pvt(c.v);
    // The checksum is right: the framer takes the frame, the decoder refuses its content.
    Framer fr;
    fr.push(f.data(), f.size());
    Frame got;
    ASSERT_TRUE(fr.next(got)) << c.what;
    ASSERT_EQ(got.type, FrameType::ubx) << c.what;
    Observation o;
    EXPECT_EQ(decode_ubx(got.data, got.size, o), DecodeStatus::invalid) << c.what;
  }
  // The limits themselves are positions: 90 deg north, -180 deg, -1000 m and 50 km.
  Pvt edge = good;
  edge.lat = 900000000;
  edge.lon = -1800000000;
  edge.hmsl = -1'000'000;
  EXPECT_TRUE(decoded(nav_pvt(edge)).has_position());
  edge.hmsl = 50'000'000;
  EXPECT_NEAR(decoded(nav_pvt(edge)).alt_msl_m, 50000.0, 1e-9);
  // Without a fix NAV-PVT's position fields are not read, so garbage there is no error.
  Pvt nofix = good;
  nofix.fix_type = 0;
  nofix.lat = 0x7FFFFFFF;
  nofix.hacc = 0;
  EXPECT_FALSE(decoded(nav_pvt(nofix)).has_position());
}

TEST(Ubx, NavHpposllhWithAnImplausiblePositionIsInvalid) {
  Bytes p(36, 0);
  put<std::int32_t>(p, 8, 152120432);
  put<std::int32_t>(p, 12, 471290927);
  put<std::int32_t>(p, 20, 826560);
  put<std::uint32_t>(p, 28, 1234);
  put<std::uint32_t>(p, 32, 2345);
  ASSERT_TRUE(decoded(frame(0x01, 0x14, p)).has_position());
  Observation o;
  Bytes bad = p;
  put<std::int32_t>(bad, 12, 900000000);  // 90 deg + 0.42e-7 deg high-precision part
  bad[25] = 42;
  Bytes f = frame(0x01, 0x14, bad);
  EXPECT_EQ(decode_ubx(f.data(), f.size(), o), DecodeStatus::invalid);
  bad = p;
  put<std::uint32_t>(bad, 28, 0);  // hAcc 0: infinitely certain
  f = frame(0x01, 0x14, bad);
  EXPECT_EQ(decode_ubx(f.data(), f.size(), o), DecodeStatus::invalid);
}

}  // namespace
}  // namespace relazy::hal::gnss
