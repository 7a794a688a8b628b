// Hardware-in-the-loop fault injection (issue 16): relazy drives the simulated robot along a
// taught route while relazy-sim does to it what robot hardware does — a drive that boots late,
// a drive fault, lost drive feedback (TPDO), a foreign node saturating the CAN bus, a frozen camera, a frame stamped in the
// future, the GNSS receiver's cable pulled — and relazy's own test hook makes its estimates NaN
// while they claim to be safe. After each, the robot must come to a ramped stop within the distance
// its stop condition states (README, "Safety: stop conditions"), stay stopped, and drive on after
// the operator's explicit resume (SIGUSR2). Measured from the simulator's ground truth, not from
// what relazy says about itself.
#include <gtest/gtest.h>

#include <signal.h>
#include <time.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "estimator/map/map_store.hpp"
#include "tests/hil/hil_process.hpp"

namespace {

using namespace relazy::hil;

const std::string kBin = RELAZY_BINARY_DIR;
const std::string kSrc = RELAZY_SOURCE_DIR;

double wall_s() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

// Speed and distance along the ground-truth track.
struct Track {
  std::vector<TruthSample> s;
  std::vector<double> dist;  // cumulative
  explicit Track(std::vector<TruthSample> samples) : s(std::move(samples)), dist(s.size(), 0.0) {
    for (std::size_t i = 1; i < s.size(); ++i)
      dist[i] = dist[i - 1] + std::hypot(s[i].x - s[i - 1].x, s[i].y - s[i - 1].y);
  }
  std::size_t at(double t) const {
    std::size_t lo = 0, hi = s.size();
    while (lo + 1 < hi) {
      const std::size_t mid = (lo + hi) / 2;
      (s[mid].t <= t ? lo : hi) = mid;
    }
    return lo;
  }
  double distance(double t0, double t1) const { return dist[at(t1)] - dist[at(t0)]; }
  double speed(double t) const { return distance(t - 0.05, t + 0.05) / 0.1; }
  // First time >= t0 from which the robot stays within 1 cm for 0.5 s; < 0 if never.
  double rest_from(double t0, double t_end) const {
    for (double t = t0; t < t_end; t += 0.05)
      if (distance(t, t + 0.5) < 0.01) return t;
    return -1.0;
  }
};

struct Injected {
  std::string fault;    // relazy-sim --fault
  double t;             // when it begins (run seconds)
  double resume_t;      // when the operator resumes (SIGUSR2)
  bool drive_reaction;  // the drives' own deceleration stops the robot (not relazy's ramp)
  bool stops = true;    // false: a stated degraded mode, relazy drives on
  bool in_sim = true;   // false: relazy's test hook (--test-nan-estimate), not relazy-sim's
};

TEST(HilSafety, EveryInjectedFaultEndsInARampedStopAndResumeDrivesOn) {
  if (!std::filesystem::exists(kBin + "/relazy-sim") || !std::filesystem::exists(kBin + "/relazy"))
    GTEST_SKIP() << "relazy or relazy-sim not built";
  const Rig rig(kBin, kSrc, "hil-safety");
  const std::string scenario = kSrc + "/tools/sim/scenarios/indoor_outdoor.yaml";
  const std::string map = rig.dir + "/map.db";
  auto sim_args = [&](std::vector<std::string> args) {
    const auto e = rig.sim_endpoints();
    args.insert(args.end(), e.begin(), e.end());
    return args;
  };

  // Teach 56 s of the route (the simulator's autopilot drives, relazy only maps), into the
  // building: the repeat below spends about 35 s stopped.
  pid_t sim = spawn(sim_args({kBin + "/relazy-sim", "--scenario", scenario, "--mode", "teach",
                              "--duration", "60", "--quiet", "--truth", rig.dir + "/teach.csv"}),
                    rig.dir + "/sim-teach.log", kSrc);
  usleep(2'000'000);
  pid_t rel = spawn({kBin + "/relazy", "run", "--config", rig.config, "--mode", "teach",
                     "--no-drive", "--duration", "56", "--map", map},
                    rig.dir + "/relazy-teach.log", kSrc);
  ASSERT_EQ(wait_exit(rel, 100), 0) << "see " << rig.dir << "/relazy-teach.log";
  wait_exit(sim, 30);

  // Repeat with one fault after another. The right drive boots 8 s into the run, after relazy:
  // nothing may turn before it is up.
  constexpr double kBootLate = 8.0;
  const std::vector<Injected> faults = {
      // A drive fault or a drive without feedback: every drive is held at zero at once (one
      // track must not drive on alone), so the drives' own profile deceleration stops it.
      {"drive-fault@16:0", 16.0, 20.0, true},
      {"tpdo-loss@28+1:1", 28.0, 32.0, true},
      // A foreign node saturating the bus (relazy-sim arbitrates as CAN does): relazy's
      // acceptance filters keep its frames out of the motor loop, but it wins every slot from
      // relazy's RPDOs and heartbeat and from the drives' heartbeats. Nothing relazy sends
      // arrives, so the stop is the drives' own: their heartbeat consumer's quick stop (0x6007),
      // while relazy latches the drives' lost heartbeats.
      {"can-flood@39+1.5", 39.0, 44.0, true},
      {"camera-freeze@51+2", 51.0, 56.0, false},
      // One frame stamped 30 s ahead is refused where it enters (src/app/frame_stamp_gate.hpp)
      // and the robot drives on; a camera whose every stamp is wrong gives no estimate at all,
      // which is estimate-stale (the camera-freeze case above covers a camera that stops).
      {"camera-future@63", 63.0, 67.0, false, false},
      // Estimates with a NaN that still claim to be safe (relazy's hook, in relazy's clock, which
      // starts about 2 s after the simulator's): the motor thread refuses them, whatever the
      // localizer's flag says, and tracks again after the resume.
      {"nan-estimate", 72.0, 78.0, false, true, false},
      // The receiver's cable pulled for 5 s (inside the building, where vision localizes): the
      // port hangs up, relazy reopens it when it is back, and drives on meanwhile.
      {"gnss-unplug@84+5", 84.0, 90.0, false, false},
  };
  std::vector<std::string> args = {kBin + "/relazy-sim",
                                   "--scenario",
                                   scenario,
                                   "--mode",
                                   "repeat",
                                   "--duration",
                                   "96",
                                   "--quiet",
                                   "--truth",
                                   rig.dir + "/repeat.csv",
                                   "--fault",
                                   "drive-boot-late@8:1"};
  for (const Injected& f : faults) {
    if (!f.in_sim) continue;
    args.push_back("--fault");
    args.push_back(f.fault);
  }
  sim = spawn(sim_args(args), rig.dir + "/sim-repeat.log", kSrc);
  const double sim_start = wall_s();
  usleep(2'000'000);
  rel = spawn({kBin + "/relazy", "run", "--config", rig.config, "--mode", "repeat", "--auto-resume",
               "--duration", "93", "--map", map, "--test-nan-estimate", "70+3"},
              rig.dir + "/relazy-repeat.log", kSrc);
  for (const Injected& f : faults) {
    const double wait = sim_start + f.resume_t - wall_s();
    if (wait > 0) usleep(static_cast<useconds_t>(wait * 1e6));
    kill(rel, SIGUSR2);  // the operator's explicit resume, once the fault has cleared
  }
  ASSERT_EQ(wait_exit(rel, 120), 0) << "see " << rig.dir << "/relazy-repeat.log";
  kill(sim, SIGINT);
  wait_exit(sim, 30);

  const Track track(read_truth(rig.dir + "/repeat.csv"));
  ASSERT_GT(track.s.size(), 1000u);
  // Both drives held at zero until the late one is up (before its boot and its SDO set-up).
  EXPECT_LT(track.distance(0.0, kBootLate + 0.5), 0.02)
      << "a track turned while the other drive was still booting";

  // The stated bound (README's table): detection within estimate_timeout_s (1 s) at the 1 m/s
  // the robot may drive, plus the ramp at stop_decel_mps2 (1 m/s^2) from 1 m/s.
  constexpr double kStopWithinM = 1.0 * 1.0 + 0.5 * 1.0 * 1.0 / 1.0;
  for (const Injected& f : faults) {
    SCOPED_TRACE(f.fault);
    const double v0 = track.distance(f.t - 1.0, f.t);
    ASSERT_GT(v0, 0.15) << "the robot was not driving when " << f.fault
                        << " began (did the previous resume work?)";
    if (!f.stops) {
      const double on = track.distance(f.t, f.t + 3.0);
      std::printf("HIL safety: %-20s driving %.2f m/s, drove on %.2f m in 3 s\n", f.fault.c_str(),
                  v0, on);
      EXPECT_GT(on, 1.5) << f.fault << " should not stop the robot";
      continue;
    }
    const double rest = track.rest_from(f.t, f.resume_t);
    ASSERT_GT(rest, 0.0) << "the robot did not stop before the resume at " << f.resume_t << " s";
    const double stop_m = track.distance(f.t, rest);
    std::printf("HIL safety: %-20s driving %.2f m/s, at rest %.2f s later after %.2f m\n",
                f.fault.c_str(), v0, rest - f.t, stop_m);
    EXPECT_LE(stop_m, kStopWithinM + 0.1);
    // A ramp, not a slam: the deceleration stays near stop_decel_mps2 (the faulted drive's own
    // quick stop is the drive's business).
    if (!f.drive_reaction) {
      double worst = 0.0;
      for (double t = f.t; t < rest; t += 0.1)
        worst = std::max(worst, (track.speed(t) - track.speed(t + 0.1)) / 0.1);
      EXPECT_LT(worst, 2.0) << "deceleration of " << worst << " m/s^2 is not a ramped stop";
    }
    // Stopped means stopped: latched until the operator resumes. (The simulator's clock starts
    // a few hundred ms after this test's estimate of it, so its resume lands that much earlier.)
    EXPECT_LT(track.distance(rest, f.resume_t - 0.7), 0.02) << "it moved again before the resume";
    // And the resume drives on, ramping up from zero.
    EXPECT_GT(track.distance(f.resume_t, f.resume_t + 4.0), 0.3)
        << "the resume at " << f.resume_t << " s did not drive on";
  }
  // relazy says what it refused (its statistics on exit).
  std::ifstream log(rig.dir + "/relazy-repeat.log");
  std::stringstream text;
  text << log.rdbuf();
  EXPECT_NE(text.str().find("1 refused for a future"), std::string::npos)
      << "the future-stamped frame was not counted as refused (see relazy-repeat.log)";
  unsigned long long fixes = 0, dropped = 0, disconnects = 0, opens = 0;
  const std::size_t g = text.str().find("  gnss: ");
  ASSERT_NE(g, std::string::npos) << "no GNSS statistics in relazy-repeat.log";
  ASSERT_EQ(std::sscanf(text.str().c_str() + g,
                        "  gnss: %llu fixes, %llu dropped, %llu disconnects, %llu opens", &fixes,
                        &dropped, &disconnects, &opens),
            4);
  EXPECT_GE(disconnects, 1u) << "the pulled cable was not noticed";
  EXPECT_GE(opens, 2u) << "the receiver was not reopened after it came back";

  // The flood met relazy's acceptance filters (all 35 x 200 x 1.5 s of it) and never took the
  // motor loop's per-cycle bound; on the wire it starved frames both ways.
  unsigned long long limited = 0, filtered = 0;
  unsigned filters = 0;
  const std::size_t m = text.str().find("rx_limited_cycles=");
  ASSERT_NE(m, std::string::npos) << "no motor statistics in relazy-repeat.log";
  ASSERT_EQ(std::sscanf(text.str().c_str() + m, "rx_limited_cycles=%llu rx_filters=%u rx_filtered=%llu",
                        &limited, &filters, &filtered),
            3);
  EXPECT_EQ(limited, 0u);
  EXPECT_EQ(filters, 2u);
  EXPECT_GE(filtered, 10000u);
  std::ifstream sim_log(rig.dir + "/sim-repeat.log");
  std::stringstream sim_text;
  sim_text << sim_log.rdbuf();
  unsigned long long starved_relazy = 0, starved_drives = 0;
  const std::size_t a = sim_text.str().find("lost arbitration to the flood: ");
  ASSERT_NE(a, std::string::npos) << "no fault statistics in sim-repeat.log";
  ASSERT_EQ(std::sscanf(sim_text.str().c_str() + a,
                        "lost arbitration to the flood: %llu of relazy's frames, %llu of the drives'",
                        &starved_relazy, &starved_drives),
            2);
  EXPECT_GT(starved_relazy, 0u);
  EXPECT_GT(starved_drives, 0u);
}

}  // namespace
