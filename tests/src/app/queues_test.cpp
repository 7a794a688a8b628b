#include <gtest/gtest.h>
#include <pthread.h>
#include <sched.h>
#include <time.h>

#include <cstdint>
#include <thread>

#include "src/app/mailbox.hpp"
#include "src/app/spsc_queue.hpp"
#include "tests/support/alloc_counter.hpp"

namespace relazy::app {

TEST(SpscQueue, FullQueueRefusesNewestAndCounts) {
  SpscQueue<int, 4> q;
  int refused = 0;
  for (int i = 1; i <= 6; ++i) refused += q.push(i) ? 0 : 1;
  EXPECT_EQ(refused, 2);
  EXPECT_EQ(q.dropped(), 2u);
  EXPECT_EQ(q.pushed(), 4u);
  int v = 0;
  std::vector<int> got;
  while (q.pop(v)) got.push_back(v);
  EXPECT_EQ(got, (std::vector<int>{1, 2, 3, 4}));
  EXPECT_TRUE(q.empty());
  // Room again after the consumer took them; wrap-around keeps the order.
  for (int i = 7; i <= 10; ++i) EXPECT_TRUE(q.push(i));
  got.clear();
  while (q.pop(v)) got.push_back(v);
  EXPECT_EQ(got, (std::vector<int>{7, 8, 9, 10}));
}

TEST(SpscQueue, NonPowerOfTwoCapacityWrapsInOrder) {
  SpscQueue<int, 3> q;
  int next_in = 0, next_out = 0;
  for (int round = 0; round < 100; ++round) {
    while (q.push(next_in)) ++next_in;
    int v = -1;
    ASSERT_TRUE(q.pop(v));
    ASSERT_EQ(v, next_out++);
  }
  int v = -1;
  while (q.pop(v)) ASSERT_EQ(v, next_out++);
  EXPECT_EQ(next_out, next_in);
}

TEST(SpscQueue, TwoThreadsDeliverInOrderWithoutAllocating) {
  static SpscQueue<std::uint32_t, 1024> q;
  constexpr std::uint32_t kN = 200000;
  std::uint64_t consumer_allocs = 0;
  std::uint32_t last = 0;
  bool ordered = true;
  std::uint32_t received = 0;
  std::atomic<bool> produced{false};
  std::thread consumer([&] {
    test::AllocCounter c;
    std::uint32_t v = 0;
    for (;;) {
      const bool done = produced.load(std::memory_order_acquire);
      if (q.pop(v)) {
        ordered = ordered && v > last;
        last = v;
        ++received;
      } else if (done) {
        break;  // the producer had finished before this empty pop
      }
    }
    consumer_allocs = c.count();
  });
  test::AllocCounter producer_allocs;
  for (std::uint32_t i = 1; i <= kN; ++i) q.push(i);
  const auto produced_allocs = producer_allocs.count();
  produced.store(true, std::memory_order_release);
  consumer.join();
  EXPECT_TRUE(ordered);  // drops may skip values, never reorder them
  EXPECT_EQ(received + q.dropped(), kN);
  EXPECT_EQ(produced_allocs, 0u);
  EXPECT_EQ(consumer_allocs, 0u);
}

// Both sides pinned to one CPU, the consumer at a higher SCHED_FIFO priority than the producer:
// the robot's layout (motor thread over localization on one core). A consumer that waited for a
// producer it preempted would never return (the producer cannot run); pop() and read() must
// return at once instead. Skips where SCHED_FIFO is refused (no CAP_SYS_NICE).
bool make_fifo(int priority) {
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(0, &set);
  if (pthread_setaffinity_np(pthread_self(), sizeof set, &set) != 0) return false;
  sched_param p{};
  p.sched_priority = priority;
  return pthread_setschedparam(pthread_self(), SCHED_FIFO, &p) == 0;
}

// Absolute-deadline periodic sleep on CLOCK_MONOTONIC, as the motor thread sleeps.
struct Period {
  explicit Period(long period_ns) : ns(period_ns) { clock_gettime(CLOCK_MONOTONIC, &next); }
  void sleep() {
    next.tv_nsec += ns;
    if (next.tv_nsec >= 1'000'000'000) {
      next.tv_nsec -= 1'000'000'000;
      ++next.tv_sec;
    }
    clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, nullptr);
  }
  long ns;
  timespec next{};
};

struct Pair {
  std::uint64_t a;
  std::uint64_t b;  // always == ~a: a torn read would break it
};

TEST(Mailbox, ReaderNeverSeesTornValue) {
  Mailbox<Pair> box;
  Pair p{};
  EXPECT_FALSE(box.read(p));
  std::atomic<bool> done{false};
  std::thread writer([&] {
    for (std::uint64_t i = 1; i <= 500000; ++i) box.write(Pair{i, ~i});
    done = true;
  });
  std::uint64_t reads = 0;
  std::uint64_t prev = 0;
  while (!done || reads == 0) {  // at least one read, even if the writer finished first
    if (box.read(p)) {
      ASSERT_EQ(p.b, ~p.a);
      ASSERT_GE(p.a, prev);
      prev = p.a;
      ++reads;
    }
  }
  writer.join();
  ASSERT_TRUE(box.read(p));
  EXPECT_EQ(p.a, 500000u);
  EXPECT_EQ(box.version(), 500000u);
  EXPECT_GT(reads, 0u);
}

