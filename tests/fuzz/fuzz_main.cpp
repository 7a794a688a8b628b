// The libFuzzer entry points of one target, built once per body by tests/fuzz/CMakeLists.txt
// with RELAZY_FUZZ_BODY (the header), RELAZY_FUZZ_ONE (its body function) and RELAZY_FUZZ_SEEDS
// (its seed generator) defined. With RELAZY_FUZZ_WRITE_SEEDS=DIR in the environment the target
// first writes its seeds into DIR (tests/fuzz/run.sh passes DIR as a corpus directory too);
// RELAZY_DATA_DIR points the seed generators at ../shared/data.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include RELAZY_FUZZ_BODY

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  const char* dir = std::getenv("RELAZY_FUZZ_WRITE_SEEDS");
  if (!dir) return 0;
  relazy::fuzz::SeedContext ctx;
  const char* data = std::getenv("RELAZY_DATA_DIR");
  ctx.source_dir = RELAZY_SOURCE_DIR;
  ctx.data_dir = data ? data : ctx.source_dir + "/../shared/data";
  std::filesystem::create_directories(dir);
  const relazy::fuzz::Seeds seeds = relazy::fuzz::RELAZY_FUZZ_SEEDS(ctx);
  for (std::size_t i = 0; i < seeds.size(); ++i) {
    char name[32];
    std::snprintf(name, sizeof name, "/seed-%03zu", i);
    relazy::fuzz::ScratchDir::write(std::string(dir) + name, std::span(seeds[i]));
  }
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return relazy::fuzz::RELAZY_FUZZ_ONE(data, size);
}
