#include "hal/gnss/ubx.hpp"

#include <cmath>
#include <cstring>

#include "hal/gnss/position_check.hpp"

namespace relazy::hal::gnss {
namespace {

constexpr std::int64_t kMsPerDay = 86'400'000;

template <class T>
T get(const std::uint8_t* p, std::size_t at) {
  T v;
  std::memcpy(&v, p + at, sizeof v);  // little-endian host (x86-64, AArch64)
  return v;
}

void set_tow(Observation& o, std::uint32_t itow) {
  o.has_tow = true;
  o.tow_ms = itow;
}

DecodeStatus decode_nav_pvt(const std::uint8_t* p, std::size_t len, Observation& o) {
  if (len < 84) return DecodeStatus::invalid;
  o.id = MessageId::ubx_nav_pvt;
  set_tow(o, get<std::uint32_t>(p, 0));
  const auto year = get<std::uint16_t>(p, 4);
  const unsigned month = p[6], day = p[7], hour = p[8], min = p[9], sec = p[10];
  const std::uint8_t valid = p[11];
  const auto nano = get<std::int32_t>(p, 16);
  const bool valid_date = valid & 0x01, valid_time = valid & 0x02;
  if (valid_time && hour < 24 && min < 60 && sec < 61) {
    double tod = hour * 3600.0 + min * 60.0 + sec + nano * 1e-9;
    std::int64_t days = valid_date ? days_from_civil(year, month, day) : 0;
    if (tod < 0) {
      tod += 86400.0;
      --days;
    } else if (tod >= 86400.0 && sec < 60) {
      tod -= 86400.0;
      ++days;
    }
    o.has_tod = true;
    o.tod_s = tod;
    o.tod_ms = std::llround(tod * 1000.0) % kMsPerDay;
    if (valid_date && month >= 1 && month <= 12 && day >= 1 && day <= 31) {
      o.has_date = true;
      o.days = days;
    }
  }
  const std::uint8_t fix_type = p[20], flags = p[21];
  const bool fix_ok = flags & 0x01, diff = flags & 0x02;
  const unsigned carr = (flags >> 6) & 0x03;
  msg::FixType fix = msg::FixType::none;
  if (fix_ok) {
    switch (fix_type) {
      case 1:
        fix = msg::FixType::dead_reckoning;
        break;
      case 2:
      case 3:
      case 4:  // GNSS + dead reckoning
        fix = carr == 2   ? msg::FixType::rtk_fixed
              : carr == 1 ? msg::FixType::rtk_float
              : diff      ? msg::FixType::dgps
                          : msg::FixType::single;
        break;
      default:
        break;  // 0 no fix, 5 time only
    }
  }
  o.fix_rank = FixRank::quality;
  o.fix = fix;
  o.satellites = p[23];
  const bool invalid_llh = len >= 92 && (p[78] & 0x01);
  if (!invalid_llh && fix != msg::FixType::none) {
    o.lon_deg = get<std::int32_t>(p, 24) * 1e-7;
    o.lat_deg = get<std::int32_t>(p, 28) * 1e-7;
    o.alt_msl_m = get<std::int32_t>(p, 36) * 1e-3;
    o.sigma_h_m = get<std::uint32_t>(p, 40) * 1e-3;
    o.sigma_v_m = get<std::uint32_t>(p, 44) * 1e-3;
    if (implausible_position(o.lat_deg, o.lon_deg, o.alt_msl_m, o.sigma_h_m, o.sigma_v_m))
      return DecodeStatus::invalid;
  }
  return DecodeStatus::decoded;
}

DecodeStatus decode_nav_hpposllh(const std::uint8_t* p, std::size_t len, Observation& o) {
  if (len < 36) return DecodeStatus::invalid;
  o.id = MessageId::ubx_nav_hpposllh;
  set_tow(o, get<std::uint32_t>(p, 4));
  if (p[3] & 0x01) return DecodeStatus::decoded;  // invalidLlh
  o.lon_deg = get<std::int32_t>(p, 8) * 1e-7 + static_cast<std::int8_t>(p[24]) * 1e-9;
  o.lat_deg = get<std::int32_t>(p, 12) * 1e-7 + static_cast<std::int8_t>(p[25]) * 1e-9;
  o.alt_msl_m = get<std::int32_t>(p, 20) * 1e-3 + static_cast<std::int8_t>(p[27]) * 1e-4;
  o.sigma_h_m = get<std::uint32_t>(p, 28) * 1e-4;
  o.sigma_v_m = get<std::uint32_t>(p, 32) * 1e-4;
  if (implausible_position(o.lat_deg, o.lon_deg, o.alt_msl_m, o.sigma_h_m, o.sigma_v_m))
    return DecodeStatus::invalid;
  return DecodeStatus::decoded;
}

}  // namespace

DecodeStatus decode_ubx(const std::uint8_t* frame, std::size_t size, Observation& out) {
  out = Observation{};
  out.source = msg::GnssSource::ubx;
  if (size < 8 || frame[0] != 0xB5 || frame[1] != 0x62) return DecodeStatus::invalid;
  const std::uint8_t cls = frame[2], id = frame[3];
  const std::size_t len = get<std::uint16_t>(frame, 4);
  if (len + 8 != size) return DecodeStatus::invalid;
  const std::uint8_t* p = frame + 6;
  if (cls != 0x01) return DecodeStatus::unsupported;
  switch (id) {
    case 0x07:
      return decode_nav_pvt(p, len, out);
    case 0x14:
      return decode_nav_hpposllh(p, len, out);
    case 0x04:
      if (len < 18) return DecodeStatus::invalid;
      out.id = MessageId::ubx_nav_dop;
      set_tow(out, get<std::uint32_t>(p, 0));
      out.hdop = get<std::uint16_t>(p, 12) * 0.01;
      return DecodeStatus::decoded;
    case 0x61:
      if (len < 4) return DecodeStatus::invalid;
      out.id = MessageId::ubx_nav_eoe;
      set_tow(out, get<std::uint32_t>(p, 0));
      out.ends_epoch = true;
      return DecodeStatus::decoded;
    default:
      return DecodeStatus::unsupported;
  }
}

}  // namespace relazy::hal::gnss
