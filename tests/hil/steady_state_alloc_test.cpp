// No steady-state allocation, proven for the whole executable (DESIGN.md section 3, issue 15):
// relazy run teaches and then repeats against relazy-sim, as in sim_teach_repeat_test.cpp, with
// librelazy_malloc_count.so (tools/alloc) preloaded. The counter sees every malloc, calloc,
// realloc, posix_memalign, aligned_alloc, memalign and valloc of the process, per thread, so what
// OpenCV, SQLite and libpng allocate is counted as well as operator new. After a warm-up the test
// arms it (SIGRTMIN+4) and, some seconds later, disarms it (SIGRTMIN+5); each side of the window
// it asks relazy for its statistics (SIGUSR1) to know how many frames, fixes, motor cycles,
// records and vertex reads the window held.
//
// Every thread loop of DESIGN.md section 3 that runs (camera, gnss, localization, motor, map I/O,
// recorder) must make no allocation in the window, except at a site of kAllowed below, each
// named, bounded per event and explained. Any other allocation fails the test with its call
// stack (symbolized with addr2line). The main thread (the supervisor's 10 Hz loop, which
// answers SIGUSR1 by printing) is reported, not asserted.
#include <gtest/gtest.h>
#include <signal.h>
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "tests/hil/hil_process.hpp"

namespace {

using namespace relazy::hil;

const std::string kBin = RELAZY_BINARY_DIR;
const std::string kSrc = RELAZY_SOURCE_DIR;

// ---- the counter's report (format: tools/alloc/malloc_count.cpp)
struct Frame {
  std::string object, offset, symbol;
};
struct Site {
  unsigned long long count = 0, bytes = 0;
  std::vector<Frame> frames;
  std::string text;  // symbolized, one line a function (inlined ones too), innermost first
};
struct ThreadAllocs {
  int tid = 0;
  std::string name;
  unsigned long long allocations = 0, bytes = 0;
  bool overflowed = false;
  std::vector<Site> sites;
};
struct AllocReport {
  double window_s = 0.0;
  std::vector<ThreadAllocs> threads;
};

AllocReport read_report(const std::string& path) {
  AllocReport r;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    char name[64] = {};
    unsigned long long a = 0, b = 0, f = 0, before = 0;
    int tid = 0, sites = 0;
    if (std::sscanf(line.c_str(), "window %lf", &r.window_s) == 1) continue;
    if (std::sscanf(line.c_str(),
                    "thread %d %63s allocations %llu bytes %llu frees %llu before %llu sites %d",
                    &tid, name, &a, &b, &f, &before, &sites) == 7) {
      ThreadAllocs t;
      t.tid = tid;
      t.name = name;
      t.allocations = a;
      t.bytes = b;
      t.overflowed = line.find(" overflowed") != std::string::npos;
      r.threads.push_back(t);
    } else if (std::sscanf(line.c_str(), "  site %llu %llu", &a, &b) == 2 && !r.threads.empty()) {
      Site s;
      s.count = a;
      s.bytes = b;
      r.threads.back().sites.push_back(s);
    } else if (line.rfind("      ", 0) == 0 && !r.threads.empty() &&
               !r.threads.back().sites.empty()) {
      std::istringstream ss(line);
      Frame fr;
      ss >> fr.object >> fr.offset;
      std::getline(ss, fr.symbol);
      if (!fr.symbol.empty() && fr.symbol[0] == ' ') fr.symbol.erase(0, 1);
      r.threads.back().sites.back().frames.push_back(fr);
    }
  }
  return r;
}

