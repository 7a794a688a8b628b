#pragma once
// Counts heap allocations made by the calling thread (the global operator new is replaced in
// tests/support/alloc_counter.cpp for every test binary).
//
//   relazy::test::AllocCounter c;   // starts counting
//   hot_loop();
//   EXPECT_EQ(c.count(), 0u);
#include <cstdint>

namespace relazy::test {

std::uint64_t thread_allocations();

class AllocCounter {
 public:
  AllocCounter() : start_(thread_allocations()) {}
  std::uint64_t count() const { return thread_allocations() - start_; }

 private:
  std::uint64_t start_;
};

}  // namespace relazy::test