struct MailboxTestAccess {
  // A writer preempted (or dead) half-way through write(): seq odd, words half new.
  template <class T>
  static void freeze_mid_write(Mailbox<T>& box) {
    box.seq_.fetch_add(1, std::memory_order_relaxed);
    box.data_[0].store(0xdeadbeef, std::memory_order_release);
  }
};

TEST(Mailbox, ReadReturnsInBoundedTimeWhenTheWriterStopsMidWrite) {
  Mailbox<Pair> box;
  box.write(Pair{7, ~7ull});
  MailboxTestAccess::freeze_mid_write(box);
  Pair p{1, 2};
  // The old reader spun here for ever; this one gives up after kReadAttempts and leaves `out`
  // alone, so the caller keeps its last good copy.
  EXPECT_FALSE(box.read(p));
  EXPECT_EQ(p.a, 1u);
  EXPECT_EQ(p.b, 2u);
  EXPECT_EQ(box.busy_reads(), 1u);
  EXPECT_EQ(box.version(), 1u);  // the frozen write is not counted as done
}

TEST(Mailbox, HigherPriorityReaderOnTheWritersCoreNeverWaits) {
  static Mailbox<Pair> box;
  std::atomic<bool> stop{false}, fifo_refused{false};
  std::atomic<std::uint64_t> writes{0};
  std::thread writer([&] {
    if (!make_fifo(10)) fifo_refused = true;
    for (std::uint64_t i = 1; !stop.load(std::memory_order_relaxed); ++i) {
      box.write(Pair{i, ~i});
      writes.store(i, std::memory_order_relaxed);
    }
  });
  // The reads start once the writer has written: a read before its first write finds nothing,
  // neither consistent nor given up (1 in 2000 in a clean-clone run), which is not what is
  // tested. Waited for here, at normal priority: a FIFO 20 reader yielding on the writer's core
  // would never let the FIFO 10 writer run (sched_yield gives way only to its own priority), and
  // under ThreadSanitizer's slower start it hung so.
  while (writes.load(std::memory_order_relaxed) == 0) std::this_thread::yield();
  std::uint64_t reads = 0, consistent = 0;
  std::thread reader([&] {
    if (!make_fifo(20)) fifo_refused = true;
    // 2000 reads, each preempting the writer wherever it is.
    Period next(200'000);  // 0.2 ms: a motor loop 100x faster than the robot's
    for (int k = 0; k < 2000; ++k) {
      next.sleep();
      Pair p{};
      ++reads;
      if (box.read(p)) {
        if (p.b != ~p.a) break;  // torn: counted as inconsistent below
        ++consistent;
      }
    }
    stop = true;
  });
  reader.join();
  stop = true;
  writer.join();
  if (fifo_refused) GTEST_SKIP() << "SCHED_FIFO refused here (needs CAP_SYS_NICE)";
  EXPECT_EQ(reads, 2000u);  // it finished: no read waited for the preempted writer
  EXPECT_EQ(consistent + box.busy_reads(), reads);  // every read consistent or given up
  EXPECT_GT(writes.load(), 0u);
}

TEST(SpscQueue, HigherPriorityConsumerOnTheProducersCoreNeverWaits) {
  static SpscQueue<std::uint64_t, 64> q;
  std::atomic<bool> stop{false}, fifo_refused{false};
  std::thread producer([&] {
    if (!make_fifo(10)) fifo_refused = true;
    for (std::uint64_t i = 1; !stop.load(std::memory_order_relaxed); ++i) q.push(i);
  });
  std::uint64_t polls = 0, received = 0, last = 0;
  bool ordered = true;
  std::thread consumer([&] {
    if (!make_fifo(20)) fifo_refused = true;
    Period next(200'000);  // 0.2 ms: a motor loop 100x faster than the robot's
    for (int k = 0; k < 2000; ++k) {
      next.sleep();
      ++polls;
      std::uint64_t v = 0;
      for (int n = 0; n < 64 && q.pop(v); ++n) {  // bounded per poll, like a motor cycle
        ordered = ordered && v > last;
        last = v;
        ++received;
      }
    }
    stop = true;
  });
  consumer.join();
  stop = true;
  producer.join();
  if (fifo_refused) GTEST_SKIP() << "SCHED_FIFO refused here (needs CAP_SYS_NICE)";
  EXPECT_EQ(polls, 2000u);
  EXPECT_TRUE(ordered);
  EXPECT_GT(received, 0u);
}

}  // namespace relazy::app
