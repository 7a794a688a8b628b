#include "tools/sim/world/serial_line.hpp"

#include <algorithm>

namespace relazy::sim {

bool SerialLine::send(const char* data, std::size_t n, double t_start_s) {
  if (n == 0) return true;
  if (n > kBytes - (tail_ - head_) || b_tail_ - b_head_ >= kBursts) {
    ++dropped_;
    return false;
  }
  for (std::size_t i = 0; i < n; ++i) buf_[(tail_ + i) % kBytes] = data[i];
  tail_ += n;
  const double t0 = std::max(t_start_s, free_at_s_);
  bursts_[b_tail_ % kBursts] = {t0, n, 0};
  ++b_tail_;
  free_at_s_ = t0 + static_cast<double>(n) * byte_time_s_;
  return true;
}

}  // namespace relazy::sim
