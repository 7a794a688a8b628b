#pragma once
// Mailbox<T>: latest-value hand-off from one writer to any number of readers (a seqlock).
//
// In:  write(value) from one writer thread; it never waits.
// Out: read(out) from any thread, in bounded time: at most kReadAttempts copies, no spinning.
//      A reader at a higher priority than the writer (the motor thread reading the estimate the
//      localization thread writes) must not wait for the writer to finish a write it preempted:
//      that would be priority inversion, and a stalled motor cycle makes the drives quick-stop.
//      So read() gives up when every attempt met a write in progress and returns false with
//      `out` untouched; the caller keeps the last value it read (and tries again next cycle).
// T must be trivially copyable.
//
// Memory orders (Boehm, "Can seqlocks get along with programming language memory models?",
// 2012). The value is stored as 64-bit atomic words so that a read racing a write is not a data
// race in the C++ memory model (a plain memcpy would be, however usual). Writer:
//   seq <- s+1 (relaxed); every word <- release; seq <- s+2 (release).
// Reader:
//   s0 <- seq (acquire); odd: a write in progress, attempt failed; every word (acquire);
//   s1 <- seq (relaxed); s0 == s1: consistent.
// A reader that loads any word of an unfinished write synchronises with that word's release
// store, so the odd seq store happens before its s1 load and s1 != s0: a torn copy is never
// accepted. An acquire load of s0 == 2k synchronises with the release of write k, so no word
// older than write k can be read. On x86 every one of these is a plain mov; no fences are used,
// so ThreadSanitizer understands all of it.
#include <atomic>
#include <cstdint>
#include <cstring>
#include <type_traits>

namespace relazy::app {

template <class T>
class Mailbox {
  static_assert(std::is_trivially_copyable_v<T>, "Mailbox<T> needs a trivially copyable T");

 public:
  static constexpr int kReadAttempts = 3;

  void write(const T& value) {
    Words w;
    std::memcpy(w.word, &value, sizeof(T));
    const std::uint64_t s = seq_.load(std::memory_order_relaxed);
    seq_.store(s + 1, std::memory_order_relaxed);  // odd: write in progress
    for (std::size_t i = 0; i < kWords; ++i) data_[i].store(w.word[i], std::memory_order_release);
    seq_.store(s + 2, std::memory_order_release);
  }

  // The newest completely written value. false when nothing was ever written, or when all
  // kReadAttempts met a write in progress (counted in busy_reads()); `out` is untouched then.
  bool read(T& out) const {
    for (int attempt = 0; attempt < kReadAttempts; ++attempt) {
      const std::uint64_t s0 = seq_.load(std::memory_order_acquire);
      if (s0 == 0) return false;
      if (s0 & 1u) continue;
      Words w;
      for (std::size_t i = 0; i < kWords; ++i) w.word[i] = data_[i].load(std::memory_order_acquire);
      if (seq_.load(std::memory_order_relaxed) == s0) {
        std::memcpy(static_cast<void*>(&out), w.word, sizeof(T));
        return true;
      }
    }
    busy_reads_.fetch_add(1, std::memory_order_relaxed);
    return false;
  }

  // Number of completed writes (a reader can tell a new value from an old one).
  std::uint64_t version() const { return seq_.load(std::memory_order_acquire) / 2; }
  // Reads that gave up because a write was in progress every time.
  std::uint64_t busy_reads() const { return busy_reads_.load(std::memory_order_relaxed); }

 private:
  friend struct MailboxTestAccess;  // tests freeze a write half-way (tests/src/app/queues_test)
  static constexpr std::size_t kWords = (sizeof(T) + 7) / 8;
  struct Words {
    std::uint64_t word[kWords] = {};
  };

  alignas(64) std::atomic<std::uint64_t> seq_{0};
  mutable std::atomic<std::uint64_t> busy_reads_{0};
  alignas(64) std::atomic<std::uint64_t> data_[kWords] = {};
};

}  // namespace relazy::app