// Every frame through addr2line (one call per object), inlined functions and source lines too.
void symbolize(AllocReport& r) {
  std::map<std::string, std::set<std::string>> wanted;
  for (const auto& t : r.threads)
    for (const auto& s : t.sites)
      for (const auto& f : s.frames)
        if (f.object != "?") wanted[f.object].insert(f.offset);
  std::map<std::pair<std::string, std::string>, std::string> names;
  for (const auto& [object, offsets] : wanted) {
    std::string cmd = "addr2line -a -f -C -i -e '" + object + "'";
    for (const auto& o : offsets) cmd += " " + o;
    int status = 0;
    std::istringstream out(run_command(cmd + " 2>/dev/null", status));
    std::string line, at, text;
    auto flush = [&] {
      if (!at.empty()) names[{object, at}] = text;
      text.clear();
    };
    bool function_line = true;
    while (std::getline(out, line)) {
      if (line.rfind("0x", 0) == 0) {
        flush();
        // addr2line prints the address zero-padded: back to the report's form.
        char buf[32];
        std::snprintf(buf, sizeof buf, "0x%llx", std::strtoull(line.c_str(), nullptr, 16));
        at = buf;
        function_line = true;
        continue;
      }
      if (function_line) {
        text += "    " + line;
      } else {
        text += " at " +
                line.substr(
                    line.find_last_of('/') == std::string::npos ? 0 : line.find_last_of('/') + 1) +
                "\n";
      }
      function_line = !function_line;
    }
    flush();
  }
  for (auto& t : r.threads)
    for (auto& s : t.sites)
      for (const auto& f : s.frames) {
        const auto it = names.find({f.object, f.offset});
        const bool known =
            it != names.end() && it->second.find("?? at") != 0 && it->second.find("    ??") != 0;
        s.text +=
            known ? it->second : "    " + f.symbol + " in " + f.object + "+" + f.offset + "\n";
      }
}

// ---- relazy's own counters, from the statistics it prints (runtime.cpp print_stats)
struct Counts {
  unsigned long long frames = 0, keyframes = 0, fixes = 0, cycles = 0, records = 0, reads = 0;
};

std::vector<Counts> read_stats(const std::string& log, const char* mode) {
  std::ifstream in(log);
  std::string line;
  std::vector<Counts> out;
  const std::string head = std::string("relazy ") + mode + ": ";
  while (std::getline(in, line)) {
    unsigned long long v = 0;
    if (line.rfind(head, 0) == 0) {
      out.emplace_back();
      std::sscanf(line.c_str() + head.size(), "%llu frames", &out.back().frames);
      const auto k = line.find("), ");
      if (k != std::string::npos)
        std::sscanf(line.c_str() + k + 3, "%llu keyframes", &out.back().keyframes);
    } else if (out.empty()) {
      continue;
    } else if (std::sscanf(line.c_str(), "  gnss: %llu fixes", &v) == 1) {
      out.back().fixes = v;
    } else if (std::sscanf(line.c_str(), "motor: cycles=%llu", &v) == 1) {
      out.back().cycles = v;
    } else if (std::sscanf(line.c_str(), "  map I/O: %llu vertices read ahead", &v) == 1) {
      out.back().reads = v;
    } else if (line.rfind("  record ", 0) == 0) {
      const auto c = line.find(": ");
      if (c != std::string::npos)
        std::sscanf(line.c_str() + c + 2, "%llu records", &out.back().records);
    }
  }
  return out;
}

// ---- what may allocate in steady state, and how much
enum class Per { keyframe, vertex_read };

struct Allowed {
  const char* thread;
  const char* site;  // a function in the symbolized stack
  Per per;
  double max_per;  // allocations at this site per event, at most
  const char* why;
};

// Each entry is a cause left in place, once per keyframe or per vertex read (never per frame),
// with a bound of about twice what it takes; the test prints what each took.
const Allowed kAllowed[] = {
    {"relazy-localize", "relazy::vision::WindowBundleAdjuster::adjust", Per::keyframe, 40,
     "the window bundle adjustment rebuilds its solver structure for the keyframe's new "
     "landmarks (estimator/solver: SchurComplementSolver::set_structure's adjacency and block "
     "vectors, the reduced system's LLT, Solver::ensure_workspace); ~19 per keyframe. To go: "
     "the structure sized at start-up for window_keyframes x max_features."},
    {"relazy-mapwr", "relazy::map::MapStore::", Per::keyframe, 64,
     "teach: the new vertex's SQLite transaction (statement parsing, row and page buffers), on "
     "the map writer thread that exists to keep it (and its sync) off the localization thread; "
     "~34 per keyframe."},
    {"relazy-mapio", "relazy::map::MapStore::", Per::vertex_read, 24,
     "repeat: SQLite reading a teach vertex ahead of the robot (result rows, page cache), on the "
     "map I/O thread that exists to keep this off the real-time loops; ~9 per vertex read."},
};

