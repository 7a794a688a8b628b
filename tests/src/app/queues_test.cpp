#include <gtest/gtest.h>

#include <cstdint>
#include <thread>

#include "src/app/mailbox.hpp"
#include "src/app/spsc_queue.hpp"
#include "tests/support/alloc_counter.hpp"

namespace relazy::app {

TEST(SpscQueue, FullQueueDropsOldestAndCounts) {
  SpscQueue<int, 4> q;
  for (int i = 1; i <= 6; ++i) q.push(i);
  EXPECT_EQ(q.dropped(), 2u);
  int v = 0;
  std::vector<int> got;
  while (q.pop(v)) got.push_back(v);
  EXPECT_EQ(got, (std::vector<int>{3, 4, 5, 6}));
}

TEST(SpscQueue, TwoThreadsDeliverInOrderWithoutAllocating) {
  static SpscQueue<std::uint32_t, 1024> q;
  constexpr std::uint32_t kN = 200000;
  std::uint64_t consumer_allocs = 0;
  std::uint32_t last = 0;
  bool ordered = true;
  std::uint32_t received = 0;
  std::thread consumer([&] {
    test::AllocCounter c;
    std::uint32_t v = 0;
    while (last < kN) {
      if (q.pop(v)) {
        ordered = ordered && v > last;
        last = v;
        ++received;
      }
    }
    consumer_allocs = c.count();
  });
  test::AllocCounter producer_allocs;
  for (std::uint32_t i = 1; i <= kN; ++i) q.push(i);
  const auto produced_allocs = producer_allocs.count();
  consumer.join();
  EXPECT_TRUE(ordered);  // drops may skip values, never reorder them
  EXPECT_EQ(received + q.dropped(), kN);
  EXPECT_EQ(produced_allocs, 0u);
  EXPECT_EQ(consumer_allocs, 0u);
}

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

}  // namespace relazy::app
