#pragma once
// EpochAssembler: merges the observations of one receiver epoch into one msg::GnssFix.
//
// In:  Observations in arrival order (from the NMEA, UBX and NovAtel decoders), each with the
//      CLOCK_MONOTONIC time its last byte arrived.
// Out: GnssFix, one per receiver epoch (pop()).
//
// Epochs. An observation belongs to the pending epoch unless one of its time keys (UTC ms of
// day, GPS ms of week) is known on both sides and differs; then the pending epoch is complete.
// Messages without time (GSA, VTG) join the pending epoch. A UBX NAV-EOE completes its epoch at
// once. Otherwise the assembler learns the receiver's "epoch ender": when two consecutive epochs
// completed by a time change ended with the same time-bearing message, that message completes
// the epoch as soon as it arrives, so a fix leaves with its last sentence instead of one epoch
// later. A message with the time of an epoch already emitted is late: it only updates the date,
// is counted, and makes the assembler relearn the ender (it fired too early).
//
// Merging (within one epoch). Position (lat/lon as a pair), altitude, satellites, HDOP and the
// sigmas: the last message that carries a value wins, as in gpsd, so a receiver sending UBX
// NAV-PVT and then NMEA GGA for one epoch reports the GGA position. Fix type: the most specific
// statement wins (GGA quality / UBX fix / NovAtel position type over FAA mode letters over A/V
// validity), the last one among equals. A fix type of none clears the position: no made-up fix.
//
// Time. UTC when the date is known: from the epoch itself (RMC, ZDA, NAV-PVT, NovAtel header) or
// carried from an earlier epoch, rolling over at midnight; else seconds of the UTC day.
#include <array>
#include <cstdint>

#include "hal/gnss/observation.hpp"
#include "src/msg/gnss_fix.hpp"

namespace relazy::hal::gnss {

struct AssemblerCounters {
  std::uint64_t epochs = 0;             // fixes produced
  std::uint64_t epochs_no_fix = 0;      // of which with fix type none
  std::uint64_t untimed_discarded = 0;  // epochs that never carried a time (dropped)
  std::uint64_t late = 0;               // observations for an epoch already emitted
  std::uint64_t output_dropped = 0;     // fixes overwritten because nobody popped them
};

class EpochAssembler {
 public:
  void add(const Observation& o, msg::MonoNs t_mono);
  // Completes the pending epoch now (end of stream, or the receiver went quiet).
  void flush();
  bool pop(msg::GnssFix& out);
  bool pending() const { return p_.active; }
  MessageId learned_ender() const { return ender_; }
  const AssemblerCounters& counters() const { return counters_; }

 private:
  struct Pending {
    bool active = false;
    bool timed = false;
    bool has_tod = false;
    std::int64_t tod_ms = -1;
    double tod_s = Observation::kNaN;
    bool has_tow = false;
    std::int64_t tow_ms = -1;
    bool has_date = false;
    std::int64_t days = 0;
    double lat = Observation::kNaN, lon = Observation::kNaN, alt = Observation::kNaN;
    MessageId position_id = MessageId::unknown;
    msg::GnssSource position_source = msg::GnssSource::nmea;
    MessageId last_timed_id = MessageId::unknown;
    msg::GnssSource last_timed_source = msg::GnssSource::nmea;
    FixRank fix_rank = FixRank::none;
    msg::FixType fix = msg::FixType::none;
    int satellites = -1;
    double hdop = Observation::kNaN, sigma_h = Observation::kNaN, sigma_v = Observation::kNaN;
    msg::MonoNs t_mono = 0;
  };

  static bool differs(bool a_has, std::int64_t a, bool b_has, std::int64_t b) {
    return a_has && b_has && a != b;
  }
  void merge(const Observation& o, msg::MonoNs t_mono);
  void close(bool by_time_change);
  void emit(const msg::GnssFix& f);

  Pending p_;
  MessageId ender_ = MessageId::unknown;
  MessageId ender_candidate_ = MessageId::unknown;
  // Date carried across epochs (for NMEA receivers that send the date only in some sentences).
  bool date_known_ = false;
  std::int64_t date_days_ = 0;
  std::int64_t date_tod_ms_ = 0;
  // Keys of the epoch emitted last, to recognise late observations.
  bool emitted_ = false;
  bool emitted_has_tod_ = false, emitted_has_tow_ = false;
  std::int64_t emitted_tod_ms_ = -1, emitted_tow_ms_ = -1;

  static constexpr std::size_t kOut = 8;
  std::array<msg::GnssFix, kOut> out_{};
  std::size_t out_head_ = 0, out_size_ = 0;
  AssemblerCounters counters_;
};

}  // namespace relazy::hal::gnss
