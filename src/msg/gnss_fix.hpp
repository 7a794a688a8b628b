#pragma once
// GnssFix: one receiver epoch, produced by hal/gnss's epoch assembler, consumed by the
// localization thread (teach: logged per vertex; repeat: the live GNSS window).
#include <cstdint>
#include <limits>

#include "src/msg/time.hpp"

namespace relazy::msg {

enum class FixType : std::uint8_t {
  none = 0,
  single,  // autonomous GNSS
  dgps,    // SBAS / code differential
  rtk_float,
  rtk_fixed,
  ppp,             // precise point positioning (converged or not)
  dead_reckoning,  // receiver-side DR/INS only
  manual,          // operator-entered position
  simulated,
};

const char* to_string(FixType t);

enum class GnssSource : std::uint8_t { nmea = 0, ubx, novatel };

const char* to_string(GnssSource s);

// The message that carried the fix's position (NMEA sentence, UBX or NovAtel log).
enum class GnssMessage : std::uint8_t {
  unknown = 0,
  gga,
  rmc,
  gns,
  gll,
  nav_pvt,
  nav_hpposllh,
  bestpos,
  bestutm,
};

const char* to_string(GnssMessage m);

struct GnssFix {
  static constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

  MonoNs t_mono = 0;  // CLOCK_MONOTONIC when the epoch's last byte was received
  // Receiver time: UTC seconds since the Unix epoch when the date is known (utc_valid), else
  // seconds of the UTC day (time_of_day_valid). NaN when the receiver gave no time.
  double t_utc = kNaN;
  bool utc_valid = false;
  bool time_of_day_valid = false;
  double lat_deg = kNaN;
  double lon_deg = kNaN;
  double alt_msl_m = kNaN;
  FixType fix = FixType::none;
  int satellites = -1;  // -1: not reported
  double hdop = kNaN;
  double sigma_h_m = kNaN;  // 1-sigma horizontal (GST, hAcc, BESTPOS lat/lon sigma)
  double sigma_v_m = kNaN;
  GnssSource source = GnssSource::nmea;
  GnssMessage message = GnssMessage::unknown;
};

inline const char* to_string(FixType t) {
  switch (t) {
    case FixType::none:
      return "none";
    case FixType::single:
      return "single";
    case FixType::dgps:
      return "dgps";
    case FixType::rtk_float:
      return "rtk_float";
    case FixType::rtk_fixed:
      return "rtk_fixed";
    case FixType::ppp:
      return "ppp";
    case FixType::dead_reckoning:
      return "dead_reckoning";
    case FixType::manual:
      return "manual";
    case FixType::simulated:
      return "simulated";
  }
  return "none";
}

inline const char* to_string(GnssSource s) {
  switch (s) {
    case GnssSource::nmea:
      return "nmea";
    case GnssSource::ubx:
      return "ubx";
    case GnssSource::novatel:
      return "novatel";
  }
  return "nmea";
}

inline const char* to_string(GnssMessage m) {
  switch (m) {
    case GnssMessage::unknown:
      return "unknown";
    case GnssMessage::gga:
      return "GGA";
    case GnssMessage::rmc:
      return "RMC";
    case GnssMessage::gns:
      return "GNS";
    case GnssMessage::gll:
      return "GLL";
    case GnssMessage::nav_pvt:
      return "NAV-PVT";
    case GnssMessage::nav_hpposllh:
      return "NAV-HPPOSLLH";
    case GnssMessage::bestpos:
      return "BESTPOS";
    case GnssMessage::bestutm:
      return "BESTUTM";
  }
  return "unknown";
}

}  // namespace relazy::msg
