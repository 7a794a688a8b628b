#pragma once
// ReceiverClock: places each fix at its measurement time on CLOCK_MONOTONIC, from the receiver's
// own epoch time, instead of at the arrival of its last byte.
//
// In:  GnssFix as the epoch assembler emits it (t_mono = arrival of the epoch's last byte; t_utc
//      the receiver's UTC time, or seconds of the UTC day, or NaN).
// Out: the measurement time (CLOCK_MONOTONIC ns): t_rx + offset, where offset estimates
//      CLOCK_MONOTONIC − receiver time. Arrival time when the fix carries no receiver time.
//
// Offset: every timed fix gives d = arrival − t_rx = offset + latency, latency ≥ its minimum
// (receiver computation + the epoch's bytes on the wire) plus jitter (sentence count, USB
// polling, scheduling; tens of ms). The minimum of d over a sliding window of `window_s` removes
// the jitter and tracks the drift between the receiver's GNSS time and the local oscillator
// (50 ppm moves the offset by 0.5 ms per 10 s; the minimum lags by at most drift × window).
// What remains is the receiver's minimum latency, which no arrival time can reveal; it is the
// same during teach and repeat (it cancels in the path-tracking error to (v_m − v_q) × latency).
// Seconds-of-day times are unwrapped at midnight; a change of time basis (the date became known)
// restarts the window. A jump (|d − offset| > max_step_s, e.g. the receiver reset its time) is
// believed after `jump_confirm` consecutive fixes; until then those fixes keep their arrival time.
// The result is never later than the arrival. Fixed memory, no allocation, no locks.
#include <array>
#include <cstdint>

#include "src/msg/gnss_fix.hpp"

namespace relazy::hal::gnss {

struct ReceiverClockConfig {
  double window_s = 10.0;
  double max_step_s = 1.0;
  int jump_confirm = 3;
};

struct ReceiverClockCounters {
  std::uint64_t mapped = 0;    // fixes placed at receiver time + offset
  std::uint64_t untimed = 0;   // fixes without receiver time: arrival time
  std::uint64_t suspect = 0;   // fixes inconsistent with the offset (arrival time)
  std::uint64_t restarts = 0;  // window restarts (jump confirmed, basis change)
};

class ReceiverClock {
 public:
  explicit ReceiverClock(const ReceiverClockConfig& config = {}) : config_(config) {}

  // The fix's measurement time on CLOCK_MONOTONIC (ns).
  msg::MonoNs measurement_time(const msg::GnssFix& fix);
  void reset();

  bool has_offset() const { return size_ > 0; }
  double offset_s() const { return offset_; }  // CLOCK_MONOTONIC − receiver time, s
  const ReceiverClockCounters& counters() const { return counters_; }

 private:
  void push(double arrival_s, double d);
  void restart();

  static constexpr int kCapacity = 512;  // > window_s × the fastest receiver rate (50 Hz)
  ReceiverClockConfig config_;
  struct Sample {
    double arrival_s, d;
  };
  std::array<Sample, kCapacity> ring_{};
  int head_ = 0, size_ = 0;
  double offset_ = 0.0;
  int jump_run_ = 0;
  // Time basis and midnight unwrapping of seconds-of-day times.
  bool basis_utc_ = false, basis_known_ = false;
  double last_tod_ = 0.0, days_ = 0.0;
  ReceiverClockCounters counters_;
};

}  // namespace relazy::hal::gnss
