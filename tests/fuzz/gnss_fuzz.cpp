// libFuzzer target for the GNSS input chain (see gnss_fuzz_body.hpp). Built by
// tests/fuzz/CMakeLists.txt with clang, -fsanitize=fuzzer,address,undefined.
#include <cstddef>
#include <cstdint>

#include "tests/fuzz/gnss_fuzz_body.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return relazy::fuzz::gnss_fuzz_one(data, size);
}
