#pragma once
// Mailbox<T>: latest-value hand-off between one writer and any number of readers (a seqlock).
//
// The writer never waits; a reader retries while a write is in progress and always returns a
// consistent copy of the most recent value. T must be trivially copyable. Used for the estimate
// the motor thread reads (LocalizationEstimate) and other "latest state" hand-offs.
#include <atomic>
#include <cstdint>
#include <cstring>
#include <type_traits>

namespace relazy::app {

template <class T>
class Mailbox {
  static_assert(std::is_trivially_copyable_v<T>, "Mailbox<T> needs a trivially copyable T");

 public:
  void write(const T& value) {
    const std::uint64_t s = seq_.load(std::memory_order_relaxed);
    seq_.store(s + 1, std::memory_order_relaxed);  // odd: write in progress
    std::atomic_thread_fence(std::memory_order_release);
    copy_in(value);
    seq_.store(s + 2, std::memory_order_release);
  }

  // Returns false when nothing was ever written.
  bool read(T& out) const {
    for (;;) {
      const std::uint64_t s0 = seq_.load(std::memory_order_acquire);
      if (s0 == 0) return false;
      if (s0 & 1u) continue;
      copy_out(out);
      std::atomic_thread_fence(std::memory_order_acquire);
      if (seq_.load(std::memory_order_relaxed) == s0) return true;
    }
  }

  // Number of writes so far (a reader can tell a new value from an old one).
  std::uint64_t version() const { return seq_.load(std::memory_order_acquire) / 2; }

 private:
  // Byte-wise copies through relaxed atomics would be the pedantic form; with the fences above
  // a plain memcpy is the usual seqlock idiom and what every compiler we target handles correctly.
  void copy_in(const T& v) { std::memcpy(static_cast<void*>(&data_), &v, sizeof(T)); }
  void copy_out(T& v) const { std::memcpy(static_cast<void*>(&v), &data_, sizeof(T)); }

  alignas(64) std::atomic<std::uint64_t> seq_{0};
  alignas(64) T data_{};
};

}  // namespace relazy::app
