// The fuzz target's body (tests/fuzz/gnss_fuzz_body.hpp) run on a fixed-seed set of mutated real
// captures, so every `make test` exercises it; the libFuzzer run itself is tests/fuzz/run.sh.
// Besides not crashing (the body aborts on a fix with garbage fields), the whole run must make
// no heap allocation: framer, decoders and assembler work in fixed memory.
#include <gtest/gtest.h>

#include <filesystem>
#include <random>
#include <vector>

#include "tests/fuzz/gnss_fuzz_body.hpp"
#include "tests/hal/gnss/capture_util.hpp"
#include "tests/support/alloc_counter.hpp"
#include "tests/support/shared_data.hpp"

namespace relazy::hal::gnss {
namespace {

namespace fs = std::filesystem;

TEST(GnssFuzzReplay, FixedSeedMutationsOfRealCapturesNeitherCrashNorAllocate) {
  RELAZY_REQUIRE_DATA("gnss/gpsd");
  std::vector<std::vector<std::uint8_t>> seeds;
  for (const char* dir : {"gnss/gpsd", "gnss/novatel"}) {
    const std::string d = relazy::test::shared_data_path(dir);
    if (d.empty()) continue;
    for (const auto& e : fs::directory_iterator(d))
      if (e.path().extension() != ".chk" && e.path().extension() != ".JSON")
        seeds.push_back(test::read_file(e.path().string()));
  }
  ASSERT_GE(seeds.size(), 10u);

  std::mt19937 rng(20260313);  // fixed seed: the same inputs on every run
  constexpr int kInputs = 3000;
  std::vector<std::vector<std::uint8_t>> inputs;
  inputs.reserve(kInputs);
  for (int i = 0; i < kInputs; ++i) {
    const auto& s = seeds[rng() % seeds.size()];
    const std::size_t len = 2 + rng() % 3000;
    const std::size_t at = s.size() > len ? rng() % (s.size() - len) : 0;
    std::vector<std::uint8_t> in(
        s.begin() + static_cast<std::ptrdiff_t>(at),
        s.begin() + static_cast<std::ptrdiff_t>(std::min(s.size(), at + len)));
    in.insert(in.begin(), static_cast<std::uint8_t>(i & 7));  // every mode of the body
    const int mutations = static_cast<int>(rng() % 8);
    for (int m = 0; m < mutations && in.size() > 2; ++m) {
      const std::size_t p = 1 + rng() % (in.size() - 1);
      switch (rng() % 4) {
        case 0:
          in[p] ^= static_cast<std::uint8_t>(1u << (rng() % 8));
          break;
        case 1:
          in[p] = static_cast<std::uint8_t>(rng());
          break;
        case 2:
          in.erase(in.begin() + static_cast<std::ptrdiff_t>(p));
          break;
        default:
          in.insert(in.begin() + static_cast<std::ptrdiff_t>(p), static_cast<std::uint8_t>(rng()));
          break;
      }
    }
    inputs.push_back(std::move(in));
  }

  fuzz::gnss_fuzz_one(inputs[0].data(), inputs[0].size());  // first call: function statics
  relazy::test::AllocCounter allocs;
  for (const auto& in : inputs) fuzz::gnss_fuzz_one(in.data(), in.size());
  EXPECT_EQ(allocs.count(), 0u);
}

}  // namespace
}  // namespace relazy::hal::gnss