struct Loop {
  const char* thread;
  const char* per;  // what one iteration of its loop is
  const char* plural;
  unsigned long long Counts::*events;
};

const Loop kLoops[] = {
    {"relazy-camera", "frame", "frames", &Counts::frames},
    {"relazy-localize", "frame", "frames", &Counts::frames},
    {"relazy-gnss", "fix", "fixes", &Counts::fixes},
    {"relazy-motor", "cycle", "cycles", &Counts::cycles},
    {"relazy-mapio", "vertex read", "vertex reads", &Counts::reads},
    {"relazy-mapwr", "vertex written", "vertices written", &Counts::keyframes},
    {"relazy-record", "record", "records", &Counts::records},
};

// Runs relazy (mode teach or repeat) under the counter against a running simulator, arming it at
// `arm_s` and disarming at `disarm_s` after its start; checks every loop and prints the numbers.
void check_run(const std::string& dir, const std::string& mode,
               const std::vector<std::string>& args, int arm_s, int disarm_s,
               const std::set<std::string>& required) {
  const std::string report_path = dir + "/alloc-" + mode + ".txt";
  const std::string log = dir + "/relazy-" + mode + ".log";
  std::filesystem::remove(report_path);
  const pid_t rel = spawn(args, log, kSrc,
                          {"LD_PRELOAD=" + kBin + "/librelazy_malloc_count.so",
                           "RELAZY_MALLOC_COUNT_REPORT=" + report_path});
  usleep(static_cast<useconds_t>(arm_s) * 1'000'000);
  kill(rel, SIGRTMIN + 4);
  kill(rel, SIGUSR1);
  usleep(static_cast<useconds_t>(disarm_s - arm_s) * 1'000'000);
  kill(rel, SIGRTMIN + 5);
  kill(rel, SIGUSR1);
  ASSERT_EQ(wait_exit(rel, 90), 0) << "see " << log;

  const std::vector<Counts> stats = read_stats(log, mode.c_str());
  ASSERT_GE(stats.size(), 3u) << "relazy printed no statistics at the window's ends (" << log
                              << ")";
  Counts window;
  for (auto field : {&Counts::frames, &Counts::keyframes, &Counts::fixes, &Counts::cycles,
                     &Counts::records, &Counts::reads})
    window.*field = stats[1].*field - stats[0].*field;
  AllocReport report = read_report(report_path);
  ASSERT_GT(report.window_s, 0.8 * (disarm_s - arm_s)) << "no armed window in " << report_path;
  ASSERT_GT(window.frames,
            5u * static_cast<unsigned>(disarm_s - arm_s))  // the simulator's camera: 10 Hz
      << "relazy processed too few frames in the window (" << log << ")";
  symbolize(report);

  std::set<std::string> seen;
  for (const Loop& loop : kLoops) {
    unsigned long long allocations = 0, bytes = 0, allowed = 0;
    bool present = false;
    std::map<const Allowed*, unsigned long long> taken;
    std::string unexplained;
    for (const ThreadAllocs& t : report.threads) {
      if (t.name != loop.thread) continue;
      present = true;
      allocations += t.allocations;
      bytes += t.bytes;
      EXPECT_FALSE(t.overflowed) << t.name << ": more distinct sites than the counter keeps";
      for (const Site& s : t.sites) {
        const Allowed* why = nullptr;
        for (const Allowed& a : kAllowed)
          if (loop.thread == std::string(a.thread) && s.text.find(a.site) != std::string::npos)
            why = &a;
        if (why) {
          taken[why] += s.count;
          allowed += s.count;
        } else {
          unexplained += "  " + std::to_string(s.count) + " allocations, " +
                         std::to_string(s.bytes) + " bytes, at\n" + s.text;
        }
      }
    }
    if (!present) {
      EXPECT_EQ(required.count(loop.thread), 0u) << loop.thread << " not seen in " << report_path;
      continue;
    }
    seen.insert(loop.thread);
    const unsigned long long events = window.*loop.events;
    const auto per = [&](unsigned long long n) {
      return events ? static_cast<double>(n) / static_cast<double>(events) : 0.0;
    };
    std::printf(
        "alloc %s %s: %.2f allocations per %s outside the allow-list (%llu in %.1f s, "
        "%llu %s); at allowed sites %llu (%.2f per %s, %llu bytes in all)\n",
        mode.c_str(), loop.thread, per(allocations - allowed), loop.per, allocations - allowed,
        report.window_s, events, loop.plural, allowed, per(allowed), loop.per, bytes);
    EXPECT_EQ(allocations - allowed, 0u)
        << mode << ", " << loop.thread << ": allocations in steady state at\n"
        << unexplained;
    for (const auto& [a, n] : taken) {
      const unsigned long long per_events =
          a->per == Per::keyframe ? window.keyframes : window.reads;
      std::printf("  allowed: %llu at %s (%.1f per %s over %llu): %s\n", n, a->site,
                  per_events ? static_cast<double>(n) / static_cast<double>(per_events) : 0.0,
                  a->per == Per::keyframe ? "keyframe" : "vertex read", per_events, a->why);
      EXPECT_LE(static_cast<double>(n), a->max_per * static_cast<double>(per_events))
          << a->site << " on " << a->thread << " beyond its bound";
    }
  }
  for (const std::string& r : required) EXPECT_EQ(seen.count(r), 1u) << r << " did not run";
  for (const ThreadAllocs& t : report.threads)
    if (t.name == "relazy")
      std::printf("alloc %s main thread (not asserted): %llu allocations in the window\n",
                  mode.c_str(), t.allocations);
}

