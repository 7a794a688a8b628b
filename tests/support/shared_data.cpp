#include "tests/support/shared_data.hpp"

#include <cstdlib>
#include <filesystem>

namespace relazy::test {

std::string shared_data_dir() {
  if (const char* env = std::getenv("RELAZY_DATA_DIR"); env && *env) return env;
  return std::string(RELAZY_SOURCE_DIR) + "/../shared/data";
}

std::string shared_data_path(const std::string& rel) {
  std::string p = shared_data_dir() + "/" + rel;
  std::error_code ec;
  return std::filesystem::exists(p, ec) ? p : std::string{};
}

}  // namespace relazy::test
