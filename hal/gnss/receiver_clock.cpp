#include "hal/gnss/receiver_clock.hpp"

#include <algorithm>
#include <cmath>

namespace relazy::hal::gnss {

void ReceiverClock::reset() {
  restart();
  basis_known_ = false;
  days_ = 0.0;
  last_tod_ = 0.0;
}

void ReceiverClock::restart() {
  head_ = 0;
  size_ = 0;
  offset_ = 0.0;
  jump_run_ = 0;
}

void ReceiverClock::push(double arrival_s, double d) {
  // Drop the samples older than the window (the ring is in arrival order), then add this one.
  while (size_ > 0) {
    const Sample& oldest =
        ring_[static_cast<std::size_t>((head_ - size_ + 1 + kCapacity) % kCapacity)];
    if (arrival_s - oldest.arrival_s <= config_.window_s && size_ < kCapacity) break;
    --size_;
  }
  head_ = (head_ + 1) % kCapacity;
  ring_[static_cast<std::size_t>(head_)] = {arrival_s, d};
  ++size_;
  double m = d;
  for (int i = 1; i < size_; ++i)
    m = std::min(m, ring_[static_cast<std::size_t>((head_ - i + kCapacity) % kCapacity)].d);
  offset_ = m;
}

msg::MonoNs ReceiverClock::measurement_time(const msg::GnssFix& fix) {
  const bool timed = (fix.utc_valid || fix.time_of_day_valid) && std::isfinite(fix.t_utc);
  if (!timed) {
    ++counters_.untimed;
    return fix.t_mono;
  }
  // Receiver time on one continuous basis.
  if (!basis_known_ || basis_utc_ != fix.utc_valid) {
    if (basis_known_) ++counters_.restarts;
    restart();
    basis_known_ = true;
    basis_utc_ = fix.utc_valid;
    days_ = 0.0;
    last_tod_ = fix.t_utc;
  }
  double t_rx = fix.t_utc;
  if (!basis_utc_) {
    if (fix.t_utc < last_tod_ - 43200.0) days_ += 86400.0;  // past midnight
    last_tod_ = fix.t_utc;
    t_rx += days_;
  }
  const double arrival_s = msg::ns_to_s(fix.t_mono);
  const double d = arrival_s - t_rx;
  if (size_ > 0 && std::abs(d - offset_) > config_.max_step_s) {
    if (++jump_run_ < config_.jump_confirm) {
      ++counters_.suspect;
      return fix.t_mono;
    }
    ++counters_.restarts;
    restart();
  }
  jump_run_ = 0;
  push(arrival_s, d);
  ++counters_.mapped;
  const auto t = static_cast<msg::MonoNs>(std::llround((t_rx + offset_) * 1e9));
  return std::min(t, fix.t_mono);
}

}  // namespace relazy::hal::gnss
