// librelazy_malloc_count.so (tools/alloc) on a process whose allocations are known: this test
// binary runs itself again (MallocCount.Child, only with RELAZY_MALLOC_COUNT_CHILD set) with the
// counter preloaded. There a thread named mc-worker makes exactly the calls below while the
// counter is armed (raise() of the arm and disarm signals: handled before raise returns), one
// named mc-quiet makes none, and both make some before arming. The report must say so, per
// thread name, with the calls' sites.
#include <gtest/gtest.h>
#include <malloc.h>
#include <pthread.h>
#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>

#include "tests/support/process.hpp"

namespace {

const std::string kBin = RELAZY_BINARY_DIR;

// Keeps the compiler from eliding an allocation whose memory is not otherwise used.
void escape(void* p) {
  asm volatile("" : : "g"(p) : "memory");
}

__attribute__((noinline)) void allocate_known_set() {
  void* p = std::malloc(100);  // 1: 100 bytes
  escape(p);
  p = std::realloc(p, 300);  // 2: 300
  escape(p);
  std::free(p);
  p = std::calloc(4, 25);  // 3: 100
  escape(p);
  std::free(p);
  void* q = nullptr;
  if (posix_memalign(&q, 64, 128) == 0) escape(q);  // 4: 128
  std::free(q);
  p = aligned_alloc(64, 256);  // 5: 256
  escape(p);
  std::free(p);
  p = memalign(32, 64);  // 6: 64
  escape(p);
  std::free(p);
  p = valloc(10);  // 7: 10
  escape(p);
  std::free(p);
  int* a = new int[8];  // 8: 32 (libstdc++'s operator new calls malloc)
  escape(a);
  delete[] a;
}
constexpr unsigned long long kCalls = 8, kBytes = 100 + 300 + 100 + 128 + 256 + 64 + 10 + 32;

TEST(MallocCount, Child) {
  if (!std::getenv("RELAZY_MALLOC_COUNT_CHILD"))
    GTEST_SKIP() << "the child half of MallocCount.CountsEveryAllocatorCallOfEachThreadWhileArmed";
  std::atomic<int> stage{0};
  std::thread worker([&] {
    pthread_setname_np(pthread_self(), "mc-worker");
    escape(std::malloc(1000));  // before arming: not counted per site
    stage = 1;
    while (stage.load() != 2) usleep(1000);
    allocate_known_set();
    stage = 3;
  });
  std::thread quiet([&] {
    pthread_setname_np(pthread_self(), "mc-quiet");
    escape(std::malloc(1000));
    while (stage.load() != 4) usleep(1000);
  });
  while (stage.load() != 1) usleep(1000);
  usleep(20'000);  // mc-quiet has allocated and is waiting
  raise(SIGRTMIN + 4);
  stage = 2;
  while (stage.load() != 3) usleep(1000);
  raise(SIGRTMIN + 5);
  stage = 4;
  worker.join();
  quiet.join();
}

struct Line {
  unsigned long long allocations = 0, bytes = 0, before = 0;
  int sites = -1;
  std::string stacks;
};

// The report's block of the thread named `name` (sites -1: no such thread).
Line thread_line(const std::string& report, const std::string& name) {
  std::istringstream in(report);
  std::string line;
  Line out;
  bool inside = false;
  while (std::getline(in, line)) {
    if (line.rfind("thread ", 0) == 0) {
      if (inside) break;
      int tid = 0;
      char n[64] = {};
      unsigned long long frees = 0;
      Line l;
      inside = std::sscanf(line.c_str(),
                           "thread %d %63s allocations %llu bytes %llu frees %llu before %llu "
                           "sites %d",
                           &tid, n, &l.allocations, &l.bytes, &frees, &l.before, &l.sites) == 7 &&
               name == n;
      if (inside) out = l;
    } else if (inside) {
      out.stacks += line + "\n";
    }
  }
  return out;
}

TEST(MallocCount, CountsEveryAllocatorCallOfEachThreadWhileArmed) {
  const std::string lib = kBin + "/librelazy_malloc_count.so";
  if (!std::filesystem::exists(lib)) GTEST_SKIP() << lib << " not built";
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  GTEST_SKIP() << "a sanitizer's own allocator replaces malloc: the counter cannot be preloaded";
#endif
  const std::string report = testing::TempDir() + "malloc-count-" + std::to_string(getpid());
  const std::string self = std::filesystem::read_symlink("/proc/self/exe");
  const relazy::test::CommandResult r = relazy::test::run_command(
      "RELAZY_MALLOC_COUNT_CHILD=1 RELAZY_MALLOC_COUNT_REPORT='" + report + "' LD_PRELOAD='" + lib +
      "' '" + self + "' --gtest_filter=MallocCount.Child 2>&1");
  ASSERT_EQ(r.status, 0) << r.out;
  std::ifstream in(report);
  std::stringstream text;
  text << in.rdbuf();
  std::filesystem::remove(report);
  ASSERT_NE(text.str().find("relazy_malloc_count 1\n"), std::string::npos) << text.str();
  ASSERT_NE(text.str().find("\nend\n"), std::string::npos) << "report cut short";

  const Line worker = thread_line(text.str(), "mc-worker");
  EXPECT_EQ(worker.allocations, kCalls) << text.str();
  EXPECT_EQ(worker.bytes, kBytes);
  EXPECT_GE(worker.before, 1u);  // the 1000 bytes before arming
  EXPECT_GE(worker.sites, 1);
  // Each site's stack reaches the function that called the allocator (dladdr: the test binary's
  // dynamic symbols may not name it, but the object and offset are always there).
  EXPECT_NE(worker.stacks.find(self), std::string::npos) << worker.stacks;

  const Line quiet = thread_line(text.str(), "mc-quiet");
  EXPECT_EQ(quiet.sites, 0) << "mc-quiet not in the report:\n" << text.str();
  EXPECT_EQ(quiet.allocations, 0u);
}

}  // namespace
