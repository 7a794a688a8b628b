#include "hal/gnss/novatel.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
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

}  // namespace
}  // namespace relazy::hal::gnss
