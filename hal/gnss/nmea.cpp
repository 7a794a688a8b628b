#include "hal/gnss/nmea.hpp"

#include <charconv>
#include <cmath>

namespace relazy::hal::gnss {
namespace {

using msg::FixType;
using std::string_view;

bool parse_double(string_view s, double& out) {
  if (s.empty()) return false;
  const char* b = s.data();
  const char* e = s.data() + s.size();
  if (*b == '+') ++b;  // from_chars rejects a leading '+', some receivers send one
  const auto r = std::from_chars(b, e, out, std::chars_format::fixed);
  return r.ec == std::errc() && r.ptr == e && std::isfinite(out);
}

bool parse_int(string_view s, int& out) {
  if (s.empty()) return false;
  const char* b = s.data();
  const char* e = s.data() + s.size();
  if (*b == '+') ++b;
  const auto r = std::from_chars(b, e, out);
  return r.ec == std::errc() && r.ptr == e;
}

// Optional field: empty -> NaN (true); present but garbled -> false.
bool opt_double(string_view s, double& out) {
  out = Observation::kNaN;
  if (s.empty()) return true;
  return parse_double(s, out);
}

bool opt_int(string_view s, int& out) {
  out = -1;
  if (s.empty()) return true;
  return parse_int(s, out) && out >= 0;
}

bool two_digits(string_view s, std::size_t at, int& out) {
  if (s.size() < at + 2 || s[at] < '0' || s[at] > '9' || s[at + 1] < '0' || s[at + 1] > '9')
    return false;
  out = (s[at] - '0') * 10 + (s[at + 1] - '0');
  return true;
}

// "hhmmss" or "hhmmss.sss" -> seconds of the day. Empty -> false with ok = true.
bool parse_time(string_view s, double& tod, bool& ok) {
  ok = true;
  if (s.empty()) return false;
  int h = 0, m = 0;
  double sec = 0;
  ok = s.size() >= 6 && two_digits(s, 0, h) && two_digits(s, 2, m) &&
       parse_double(s.substr(4), sec) && h < 24 && m < 60 && sec >= 0 && sec < 61;
  if (!ok) return false;
  tod = h * 3600.0 + m * 60.0 + sec;
  return true;
}

void set_time(Observation& o, double tod) {
  o.has_tod = true;
  o.tod_s = tod;
  o.tod_ms = std::llround(tod * 1000.0);
}

// "ddmm.mmmm" + N/S or "dddmm.mmmm" + E/W -> degrees. Both empty -> NaN (ok).
bool parse_coord(string_view v, string_view hemi, bool is_lat, double& out) {
  out = Observation::kNaN;
  if (v.empty() && hemi.empty()) return true;
  double x = 0;
  if (!parse_double(v, x) || x < 0 || hemi.size() != 1) return false;
  const double deg = std::floor(x / 100.0);
  const double min = x - deg * 100.0;
  if (min >= 60.0) return false;
  double d = deg + min / 60.0;
  const char h = hemi[0];
  if (is_lat) {
    if (h == 'S')
      d = -d;
    else if (h != 'N')
      return false;
    if (d > 90.0 || d < -90.0) return false;
  } else {
    if (h == 'W')
      d = -d;
    else if (h != 'E')
      return false;
    if (d > 180.0 || d < -180.0) return false;
  }
  out = d;
  return true;
}

void set_fix(Observation& o, FixRank rank, FixType fix) {
  o.fix_rank = rank;
  o.fix = fix;
}

// NMEA 4.10/4.11 navigational status (the last field of GNS and RMC): S safe, C caution,
// U unsafe, V "the equipment does not provide a navigational status indication". Only U says
// something about the fix (its integrity check failed); V is the absence of a statement, not an
// invalid fix (gpsd ignores the field too). Unsafe clears the fix at the highest rank, so no
// other sentence of the epoch can bring it back.
void nav_status(Observation& o, string_view status) {
  if (status == "U") set_fix(o, FixRank::quality, FixType::none);
}

// RMC/GLL: status A/V plus an optional FAA mode letter (NMEA 2.3+).
void status_and_mode(Observation& o, string_view status, string_view mode) {
  if (status == "V") {
    set_fix(o, FixRank::quality, FixType::none);  // the receiver says the data is not valid
    return;
  }
  if (!mode.empty())
    set_fix(o, FixRank::mode_letter, fix_from_faa_mode(mode[0]));
  else if (status == "A")
    set_fix(o, FixRank::validity, FixType::single);
}

DecodeStatus decode_gga(const NmeaFields& f, Observation& o) {
  o.id = MessageId::nmea_gga;
  double tod = 0;
  bool ok = true;
  if (parse_time(f[1], tod, ok)) set_time(o, tod);
  int quality = -1;
  if (!ok || !parse_coord(f[2], f[3], true, o.lat_deg) ||
      !parse_coord(f[4], f[5], false, o.lon_deg) || !opt_int(f[6], quality) ||
      !opt_int(f[7], o.satellites) || !opt_double(f[8], o.hdop) || !opt_double(f[9], o.alt_msl_m))
    return DecodeStatus::invalid;
  if (quality >= 0) set_fix(o, FixRank::quality, fix_from_gga_quality(quality));
  return DecodeStatus::decoded;
}

DecodeStatus decode_rmc(const NmeaFields& f, Observation& o) {
  o.id = MessageId::nmea_rmc;
  double tod = 0;
  bool ok = true;
  if (parse_time(f[1], tod, ok)) set_time(o, tod);
  if (!ok || !parse_coord(f[3], f[4], true, o.lat_deg) ||
      !parse_coord(f[5], f[6], false, o.lon_deg))
    return DecodeStatus::invalid;
  const string_view date = f[9];
  if (!date.empty()) {
    int d = 0, m = 0, y = 0;
    if (date.size() != 6 || !two_digits(date, 0, d) || !two_digits(date, 2, m) ||
        !two_digits(date, 4, y) || d < 1 || d > 31 || m < 1 || m > 12)
      return DecodeStatus::invalid;
    if (o.has_tod) {
      o.has_date = true;
      o.days = days_from_civil(y < 80 ? 2000 + y : 1900 + y, static_cast<unsigned>(m),
                               static_cast<unsigned>(d));
    }
  }
  status_and_mode(o, f[2], f[12]);
  nav_status(o, f[13]);
  return DecodeStatus::decoded;
}

DecodeStatus decode_gll(const NmeaFields& f, Observation& o) {
  o.id = MessageId::nmea_gll;
  double tod = 0;
  bool ok = true;
  if (parse_time(f[5], tod, ok)) set_time(o, tod);
  if (!ok || !parse_coord(f[1], f[2], true, o.lat_deg) ||
      !parse_coord(f[3], f[4], false, o.lon_deg))
    return DecodeStatus::invalid;
  status_and_mode(o, f[6], f[7]);
  return DecodeStatus::decoded;
}

DecodeStatus decode_gns(const NmeaFields& f, Observation& o) {
  o.id = MessageId::nmea_gns;
  double tod = 0;
  bool ok = true;
  if (parse_time(f[1], tod, ok)) set_time(o, tod);
  if (!ok || !parse_coord(f[2], f[3], true, o.lat_deg) ||
      !parse_coord(f[4], f[5], false, o.lon_deg) || !opt_int(f[7], o.satellites) ||
      !opt_double(f[8], o.hdop) || !opt_double(f[9], o.alt_msl_m))
    return DecodeStatus::invalid;
  const string_view mode = f[6];  // one letter per constellation: GPS, GLONASS, Galileo, BDS, ...
  if (!mode.empty()) {
    FixType best = FixType::none;
    for (char c : mode)
      if (fix_preference(fix_from_faa_mode(c)) > fix_preference(best)) best = fix_from_faa_mode(c);
    set_fix(o, FixRank::quality, best);
  }
  nav_status(o, f[13]);
  return DecodeStatus::decoded;
}

DecodeStatus decode_gst(const NmeaFields& f, Observation& o) {
  o.id = MessageId::nmea_gst;
  double tod = 0, s_lat = 0, s_lon = 0;
  bool ok = true;
  if (parse_time(f[1], tod, ok)) set_time(o, tod);
  if (!ok || !opt_double(f[6], s_lat) || !opt_double(f[7], s_lon) || !opt_double(f[8], o.sigma_v_m))
    return DecodeStatus::invalid;
  o.sigma_h_m = std::sqrt(s_lat * s_lat + s_lon * s_lon);  // NaN when either is absent
  return DecodeStatus::decoded;
}

DecodeStatus decode_gsa(const NmeaFields& f, Observation& o) {
  o.id = MessageId::nmea_gsa;
  int dim = -1;
  double pdop = 0, vdop = 0;
  if (!opt_int(f[2], dim) || !opt_double(f[15], pdop) || !opt_double(f[16], o.hdop) ||
      !opt_double(f[17], vdop))
    return DecodeStatus::invalid;
  if (dim == 1)
    set_fix(o, FixRank::validity, FixType::none);
  else if (dim == 2 || dim == 3)
    set_fix(o, FixRank::validity, FixType::single);
  return DecodeStatus::decoded;
}

DecodeStatus decode_vtg(const NmeaFields& f, Observation& o) {
  o.id = MessageId::nmea_vtg;
  // NMEA 2.3+: "course,T,course,M,speed,N,speed,K,mode"; older receivers omit the unit letters.
  const string_view mode = f.count >= 10 ? f[9] : string_view{};
  if (mode.size() == 1) set_fix(o, FixRank::mode_letter, fix_from_faa_mode(mode[0]));
  return DecodeStatus::decoded;
}

DecodeStatus decode_zda(const NmeaFields& f, Observation& o) {
  o.id = MessageId::nmea_zda;
  double tod = 0;
  bool ok = true;
  if (parse_time(f[1], tod, ok)) set_time(o, tod);
  if (!ok) return DecodeStatus::invalid;
  if (f[2].empty() && f[3].empty() && f[4].empty()) return DecodeStatus::decoded;
  int d = 0, m = 0, y = 0;
  if (!parse_int(f[2], d) || !parse_int(f[3], m) || !parse_int(f[4], y) || d < 1 || d > 31 ||
      m < 1 || m > 12 || y < 1980 || y > 2200)
    return DecodeStatus::invalid;
  if (o.has_tod) {
    o.has_date = true;
    o.days = days_from_civil(y, static_cast<unsigned>(m), static_cast<unsigned>(d));
  }
  return DecodeStatus::decoded;
}

bool is_upper_alnum(char c) {
  return (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9');
}

}  // namespace

std::int64_t days_from_civil(int y, unsigned m, unsigned d) {
  // Howard Hinnant's days_from_civil: proleptic Gregorian date -> days since 1970-01-01.
  y -= m <= 2;
  const int era = (y >= 0 ? y : y - 399) / 400;
  const auto yoe = static_cast<unsigned>(y - era * 400);
  const unsigned doy = (153 * (m + (m > 2 ? -3 : 9)) + 2) / 5 + d - 1;
  const unsigned doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
  return static_cast<std::int64_t>(era) * 146097 + static_cast<std::int64_t>(doe) - 719468;
}

FixType fix_from_faa_mode(char mode) {
  switch (mode) {
    case 'A':
      return FixType::single;
    case 'D':
      return FixType::dgps;
    case 'E':
      return FixType::dead_reckoning;
    case 'F':
      return FixType::rtk_float;
    case 'M':
      return FixType::manual;
    case 'P':
      return FixType::ppp;
    case 'R':
      return FixType::rtk_fixed;
    case 'S':
      return FixType::simulated;
    default:
      return FixType::none;  // 'N' and anything unknown
  }
}

FixType fix_from_gga_quality(int quality) {
  switch (quality) {
    case 1:
      return FixType::single;
    case 2:
      return FixType::dgps;
    case 3:
      return FixType::single;  // PPS (precise code) fix
    case 4:
      return FixType::rtk_fixed;
    case 5:
      return FixType::rtk_float;
    case 6:
      return FixType::dead_reckoning;
    case 7:
      return FixType::manual;
    case 8:
      return FixType::simulated;
    case 9:
      return FixType::dgps;  // SBAS (WAAS), used by some receivers
    default:
      return FixType::none;
  }
}

int fix_preference(FixType t) {
  switch (t) {
    case FixType::rtk_fixed:
      return 8;
    case FixType::rtk_float:
      return 7;
    case FixType::ppp:
      return 6;
    case FixType::dgps:
      return 5;
    case FixType::single:
      return 4;
    case FixType::dead_reckoning:
      return 3;
    case FixType::manual:
      return 2;
    case FixType::simulated:
      return 1;
    case FixType::none:
      return 0;
  }
  return 0;
}

bool split_nmea(const std::uint8_t* data, std::size_t size, NmeaFields& out) {
  out.count = 0;
  out.truncated = false;
  if (size < 4 || (data[0] != '$' && data[0] != '!') || data[size - 3] != '*') return false;
  const char* p = reinterpret_cast<const char*>(data) + 1;
  const char* end = reinterpret_cast<const char*>(data) + size - 3;
  const char* start = p;
  for (;; ++p) {
    if (p == end || *p == ',') {
      if (out.count < NmeaFields::kMaxFields)
        out.field[static_cast<std::size_t>(out.count++)] =
            string_view(start, static_cast<std::size_t>(p - start));
      else
        out.truncated = true;
      if (p == end) break;
      start = p + 1;
    }
  }
  return true;
}

DecodeStatus decode_nmea(const std::uint8_t* data, std::size_t size, Observation& out) {
  out = Observation{};
  out.source = msg::GnssSource::nmea;
  NmeaFields f;
  if (!split_nmea(data, size, f)) return DecodeStatus::invalid;
  const string_view addr = f[0];
  // Standard sentences: a two-letter talker and a three-letter formatter.
  if (addr.size() != 5 || addr[0] == 'P' || !is_upper_alnum(addr[0]) || !is_upper_alnum(addr[1]))
    return DecodeStatus::unsupported;
  const string_view type = addr.substr(2);
  if (type == "GGA") return decode_gga(f, out);
  if (type == "RMC") return decode_rmc(f, out);
  if (type == "GNS") return decode_gns(f, out);
  if (type == "GLL") return decode_gll(f, out);
  if (type == "GST") return decode_gst(f, out);
  if (type == "GSA") return decode_gsa(f, out);
  if (type == "VTG") return decode_vtg(f, out);
  if (type == "ZDA") return decode_zda(f, out);
  return DecodeStatus::unsupported;
}

}  // namespace relazy::hal::gnss
