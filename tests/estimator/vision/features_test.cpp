// The binary descriptor's Hamming distance against a bit-by-bit count (the independent
// computation): random descriptors, the extremes, and single differing bits in every word.
#include <gtest/gtest.h>

#include <cstdint>
#include <random>

#include "estimator/vision/features.hpp"

namespace {

using relazy::vision::Descriptor;
using relazy::vision::hamming;

int bit_by_bit(const Descriptor& a, const Descriptor& b) {
  int n = 0;
  for (int bit = 0; bit < 256; ++bit) {
    const std::uint64_t m = std::uint64_t{1} << (bit & 63);
    n += ((a[static_cast<std::size_t>(bit >> 6)] ^ b[static_cast<std::size_t>(bit >> 6)]) & m) != 0;
  }
  return n;
}

TEST(Hamming, EqualsABitByBitCount) {
  std::mt19937_64 rng(7);
  for (int trial = 0; trial < 20000; ++trial) {
    Descriptor a, b;
    for (auto& w : a) w = rng();
    // Sparse and dense differences as well as independent words.
    for (std::size_t k = 0; k < 4; ++k) {
      const std::uint64_t r = rng();
      b[k] = trial % 3 == 0 ? a[k] ^ (r & rng() & rng()) : trial % 3 == 1 ? ~a[k] ^ (r & rng()) : r;
    }
    ASSERT_EQ(hamming(a, b), bit_by_bit(a, b)) << "trial " << trial;
  }
}

TEST(Hamming, ExtremesAndSingleBits) {
  const Descriptor zero{}, ones{~0ULL, ~0ULL, ~0ULL, ~0ULL};
  EXPECT_EQ(hamming(zero, zero), 0);
  EXPECT_EQ(hamming(ones, ones), 0);
  EXPECT_EQ(hamming(zero, ones), 256);
  for (int bit = 0; bit < 256; ++bit) {
    Descriptor d{};
    d[static_cast<std::size_t>(bit >> 6)] = std::uint64_t{1} << (bit & 63);
    EXPECT_EQ(hamming(zero, d), 1) << bit;
    EXPECT_EQ(hamming(ones, d), 255) << bit;
  }
}

}  // namespace
