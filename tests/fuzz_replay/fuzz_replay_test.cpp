// The libFuzzer targets' bodies (tests/fuzz/*_body.hpp) compiled with g++ and run in `make test`:
//   RegressionInputs   every committed crasher of tests/fuzz/regressions/<target>/ (inputs that
//                      once crashed a parser or broke an invariant; they must now pass the body)
//   SeedsAndMutations  each target's seeds, then a fixed-seed set of random mutations of them (the
//                      same inputs on every run), so every parser meets broken input in every test
//                      run even where nobody runs `make fuzz`
// A body aborts on a crash or a broken invariant, which fails the test. The seeds must mostly be
// accepted (they are what relazy itself writes, or real data) and the mutations must reach both
// outcomes, accepted and refused (for the CiA 402 master: all drives enabled, or not), or the
// body no longer exercises the parser. The real-time decoders (cannelloni datagrams, CAN frame
// text, the CiA 402 master) must not allocate at all.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "tests/fuzz/calibration_body.hpp"
#include "tests/fuzz/can_text_body.hpp"
#include "tests/fuzz/cannelloni_body.hpp"
#include "tests/fuzz/cia402_body.hpp"
#include "tests/fuzz/config_body.hpp"
#include "tests/fuzz/input_log_body.hpp"
#include "tests/fuzz/map_body.hpp"
#include "tests/fuzz/png_body.hpp"
#include "tests/fuzz/shm_ring_body.hpp"
#include "tests/support/alloc_counter.hpp"
#include "tests/support/shared_data.hpp"

namespace relazy::fuzz {
namespace {

namespace fs = std::filesystem;

struct Target {
  const char* name;
  int (*one)(const std::uint8_t*, std::size_t);
  Seeds (*seeds)(const SeedContext&);
  int mutations;     // fixed-seed mutated inputs per run (each target takes ~1 s)
  int max_edits;     // byte edits per mutated input
  std::size_t keep;  // leading mode bytes the mutator leaves alone
  bool allocation_free;
  double min_seed_accept;  // fraction of the unmutated seeds the parser must accept
};

const Target kTargets[] = {
    {"cannelloni", cannelloni_fuzz_one, cannelloni_seeds, 20000, 6, 1, true, 1.0},
    {"can_text", can_text_fuzz_one, can_text_seeds, 5000, 3, 0, true, 1.0},
    {"cia402", cia402_fuzz_one, cia402_seeds, 400, 6, 1, true, 0.6},
    {"input_log", input_log_fuzz_one, input_log_seeds, 2000, 4, 1, false, 1.0},
    {"map", map_fuzz_one, map_seeds, 300, 4, 1, false, 0.3},
    {"config", config_fuzz_one, config_seeds, 600, 3, 0, false, 1.0},
    {"calibration", calibration_fuzz_one, calibration_seeds, 300, 3, 1, false, 1.0},
    {"shm_ring", shm_ring_fuzz_one, shm_ring_seeds, 600, 4, 1, false, 0.5},
    {"png", png_fuzz_one, png_seeds, 800, 3, 1, false, 1.0},
};

SeedContext context() {
  return {relazy::test::shared_data_dir(), RELAZY_SOURCE_DIR};
}

class FuzzReplay : public ::testing::TestWithParam<Target> {};

TEST_P(FuzzReplay, RegressionInputs) {
  const Target& t = GetParam();
  const fs::path dir = fs::path(RELAZY_SOURCE_DIR) / "tests/fuzz/regressions" / t.name;
  std::vector<fs::path> files;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec))
    if (e.is_regular_file() && e.path().filename() != "README.md") files.push_back(e.path());
  if (files.empty())
    GTEST_SKIP() << "no regression inputs in " << dir << ": the fuzzer found nothing in " << t.name;
  std::sort(files.begin(), files.end());
  for (const fs::path& f : files) {
    SCOPED_TRACE(f.string());
    const std::vector<std::uint8_t> in = read_file_bytes(f);
    ASSERT_FALSE(in.empty());
    t.one(in.data(), in.size());  // aborts (fails the test) if the bug is back
  }
  SUCCEED() << files.size() << " inputs replayed";
}

TEST_P(FuzzReplay, SeedsAndMutations) {
  const Target& t = GetParam();
  const Seeds seeds = t.seeds(context());
  ASSERT_FALSE(seeds.empty());
  const std::uint64_t before = accepted_count();
  for (const auto& s : seeds) t.one(s.data(), s.size());
  const std::uint64_t seeds_accepted = accepted_count() - before;
  EXPECT_GE(static_cast<double>(seeds_accepted), t.min_seed_accept * seeds.size())
      << seeds_accepted << " of " << seeds.size() << " seeds accepted";

  std::mt19937 rng(20261218);  // fixed: the same inputs on every run
  std::vector<std::vector<std::uint8_t>> inputs;
  inputs.reserve(static_cast<std::size_t>(t.mutations));
  for (int i = 0; i < t.mutations; ++i)
    inputs.push_back(
        mutate(seeds[static_cast<std::size_t>(i) % seeds.size()], rng, t.max_edits, t.keep));
  const std::uint64_t start = accepted_count();
  relazy::test::AllocCounter allocs;
  for (const auto& in : inputs) t.one(in.data(), in.size());
  if (t.allocation_free) {
    EXPECT_EQ(allocs.count(), 0u) << t.name << " allocated";
  }
  const std::uint64_t accepted = accepted_count() - start;
  EXPECT_GT(accepted, 0u) << "no mutated input got through the parser";
  EXPECT_LT(accepted, inputs.size()) << "every mutated input was accepted: nothing was refused";
}

INSTANTIATE_TEST_SUITE_P(Parsers, FuzzReplay, ::testing::ValuesIn(kTargets),
                         [](const ::testing::TestParamInfo<Target>& i) {
                           return std::string(i.param.name);
                         });

}  // namespace
}  // namespace relazy::fuzz
