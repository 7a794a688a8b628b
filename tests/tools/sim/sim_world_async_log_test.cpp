// AsyncFile, the simulator's logs written off the stepping thread (tools/sim/world/async_log.hpp):
// every byte appended arrives in order, flush() means "in the file", and the destructor writes
// what is left; PiMutex is a working mutex with priority inheritance.
#include <gtest/gtest.h>
#include <pthread.h>
#include <unistd.h>

#include <fstream>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>

#include "tools/sim/world/async_log.hpp"

namespace relazy::sim {
namespace {

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string temp_path(const char* tag) {
  return "/tmp/relazy-async-log-" + std::to_string(::getpid()) + "-" + tag;
}

TEST(AsyncFile, EveryLineArrivesInOrderAndFlushMeansWritten) {
  const std::string path = temp_path("order");
  std::string expected;
  {
    AsyncFile f(path, "w", 5);
    for (int i = 0; i < 50000; ++i) {
      f.printf("%d,%.5f\n", i, i * 0.005);
      char line[64];
      std::snprintf(line, sizeof line, "%d,%.5f\n", i, i * 0.005);
      expected += line;
      if (i == 25000) {
        f.flush();  // everything so far is in the file now, while appends go on
        EXPECT_EQ(slurp(path), expected);
      }
    }
    f.append("end\n", 4);
    expected += "end\n";
  }  // the destructor writes the rest
  EXPECT_EQ(slurp(path), expected);
  std::remove(path.c_str());
}

TEST(AsyncFile, AnOutputThatCannotBeOpenedIsAnError) {
  EXPECT_THROW(AsyncFile("/nonexistent-dir/truth.csv", "w"), std::runtime_error);
}

TEST(PiMutex, ExcludesLikeAMutex) {
  PiMutex m;
  long counter = 0;
  auto work = [&] {
    for (int i = 0; i < 100000; ++i) {
      std::lock_guard<PiMutex> lock(m);
      ++counter;
    }
  };
  std::thread a(work), b(work);
  a.join();
  b.join();
  EXPECT_EQ(counter, 200000);
}

}  // namespace
}  // namespace relazy::sim
