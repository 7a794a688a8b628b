#include "hal/gnss/nmea.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "tests/hal/gnss/capture_util.hpp"

namespace relazy::hal::gnss {
namespace {

using msg::FixType;
using test::with_checksum;

DecodeStatus decode(const std::string& s, Observation& o) {
  return decode_nmea(reinterpret_cast<const std::uint8_t*>(s.data()), s.size(), o);
}

Observation decoded(const std::string& s) {
  Observation o;
  EXPECT_EQ(decode(s, o), DecodeStatus::decoded) << s;
  return o;
}

TEST(Nmea, DecodesTheClassicGgaExample) {
  const Observation o =
      decoded("$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47");
  EXPECT_EQ(o.id, MessageId::nmea_gga);
  EXPECT_TRUE(o.has_tod);
  EXPECT_EQ(o.tod_ms, (12 * 3600 + 35 * 60 + 19) * 1000);
  EXPECT_NEAR(o.lat_deg, 48 + 7.038 / 60, 1e-12);
  EXPECT_NEAR(o.lon_deg, 11 + 31.0 / 60, 1e-12);
  EXPECT_EQ(o.fix, FixType::single);
  EXPECT_EQ(o.fix_rank, FixRank::quality);
  EXPECT_EQ(o.satellites, 8);
  EXPECT_DOUBLE_EQ(o.hdop, 0.9);
  EXPECT_DOUBLE_EQ(o.alt_msl_m, 545.4);
}

TEST(Nmea, AnyTalkerDecodesTheSame) {
  const std::string body =
      "GGA,132819.60,4134.49795459,S,09345.03431408,W,4,10,0.9,278.161,M,-31.442,M,6.6,0133";
  for (const char* talker : {"GP", "GN", "GL", "GA", "GB", "BD", "GQ", "GI"}) {
    const Observation o = decoded(with_checksum(std::string("$") + talker + body));
    EXPECT_NEAR(o.lat_deg, -(41 + 34.49795459 / 60), 1e-12) << talker;
    EXPECT_NEAR(o.lon_deg, -(93 + 45.03431408 / 60), 1e-12) << talker;
    EXPECT_EQ(o.fix, FixType::rtk_fixed) << talker;
  }
}

TEST(Nmea, GgaQualityZeroToNineKeepsRtkFixedAndFloatApart) {
  const FixType expected[] = {
      FixType::none,      FixType::single,    FixType::dgps,           FixType::single,
      FixType::rtk_fixed, FixType::rtk_float, FixType::dead_reckoning, FixType::manual,
      FixType::simulated, FixType::dgps};
  for (int q = 0; q <= 9; ++q) {
    const Observation o = decoded(with_checksum("$GNGGA,231408.00,4503.94632,N,00739.54368,E," +
                                                std::to_string(q) + ",12,0.82,257.4,M,47.2,M,,"));
    EXPECT_EQ(o.fix, expected[q]) << "quality " << q;
  }
}

TEST(Nmea, EmptyFieldsAreNoValueNeverZero) {
  const Observation o = decoded(with_checksum("$GPGGA,,,,,,0,,,,,,,,"));
  EXPECT_FALSE(o.has_tod);
  EXPECT_TRUE(std::isnan(o.lat_deg));
  EXPECT_TRUE(std::isnan(o.lon_deg));
  EXPECT_TRUE(std::isnan(o.hdop));
  EXPECT_TRUE(std::isnan(o.alt_msl_m));
  EXPECT_EQ(o.satellites, -1);
  EXPECT_EQ(o.fix, FixType::none);
  const Observation gst = decoded("$GPGST,131519.00,11,,,,0.70,0.49,1.1*53");  // gpsd isync.log
  EXPECT_NEAR(gst.sigma_h_m, std::hypot(0.70, 0.49), 1e-12);
  const Observation half = decoded(with_checksum("$GPGST,131519.00,11,,,,,0.49,"));
  EXPECT_TRUE(std::isnan(half.sigma_h_m));
  EXPECT_TRUE(std::isnan(half.sigma_v_m));
}

TEST(Nmea, RmcTwoDigitYearsModeLettersAndFieldCounts) {
  // NMEA 2.3 (mode letter), 4.10 (+ navigational status) from real receivers, and 2.1 (none).
  const Observation v23 = decoded(
      "$GNRMC,132819.60,A,4134.49795459,N,09345.03431408,W,0.148,124.888,180320,11.5985,E,D*3F");
  EXPECT_TRUE(v23.has_date);
  EXPECT_EQ(v23.days, days_from_civil(2020, 3, 18));
  EXPECT_EQ(v23.fix, FixType::dgps);
  EXPECT_EQ(v23.fix_rank, FixRank::mode_letter);
  const Observation v41 =
      decoded("$GNRMC,231408.00,A,4503.94632,N,00739.54368,E,0.013,,110425,,,F,V*17");
  EXPECT_EQ(v41.days, days_from_civil(2025, 4, 11));
  EXPECT_EQ(v41.fix, FixType::rtk_float);
  const Observation v21 = decoded(
      with_checksum("$GPRMC,235959.50,A,4807.038,N,01131.000,E,022.4,084.4,311299,003.1,W"));
  EXPECT_EQ(v21.days, days_from_civil(1999, 12, 31));
  EXPECT_EQ(v21.fix, FixType::single);
  EXPECT_EQ(v21.fix_rank, FixRank::validity);
  EXPECT_EQ(v21.tod_ms, (23 * 3600 + 59 * 60 + 59) * 1000 + 500);
  const Observation invalid = decoded(with_checksum("$GPRMC,000001.00,V,,,,,,,010180,,,N"));
  EXPECT_EQ(invalid.fix, FixType::none);
  EXPECT_EQ(invalid.fix_rank, FixRank::quality);
  EXPECT_EQ(invalid.days, days_from_civil(1980, 1, 1));
}

TEST(Nmea, FaaModeLetters) {
  const std::pair<char, FixType> modes[] = {
      {'A', FixType::single},    {'D', FixType::dgps},      {'E', FixType::dead_reckoning},
      {'F', FixType::rtk_float}, {'M', FixType::manual},    {'N', FixType::none},
      {'P', FixType::ppp},       {'R', FixType::rtk_fixed}, {'S', FixType::simulated}};
  for (auto [c, fix] : modes) {
    const Observation o = decoded(
        with_checksum(std::string("$GPGLL,4404.1295864,N,12118.8685453,W,213121.000,A,") + c));
    EXPECT_EQ(o.fix, fix) << c;
  }
}

TEST(Nmea, GnsTakesTheBestConstellationModeAndHonoursNavStatus) {
  const Observation o = decoded(
      with_checksum("$GNGNS,014035.00,4332.69262,S,17235.48549,E,RRFN,13,0.9,25.63,11.24,,,S"));
  EXPECT_EQ(o.fix, FixType::rtk_fixed);
  EXPECT_EQ(o.satellites, 13);
  EXPECT_NEAR(o.lat_deg, -(43 + 32.69262 / 60), 1e-12);
  EXPECT_DOUBLE_EQ(o.alt_msl_m, 25.63);
  const Observation unsafe = decoded(
      with_checksum("$GNGNS,014035.00,4332.69262,S,17235.48549,E,AA,13,0.9,25.63,11.24,,,U"));
  EXPECT_EQ(unsafe.fix, FixType::none);
  EXPECT_EQ(unsafe.fix_rank, FixRank::quality);
}

// NMEA 4.11 (and 4.10), GNS field 13 / RMC field 13, the navigational status: S safe, C caution,
// U unsafe, V "equipment does not provide navigational status indication". V is not an invalid
// fix; the fix comes from the mode letters. Sentences written from the standard's field lists,
// checksums computed by hand (XOR of the bytes between '$' and '*').
TEST(Nmea, Nmea411NavStatusVMeansNoStatusNotInvalid) {
  const Observation gns =
      decoded("$GNGNS,014035.00,4332.69262,S,17235.48549,E,RRFN,13,0.9,25.63,11.24,,,V*02");
  EXPECT_EQ(gns.fix, FixType::rtk_fixed);
  EXPECT_TRUE(gns.has_position());
  EXPECT_NEAR(gns.lat_deg, -(43 + 32.69262 / 60), 1e-12);
  const Observation rmc =
      decoded("$GNRMC,014035.00,A,4332.69262,S,17235.48549,E,0.12,41.3,180425,,,R,V*31");
  EXPECT_EQ(rmc.fix, FixType::rtk_fixed);
  EXPECT_EQ(rmc.fix_rank, FixRank::mode_letter);
  EXPECT_EQ(rmc.days, days_from_civil(2025, 4, 18));
  // Safe and caution say nothing against the fix either.
  for (const char* st : {"S", "C"}) {
    const Observation o = decoded(with_checksum(
        std::string("$GNGNS,014035.00,4332.69262,S,17235.48549,E,AA,13,0.9,25.63,11.24,,,") + st));
    EXPECT_EQ(o.fix, FixType::single) << st;
  }
  // Unsafe (the receiver's integrity check failed) is no fix, on RMC as on GNS.
  EXPECT_EQ(decoded("$GNGNS,014035.00,4332.69262,S,17235.48549,E,AA,13,0.9,25.63,11.24,,,U*09").fix,
            FixType::none);
  EXPECT_EQ(decoded("$GNRMC,014035.00,A,4332.69262,S,17235.48549,E,0.12,41.3,180425,,,A,U*21").fix,
            FixType::none);
  // Without satellites the mode letters still say no fix, whatever the status field.
  EXPECT_EQ(decoded("$GNGNS,014035.00,4332.69262,S,17235.48549,E,NN,00,,,,,,V*2B").fix,
            FixType::none);
}

TEST(Nmea, GsaVtgZdaAndGst) {
  const Observation gsa = decoded("$GNGSA,A,3,30,11,09,07,05,13,20,,,,,,1.42,0.82,1.17,1*03");
  EXPECT_DOUBLE_EQ(gsa.hdop, 0.82);
  EXPECT_FALSE(gsa.has_tod);
  EXPECT_EQ(gsa.fix_rank, FixRank::validity);
  const Observation vtg = decoded("$GNVTG,,T,,M,0.013,N,0.025,K,D*3D");
  EXPECT_EQ(vtg.fix, FixType::dgps);
  const Observation zda = decoded("$GNZDA,231408.00,11,04,2025,00,00*75");
  EXPECT_TRUE(zda.has_date);
  EXPECT_EQ(zda.days, days_from_civil(2025, 4, 11));
  EXPECT_EQ(zda.tod_ms, (23 * 3600 + 14 * 60 + 8) * 1000);
  const Observation gst = decoded("$GNGST,231408.00,32,0.19,0.12,97,0.049,0.078,0.088*43");
  EXPECT_NEAR(gst.sigma_h_m, std::hypot(0.049, 0.078), 1e-12);
  EXPECT_DOUBLE_EQ(gst.sigma_v_m, 0.088);
}

TEST(Nmea, UnknownAndProprietarySentencesAreUnsupportedNotErrors) {
  Observation o;
  EXPECT_EQ(decode("$SNRSTAT,1,1,0,0*5D", o), DecodeStatus::unsupported);
  EXPECT_EQ(decode(with_checksum("$GYOACC,090624,000653.10,0.004960"), o),
            DecodeStatus::unsupported);
  EXPECT_EQ(decode("$PTNTA,20160203131536,2,T4,000000066,+108,3,0,3*18", o),
            DecodeStatus::unsupported);
  EXPECT_EQ(decode(with_checksum("$GPGSV,3,1,11,04,02,085,16"), o), DecodeStatus::unsupported);
}

TEST(Nmea, GarbledFieldsAreRejected) {
  Observation o;
  EXPECT_EQ(
      decode(with_checksum("$GPGGA,123519,48x7.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,"), o),
      DecodeStatus::invalid);
  EXPECT_EQ(
      decode(with_checksum("$GPGGA,123519,4807.038,Q,01131.000,E,1,08,0.9,545.4,M,46.9,M,,"), o),
      DecodeStatus::invalid);
  EXPECT_EQ(
      decode(with_checksum("$GPGGA,256019,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,"), o),
      DecodeStatus::invalid);
  EXPECT_EQ(
      decode(with_checksum("$GPGGA,123519,4867.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,"), o),
      DecodeStatus::invalid);  // 67 minutes
  EXPECT_EQ(
      decode(with_checksum("$GPRMC,235959.50,A,4807.038,N,01131.000,E,022.4,084.4,321399,,"), o),
      DecodeStatus::invalid);
}

TEST(Nmea, DaysFromCivilMatchesKnownDates) {
  EXPECT_EQ(days_from_civil(1970, 1, 1), 0);
  EXPECT_EQ(days_from_civil(1980, 1, 6), 3657);  // GPS epoch
  EXPECT_EQ(days_from_civil(2000, 3, 1), 11017);
  EXPECT_EQ(days_from_civil(2020, 3, 18) * 86400, 1584489600);
}

}  // namespace
}  // namespace relazy::hal::gnss
