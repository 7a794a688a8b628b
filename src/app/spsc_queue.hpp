#pragma once
// SpscQueue<T, N>: the fixed-capacity, wait-free queue between two threads (DESIGN.md section 3).
//
// In:  push(value) from exactly one producer thread.
// Out: pop(out) on exactly one consumer thread, in arrival order.
// Capacity N is fixed at compile time and the storage is inline: nothing allocates. Neither
// side ever waits for the other, so a high-priority thread on either end cannot be held up by
// a preempted low-priority one (no priority inversion):
//  - a full queue refuses the new element: push() returns false and counts the drop. The
//    producer keeps the element (a camera frame's pool slot, say) and can release it. Dropping
//    the oldest instead would need the producer to pop, i.e. a second consumer racing the first.
//  - pop() on an empty queue returns false at once; a slot becomes visible to the consumer only
//    after it is completely written, so there is never a half-written element to wait for.
//
// Memory orders (Lamport's ring, with cached indices): the producer writes slot[tail] and then
// publishes tail+1 with a release store; the consumer acquire-loads tail before reading the slot
// and publishes head+1 with a release store once it has copied it out; the producer
// acquire-loads head before reusing a slot. Each slot is therefore written and read by one
// thread at a time, ordered by those pairs: no data race. Each side caches the other's index
// and reloads it only when the cache says full / empty.
#include <atomic>
#include <cstdint>
#include <type_traits>

namespace relazy::app {

template <class T, unsigned N>
class SpscQueue {
  static_assert(N >= 1, "SpscQueue needs a capacity");
  static_assert(std::is_copy_assignable_v<T>, "SpscQueue<T> copies its elements");

 public:
  // Producer side. false (and counted) when the queue is full: the element was not queued.
  bool push(const T& value) {
    const std::uint64_t t = tail_.load(std::memory_order_relaxed);
    if (t - head_cache_ == N) {
      head_cache_ = head_.load(std::memory_order_acquire);
      if (t - head_cache_ == N) {
        dropped_.fetch_add(1, std::memory_order_relaxed);
        return false;
      }
    }
    slots_[t % N] = value;
    tail_.store(t + 1, std::memory_order_release);
    return true;
  }

  // Consumer side. false when empty.
  bool pop(T& out) {
    const std::uint64_t h = head_.load(std::memory_order_relaxed);
    if (h == tail_cache_) {
      tail_cache_ = tail_.load(std::memory_order_acquire);
      if (h == tail_cache_) return false;
    }
    out = slots_[h % N];
    head_.store(h + 1, std::memory_order_release);
    return true;
  }

  // From either side (a snapshot).
  bool empty() const {
    return head_.load(std::memory_order_acquire) == tail_.load(std::memory_order_acquire);
  }
  static constexpr unsigned capacity() { return N; }
  std::uint64_t pushed() const { return tail_.load(std::memory_order_relaxed); }
  std::uint64_t dropped() const { return dropped_.load(std::memory_order_relaxed); }

 private:
  alignas(64) std::atomic<std::uint64_t> tail_{0};  // written by the producer
  std::uint64_t head_cache_ = 0;                    // producer's copy of head_
  std::atomic<std::uint64_t> dropped_{0};
  alignas(64) std::atomic<std::uint64_t> head_{0};  // written by the consumer
  std::uint64_t tail_cache_ = 0;                    // consumer's copy of tail_
  alignas(64) T slots_[N]{};
};

}  // namespace relazy::app
