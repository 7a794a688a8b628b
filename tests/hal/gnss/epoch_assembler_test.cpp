#include "hal/gnss/epoch_assembler.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "hal/gnss/gnss_decoder.hpp"
#include "hal/gnss/nmea.hpp"
#include "tests/hal/gnss/capture_util.hpp"
#include "tests/support/alloc_counter.hpp"
#include "tests/support/shared_data.hpp"

namespace relazy::hal::gnss {
namespace {

using msg::FixType;
using test::with_checksum;

// Feeds sentences one by one (each at t_mono = its index) and returns the fixes, noting after
// which sentence each fix came out.
struct Feed {
  std::vector<msg::GnssFix> fixes;
  std::vector<std::size_t> after;
};

Feed run(const std::vector<std::string>& sentences, GnssDecoder& dec, bool finish = true) {
  Feed r;
  for (std::size_t i = 0; i < sentences.size(); ++i) {
    const std::string s = sentences[i] + "\r\n";
    dec.feed(reinterpret_cast<const std::uint8_t*>(s.data()), s.size(), static_cast<msg::MonoNs>(i),
             [&](const msg::GnssFix& f) {
               r.fixes.push_back(f);
               r.after.push_back(i);
             });
  }
  if (finish)
    dec.finish(0, [&](const msg::GnssFix& f) {
      r.fixes.push_back(f);
      r.after.push_back(sentences.size());
    });
  return r;
}

std::string gga(const std::string& t, int quality, const std::string& lat = "4134.49795459") {
  return with_checksum("$GNGGA," + t + "," + lat + ",N,09345.03431408,W," +
                       std::to_string(quality) + ",10,0.9,278.161,M,-31.442,M,6.6,0133");
}
std::string rmc(const std::string& t, const std::string& date, char mode = 'A') {
  return with_checksum("$GNRMC," + t + ",A,4134.49795459,N,09345.03431408,W,0.148,124.888," + date +
                       ",11.5985,E," + mode);
}

TEST(EpochAssembler, MergesGgaAndRmcIntoOneDatedFixAndLearnsTheEpochEnder) {
  GnssDecoder dec;
  const Feed r = run({gga("132819.60", 4), rmc("132819.60", "180320"), gga("132819.70", 4),
                      rmc("132819.70", "180320"), gga("132819.80", 4), rmc("132819.80", "180320")},
                     dec, /*finish=*/false);
  ASSERT_EQ(r.fixes.size(), 3u);
  // Epochs 1 and 2 close when the next begins; both ended with RMC, so from epoch 3 on RMC (the
  // learned ender) closes its epoch at once.
  EXPECT_EQ(r.after[0], 2u);
  EXPECT_EQ(r.after[1], 4u);
  EXPECT_EQ(r.after[2], 5u);
  EXPECT_EQ(dec.assembler().learned_ender(), MessageId::nmea_rmc);
  const msg::GnssFix& f = r.fixes[0];
  EXPECT_TRUE(f.utc_valid);
  EXPECT_NEAR(f.t_utc, 1584538099.6, 1e-6);     // 2020-03-18T13:28:19.600Z
  EXPECT_EQ(f.fix, FixType::rtk_fixed);         // GGA quality 4 outranks RMC's mode letter A
  EXPECT_EQ(f.message, msg::GnssMessage::rmc);  // last position-bearing message of the epoch
  EXPECT_EQ(f.satellites, 10);
  EXPECT_DOUBLE_EQ(f.hdop, 0.9);
  EXPECT_DOUBLE_EQ(f.alt_msl_m, 278.161);
  EXPECT_EQ(f.t_mono, 1);  // the epoch's last sentence
}

// An NMEA 4.11 receiver: GNS and RMC end with the navigational status V ("not provided").
// Every epoch is a fix (before, the GNS 'V' cleared all of them).
TEST(EpochAssembler, Nmea411ReceiverWithNavStatusVGivesEveryFix) {
  GnssDecoder dec;
  std::vector<std::string> s;
  for (const char* t : {"132819.60", "132819.70", "132819.80"}) {
    s.push_back(gga(t, 1));
    s.push_back(with_checksum(std::string("$GNGNS,") + t +
                              ",4134.49795459,N,09345.03431408,W,AAAN,10,0.9,278.161,-31.442,,,V"));
    s.push_back(with_checksum(std::string("$GNRMC,") + t +
                              ",A,4134.49795459,N,09345.03431408,W,0.148,124.888,180320,,,A,V"));
  }
  const Feed r = run(s, dec);
  ASSERT_EQ(r.fixes.size(), 3u);
  for (const msg::GnssFix& f : r.fixes) {
    EXPECT_EQ(f.fix, FixType::single);
    EXPECT_NEAR(f.lat_deg, 41 + 34.49795459 / 60, 1e-12);
  }
  EXPECT_EQ(dec.assembler().counters().epochs_no_fix, 0u);
}

TEST(EpochAssembler, TimeOfDayOnlyUntilTheDateIsKnownThenRollsOverAtMidnight) {
  GnssDecoder dec;
  const Feed r = run({gga("235959.00", 1), gga("235959.50", 1), rmc("235959.50", "311299"),
                      gga("000000.00", 1), gga("000000.50", 1)},
                     dec);
  ASSERT_EQ(r.fixes.size(), 4u);
  EXPECT_FALSE(r.fixes[0].utc_valid);
  EXPECT_TRUE(r.fixes[0].time_of_day_valid);
  EXPECT_DOUBLE_EQ(r.fixes[0].t_utc, 86399.0);
  EXPECT_TRUE(r.fixes[1].utc_valid);
  EXPECT_NEAR(r.fixes[1].t_utc, 946684799.5, 1e-6);  // 1999-12-31T23:59:59.5Z
  EXPECT_NEAR(r.fixes[2].t_utc, 946684800.0, 1e-6);  // 2000-01-01T00:00:00Z
  EXPECT_NEAR(r.fixes[3].t_utc, 946684800.5, 1e-6);
}

TEST(EpochAssembler, NoFixClearsThePositionInsteadOfMakingOneUp) {
  GnssDecoder dec;
  const Feed r =
      run({gga("120000.00", 0),
           with_checksum("$GPRMC,120001.00,V,4134.49795459,N,09345.03431408,W,,,180320,,,N"),
           gga("120002.00", 1)},
          dec);
  ASSERT_EQ(r.fixes.size(), 3u);
  EXPECT_EQ(r.fixes[0].fix, FixType::none);
  EXPECT_TRUE(std::isnan(r.fixes[0].lat_deg));
  EXPECT_EQ(r.fixes[1].fix, FixType::none);
  EXPECT_TRUE(std::isnan(r.fixes[1].lat_deg));
  EXPECT_EQ(r.fixes[2].fix, FixType::single);
  EXPECT_TRUE(r.fixes[2].utc_valid);  // date from the invalid RMC is still a date
  EXPECT_EQ(dec.assembler_counters().epochs_no_fix, 2u);
}

TEST(EpochAssembler, CorruptedSentenceInsideAValidStreamLeavesTheOtherFixesIntact) {
  std::vector<std::string> s;
  for (int i = 0; i < 10; ++i) {
    const std::string t = "1328" + std::to_string(10 + i) + ".00";
    s.push_back(gga(t, 2));
    s.push_back(rmc(t, "180320", 'D'));
  }
  GnssDecoder clean;
  const Feed a = run(s, clean);
  s[8][25] ^= 0x01;  // the GGA of epoch 4: a flipped bit, checksum fails
  // The GGA of epoch 5: checksum right, a latitude that does not parse.
  s[10] =
      with_checksum("$GNGGA,132815.00,41x4.49795459,N,09345.03431408,W,2,10,0.9,278.161,M,,M,,");
  GnssDecoder dirty;
  const Feed b = run(s, dirty);
  ASSERT_EQ(a.fixes.size(), 10u);
  ASSERT_EQ(b.fixes.size(), 10u);  // epochs 4 and 5 still have their RMC
  for (std::size_t i = 0; i < 10; ++i) {
    EXPECT_DOUBLE_EQ(a.fixes[i].t_utc, b.fixes[i].t_utc);
    EXPECT_DOUBLE_EQ(a.fixes[i].lat_deg, b.fixes[i].lat_deg);
    EXPECT_EQ(b.fixes[i].fix, FixType::dgps);
  }
  for (int i : {4, 5}) {
    EXPECT_EQ(b.fixes[i].message, msg::GnssMessage::rmc);
    EXPECT_TRUE(std::isnan(b.fixes[i].alt_msl_m));  // only GGA carries the altitude
  }
  EXPECT_EQ(a.fixes[4].message, msg::GnssMessage::rmc);
  EXPECT_DOUBLE_EQ(a.fixes[4].alt_msl_m, 278.161);
  EXPECT_EQ(dirty.framer_counters().checksum_failures[0], 1u);
  EXPECT_EQ(dirty.counters().rejected[0], 1u);
}

TEST(EpochAssembler, LateMessagesOfAnEmittedEpochAreCountedNotReEmitted) {
  GnssDecoder dec;
  // Epochs 0 and 1: GGA, RMC -> ender RMC. Epoch 2 repeats its GGA after the RMC (late).
  const Feed r = run({gga("100000.00", 1), rmc("100000.00", "010125"), gga("100001.00", 1),
                      rmc("100001.00", "010125"), gga("100002.00", 1), rmc("100002.00", "010125"),
                      gga("100002.00", 1), gga("100003.00", 1)},
                     dec);
  EXPECT_EQ(r.fixes.size(), 4u);
  EXPECT_EQ(r.after[2], 5u);
  EXPECT_EQ(dec.assembler_counters().late, 1u);
  EXPECT_EQ(dec.assembler().learned_ender(), MessageId::unknown);
}

TEST(EpochAssembler, AssemblesWholeCapturesWithoutAllocating) {
  RELAZY_REQUIRE_DATA("gnss/gpsd/ublox-zed-f9r.log");
  const auto in = test::read_file(relazy::test::shared_data_path("gnss/gpsd/ublox-zed-f9r.log"));
  static GnssDecoder dec(/*capture_comments=*/true);
  std::size_t fixes = 0;
  relazy::test::AllocCounter allocs;
  for (std::size_t i = 0; i < in.size(); i += 256)
    dec.feed(in.data() + i, std::min<std::size_t>(256, in.size() - i), 0,
             [&](const msg::GnssFix&) { ++fixes; });
  dec.finish(0, [&](const msg::GnssFix&) { ++fixes; });
  EXPECT_EQ(allocs.count(), 0u);
  EXPECT_EQ(fixes, 30u);
}

}  // namespace
}  // namespace relazy::hal::gnss
