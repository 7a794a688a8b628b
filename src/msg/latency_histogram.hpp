#pragma once
// LatencyHistogram: a fixed-size log-scale histogram of durations, one per stage (the PX4 perf
// counter idea). record() is wait-free for a single writer (a fixed number of atomic operations,
// no retry loop) and never allocates; percentiles and bins are read by anyone. Bins are 2^(1/8)
// wide from 100 ns to ~100 s (a quantile is exact to one bin, i.e. within +9 %): bin 0 holds
// [0, 100 ns], bin b > 0 holds (upper_edge_ns(b - 1), upper_edge_ns(b)], the last also everything
// longer. `relazy run --profile` writes them (src/app/latency_profile.hpp).
// It lives in src/msg because every layer (estimator stages, drivers, threads) keeps one and
// src/msg is the only folder they all may include.
#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstdio>

namespace relazy::msg {

class LatencyHistogram {
 public:
  static constexpr int kBinsPerOctave = 8;
  static constexpr int kBins = 30 * kBinsPerOctave;  // 100 ns * 2^30 ~ 107 s
  static constexpr double kMinNs = 100.0;

  void record_ns(std::int64_t ns) {
    const int b = bin_of(static_cast<double>(ns));
    bins_[static_cast<std::size_t>(b)].fetch_add(1, std::memory_order_relaxed);
    count_.fetch_add(1, std::memory_order_relaxed);
    // One writer: nobody else raises the maximum, so a plain store cannot lose a larger value.
    if (ns > max_ns_.load(std::memory_order_relaxed)) max_ns_.store(ns, std::memory_order_relaxed);
    sum_ns_.fetch_add(ns, std::memory_order_relaxed);
  }

  std::uint64_t count() const { return count_.load(std::memory_order_relaxed); }
  std::int64_t max_ns() const { return max_ns_.load(std::memory_order_relaxed); }
  double mean_ns() const {
    const auto n = count();
    return n ? static_cast<double>(sum_ns_.load(std::memory_order_relaxed)) / static_cast<double>(n)
             : 0.0;
  }

  // Upper edge of the bin holding quantile q (0..1); exact to the bin width. 0 when empty.
  double quantile_ns(double q) const {
    const auto n = count();
    if (n == 0) return 0.0;
    const auto target = static_cast<std::uint64_t>(std::ceil(q * static_cast<double>(n)));
    std::uint64_t acc = 0;
    for (int b = 0; b < kBins; ++b) {
      acc += bins_[static_cast<std::size_t>(b)].load(std::memory_order_relaxed);
      if (acc >= std::max<std::uint64_t>(target, 1)) {
        return std::min(upper_edge_ns(b), static_cast<double>(max_ns()));
      }
    }
    return static_cast<double>(max_ns());
  }

  // Samples in bin b (0..kBins-1), and the bins' edges in nanoseconds.
  std::uint64_t bin_count(int b) const {
    return bins_[static_cast<std::size_t>(b)].load(std::memory_order_relaxed);
  }
  static double upper_edge_ns(int b) {
    return kMinNs * std::exp2(static_cast<double>(b) / kBinsPerOctave);
  }
  static double lower_edge_ns(int b) { return b == 0 ? 0.0 : upper_edge_ns(b - 1); }

  void reset() {
    for (auto& b : bins_) b.store(0, std::memory_order_relaxed);
    count_.store(0);
    max_ns_.store(0);
    sum_ns_.store(0);
  }

  // "name: n=123 p50=1.23ms p99=4.56ms max=7.89ms" into buf (no allocation).
  int format(const char* name, char* buf, std::size_t size) const {
    return std::snprintf(buf, size, "%s: n=%llu p50=%.3fms p99=%.3fms max=%.3fms", name,
                         static_cast<unsigned long long>(count()), quantile_ns(0.5) * 1e-6,
                         quantile_ns(0.99) * 1e-6, static_cast<double>(max_ns()) * 1e-6);
  }

 private:
  static int bin_of(double ns) {
    if (ns <= kMinNs) return 0;
    const int b = static_cast<int>(std::ceil(std::log2(ns / kMinNs) * kBinsPerOctave));
    return std::clamp(b, 0, kBins - 1);
  }

  std::array<std::atomic<std::uint64_t>, kBins> bins_{};
  std::atomic<std::uint64_t> count_{0};
  std::atomic<std::int64_t> max_ns_{0};
  std::atomic<std::int64_t> sum_ns_{0};
};

}  // namespace relazy::msg
