// The key proof of hal/gnss: every capture of gpsd's regression suite decodes to the same fixes
// gpsd itself reports. For each TPV in X.log.chk with time, lat and lon there must be a decoded
// fix with the same UTC time (+-1 ms), lat/lon within 1e-8 deg and the equivalent fix status.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "tests/hal/gnss/capture_util.hpp"
#include "tests/support/shared_data.hpp"

namespace relazy::hal::gnss {
namespace {

namespace fs = std::filesystem;
using msg::FixType;

struct Tpv {
  double t = 0;
  double lat = 0, lon = 0;
  int status = 1;  // absent = 1 (normal)
  int mode = 0;
  std::string time;
};

// gpsd's TPV status for one of our fix types ("equivalent status").
int gpsd_status(FixType f) {
  switch (f) {
    case FixType::dgps:
      return 2;
    case FixType::rtk_fixed:
      return 3;
    case FixType::rtk_float:
      return 4;
    case FixType::dead_reckoning:
      return 6;
    case FixType::simulated:
      return 8;
    default:
      return 1;  // single, ppp, manual: gpsd's plain GPS status
  }
}

std::vector<Tpv> read_tpvs(const std::string& chk) {
  std::vector<Tpv> out;
  std::ifstream in(chk);
  std::string line;
  while (std::getline(in, line)) {
    if (line.find("\"class\":\"TPV\"") == std::string::npos) continue;
    const auto time = test::json_field(line, "time");
    const auto lat = test::json_field(line, "lat");
    const auto lon = test::json_field(line, "lon");
    if (!time || !lat || !lon) continue;
    Tpv t;
    t.time = *time;
    t.t = test::iso_to_unix(*time);
    t.lat = std::atof(lat->c_str());
    t.lon = std::atof(lon->c_str());
    if (const auto s = test::json_field(line, "status")) t.status = std::atoi(s->c_str());
    if (const auto m = test::json_field(line, "mode")) t.mode = std::atoi(m->c_str());
    if (t.status == 0) t.status = 1;
    out.push_back(t);
  }
  return out;
}

struct FileResult {
  std::string name;
  std::size_t tpvs = 0, matched = 0, fixes = 0;
  std::uint64_t checksum_failures = 0, skipped = 0;
  std::string first_failure;
};

FileResult check_capture(const fs::path& log, std::size_t chunk) {
  FileResult r;
  r.name = log.filename().string();
  GnssDecoder dec(/*capture_comments=*/true);
  const auto fixes = test::decode_all(test::read_file(log.string()), chunk, dec);
  r.fixes = fixes.size();
  for (auto c : dec.framer_counters().checksum_failures) r.checksum_failures += c;
  r.skipped = dec.framer_counters().bytes_skipped;
  const auto tpvs = read_tpvs(log.string() + ".chk");
  r.tpvs = tpvs.size();
  for (const Tpv& t : tpvs) {
    const msg::GnssFix* match = nullptr;
    for (const auto& f : fixes)
      if (f.utc_valid && std::abs(f.t_utc - t.t) <= 1e-3) {
        match = &f;
        break;
      }
    std::ostringstream why;
    if (!match) {
      why << t.time << ": no fix at that time";
    } else if (!(std::abs(match->lat_deg - t.lat) <= 1e-8 &&
                 std::abs(match->lon_deg - t.lon) <= 1e-8)) {
      why.precision(12);
      why << t.time << ": lat/lon " << match->lat_deg << "," << match->lon_deg << " vs gpsd "
          << t.lat << "," << t.lon;
    } else if (gpsd_status(match->fix) != t.status) {
      why << t.time << ": fix " << msg::to_string(match->fix) << " vs gpsd status " << t.status;
    } else {
      ++r.matched;
      continue;
    }
    if (r.first_failure.empty()) r.first_failure = why.str();
  }
  return r;
}

std::vector<fs::path> captures() {
  std::vector<fs::path> logs;
  for (const auto& e : fs::directory_iterator(relazy::test::shared_data_path("gnss/gpsd")))
    if (e.path().extension() == ".log" && fs::exists(e.path().string() + ".chk"))
      logs.push_back(e.path());
  std::sort(logs.begin(), logs.end());
  return logs;
}

TEST(GpsdCaptures, EveryTpvIsMatchedByADecodedFix) {
  RELAZY_REQUIRE_DATA("gnss/gpsd");
  const auto logs = captures();
  ASSERT_GE(logs.size(), 8u);
  std::ostringstream md;
  md << "| capture | gpsd TPVs with time+lat+lon | matched | fixes decoded | checksum failures | "
        "bytes skipped |\n|---|---|---|---|---|---|\n";
  std::size_t total = 0, matched = 0;
  for (const auto& log : logs) {
    const FileResult r = check_capture(log, 4096);
    EXPECT_GT(r.tpvs, 0u) << r.name;
    EXPECT_EQ(r.matched, r.tpvs) << r.name << ": first mismatch " << r.first_failure;
    md << "| " << r.name << " | " << r.tpvs << " | " << r.matched << " | " << r.fixes << " | "
       << r.checksum_failures << " | " << r.skipped << " |\n";
    total += r.tpvs;
    matched += r.matched;
  }
  md << "| **all** | " << total << " | " << matched << " | | | |\n";
  std::printf("%s", md.str().c_str());
  if (const char* out = std::getenv("RELAZY_GNSS_RESULTS"); out && *out) {
    std::ofstream f(out);
    f << "# GNSS decoder against gpsd's regression captures\n\n"
         "Every gpsd TPV (in `X.log.chk`) that has `time`, `lat` and `lon` must be matched by a "
         "fix decoded by hal/gnss from the raw capture `X.log`: same UTC time within 1 ms, "
         "lat/lon within 1e-8 deg, equivalent status (gpsd 2 = dgps, 3 = rtk_fixed, "
         "4 = rtk_float, 1/absent = single).\n\n"
      << md.str()
      << "\ngpsd reports a TPV per message cycle, so receivers that send UBX and NMEA for one "
         "epoch (ZED-F9R, F9T) or several cycles per epoch (Unicore) have more TPVs than epochs; "
         "hal/gnss emits one fix per receiver epoch. A few more fixes than TPVs: gpsd did not "
         "report the capture's first epoch(s). Bytes skipped: the sentence fragments around the "
         "collision injected into isync.log, and a stray line feed after the last UBX frame.\n"
      << "\nRegenerate (from the repository root): `cmake --build build --target test_hal_gnss && "
         "RELAZY_GNSS_RESULTS=tools/gnss-results.md build/test_hal_gnss "
         "--gtest_filter=GpsdCaptures.EveryTpvIsMatchedByADecodedFix` (set RELAZY_DATA_DIR if the "
         "data is not in ../shared/data).\n";
  }
}
// Same captures fed one byte at a time and in odd chunks: framing must not depend on how the
// serial driver splits the stream.
TEST(GpsdCaptures, ResultsDoNotDependOnReadSize) {
  RELAZY_REQUIRE_DATA("gnss/gpsd");
  for (const auto& log : captures()) {
    const FileResult whole = check_capture(log, 1 << 20);
    for (std::size_t chunk : {1u, 7u, 113u}) {
      const FileResult r = check_capture(log, chunk);
      EXPECT_EQ(r.fixes, whole.fixes) << log.filename() << " chunk " << chunk;
      EXPECT_EQ(r.matched, whole.matched) << log.filename() << " chunk " << chunk;
      EXPECT_EQ(r.skipped, whole.skipped) << log.filename() << " chunk " << chunk;
    }
  }
}

}  // namespace
}  // namespace relazy::hal::gnss
