#include "hal/gnss/epoch_assembler.hpp"

namespace relazy::hal::gnss {
namespace {

constexpr std::int64_t kMsPerDay = 86'400'000;

msg::GnssMessage message_of(MessageId id) {
  switch (id) {
    case MessageId::nmea_gga:
      return msg::GnssMessage::gga;
    case MessageId::nmea_rmc:
      return msg::GnssMessage::rmc;
    case MessageId::nmea_gns:
      return msg::GnssMessage::gns;
    case MessageId::nmea_gll:
      return msg::GnssMessage::gll;
    case MessageId::ubx_nav_pvt:
      return msg::GnssMessage::nav_pvt;
    case MessageId::ubx_nav_hpposllh:
      return msg::GnssMessage::nav_hpposllh;
    case MessageId::novatel_bestpos:
      return msg::GnssMessage::bestpos;
    case MessageId::novatel_bestutm:
      return msg::GnssMessage::bestutm;
    default:
      return msg::GnssMessage::unknown;
  }
}

bool has(double v) {
  return v == v;
}

}  // namespace

const char* to_string(MessageId m) {
  switch (m) {
    case MessageId::unknown:
      return "unknown";
    case MessageId::nmea_gga:
      return "GGA";
    case MessageId::nmea_rmc:
      return "RMC";
    case MessageId::nmea_gns:
      return "GNS";
    case MessageId::nmea_gll:
      return "GLL";
    case MessageId::nmea_gst:
      return "GST";
    case MessageId::nmea_gsa:
      return "GSA";
    case MessageId::nmea_vtg:
      return "VTG";
    case MessageId::nmea_zda:
      return "ZDA";
    case MessageId::ubx_nav_pvt:
      return "NAV-PVT";
    case MessageId::ubx_nav_hpposllh:
      return "NAV-HPPOSLLH";
    case MessageId::ubx_nav_dop:
      return "NAV-DOP";
    case MessageId::ubx_nav_eoe:
      return "NAV-EOE";
    case MessageId::novatel_bestpos:
      return "BESTPOS";
    case MessageId::novatel_bestutm:
      return "BESTUTM";
    case MessageId::count_:
      break;
  }
  return "unknown";
}

void EpochAssembler::add(const Observation& o, msg::MonoNs t_mono) {
  const bool timed = o.has_tod || o.has_tow;
  if (p_.active && timed &&
      (differs(p_.has_tod, p_.tod_ms, o.has_tod, o.tod_ms) ||
       differs(p_.has_tow, p_.tow_ms, o.has_tow, o.tow_ms)))
    close(/*by_time_change=*/true);

  // Late: the time of the epoch emitted last, with no newer epoch begun. Keep only its date.
  if (timed && emitted_ && !p_.timed &&
      !differs(emitted_has_tod_, emitted_tod_ms_, o.has_tod, o.tod_ms) &&
      !differs(emitted_has_tow_, emitted_tow_ms_, o.has_tow, o.tow_ms) &&
      ((emitted_has_tod_ && o.has_tod) || (emitted_has_tow_ && o.has_tow))) {
    ++counters_.late;
    ender_ = ender_candidate_ = MessageId::unknown;  // the ender closed too early: relearn it
    if (o.has_date && o.has_tod) {
      date_known_ = true;
      date_days_ = o.days;
      date_tod_ms_ = o.tod_ms;
    }
    return;
  }

  merge(o, t_mono);
  if (o.ends_epoch || (timed && ender_ != MessageId::unknown && o.id == ender_))
    close(/*by_time_change=*/false);
}

void EpochAssembler::merge(const Observation& o, msg::MonoNs t_mono) {
  p_.active = true;
  p_.t_mono = t_mono;
  if (o.has_tod || o.has_tow) {
    p_.timed = true;
    p_.last_timed_id = o.id;
    p_.last_timed_source = o.source;
  }
  if (o.has_tod && !p_.has_tod) {
    p_.has_tod = true;
    p_.tod_ms = o.tod_ms;
    p_.tod_s = o.tod_s;
  }
  if (o.has_tow && !p_.has_tow) {
    p_.has_tow = true;
    p_.tow_ms = o.tow_ms;
  }
  if (o.has_date && o.has_tod && !p_.has_date) {
    p_.has_date = true;
    p_.days = o.days;
    // The message's own day and second of day, so a UBX time a few ns before midnight keeps
    // its date (tod_s may then differ from an NMEA tod_s by that much).
    p_.tod_s = o.tod_s;
  }
  if (o.has_position()) {
    p_.lat = o.lat_deg;
    p_.lon = o.lon_deg;
    p_.position_id = o.id;
    p_.position_source = o.source;
  }
  if (has(o.alt_msl_m)) p_.alt = o.alt_msl_m;
  if (o.fix_rank != FixRank::none && o.fix_rank >= p_.fix_rank) {
    p_.fix_rank = o.fix_rank;
    p_.fix = o.fix;
  }
  if (o.satellites >= 0) p_.satellites = o.satellites;
  if (has(o.hdop)) p_.hdop = o.hdop;
  if (has(o.sigma_h_m)) p_.sigma_h = o.sigma_h_m;
  if (has(o.sigma_v_m)) p_.sigma_v = o.sigma_v_m;
}

void EpochAssembler::flush() {
  if (p_.active) close(/*by_time_change=*/false);
}

void EpochAssembler::close(bool by_time_change) {
  const Pending p = p_;
  p_ = Pending{};
  if (!p.timed) {
    ++counters_.untimed_discarded;
    return;
  }
  if (by_time_change) {
    // Two consecutive epochs that ended with the same message confirm it as the ender.
    if (p.last_timed_id == ender_candidate_) ender_ = ender_candidate_;
    ender_candidate_ = p.last_timed_id;
  }

  emitted_ = true;
  emitted_has_tod_ = p.has_tod;
  emitted_has_tow_ = p.has_tow;
  emitted_tod_ms_ = p.tod_ms;
  emitted_tow_ms_ = p.tow_ms;

  msg::GnssFix f;
  f.t_mono = p.t_mono;
  if (p.has_tod) {
    std::int64_t days = 0;
    bool dated = false;
    if (p.has_date) {
      days = p.days;
      dated = true;
    } else if (date_known_) {
      days = date_days_;
      if (p.tod_ms < date_tod_ms_ - kMsPerDay / 2) ++days;  // midnight passed since the date
      dated = true;
    }
    if (dated) {
      date_known_ = true;
      date_days_ = days;
      date_tod_ms_ = p.tod_ms;
      f.t_utc = static_cast<double>(days) * 86400.0 + p.tod_s;
      f.utc_valid = true;
    } else {
      f.t_utc = p.tod_s;
    }
    f.time_of_day_valid = true;
  }
  const bool positioned = has(p.lat) && has(p.lon);
  // A position with no statement about the fix (e.g. NAV-HPPOSLLH alone) is a single fix.
  f.fix = p.fix_rank == FixRank::none ? (positioned ? msg::FixType::single : msg::FixType::none)
                                      : p.fix;
  if (f.fix != msg::FixType::none && positioned) {
    f.lat_deg = p.lat;
    f.lon_deg = p.lon;
    f.alt_msl_m = p.alt;
    f.sigma_h_m = p.sigma_h;
    f.sigma_v_m = p.sigma_v;
  } else {
    f.fix = msg::FixType::none;
    ++counters_.epochs_no_fix;
  }
  f.satellites = p.satellites;
  f.hdop = p.hdop;
  if (p.position_id != MessageId::unknown) {
    f.source = p.position_source;
    f.message = message_of(p.position_id);
  } else {
    f.source = p.last_timed_source;
    f.message = message_of(p.last_timed_id);
  }
  ++counters_.epochs;
  emit(f);
}

void EpochAssembler::emit(const msg::GnssFix& f) {
  if (out_size_ == kOut) {  // nobody popped: drop the oldest
    out_head_ = (out_head_ + 1) % kOut;
    --out_size_;
    ++counters_.output_dropped;
  }
  out_[(out_head_ + out_size_) % kOut] = f;
  ++out_size_;
}

bool EpochAssembler::pop(msg::GnssFix& out) {
  if (out_size_ == 0) return false;
  out = out_[out_head_];
  out_head_ = (out_head_ + 1) % kOut;
  --out_size_;
  return true;
}

}  // namespace relazy::hal::gnss
