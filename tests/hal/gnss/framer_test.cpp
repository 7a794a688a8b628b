#include "hal/gnss/framer.hpp"

#include <gtest/gtest.h>

#include <cstring>
#include <string>
#include <vector>

#include "hal/gnss/checksum.hpp"
#include "tests/hal/gnss/capture_util.hpp"
#include "tests/support/alloc_counter.hpp"
#include "tests/support/shared_data.hpp"

namespace relazy::hal::gnss {
namespace {

using Bytes = std::vector<std::uint8_t>;

Bytes bytes(const std::string& s) {
  return Bytes(s.begin(), s.end());
}
void append(Bytes& a, const Bytes& b) {
  a.insert(a.end(), b.begin(), b.end());
}
void append(Bytes& a, const std::string& b) {
  a.insert(a.end(), b.begin(), b.end());
}

struct Seen {
  FrameType type;
  std::string text;  // frame bytes
  std::uint64_t offset;
};

std::vector<Seen> frame_all(Framer& f, const Bytes& in, bool finish = true) {
  std::vector<Seen> out;
  Frame fr;
  std::size_t i = 0;
  while (i < in.size()) {
    i += f.push(in.data() + i, in.size() - i);
    while (f.next(fr))
      out.push_back(
          {fr.type, std::string(reinterpret_cast<const char*>(fr.data), fr.size), fr.offset});
  }
  if (finish) {
    f.finish();
    while (f.next(fr))
      out.push_back(
          {fr.type, std::string(reinterpret_cast<const char*>(fr.data), fr.size), fr.offset});
  }
  return out;
}

// NAV-EOE as sent by a ZED-F9P (ublox-zed-f9p-rtk.log): iTOW 0x0CAD4510, CK 74 3C.
const Bytes kNavEoe = {0xB5, 0x62, 0x01, 0x61, 0x04, 0x00, 0x10, 0x45, 0xAD, 0x0C, 0x74, 0x3C};
// The classic GGA example of the NMEA literature, checksum 47.
const std::string kGga = "$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47";

TEST(Checksums, MatchPublishedCheckValues) {
  const auto check = bytes("123456789");
  EXPECT_EQ(novatel_crc32(check.data(), check.size()), 0x2DFD2D88u);  // not zlib's 0xCBF43926
  EXPECT_EQ(rtcm_crc24q(check.data(), check.size()), 0xCDE703u);      // CRC-24/LTE-A check
  EXPECT_EQ(ubx_fletcher(kNavEoe.data() + 2, 8), 0x3C74u);
  const auto gga = bytes(kGga);
  EXPECT_EQ(nmea_xor(gga.data() + 1, gga.size() - 4), 0x47);
}

TEST(Framer, FindsEveryFrameTypeInAMixedStreamWithGarbage) {
  const std::string novatel_ascii =
      "#BESTUTMA,USB1,0,73.0,FINESTEERING,2237,270605.000,1a000000,a40a,17007;SOL_COMPUTED,"
      "WAAS,11,U,5670746.0187,707662.0088,1098.7489,-17.0000,WGS84,0.8816,0.6843,1.9549,"
      "\"131\",4.000,0.000,30,9,9,9,0,06,00,03*16afb629";
  Bytes in;
  append(in, "<OK [COM1]\r\n");  // a NovAtel prompt: 12 garbage bytes
  append(in, kGga + "\r\n");
  append(in, kNavEoe);
  append(in, Bytes{0x00, 0xFF, 0x13});  // noise: 3 bytes
  append(in, novatel_ascii + "\n");
  append(in, "$GNVTG,,T,,M,0.013,N,0.025,K,D*3D\r\n");
  Framer f;
  const auto seen = frame_all(f, in);
  ASSERT_EQ(seen.size(), 4u);
  EXPECT_EQ(seen[0].type, FrameType::nmea);
  EXPECT_EQ(seen[0].text, kGga);
  EXPECT_EQ(seen[0].offset, 12u);
  EXPECT_EQ(seen[1].type, FrameType::ubx);
  EXPECT_EQ(seen[1].text.size(), kNavEoe.size());
  EXPECT_EQ(seen[2].type, FrameType::novatel_ascii);
  EXPECT_EQ(seen[2].text, novatel_ascii);
  EXPECT_EQ(seen[3].type, FrameType::nmea);
  EXPECT_EQ(f.counters().bytes_skipped, 15u);
  EXPECT_EQ(f.counters().bytes_in, in.size());
}

TEST(Framer, CorruptedSentenceIsCountedAndLeavesItsNeighboursIntact) {
  std::string bad = kGga;
  bad[20] = '9';  // one flipped digit: checksum no longer matches
  Bytes in;
  append(in, kGga + "\r\n" + bad + "\r\n" + kGga + "\r\n");
  Framer f;
  const auto seen = frame_all(f, in);
  ASSERT_EQ(seen.size(), 2u);
  EXPECT_EQ(seen[0].text, kGga);
  EXPECT_EQ(seen[1].text, kGga);
  EXPECT_EQ(f.counters().checksum_failures[static_cast<int>(FrameType::nmea)], 1u);
  EXPECT_EQ(f.counters().bytes_skipped, bad.size() + 2);
}

TEST(Framer, SentenceInterruptedByAnotherIsRejectedAndTheInnerOneKept) {
  // As in gpsd's isync.log: a microcontroller injects a sentence into the middle of another.
  const std::string inner = "$PTNTA,20160203131539,2,T4,000000066,+107,3,0,3*18";
  Bytes in;
  append(in,
         "$GPGSV,4,1,15,02,11,115,36,0" + inner + "\r\n5,34,060,48,07,00,023,,13,56,090,49*71\r\n");
  Framer f;
  const auto seen = frame_all(f, in);
  ASSERT_EQ(seen.size(), 1u);
  EXPECT_EQ(seen[0].text, inner);
  EXPECT_EQ(f.counters().malformed, 1u);
}

TEST(Framer, FalseUbxSyncWithALongLengthDoesNotHideTheFramesBehindIt) {
  // B5 62 then a 4000-byte length: the framer holds the candidate until the length is reached,
  // rejects it on the checksum and rescans every byte it held.
  Bytes in = {0xB5, 0x62, 0x01, 0x07, 0xA0, 0x0F};
  for (int i = 0; i < 80; ++i) append(in, kGga + "\r\n");
  Framer f;
  const auto seen = frame_all(f, in, /*finish=*/false);
  EXPECT_EQ(seen.size(), 80u);
  EXPECT_EQ(f.counters().checksum_failures[static_cast<int>(FrameType::ubx)], 1u);
}

TEST(Framer, TruncatedCandidateAtEndOfStreamIsRescanned) {
  Bytes in = {0xAA, 0x44, 0x12, 0x1C, 0x2A, 0x00, 0x00, 0x00, 0x48, 0x00};  // BESTPOS header start
  append(in, kGga + "\r\n");
  Framer f;
  const auto seen = frame_all(f, in, /*finish=*/true);
  ASSERT_EQ(seen.size(), 1u);
  EXPECT_EQ(seen[0].text, kGga);
}

TEST(Framer, OversizeLineResynchronisesOnTheNextSentence) {
  Bytes in;
  append(in, "$GPTXT," + std::string(Framer::kMaxNmea + 100, 'x') + "\r\n");
  append(in, kGga + "\r\n");
  Framer f;
  const auto seen = frame_all(f, in);
  ASSERT_EQ(seen.size(), 1u);
  EXPECT_EQ(seen[0].text, kGga);
  EXPECT_EQ(f.counters().oversize, 1u);
}

TEST(Framer, AcceptsSentencesLongerThan82CharactersAndRejectsMissingChecksums) {
  const std::string long_gga =  // 93 characters, Trimble (gpsd nmea-rtk.log)
      "$GNGGA,132819.60,4134.49795459,N,09345.03431408,W,2,10,0.9,278.161,M,-31.442,M,6.6,0133*6A";
  ASSERT_GT(long_gga.size(), 82u);
  Bytes in;
  append(in, long_gga + "\r\n$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,\r\n");
  Framer f;
  const auto seen = frame_all(f, in);
  ASSERT_EQ(seen.size(), 1u);
  EXPECT_EQ(seen[0].text, long_gga);
  EXPECT_EQ(f.counters().malformed, 1u);
}

TEST(Framer, CaptureCommentsAreSkippedOnlyWhenAskedFor) {
  Bytes in;
  append(in, "# Name: Trimble NMEA with RTK-4 fix.\n#\n" + kGga + "\r\n");
  Framer with(/*capture_comments=*/true), without;
  const auto a = frame_all(with, in);
  const auto b = frame_all(without, in);
  ASSERT_EQ(a.size(), 1u);
  ASSERT_EQ(b.size(), 1u);
  EXPECT_EQ(with.counters().comment_lines, 2u);
  EXPECT_EQ(with.counters().bytes_skipped, 0u);
  EXPECT_EQ(without.counters().comment_lines, 0u);
  EXPECT_EQ(without.counters().bytes_skipped, 39u);
}

TEST(Framer, RecognisesEveryRtcm3FrameOfARealCapture) {
  RELAZY_REQUIRE_DATA("gnss/gpsd/ublox-f9p-rtcm.log");
  // 15 RTCM3 and 16 UBX frames, counted by walking the capture's length fields by hand.
  const auto in = test::read_file(relazy::test::shared_data_path("gnss/gpsd/ublox-f9p-rtcm.log"));
  Framer f(/*capture_comments=*/true);
  frame_all(f, Bytes(in.begin(), in.end()));
  EXPECT_EQ(f.counters().frames[static_cast<int>(FrameType::rtcm3)], 15u);
  EXPECT_EQ(f.counters().frames[static_cast<int>(FrameType::ubx)], 16u);
  for (auto c : f.counters().checksum_failures) EXPECT_EQ(c, 0u);
}

TEST(Framer, NeverAllocatesWhileFraming) {
  RELAZY_REQUIRE_DATA("gnss/gpsd/ublox-zed-f9r.log");
  const auto in = test::read_file(relazy::test::shared_data_path("gnss/gpsd/ublox-zed-f9r.log"));
  static Framer f(/*capture_comments=*/true);
  Frame fr;
  std::size_t frames = 0;
  relazy::test::AllocCounter allocs;
  for (std::size_t i = 0; i < in.size();) {
    i += f.push(in.data() + i, std::min<std::size_t>(in.size() - i, 500));
    while (f.next(fr)) ++frames;
  }
  EXPECT_EQ(allocs.count(), 0u);
  EXPECT_GT(frames, 1000u);
}

}  // namespace
}  // namespace relazy::hal::gnss
