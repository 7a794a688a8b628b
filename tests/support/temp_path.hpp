#pragma once
// temp_path(name): a file name in the test temp directory that is this process's own. ctest runs
// every test as its own process, two at a time (make test), and several builds of relazy may run
// their suites on one machine at once: a fixed name in /tmp would be shared between them.
#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <string>

namespace relazy::test {

inline std::string temp_path(const std::string& name) {
  static std::atomic<int> calls{0};
  return ::testing::TempDir() + std::to_string(::getpid()) + "_" + std::to_string(++calls) + "_" +
         name;
}

}  // namespace relazy::test
