// relazy run --profile against relazy-sim (as sim_teach_repeat_test.cpp starts them, shorter): a
// teach, then a repeat that relazy drives, each writing its latency profile
// (src/app/latency_profile.hpp). The profile's counts must agree with the run itself — the
// statistics relazy prints, the map's vertices, the motor period over the run's duration — and
// with each other along the estimate chain; tools/latency/report.py must draw both files.
// Times are not asserted: they are the machine's.
#include <gtest/gtest.h>
#include <signal.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>

#include "estimator/map/map_store.hpp"
#include "tests/hil/hil_process.hpp"

namespace {

using namespace relazy::hil;

const std::string kBin = RELAZY_BINARY_DIR;
const std::string kSrc = RELAZY_SOURCE_DIR;

std::string read_text(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// The profile's histogram counts and counters, read with python3's json module (a reader
// independent of the writer), one "name value" line each: "h NAME COUNT" and "c NAME VALUE",
// plus "written WHY", "elapsed S" and "binsum NAME SUM" (the bins of each histogram added up).
struct Profile {
  std::map<std::string, unsigned long long> count, counter, binsum;
  std::string written;
  double elapsed_s = 0.0;
  bool ok = false;
};

Profile read_profile(const std::string& path) {
  const std::string py =
      "import json,sys\n"
      "d=json.load(open(sys.argv[1]))\n"
      "assert d['format']=='relazy-profile' and d['version']==1\n"
      "print('written',d['written']); print('elapsed',d['elapsed_s'])\n"
      "for h in d['histograms']:\n"
      "  assert h['unit']=='ns' and h['p50']<=h['p90']<=h['p99']<=h['max']\n"
      "  print('h',h['name'],h['count']); print('binsum',h['name'],sum(b[2] for b in h['bins']))\n"
      "for k,v in d['counters'].items(): print('c',k,v)\n";
  const std::string script = path + ".check.py";
  std::ofstream(script) << py;
  int status = 0;
  std::istringstream out(run_command("/usr/bin/python3 " + script + " " + path + " 2>&1", status));
  Profile p;
  p.ok = status == 0;
  std::string kind, name;
  while (out >> kind) {
    if (kind == "written") {
      out >> p.written;
    } else if (kind == "elapsed") {
      out >> p.elapsed_s;
    } else if (kind == "h" || kind == "c" || kind == "binsum") {
      unsigned long long v = 0;
      out >> name >> v;
      (kind == "h" ? p.count : kind == "c" ? p.counter : p.binsum)[name] = v;
    } else {
      p.ok = false;  // python's error text
      break;
    }
  }
  return p;
}

// "relazy teach: 123 frames (...), 45 keyframes, vertex 44" from relazy's closing statistics.
void closing_counts(const std::string& log, const char* mode, unsigned long long& frames,
                    unsigned long long& keyframes) {
  const std::string head = std::string("relazy ") + mode + ": ";
  const std::size_t at = log.rfind(head);
  ASSERT_NE(at, std::string::npos) << "no '" << head << "' line";
  ASSERT_EQ(std::sscanf(log.c_str() + at + head.size(), "%llu frames", &frames), 1);
  const std::size_t k = log.find(" keyframes, vertex", at);
  ASSERT_NE(k, std::string::npos);
  const std::size_t start = log.rfind(", ", k);
  ASSERT_EQ(std::sscanf(log.c_str() + start + 2, "%llu keyframes", &keyframes), 1);
}

TEST(Hil, ProfileCountsEveryStageOfTheRun) {
  if (!std::filesystem::exists(kBin + "/relazy-sim") || !std::filesystem::exists(kBin + "/relazy"))
    GTEST_SKIP() << "relazy or relazy-sim not built";
  const Rig rig(kBin, kSrc, "hil-profile");
  const std::string scenario = kSrc + "/tools/sim/scenarios/indoor_outdoor.yaml";
  const std::string map = rig.dir + "/map.db";
  const std::vector<std::string> endpoints = rig.sim_endpoints();
  auto sim_args = [&](std::vector<std::string> args) {
    args.insert(args.end(), endpoints.begin(), endpoints.end());
    return args;
  };

  // Teach, 10 s, localizing only.
  const std::string teach_profile = rig.dir + "/teach.json";
  pid_t sim = spawn(sim_args({kBin + "/relazy-sim", "--scenario", scenario, "--mode", "teach",
                              "--duration", "14", "--quiet"}),
                    rig.dir + "/sim-teach.log", kSrc);
  usleep(2'000'000);
  pid_t rel = spawn({kBin + "/relazy", "run", "--config", rig.config, "--mode", "teach",
                     "--no-drive", "--duration", "10", "--map", map, "--profile", teach_profile},
                    rig.dir + "/relazy-teach.log", kSrc);
  ASSERT_EQ(wait_exit(rel, 60), 0) << "see " << rig.dir << "/relazy-teach.log";
  wait_exit(sim, 30);
  {
    const Profile p = read_profile(teach_profile);
    ASSERT_TRUE(p.ok) << teach_profile << " is not a valid profile";
    EXPECT_EQ(p.written, "exit");
    EXPECT_GE(p.elapsed_s, 10.0);
    unsigned long long frames = 0, keyframes = 0;
    closing_counts(read_text(rig.dir + "/relazy-teach.log"), "teach", frames, keyframes);
    relazy::map::MapStore store(map, relazy::map::MapStore::Mode::read_only);
    ASSERT_GT(store.vertex_count(0), 3u);
    // Every keyframe counted: the map's vertices, the statistics, the profile's stage.
    EXPECT_EQ(p.counter.at("run.keyframes"), store.vertex_count(0));
    EXPECT_EQ(keyframes, store.vertex_count(0));
    EXPECT_EQ(p.count.at("e2e.capture_to_vertex"), store.vertex_count(0));
    // Every frame taken through each per-frame stage.
    EXPECT_EQ(p.counter.at("run.frames"), frames);
    // A real run, so the equalities say something; how many frames depends on the build's speed
    // (60-100 in the 10 s; 25 under ThreadSanitizer), which this test does not judge.
    EXPECT_GE(frames, 10u);
    EXPECT_EQ(p.count.at("localization.queue_wait"), frames);
    EXPECT_EQ(p.count.at("localization.frame"), frames);
    EXPECT_EQ(p.count.at("vo.total"), frames);
    EXPECT_EQ(p.count.at("vo.features"), frames);
    EXPECT_EQ(p.count.count("motor.cycle_time"), 0u) << "--no-drive has no motor thread";
    for (const auto& [name, n] : p.count) EXPECT_EQ(p.binsum.at(name), n) << name;
  }

  // Repeat, 16 s, relazy driving; a SIGUSR1 half-way writes the profile too.
  const std::string repeat_profile = rig.dir + "/repeat.json";
  const double duration_s = 16.0;
  sim = spawn(sim_args({kBin + "/relazy-sim", "--scenario", scenario, "--mode", "repeat",
                        "--duration", "24", "--quiet"}),
              rig.dir + "/sim-repeat.log", kSrc);
  usleep(2'000'000);
  rel = spawn({kBin + "/relazy", "run", "--config", rig.config, "--mode", "repeat", "--auto-resume",
               "--duration", "16", "--map", map, "--profile", repeat_profile},
              rig.dir + "/relazy-repeat.log", kSrc);
  usleep(8'000'000);
  kill(rel, SIGUSR1);
  usleep(1'000'000);
  const Profile mid = read_profile(repeat_profile);
  ASSERT_EQ(wait_exit(rel, 60), 0) << "see " << rig.dir << "/relazy-repeat.log";
  kill(sim, SIGINT);
  wait_exit(sim, 30);
  EXPECT_TRUE(mid.ok);
  EXPECT_EQ(mid.written, "signal");
  const Profile p = read_profile(repeat_profile);
  ASSERT_TRUE(p.ok) << repeat_profile << " is not a valid profile";
  EXPECT_EQ(p.written, "exit");
  EXPECT_GT(p.count.at("localization.frame"), mid.count.at("localization.frame"));
  unsigned long long frames = 0, keyframes = 0;
  const std::string log = read_text(rig.dir + "/relazy-repeat.log");
  closing_counts(log, "repeat", frames, keyframes);
  EXPECT_GE(frames, 10u);  // a real run (35 in the 16 s under ThreadSanitizer)
  EXPECT_EQ(p.counter.at("run.frames"), frames);
  EXPECT_EQ(p.counter.at("run.keyframes"), keyframes);
  // Every frame the camera thread read was queued, and taken, or skipped to stay current (or
  // still queued at the stop).
  EXPECT_GE(p.count.at("camera.capture_to_read"), frames + p.counter.at("run.skipped"));
  // Every frame gives an estimate; every keyframe is localized against the map.
  EXPECT_EQ(p.count.at("localization.queue_wait"), frames);
  EXPECT_EQ(p.count.at("localization.frame"), frames);
  EXPECT_EQ(p.count.at("e2e.capture_to_mailbox"), frames);
  EXPECT_EQ(p.count.at("e2e.read_to_mailbox"), frames);
  EXPECT_EQ(p.count.at("localization.keyframe"), keyframes);
  EXPECT_GT(keyframes, 0u);
  // The motor thread: one wake-up and one cycle time per cycle, a period between two cycles,
  // and about duration / period cycles (plus the shutdown ramp after the duration).
  const unsigned long long cycles = p.counter.at("motor.cycles");
  const double period_s = static_cast<double>(p.counter.at("motor.period_ns")) * 1e-9;
  EXPECT_EQ(p.count.at("motor.wakeup_latency"), cycles);
  EXPECT_EQ(p.count.at("motor.cycle_time"), cycles);
  EXPECT_EQ(p.count.at("motor.period_jitter"), cycles - 1);
  EXPECT_GE(static_cast<double>(cycles + p.counter.at("motor.overruns")),
            0.9 * duration_s / period_s);
  EXPECT_LE(static_cast<double>(cycles), (duration_s + 6.0) / period_s);
  // The chain's last stages are recorded together, once per estimate that reached the bus.
  const unsigned long long to_can = p.count.at("e2e.capture_to_can");
  EXPECT_GT(to_can, 0u);
  EXPECT_LE(to_can, p.counter.at("motor.estimates"));
  EXPECT_LE(p.counter.at("motor.estimates"), frames);
  EXPECT_EQ(p.count.at("motor.mailbox_to_take"), to_can);
  EXPECT_EQ(p.count.at("motor.take_to_can"), to_can);
  for (const auto& [name, n] : p.count) EXPECT_EQ(p.binsum.at(name), n) << name;

  // The report draws both files (a PNG with something in it).
  const std::string png = rig.dir + "/profile.png";
  int status = 0;
  const std::string out =
      run_command("/usr/bin/python3 " + kSrc + "/tools/latency/report.py " + teach_profile + " " +
                      repeat_profile + " -o " + png + " 2>&1",
                  status);
  EXPECT_EQ(status, 0) << out;
  ASSERT_TRUE(std::filesystem::exists(png)) << out;
  EXPECT_GT(std::filesystem::file_size(png), 10'000u);
  EXPECT_NE(out.find("e2e.capture_to_can"), std::string::npos) << out;
}

}  // namespace
