#pragma once
// Observation: what one decoded message (an NMEA sentence, a UBX or NovAtel log) says about its
// receiver epoch. The decoders (nmea.hpp, ubx.hpp, novatel.hpp) fill it; the epoch assembler
// (epoch_assembler.hpp) merges the observations of one epoch into a GnssFix.
//
// Absent values are NaN / -1 / false: an empty NMEA field is "no value", never 0.
#include <cstdint>
#include <limits>

#include "src/msg/gnss_fix.hpp"

namespace relazy::hal::gnss {

// How specific a message is about the fix type, so that e.g. RMC's A/V status never overrides
// GGA's RTK quality in the same epoch.
enum class FixRank : std::uint8_t {
  none = 0,     // message says nothing about the fix type
  validity,     // RMC/GLL status A/V, GSA 1/2/3: fix or no fix only
  mode_letter,  // FAA mode letter (RMC, GLL, VTG, GNS)
  quality,      // GGA quality, UBX fixType+flags, NovAtel position type
};

// Message identity, also used to learn which message ends a receiver's epoch.
enum class MessageId : std::uint8_t {
  unknown = 0,
  nmea_gga,
  nmea_rmc,
  nmea_gns,
  nmea_gll,
  nmea_gst,
  nmea_gsa,
  nmea_vtg,
  nmea_zda,
  ubx_nav_pvt,
  ubx_nav_hpposllh,
  ubx_nav_dop,
  ubx_nav_eoe,
  novatel_bestpos,
  novatel_bestutm,
  count_,
};
const char* to_string(MessageId m);

struct Observation {
  static constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

  MessageId id = MessageId::unknown;
  msg::GnssSource source = msg::GnssSource::nmea;

  // Epoch identity. tod_ms: UTC milliseconds of the day (rounded); tow_ms: GPS ms of week.
  bool has_tod = false;
  std::int64_t tod_ms = -1;
  double tod_s = kNaN;  // UTC seconds of the day, full resolution (may be < 0 or >= 86400
                        // after a negative/large UBX nano correction; see has_date)
  bool has_tow = false;
  std::int64_t tow_ms = -1;
  bool has_date = false;
  std::int64_t days = 0;    // UTC days since 1970-01-01 of tod_s
  bool ends_epoch = false;  // UBX NAV-EOE

  double lat_deg = kNaN;
  double lon_deg = kNaN;
  double alt_msl_m = kNaN;
  FixRank fix_rank = FixRank::none;
  msg::FixType fix = msg::FixType::none;
  int satellites = -1;
  double hdop = kNaN;
  double sigma_h_m = kNaN;
  double sigma_v_m = kNaN;

  bool has_position() const { return lat_deg == lat_deg && lon_deg == lon_deg; }
};

}  // namespace relazy::hal::gnss
