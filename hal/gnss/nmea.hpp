#pragma once
// NMEA 0183 decoding: one checksum-valid sentence (from the framer) -> one Observation.
//
// Decoded: GGA, RMC, GNS, GLL, GST, GSA, VTG, ZDA from any talker (GP, GN, GL, GA, GB, BD, GQ,
// GI, ...), NMEA 2.3 / 4.10 / 4.11 field counts (trailing fields are optional), sentences longer
// than 82 characters. Empty fields are "no value" (NaN / -1), never 0. RMC two-digit years pivot
// at 1980 (80..99 -> 19xx, 00..79 -> 20xx). GGA quality 0-9 is kept apart (4 RTK fixed, 5 RTK
// float); FAA mode letters map to fix types (A single, D dgps, E dead reckoning, F RTK float,
// M manual, N none, P ppp, R RTK fixed, S simulated). The 4.10/4.11 navigational status of GNS
// and RMC: U (unsafe) clears the fix; S, C and V ("no status provided") leave it alone.
// Not decoded (reported as unsupported, not as errors): GSV, TXT, proprietary ($P...) and
// non-standard addresses ($SNRSTAT, $GYOACC).
#include <array>
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "hal/gnss/observation.hpp"

namespace relazy::hal::gnss {

struct NmeaFields {
  static constexpr int kMaxFields = 64;
  std::array<std::string_view, kMaxFields> field{};  // field[0] is the address, e.g. "GNGGA"
  int count = 0;
  bool truncated = false;  // more than kMaxFields fields: the rest were dropped

  std::string_view operator[](int i) const {
    return i < count ? field[static_cast<std::size_t>(i)] : std::string_view{};
  }
};

// Splits "$ADDR,f1,...,fn*hh" (checksum already checked) into fields. False if not "$...*hh".
bool split_nmea(const std::uint8_t* data, std::size_t size, NmeaFields& out);

enum class DecodeStatus : std::uint8_t { decoded, unsupported, invalid };

// Decodes one sentence. `invalid`: a known sentence whose fields do not parse (counted as a
// rejection by the caller; the observation must not be used).
DecodeStatus decode_nmea(const std::uint8_t* data, std::size_t size, Observation& out);

// Helpers shared with the other decoders and tests.
std::int64_t days_from_civil(int y, unsigned m, unsigned d);
msg::FixType fix_from_faa_mode(char mode);
msg::FixType fix_from_gga_quality(int quality);
// Better-of for per-constellation mode strings (GNS): RTK fixed > float > PPP > DGPS > single > DR.
int fix_preference(msg::FixType t);

}  // namespace relazy::hal::gnss