TEST(Hil, NoThreadLoopAllocatesInSteadyState) {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  GTEST_SKIP() << "a sanitizer's own allocator replaces malloc: the counter cannot be preloaded";
#endif
  for (const char* f : {"/relazy", "/relazy-sim", "/librelazy_malloc_count.so"})
    if (!std::filesystem::exists(kBin + f)) GTEST_SKIP() << kBin << f << " not built";
  if (std::system("command -v addr2line >/dev/null") != 0)
    GTEST_SKIP() << "addr2line (binutils) is not installed: the allocation sites cannot be named";
  const Rig rig(kBin, kSrc, "hil-alloc");
  const std::string map = rig.dir + "/map.db";
  const std::string scenario = kSrc + "/tools/sim/scenarios/indoor_outdoor.yaml";
  auto sim = [&](const std::string& mode, int duration) {
    std::vector<std::string> a = {
        kBin + "/relazy-sim",     "--scenario", scenario, "--mode", mode, "--duration",
        std::to_string(duration), "--quiet"};
    for (const auto& e : rig.sim_endpoints()) a.push_back(e);
    return spawn(a, rig.dir + "/sim-" + mode + ".log", kSrc);
  };

  // Teach (the simulator's autopilot drives; recording the inputs): warm-up 8 s, window 16 s.
  pid_t s = sim("teach", 32);
  usleep(2'000'000);
  check_run(rig.dir, "teach",
            {kBin + "/relazy", "run", "--config", rig.config, "--mode", "teach", "--no-drive",
             "--duration", "26", "--map", map, "--record", rig.dir + "/teach.rlog"},
            8, 24,
            {"relazy-camera", "relazy-localize", "relazy-gnss", "relazy-mapwr", "relazy-record"});
  wait_exit(s, 30);
  if (HasFatalFailure()) return;

  // Repeat (relazy drives): warm-up 12 s (localized, driving), window 18 s.
  s = sim("repeat", 40);
  usleep(2'000'000);
  check_run(rig.dir, "repeat",
            {kBin + "/relazy", "run", "--config", rig.config, "--mode", "repeat", "--auto-resume",
             "--duration", "32", "--map", map, "--record", rig.dir + "/repeat.rlog"},
            12, 30,
            {"relazy-camera", "relazy-localize", "relazy-gnss", "relazy-motor", "relazy-mapio",
             "relazy-record"});
  kill(s, SIGINT);
  wait_exit(s, 30);
}

}  // namespace
