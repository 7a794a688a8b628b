#pragma once
// SerialLine: the receiver's UART in time. A 10 Hz receiver computes an epoch, then sends its
// sentences as one burst: the first byte leaves at the epoch's send time (its time tag plus the
// receiver's latency) or when the previous burst is done, then one byte every 10 / baud seconds
// (8N1). poll(t) hands over the bytes whose transmission has completed by t.
//
// In:  send(bytes, n, t_start) per epoch; poll(t, sink) every plant step.
// Out: sink(data, n) with the bytes due, in order (at most two calls per poll: the ring wraps).
// No allocation: a fixed byte ring and a fixed queue of bursts; an epoch that does not fit (a
// line far slower than the epochs) is dropped whole and counted.
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>

namespace relazy::sim {

class SerialLine {
 public:
  explicit SerialLine(double baud) : byte_time_s_(10.0 / baud) {}

  // Queues n bytes whose first byte starts at t_start_s (or when the line is free). False when
  // the queue is full: the epoch is dropped.
  bool send(const char* data, std::size_t n, double t_start_s);

  template <class Sink>
  void poll(double t_s, Sink&& sink) {
    while (b_head_ != b_tail_) {
      Burst& b = bursts_[b_head_ % kBursts];
      const double done = std::floor((t_s - b.t0_s) / byte_time_s_ + 1e-9);
      if (done <= static_cast<double>(b.sent)) return;
      const std::size_t upto =
          done >= static_cast<double>(b.n) ? b.n : static_cast<std::size_t>(done);
      emit(upto - b.sent, sink);
      b.sent = upto;
      if (b.sent < b.n) return;
      ++b_head_;
    }
  }

  double byte_time_s() const { return byte_time_s_; }
  // When the last queued byte will have been sent.
  double free_at_s() const { return free_at_s_; }
  std::size_t pending_bytes() const { return tail_ - head_; }
  std::uint64_t dropped_epochs() const { return dropped_; }

 private:
  static constexpr std::size_t kBytes = 16384, kBursts = 64;
  struct Burst {
    double t0_s = 0.0;
    std::size_t n = 0, sent = 0;
  };
  template <class Sink>
  void emit(std::size_t n, Sink& sink) {
    while (n > 0) {
      const std::size_t at = head_ % kBytes;
      const std::size_t run = n < kBytes - at ? n : kBytes - at;
      sink(buf_.data() + at, run);
      head_ += run;
      n -= run;
    }
  }

  double byte_time_s_;
  std::array<char, kBytes> buf_{};
  std::array<Burst, kBursts> bursts_{};
  std::size_t head_ = 0, tail_ = 0;      // byte counters (ring index: % kBytes)
  std::size_t b_head_ = 0, b_tail_ = 0;  // burst counters
  double free_at_s_ = -std::numeric_limits<double>::infinity();
  std::uint64_t dropped_ = 0;
};

}  // namespace relazy::sim
