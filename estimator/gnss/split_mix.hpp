#pragma once
// SplitMix64 (Steele, Lea, Flood 2014): a small, fast, seedable generator for the GNSS window
// fits' RANSAC draws, which depend only on the seed (PathErrorConfig::ransac_seed), so a window
// fits the same way every time. Internal to estimator/gnss.
#include <cstdint>

namespace relazy::gnss::detail {

struct SplitMix64 {
  std::uint64_t state;
  std::uint64_t next() {
    std::uint64_t z = (state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  int below(int n) { return static_cast<int>(next() % static_cast<std::uint64_t>(n)); }
};

}  // namespace relazy::gnss::detail
