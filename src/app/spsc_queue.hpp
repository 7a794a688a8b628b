#pragma once
// SpscQueue<T, N>: the fixed-capacity lock-free queue between two threads (DESIGN.md section 3).
//
// One producer thread calls push(); one consumer thread calls pop(). Capacity N is fixed at compile
// time and storage is inline: nothing allocates after construction. A full queue never blocks the
// producer: push() drops the *oldest* element (the consumer wants fresh data) and counts the drop.
// Built on Debian's atomic_queue (AtomicQueue2, which is safe for a second popper, so the producer
// may evict the oldest element while the consumer pops).
#include <atomic>
#include <cstdint>

#include <atomic_queue/atomic_queue.h>

namespace relazy::app {

template <class T, unsigned N>
class SpscQueue {
 public:
  // Producer side. Returns false when an element had to be dropped to make room.
  bool push(const T& value) {
    if (q_.try_push(value)) {
      pushed_.fetch_add(1, std::memory_order_relaxed);
      return true;
    }
    T evicted;
    if (q_.try_pop(evicted)) dropped_.fetch_add(1, std::memory_order_relaxed);
    if (!q_.try_push(value)) {  // the consumer cannot refill it; only a racing evict can fail
      dropped_.fetch_add(1, std::memory_order_relaxed);
      return false;
    }
    pushed_.fetch_add(1, std::memory_order_relaxed);
    return false;
  }

  // Consumer side. Returns false when empty.
  bool pop(T& out) { return q_.try_pop(out); }

  bool empty() const { return q_.was_empty(); }
  static constexpr unsigned capacity() { return N; }
  std::uint64_t pushed() const { return pushed_.load(std::memory_order_relaxed); }
  std::uint64_t dropped() const { return dropped_.load(std::memory_order_relaxed); }

 private:
  // SPSC hint off: the producer's eviction is a second pop.
  atomic_queue::AtomicQueue2<T, N, /*MINIMIZE_CONTENTION=*/true, /*MAXIMIZE_THROUGHPUT=*/true,
                             /*TOTAL_ORDER=*/false, /*SPSC=*/false>
      q_;
  std::atomic<std::uint64_t> pushed_{0};
  std::atomic<std::uint64_t> dropped_{0};
};

}  // namespace relazy::app
