#include "hal/gnss/novatel.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "hal/gnss/checksum.hpp"
#include "hal/gnss/gnss_decoder.hpp"
#include "tests/hal/gnss/capture_util.hpp"
#include "tests/support/shared_data.hpp"

namespace relazy::hal::gnss {
namespace {

using Bytes = std::vector<std::uint8_t>;
using msg::FixType;

struct Decoded {
  FrameType type;
  NovatelHeader h;
  NovatelSolution s;
};

std::vector<Decoded> decode_file(const std::string& rel, FramerCounters* counters = nullptr) {
  const auto in = test::read_file(relazy::test::shared_data_path(rel));
  Framer f;
  std::vector<Decoded> out;
  Frame fr;
  auto take = [&] {
    while (f.next(fr)) {
      Decoded d{fr.type, {}, {}};
      if (decode_novatel(fr.type, fr.data, fr.size, d.h, d.s) == DecodeStatus::decoded)
        out.push_back(d);
    }
  };
  for (std::size_t i = 0; i < in.size();) {
    i += f.push(in.data() + i, in.size() - i);
    take();
  }
  f.finish();
  take();
  if (counters) *counters = f.counters();
  return out;
}

double json_number(const std::string& json, const std::string& key) {
  const auto v = test::json_field(json, key);
  EXPECT_TRUE(v.has_value()) << key;
  return v ? std::atof(v->c_str()) : NAN;
}

TEST(Novatel, BestUtmBinaryAndAsciiMatchTheReceiverAndEdie) {
  RELAZY_REQUIRE_DATA("gnss/novatel/BESTUTMBIN.GPS");
  const auto logs = decode_file("gnss/novatel/BESTUTMBIN.GPS");
  ASSERT_EQ(logs.size(), 2u);  // BESTUTMB, BESTUTMA (VERSIONA is not a position log)

  // Binary BESTUTMB: zone 11U, N 5670746.15, E 707662.09.
  const Decoded& b = logs[0];
  EXPECT_EQ(b.type, FrameType::novatel_binary);
  EXPECT_EQ(b.h.message_id, 726);
  EXPECT_EQ(b.s.utm_zone, 11);
  EXPECT_EQ(b.s.utm_letter, 'U');
  EXPECT_NEAR(b.s.northing, 5670746.15, 0.005);
  EXPECT_NEAR(b.s.easting, 707662.09, 0.005);

  // ASCII BESTUTMA against EDIE's own JSON decode of the same log.
  std::ifstream jf(relazy::test::shared_data_path("gnss/novatel/BESTUTMBIN.GPS.JSON"));
  std::stringstream ss;
  ss << jf.rdbuf();
  const std::string json = ss.str();
  const Decoded& a = logs[1];
  EXPECT_EQ(a.type, FrameType::novatel_ascii);
  EXPECT_EQ(a.h.week, json_number(json, "week"));
  EXPECT_EQ(a.h.ms, std::llround(json_number(json, "seconds") * 1000));
  EXPECT_EQ(a.h.time_status, 180);  // FINESTEERING
  EXPECT_EQ(a.s.pos_type, 18u);     // WAAS
  EXPECT_EQ(a.s.sol_status, 0u);    // SOL_COMPUTED
  EXPECT_EQ(a.s.utm_zone, json_number(json, "zone_number"));
  EXPECT_EQ(std::string(1, a.s.utm_letter), *test::json_field(json, "zone_letter"));
  EXPECT_DOUBLE_EQ(a.s.northing, json_number(json, "northing"));
  EXPECT_DOUBLE_EQ(a.s.easting, json_number(json, "easting"));
  EXPECT_DOUBLE_EQ(a.s.height_msl, json_number(json, "height"));
  EXPECT_FLOAT_EQ(a.s.undulation, json_number(json, "undulation"));
  EXPECT_FLOAT_EQ(a.s.sigma_1, json_number(json, "latitude_std_dev"));
  EXPECT_FLOAT_EQ(a.s.sigma_2, json_number(json, "longitude_std_dev"));
  EXPECT_FLOAT_EQ(a.s.sigma_h, json_number(json, "height_std_dev"));
  EXPECT_EQ(a.s.svs_tracked, json_number(json, "num_svs"));
  EXPECT_EQ(a.s.svs_used, json_number(json, "num_soln_svs"));

  Observation o;
  novatel_observation(a.h, a.s, o);
  EXPECT_EQ(o.fix, FixType::dgps);
  EXPECT_EQ(o.source, msg::GnssSource::novatel);
  EXPECT_NEAR(o.sigma_h_m, std::hypot(0.8816, 0.6843), 1e-6);
  // GPS week 2237, 270605 s -> 2022-11-23 03:09:47 UTC (GPS - UTC = 18 s).
  EXPECT_TRUE(o.has_date);
  EXPECT_EQ(o.days, days_from_civil(2022, 11, 23));
  EXPECT_NEAR(o.tod_s, 3 * 3600 + 9 * 60 + 47, 1e-6);
  EXPECT_EQ(o.tow_ms, 270605000);
}

TEST(Novatel, Oem7BinaryCaptureDecodesEveryBestPosAndBestUtm) {
  RELAZY_REQUIRE_DATA("gnss/novatel/oem7-bestpos.gps");
  FramerCounters c;
  const auto logs = decode_file("gnss/novatel/oem7-bestpos.gps", &c);
  // BESTPOSB x5, BESTUTMB x2 (values read by hand from the bytes); BESTVEL, PSRDOP2, INSPVAX
  // and the short-header INSPVAS are framed but not decoded.
  ASSERT_EQ(logs.size(), 7u);
  EXPECT_EQ(c.frames[static_cast<int>(FrameType::novatel_binary)], 16u);
  EXPECT_EQ(c.frames[static_cast<int>(FrameType::novatel_binary_short)], 10u);
  for (auto f : c.checksum_failures) EXPECT_EQ(f, 0u);
  const Decoded& p = logs[0];
  EXPECT_EQ(p.h.message_id, 42);
  EXPECT_EQ(p.h.week, 2134);
  EXPECT_EQ(p.h.ms, 506710000u);
  EXPECT_EQ(p.s.pos_type, 16u);
  EXPECT_DOUBLE_EQ(p.s.lat_deg, 51.15043782363468);
  EXPECT_DOUBLE_EQ(p.s.lon_deg, -114.03068530001241);
  EXPECT_NEAR(p.s.height_msl, 1094.0990624893457, 1e-9);
  EXPECT_EQ(p.s.svs_used, 16);
  int bestpos = 0, bestutm = 0;
  for (const auto& d : logs) (d.h.message_id == 42 ? bestpos : bestutm)++;
  EXPECT_EQ(bestpos, 5);
  EXPECT_EQ(bestutm, 2);
  EXPECT_EQ(logs[4].s.pos_type, 53u);  // INS_PSRSP
  EXPECT_EQ(fix_from_novatel_position_type(53), FixType::single);
}

TEST(Novatel, Oem7CaptureGivesOneFixPerEpoch) {
  RELAZY_REQUIRE_DATA("gnss/novatel/oem7-bestpos.gps");
  GnssDecoder dec;
  const auto fixes = test::decode_all(
      test::read_file(relazy::test::shared_data_path("gnss/novatel/oem7-bestpos.gps")), 64, dec);
  ASSERT_EQ(fixes.size(), 5u);  // GPS ms 506710000, ...712, 714, 716, 718
  for (std::size_t i = 0; i < fixes.size(); ++i) {
    EXPECT_TRUE(fixes[i].utc_valid);
    EXPECT_EQ(fixes[i].source, msg::GnssSource::novatel);
    EXPECT_EQ(fixes[i].fix, FixType::single);
    // 2134 * 604800 + 506710 s GPS = 1606832692 s Unix UTC (18 leap seconds).
    EXPECT_NEAR(fixes[i].t_utc, 315964800.0 + 2134 * 604800.0 + 506710.0 + 2.0 * i - 18, 1e-6);
  }
  EXPECT_NEAR(fixes[0].lat_deg, 51.15043782363468, 1e-12);
  EXPECT_NEAR(fixes[0].sigma_h_m, std::hypot(1.9175126552581787, 1.6865170001983643), 1e-6);
}

TEST(Novatel, SyncErrorFilesAreRejectedAndTheFramerResyncs) {
  RELAZY_REQUIRE_DATA("gnss/novatel/binary_sync_error.BIN");
  const auto good = test::read_file(relazy::test::shared_data_path("gnss/novatel/BESTUTMBIN.GPS"));
  for (const char* name :
       {"gnss/novatel/binary_sync_error.BIN", "gnss/novatel/ascii_sync_error.ASC"}) {
    auto in = test::read_file(relazy::test::shared_data_path(name));
    const std::size_t bad_size = in.size();
    GnssDecoder alone;
    EXPECT_TRUE(test::decode_all(in, 4096, alone).empty()) << name;
    std::uint64_t frames = 0;
    for (auto n : alone.framer_counters().frames) frames += n;
    EXPECT_EQ(frames, 0u) << name;
    EXPECT_GE(alone.framer_counters().oversize, 1u) << name;
    EXPECT_EQ(alone.framer_counters().bytes_skipped, bad_size) << name;

    // The oversize frame followed by real logs: they are all found.
    in.insert(in.end(), good.begin(), good.end());
    GnssDecoder dec;
    const auto fixes = test::decode_all(in, 4096, dec);
    EXPECT_EQ(dec.counters().decoded[static_cast<int>(MessageId::novatel_bestutm)], 2u) << name;
    EXPECT_EQ(fixes.size(), 2u) << name;
  }
}

TEST(Novatel, AsciiBestPosAndGpsUtcLeapSeconds) {
  // An OEM7 BESTPOSA with its CRC computed by the (check-value-tested) CRC-32.
  std::string body =
      "BESTPOSA,COM1,0,78.5,FINESTEERING,1419,336208.000,00000040,6145,2724;SOL_COMPUTED,"
      "NARROW_INT,51.11635910984,-114.03833105168,1063.8416,-16.2712,WGS84,0.0123,0.0098,"
      "0.0250,\"AAAA\",1.000,0.000,13,12,12,12,0,06,00,03";
  char crc[16];
  std::snprintf(crc, sizeof crc, "*%08x",
                novatel_crc32(reinterpret_cast<const std::uint8_t*>(body.data()), body.size()));
  const std::string log = "#" + body + crc;
  NovatelHeader h;
  NovatelSolution s;
  ASSERT_EQ(decode_novatel(FrameType::novatel_ascii,
                           reinterpret_cast<const std::uint8_t*>(log.data()), log.size(), h, s),
            DecodeStatus::decoded);
  EXPECT_EQ(h.message_id, 42);
  EXPECT_EQ(s.pos_type, 50u);
  EXPECT_DOUBLE_EQ(s.lat_deg, 51.11635910984);
  EXPECT_DOUBLE_EQ(s.lon_deg, -114.03833105168);
  EXPECT_EQ(s.svs_used, 12);
  Observation o;
  novatel_observation(h, s, o);
  EXPECT_EQ(o.fix, FixType::rtk_fixed);
  // Week 1419 (2007): GPS - UTC was 14 s.
  EXPECT_EQ(gps_utc_leap_seconds(1419 * 604800.0), 14);
  EXPECT_EQ(gps_utc_leap_seconds(2237 * 604800.0), 18);
  EXPECT_EQ(gps_utc_leap_seconds(0.0), 0);
}

// A binary BESTPOS (long header, 72-byte body) with its CRC-32, as an OEM7 sends it.
struct BestPos {
  std::uint32_t sol_status = 0, pos_type = 50;  // SOL_COMPUTED, NARROW_INT
  double lat = 51.11635910984, lon = -114.03833105168, hgt = 1063.8416;
  float sig_lat = 0.0123f, sig_lon = 0.0098f, sig_hgt = 0.0250f;
};

Bytes bestpos_binary(const BestPos& v) {
  Bytes f(28 + 72, 0);
  auto put = [&](std::size_t at, auto x) { std::memcpy(f.data() + at, &x, sizeof x); };
  f[0] = 0xAA, f[1] = 0x44, f[2] = 0x12, f[3] = 28;
  put(4, std::uint16_t{42});
  put(8, std::uint16_t{72});
  f[13] = 180;  // FINESTEERING
  put(14, std::uint16_t{2237});
  put(16, std::uint32_t{336208000});
  put(28 + 0, v.sol_status);
  put(28 + 4, v.pos_type);
  put(28 + 8, v.lat);
  put(28 + 16, v.lon);
  put(28 + 24, v.hgt);
  put(28 + 40, v.sig_lat);
  put(28 + 44, v.sig_lon);
  put(28 + 48, v.sig_hgt);
  f[28 + 64] = 13, f[28 + 65] = 12;
  const std::uint32_t crc = novatel_crc32(f.data(), f.size());
  for (int i = 0; i < 4; ++i) f.push_back(static_cast<std::uint8_t>(crc >> (8 * i)));
  return f;
}

// The frame as the framer hands it over (so its CRC is proven right), decoded.
DecodeStatus framed_decode(const Bytes& bytes, Observation& o) {
  Framer fr;
  fr.push(bytes.data(), bytes.size());
  fr.finish();
  Frame f;
  if (!fr.next(f)) return DecodeStatus::unsupported;
  EXPECT_TRUE(f.type == FrameType::novatel_binary || f.type == FrameType::novatel_ascii);
  return decode_novatel(f.type, f.data, f.size, o);
}

TEST(Novatel, BinaryBestPosWithNonFiniteOrOutOfRangeFieldsIsInvalid) {
  Observation o;
  ASSERT_EQ(framed_decode(bestpos_binary({}), o), DecodeStatus::decoded);
  EXPECT_NEAR(o.lat_deg, 51.11635910984, 1e-12);
  EXPECT_NEAR(o.sigma_h_m, std::hypot(0.0123, 0.0098), 1e-6);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  struct Case {
    const char* what;
    BestPos v;
  } cases[] = {
      {"lat NaN", {.lat = nan}},
      {"lat 91", {.lat = 91.0}},
      {"lon -inf", {.lon = -inf}},
      {"lon 180.5", {.lon = 180.5}},
      {"height NaN", {.hgt = nan}},
      {"height 1e9", {.hgt = 1e9}},
      {"lat sigma NaN", {.sig_lat = std::numeric_limits<float>::quiet_NaN()}},
      {"lon sigma -0.01", {.sig_lon = -0.01f}},
      {"height sigma 0", {.sig_hgt = 0.0f}},
      {"height sigma inf", {.sig_hgt = std::numeric_limits<float>::infinity()}},
  };
  for (const Case& c : cases)
    EXPECT_EQ(framed_decode(bestpos_binary(c.v), o), DecodeStatus::invalid) << c.what;
  // No solution computed: its position fields are not used, so NaN there is no error.
  BestPos none;
  none.sol_status = 1;  // INSUFFICIENT_OBS
  none.lat = nan;
  ASSERT_EQ(framed_decode(bestpos_binary(none), o), DecodeStatus::decoded);
  EXPECT_EQ(o.fix, FixType::none);
  EXPECT_FALSE(o.has_position());
}

TEST(Novatel, AsciiBestPosAndBestUtmWithNanOrOutOfRangeFieldsAreInvalid) {
  auto ascii = [](const std::string& body) {
    char crc[16];
    std::snprintf(crc, sizeof crc, "*%08x",
                  novatel_crc32(reinterpret_cast<const std::uint8_t*>(body.data()), body.size()));
    const std::string log = "#" + body + crc + "\r\n";
    return Bytes(log.begin(), log.end());
  };
  const std::string header =
      "BESTPOSA,COM1,0,78.5,FINESTEERING,1419,336208.000,00000040,6145,2724;";
  auto bestpos = [&](const std::string& lat, const std::string& hgt, const std::string& sig) {
    return ascii(header + "SOL_COMPUTED,NARROW_INT," + lat + ",-114.03833105168," + hgt +
                 ",-16.2712,WGS84," + sig +
                 ",0.0098,0.0250,\"AAAA\",1.000,0.000,13,12,12,12,0,"
                 "06,00,03");
  };
  Observation o;
  ASSERT_EQ(framed_decode(bestpos("51.11635910984", "1063.8416", "0.0123"), o),
            DecodeStatus::decoded);
  EXPECT_NEAR(o.alt_msl_m, 1063.8416, 1e-9);
  EXPECT_EQ(framed_decode(bestpos("nan", "1063.8416", "0.0123"), o), DecodeStatus::invalid);
  EXPECT_EQ(framed_decode(bestpos("-90.5", "1063.8416", "0.0123"), o), DecodeStatus::invalid);
  EXPECT_EQ(framed_decode(bestpos("51.1", "inf", "0.0123"), o), DecodeStatus::invalid);
  EXPECT_EQ(framed_decode(bestpos("51.1", "1063.8416", "-0.0123"), o), DecodeStatus::invalid);
  EXPECT_EQ(framed_decode(bestpos("51.1", "1063.8416", "nan"), o), DecodeStatus::invalid);
  // BESTUTM: zone 11 U, northing/easting in range, then a NaN height and a zone 61.
  auto bestutm = [&](const std::string& zone, const std::string& hgt) {
    return ascii(
        "BESTUTMA,COM1,0,73.0,FINESTEERING,1419,336021.000,00000000,eb16,2724;"
        "SOL_COMPUTED,NARROW_INT," +
        zone + ",U,5666936.4417,707279.3875," + hgt +
        ",-16.2712,WGS84,0.0135,0.0084,0.0221,\"AAAA\",1.000,0.000,8,8,8,8,0,01,0,33");
  };
  ASSERT_EQ(framed_decode(bestutm("11", "1063.8401"), o), DecodeStatus::decoded);
  EXPECT_NEAR(o.lat_deg, 51.1, 0.1);
  EXPECT_EQ(framed_decode(bestutm("11", "nan"), o), DecodeStatus::invalid);
  EXPECT_EQ(framed_decode(bestutm("61", "1063.8401"), o), DecodeStatus::invalid);
}

}  // namespace
}  // namespace relazy::hal::gnss
