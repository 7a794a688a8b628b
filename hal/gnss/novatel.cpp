#include "hal/gnss/novatel.hpp"

#include <GeographicLib/UTMUPS.hpp>

#include <charconv>
#include <cmath>
#include <cstring>
#include <string_view>

#include "hal/gnss/position_check.hpp"

namespace relazy::hal::gnss {
namespace {

using std::string_view;

constexpr std::uint16_t kBestPos = 42;
constexpr std::uint16_t kBestUtm = 726;
constexpr std::int64_t kMsPerDay = 86'400'000;

template <class T>
T get(const std::uint8_t* p, std::size_t at) {
  T v;
  std::memcpy(&v, p + at, sizeof v);
  return v;
}

struct Named {
  const char* name;
  std::uint32_t value;
};

constexpr Named kPosTypes[] = {
    {"NONE", 0},
    {"FIXEDPOS", 1},
    {"FIXEDHEIGHT", 2},
    {"DOPPLER_VELOCITY", 8},
    {"SINGLE", 16},
    {"PSRDIFF", 17},
    {"WAAS", 18},
    {"PROPAGATED", 19},
    {"L1_FLOAT", 32},
    {"IONOFREE_FLOAT", 33},
    {"NARROW_FLOAT", 34},
    {"L1_INT", 48},
    {"WIDE_INT", 49},
    {"NARROW_INT", 50},
    {"RTK_DIRECT_INS", 51},
    {"INS_SBAS", 52},
    {"INS_PSRSP", 53},
    {"INS_PSRDIFF", 54},
    {"INS_RTKFLOAT", 55},
    {"INS_RTKFIXED", 56},
    {"PPP_CONVERGING", 68},
    {"PPP", 69},
    {"OPERATIONAL", 70},
    {"WARNING", 71},
    {"OUT_OF_BOUNDS", 72},
    {"INS_PPP_CONVERGING", 73},
    {"INS_PPP", 74},
    {"PPP_BASIC_CONVERGING", 77},
    {"PPP_BASIC", 78},
    {"INS_PPP_BASIC_CONVERGING", 79},
    {"INS_PPP_BASIC", 80},
};

constexpr Named kTimeStatus[] = {
    {"UNKNOWN", 20},        {"APPROXIMATE", 60},     {"COARSEADJUSTING", 80},
    {"COARSE", 100},        {"COARSESTEERING", 120}, {"FREEWHEELING", 130},
    {"FINEADJUSTING", 140}, {"FINE", 160},           {"FINEBACKUPSTEERING", 170},
    {"FINESTEERING", 180},  {"SATTIME", 200},
};

template <std::size_t N>
bool lookup(const Named (&table)[N], string_view s, std::uint32_t& out) {
  for (const Named& n : table)
    if (s == n.name) {
      out = n.value;
      return true;
    }
  return false;
}

// Splits [b, e) at ',' into at most N fields; returns the count.
template <std::size_t N>
int split(const char* b, const char* e, string_view (&f)[N]) {
  int n = 0;
  const char* start = b;
  for (const char* p = b;; ++p) {
    if (p == e || *p == ',') {
      if (n < static_cast<int>(N)) f[n++] = string_view(start, static_cast<std::size_t>(p - start));
      if (p == e) break;
      start = p + 1;
    }
  }
  return n;
}

template <class T>
bool num(string_view s, T& out) {
  if (s.empty()) return false;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), out);
  return r.ec == std::errc() && r.ptr == s.data() + s.size();
}

DecodeStatus decode_binary_body(std::uint16_t id, const std::uint8_t* b, std::size_t len,
                                NovatelSolution& s) {
  if (id == kBestPos) {
    if (len < 72) return DecodeStatus::invalid;
    s.sol_status = get<std::uint32_t>(b, 0);
    s.pos_type = get<std::uint32_t>(b, 4);
    s.lat_deg = get<double>(b, 8);
    s.lon_deg = get<double>(b, 16);
    s.height_msl = get<double>(b, 24);
    s.undulation = get<float>(b, 32);
    s.sigma_1 = get<float>(b, 40);
    s.sigma_2 = get<float>(b, 44);
    s.sigma_h = get<float>(b, 48);
    s.svs_tracked = b[64];
    s.svs_used = b[65];
    return DecodeStatus::decoded;
  }
  if (len < 80) return DecodeStatus::invalid;
  s.sol_status = get<std::uint32_t>(b, 0);
  s.pos_type = get<std::uint32_t>(b, 4);
  s.utm_zone = static_cast<int>(get<std::uint32_t>(b, 8));
  s.utm_letter = static_cast<char>(get<std::uint32_t>(b, 12));
  s.northing = get<double>(b, 16);
  s.easting = get<double>(b, 24);
  s.height_msl = get<double>(b, 32);
  s.undulation = get<float>(b, 40);
  s.sigma_1 = get<float>(b, 48);
  s.sigma_2 = get<float>(b, 52);
  s.sigma_h = get<float>(b, 56);
  s.svs_tracked = b[72];
  s.svs_used = b[73];
  return DecodeStatus::decoded;
}

