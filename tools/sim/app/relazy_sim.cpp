// relazy-sim: the robot's stand-in for hardware-in-the-loop tests and `make demo`.
//
//   relazy-sim --scenario tools/sim/scenarios/indoor_outdoor.yaml --mode teach
//
// It serves relazy's drivers exactly as the robot does: CiA 402 drives on a CAN bus
// (cannelloni-compatible UDP by default), a GNSS receiver writing NMEA into a pseudo-terminal,
// and a stereo camera publishing into the shared-memory ring. Defaults match config/sim.yaml.
// Exit status: 0 after a clean run or SIGINT/SIGTERM, 2 on a bad command line or scenario,
// 1 when an output cannot be opened.
#include <CLI/CLI.hpp>

#include <pthread.h>
#include <sched.h>
#include <atomic>

#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <exception>
#include <string>
#include <vector>

#include "tools/sim/world/day_layout.hpp"
#include "tools/sim/world/scenario.hpp"
#include "tools/sim/world/simulator.hpp"

namespace {

std::atomic<bool> g_stop{false};

extern "C" void on_signal(int) {
  g_stop.store(true);
}

// "2026-06-19T17:30:00Z" (UTC) or seconds since 1970; false when it is neither.
bool parse_utc(const std::string& text, double& out) {
  std::tm tm{};
  const char* end = strptime(text.c_str(), "%Y-%m-%dT%H:%M:%S", &tm);
  if (end != nullptr && (std::strcmp(end, "Z") == 0 || *end == '\0')) {
    out = static_cast<double>(timegm(&tm));
    return true;
  }
  char* num_end = nullptr;
  const double v = std::strtod(text.c_str(), &num_end);
  if (num_end != text.c_str() && *num_end == '\0' && std::isfinite(v) && v >= 0.0) {
    out = v;
    return true;
  }
  return false;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "relazy-sim: the simulated robot (drives on CAN, GNSS on a pty, stereo camera in "
      "shared memory)"};
  std::string scenario_path;
  std::string mode = "teach";
  relazy::sim::SimOptions opt;
  app.add_option("--scenario", scenario_path, "scenario YAML (tools/sim/scenarios/*.yaml)")
      ->required()
      ->check(CLI::ExistingFile);
  app.add_option("--mode", mode,
                 "teach: the simulator drives the route itself; repeat: the vehicle moves only "
                 "by the wheel speeds relazy commands")
      ->check(CLI::IsMember({"teach", "repeat"}))
      ->capture_default_str();
  app.add_option("--seed", opt.seed, "run seed (noise); the place comes from world.seed")
      ->capture_default_str();
  app.add_option("--realtime-factor", opt.realtime_factor,
                 "simulated seconds per wall second; <= 0 runs as fast as possible")
      ->capture_default_str();
  app.add_option("--duration", opt.duration_s,
                 "stop after this many simulated seconds (0: teach stops after the route, repeat "
                 "runs until SIGINT/SIGTERM)")
      ->capture_default_str();
  app.add_option("--linger", opt.linger_s, "teach: seconds standing still after the route end")
      ->capture_default_str();
  app.add_option("--teach-wait", opt.teach_wait_s,
                 "teach (autopilot): seconds standing still at the start before driving, so that "
                 "relazy started after the simulator teaches the route from its start")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 600.0));
  std::string teach_driver = "autopilot";
  app.add_option("--teach-driver", teach_driver,
                 "teach: autopilot (the simulator drives the route) or can (the vehicle moves "
                 "only by the wheel speeds relazy commands, e.g. from its joystick; ends with "
                 "--duration or a signal)")
      ->check(CLI::IsMember({"autopilot", "can"}))
      ->capture_default_str();
  app.add_option("--can", opt.can_uri,
                 "the drives' CAN bus (udp:LOCAL:PEER_HOST:PEER_PORT, "
                 "socketcan:IFACE, or none)")
      ->capture_default_str();
  app.add_option("--gnss-link", opt.gnss_link,
                 "symlink to the GNSS pseudo-terminal relazy opens (none: no pty)")
      ->capture_default_str();
  app.add_option("--gnss-log", opt.gnss_log, "also write the NMEA bytes to this file");
  app.add_option("--gnss-truth", opt.gnss_truth_csv,
                 "per GNSS epoch, the true and the reported antenna position (CSV: t,utc,quality,"
                 "antenna_x,antenna_y,reported_x,reported_y,...; world frame of --truth)");
  app.add_option("--camera-shm", opt.camera_shm, "stereo frame ring (shm:NAME, or none)")
      ->capture_default_str();
  app.add_option("--truth", opt.truth_csv, "ground truth CSV (t,x,y,yaw) at the plant rate");
  app.add_option("--lighting-scale", opt.lighting_scale,
                 "multiplies the scenario's outdoor lighting (1 midday, 0.1 night)")
      ->capture_default_str();
  std::string start_utc;
  app.add_option("--start-utc", start_utc,
                 "UTC at the start of the run (2026-06-19T17:30:00Z or seconds since 1970; "
                 "default: the scenario's start_utc_s): the GNSS time tags and the sky part of "
                 "the multipath follow it, so a repeat hours after the teach sees other biases")
      ->check([](const std::string& v) {
        double t = 0.0;
        return parse_utc(v, t) ? std::string() : "not an ISO 8601 UTC time or seconds: " + v;
      });
  std::vector<std::string> faults;
  app.add_option("--fault", faults,
                 "inject a fault, KIND@START[+DURATION][:ARG] in run seconds (repeatable): "
                 "drive-boot-late@T:N, drive-fault@T:N, tpdo-loss@T+D:N (N: 0 left, 1 right "
                 "drive), can-flood@T+D[:FRAMES_PER_STEP, default 35 = a saturated 1 Mbit/s bus, "
                 "which starves every frame the babbler at 0x1A1 outranks], "
                 "gnss-silent@T+D, gnss-unplug@T+D, camera-freeze@T+D, "
                 "camera-future@T[:SECONDS], camera-blind@T+D, host-stall@T+D");
  bool quiet = false;
  app.add_flag("--quiet", quiet, "no progress lines on stderr");
  int rt_priority = 30;
  app.add_option("--rt-priority", rt_priority,
                 "SCHED_FIFO priority of the stepping thread (drives, plant, GNSS) so that a busy "
                 "machine does not stall the emulated drives' heartbeats; 0: normal scheduling")
      ->capture_default_str()
      ->check(CLI::Range(0, 99));
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  opt.mode = mode == "repeat" ? relazy::sim::SimMode::repeat : relazy::sim::SimMode::teach;
  opt.verbose = !quiet;
  if (!start_utc.empty()) parse_utc(start_utc, opt.start_utc_s);
  opt.teach_from_can = teach_driver == "can";
  for (const std::string& f : faults) {
    std::string err;
    if (!opt.faults.add(f, &err)) {
      std::fprintf(stderr, "relazy-sim: %s\n", err.c_str());
      return 2;
    }
  }

  relazy::sim::Scenario scenario;
  try {
    scenario = relazy::sim::load_scenario(scenario_path);
  } catch (const relazy::sim::ScenarioError& e) {
    std::fprintf(stderr, "relazy-sim: %s\n", e.what());
    return 2;
  }

  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
  std::signal(SIGPIPE, SIG_IGN);

  try {
    relazy::sim::Simulator sim(scenario, opt);
    // After the constructor: the renderer thread it started keeps normal scheduling.
    if (rt_priority > 0 && opt.realtime_factor > 0.0) {  // never for as-fast-as-possible runs
      sched_param sp{};
      sp.sched_priority = rt_priority;
      const int err = pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp);
      if (err != 0 && !quiet)
        std::fprintf(stderr, "relazy-sim: no SCHED_FIFO %d (%s): stepping at normal priority\n",
                     rt_priority, std::strerror(err));
    }
    if (!quiet) {
      std::fprintf(stderr,
                   "relazy-sim: scenario '%s' (%s), %s, route %.1f m, seed %llu, CAN %s, GNSS %s, "
                   "camera %s\n",
                   scenario.name.c_str(), scenario.path.c_str(), mode.c_str(), sim.route().length(),
                   static_cast<unsigned long long>(opt.seed), opt.can_uri.c_str(),
                   opt.gnss_link.c_str(), opt.camera_shm.c_str());
    }
    {
      // The world of the run's day (tools/sim/world/day_layout.hpp), for the experiment's logs.
      const double utc = std::isfinite(opt.start_utc_s) ? opt.start_utc_s : scenario.start_utc_s;
      int movable = 0, displaced = 0, gone = 0;
      for (const relazy::sim::PlacedBox& p : relazy::sim::boxes_on_day(scenario, utc)) {
        movable += p.box.movable >= 0;
        displaced += p.displaced;
        gone += !p.present;
      }
      std::fprintf(stderr,
                   "relazy-sim: day %+lld of the scenario's layout: %d of %d movable objects "
                   "displaced, %d of them gone\n",
                   static_cast<long long>(relazy::sim::local_day(scenario, utc) -
                                          relazy::sim::local_day(scenario, scenario.layout_utc_s)),
                   displaced, movable, gone);
    }
    // Truth times are seconds since t = 0; relazy stamps frames on CLOCK_MONOTONIC. This line
    // lets a script put the two side by side (tools/experiment/dead_reckoning.py).
    std::fprintf(stderr, "relazy-sim: t0_mono_ns %lld\n",
                 static_cast<long long>(sim.mono_origin()));
    sim.run(g_stop);
    sim.print_summary(stderr);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "relazy-sim: %s\n", e.what());
    return 1;
  }
  return 0;
}