DecodeStatus decode_ascii_body(std::uint16_t id, string_view (&f)[32], int n, NovatelSolution& s) {
  std::uint32_t v = 0;
  s.sol_status = (n > 0 && f[0] == "SOL_COMPUTED") ? 0 : 1;
  if (n < 2 || !lookup(kPosTypes, f[1], v)) return DecodeStatus::invalid;
  s.pos_type = v;
  const int k = id == kBestPos ? 0 : 2;  // BESTUTM has zone number and letter before the position
  if (n < 16 + k) return DecodeStatus::invalid;
  if (id == kBestPos) {
    if (!num(f[2], s.lat_deg) || !num(f[3], s.lon_deg)) return DecodeStatus::invalid;
  } else {
    if (!num(f[2], s.utm_zone) || f[3].size() != 1 || !num(f[4], s.northing) ||
        !num(f[5], s.easting))
      return DecodeStatus::invalid;
    s.utm_letter = f[3][0];
  }
  if (!num(f[4 + k], s.height_msl) || !num(f[5 + k], s.undulation) || !num(f[7 + k], s.sigma_1) ||
      !num(f[8 + k], s.sigma_2) || !num(f[9 + k], s.sigma_h) || !num(f[13 + k], s.svs_tracked) ||
      !num(f[14 + k], s.svs_used))
    return DecodeStatus::invalid;
  return DecodeStatus::decoded;
}

}  // namespace

namespace {

// A solution that claims a position (SOL_COMPUTED, a position type with a fix) must hold one a
// receiver can report (position_check.hpp). BESTUTM's latitude and longitude follow from its
// zone, easting and northing, so those are held to the UTM domain GeographicLib inverts.
bool plausible(std::uint16_t id, const NovatelSolution& s) {
  if (s.sol_status != 0 || fix_from_novatel_position_type(s.pos_type) == msg::FixType::none)
    return true;  // no position claimed: none is used
  const double sigma_h = s.sigma_1 > 0.0f && s.sigma_2 > 0.0f
                             ? std::hypot(double(s.sigma_1), double(s.sigma_2))
                             : Observation::kNaN;
  if (id == kBestPos)
    return !implausible_position(s.lat_deg, s.lon_deg, s.height_msl, sigma_h, s.sigma_h);
  if (s.utm_zone < 1 || s.utm_zone > 60 || !(s.easting > 0 && s.easting < 1e6) ||
      !(s.northing >= 0 && s.northing < 1e7))
    return false;
  return !implausible_position(0.0, 0.0, s.height_msl, sigma_h, s.sigma_h);
}

}  // namespace

int gps_utc_leap_seconds(double gps_seconds) {
  // GPS seconds (since 1980-01-06) at which GPS - UTC became 1..18 s (IERS Bulletin C).
  static constexpr double kSteps[] = {46828800,   78364801,   109900802, 173059203, 252028804,
                                      315187205,  346723206,  393984007, 425520008, 457056009,
                                      504489610,  551750411,  599184012, 820108813, 914803214,
                                      1025136015, 1119744016, 1167264017};
  int leap = 0;
  for (double s : kSteps)
    if (gps_seconds >= s) ++leap;
  return leap;
}

msg::FixType fix_from_novatel_position_type(std::uint32_t t) {
  using msg::FixType;
  switch (t) {
    case 1:
    case 2:
      return FixType::manual;
    case 8:
    case 19:
      return FixType::dead_reckoning;
    case 16:
    case 53:
      return FixType::single;
    case 17:
    case 18:
    case 52:
    case 54:
      return FixType::dgps;
    case 32:
    case 33:
    case 34:
    case 55:
      return FixType::rtk_float;
    case 48:
    case 49:
    case 50:
    case 51:
    case 56:
      return FixType::rtk_fixed;
    case 68:
    case 69:
    case 73:
    case 74:
    case 77:
    case 78:
    case 79:
    case 80:
      return FixType::ppp;
    case 70:  // RTK ASSIST / alignment states: a solution, quality unspecified
    case 71:
    case 72:
      return FixType::single;
    default:
      return FixType::none;
  }
}

DecodeStatus decode_novatel(FrameType type, const std::uint8_t* frame, std::size_t size,
                            NovatelHeader& h, NovatelSolution& s) {
  h = NovatelHeader{};
  s = NovatelSolution{};
  if (type == FrameType::novatel_binary || type == FrameType::novatel_binary_short) {
    const bool shrt = type == FrameType::novatel_binary_short;
    if (size < 16) return DecodeStatus::invalid;
    const std::size_t hlen = shrt ? 12 : frame[3];
    if (hlen < (shrt ? 12u : 20u) || size < hlen + 4) return DecodeStatus::invalid;
    h.message_id = get<std::uint16_t>(frame, 4);
    h.time_status = shrt ? 180 : frame[13];  // the short header has no time status
    h.week = get<std::uint16_t>(frame, shrt ? 6 : 14);
    h.ms = get<std::uint32_t>(frame, shrt ? 8 : 16);
    if (h.message_id != kBestPos && h.message_id != kBestUtm) return DecodeStatus::unsupported;
    const DecodeStatus st = decode_binary_body(h.message_id, frame + hlen, size - hlen - 4, s);
    return st == DecodeStatus::decoded && !plausible(h.message_id, s) ? DecodeStatus::invalid : st;
  }
  if ((type != FrameType::novatel_ascii && type != FrameType::novatel_ascii_short) || size < 11 ||
      frame[size - 9] != '*')
    return DecodeStatus::invalid;
  const char* b = reinterpret_cast<const char*>(frame) + 1;
  const char* star = reinterpret_cast<const char*>(frame) + size - 9;
  const char* semi =
      static_cast<const char*>(std::memchr(b, ';', static_cast<std::size_t>(star - b)));
  if (!semi) return DecodeStatus::invalid;
  string_view hf[12];
  const int nh = split(b, semi, hf);
  if (nh < 1) return DecodeStatus::invalid;
  string_view name = hf[0];
  if (name == "BESTPOSA")
    h.message_id = kBestPos;
  else if (name == "BESTUTMA")
    h.message_id = kBestUtm;
  else
    return DecodeStatus::unsupported;
  double seconds = 0;
  if (type == FrameType::novatel_ascii) {
    std::uint32_t ts = 0;
    if (nh < 10 || !lookup(kTimeStatus, hf[4], ts) || !num(hf[5], h.week) || !num(hf[6], seconds))
      return DecodeStatus::invalid;
    h.time_status = static_cast<std::uint8_t>(ts);
  } else {
    if (nh < 3 || !num(hf[1], h.week) || !num(hf[2], seconds)) return DecodeStatus::invalid;
    h.time_status = 180;
  }
  h.ms = static_cast<std::uint32_t>(std::llround(seconds * 1000.0));
  string_view bf[32];
  const int nb = split(semi + 1, star, bf);
  const DecodeStatus st = decode_ascii_body(h.message_id, bf, nb, s);
  return st == DecodeStatus::decoded && !plausible(h.message_id, s) ? DecodeStatus::invalid : st;
}

void novatel_observation(const NovatelHeader& h, const NovatelSolution& s, Observation& o) {
  o = Observation{};
  o.source = msg::GnssSource::novatel;
  o.id = h.message_id == kBestPos ? MessageId::novatel_bestpos : MessageId::novatel_bestutm;
  if (h.time_status > 20 && h.week > 0) {  // not UNKNOWN
    o.has_tow = true;
    o.tow_ms = h.ms;
    if (h.time_status >= 100) {  // COARSE or better: the week is right, so is the date
      const double gps = h.week * 604800.0 + h.ms * 1e-3;
      const double utc_unix = gps + 315964800.0 - gps_utc_leap_seconds(gps);
      const double days = std::floor(utc_unix / 86400.0);
      o.has_tod = true;
      o.tod_s = utc_unix - days * 86400.0;
      o.tod_ms = std::llround(o.tod_s * 1000.0) % kMsPerDay;
      o.has_date = true;
      o.days = static_cast<std::int64_t>(days);
    }
  }
  o.fix_rank = FixRank::quality;
  o.fix = s.sol_status == 0 ? fix_from_novatel_position_type(s.pos_type) : msg::FixType::none;
  if (o.fix == msg::FixType::none) return;
  if (h.message_id == kBestPos) {
    o.lat_deg = s.lat_deg;
    o.lon_deg = s.lon_deg;
  } else {
    const bool north = s.utm_letter >= 'N';
    // GeographicLib throws on coordinates outside the UTM domain: reject them here instead.
    if (s.utm_zone < 1 || s.utm_zone > 60 || !(s.easting > 0 && s.easting < 1e6) ||
        !(s.northing >= 0 && s.northing < 1e7)) {
      o.fix = msg::FixType::none;
      return;
    }
    try {
      GeographicLib::UTMUPS::Reverse(s.utm_zone, north, s.easting, s.northing, o.lat_deg,
                                     o.lon_deg);
    } catch (const std::exception&) {  // zone out of range: a corrupt log, not a fix
      o.fix = msg::FixType::none;
      o.lat_deg = o.lon_deg = Observation::kNaN;
      return;
    }
  }
  o.alt_msl_m = s.height_msl;
  o.sigma_h_m = std::sqrt(double(s.sigma_1) * s.sigma_1 + double(s.sigma_2) * s.sigma_2);
  o.sigma_v_m = s.sigma_h;
  o.satellites = s.svs_used;
}

DecodeStatus decode_novatel(FrameType type, const std::uint8_t* frame, std::size_t size,
                            Observation& out) {
  NovatelHeader h;
  NovatelSolution s;
  const DecodeStatus st = decode_novatel(type, frame, size, h, s);
  if (st == DecodeStatus::decoded)
    novatel_observation(h, s, out);
  else {
    out = Observation{};
    out.source = msg::GnssSource::novatel;
  }
  return st;
}

}  // namespace relazy::hal::gnss
