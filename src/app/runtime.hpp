#pragma once
// Runtime: relazy as a service (`relazy run`): the threads of DESIGN.md section 3 wired together.
// Each thread is a stage of src/app/runtime_stages.hpp; run_runtime (runtime.cpp) opens them,
// starts them in the order the data flows, supervises and stops them in reverse.
//
//   camera ──StereoFrame slot──► localization ──EstimateMail (seqlock)──► motor ──CAN──► drives
//   gnss   ──GnssFix──────────►      ▲                                     │
//                                    └────────── WheelOdometry ◄────────────┘
//
// camera: StereoSource::read() into the source's fixed frame pool, slot index pushed to an SPSC
//   queue (pool back-pressure: when localization holds every slot the source drops the frame and
//   counts it). gnss: GnssThread (serial port, reconnect). localization: in timestamp order,
//   GNSS fixes up to each frame's time, then the frame, through TeachSession (teach: a vertex per
//   keyframe, committed at once) or RepeatSession (repeat: T_qm per frame, published to the
//   motor thread). motor: MotorThread (CiA 402 master, path tracker, safety, 50 Hz).
//
// joystick: JoystickThread per device (joystick.device, safety.deadman_device; one thread when
//   they are the same), JoystickState mailboxes read by the motor thread. control: ControlServer
//   on runtime.control_socket (`relazy ctl stop|resume|status`), talking to the motor thread's
//   atomics only.
//
// Service behaviour: sd_notify READY=1 once every thread runs, WATCHDOG=1 while the localization
// loop is alive (WatchdogSec= in the unit), STATUS= with the mode and vertex. SIGTERM/SIGINT: an
// orderly stop, motors first: a latched stop ramps the robot to zero and the motor thread runs
// the drives' shutdown while camera and localization still run (nothing it reads goes stale),
// then the other threads stop and the map is closed. SIGUSR1: every latency histogram and
// counter to stdout (and, with --profile FILE, to FILE). SIGUSR2 (or `relazy ctl resume`): resume
// driving after a safety stop (the explicit command the safety logic waits for). umask 027: maps,
// logs and sockets are not readable by others. Optional mlockall and SCHED_FIFO priorities / CPU
// affinity per thread from the configuration.
//
// Recording (--record LOG, or a new file in runtime.log_dir): the localization thread records
// exactly what it feeds the estimator, in that order — each GNSS fix as it is merged, the wheel
// odometry passed with a frame, the frame, then the estimate (repeat) or the vertex (teach) it
// gave — through an InputRecorder (src/app/input_recorder.hpp: fixed slots, a lock-free queue,
// a writer thread doing the file I/O; a full pool drops and counts, never blocks). The log's
// header holds the mode, the configuration text, the teach run and the camera calibration, so
// `relazy replay` (src/app/replay.hpp) can rebuild the same estimator.
#include <cstdint>
#include <string>

#include "src/app/config.hpp"
#include "src/app/localization_pipeline.hpp"

namespace relazy::app {

struct RuntimeOptions {
  RunMode mode = RunMode::repeat;
  std::string map_path;         // empty: config.map.path
  std::uint32_t teach_run = 0;  // repeat: which teach run to follow
  bool append = false;          // teach: add a run to a map that already holds runs
  bool drive = true;            // start the motor thread (needs can.bus and can.drives)
  bool auto_resume = false;     // release the power-up safety latch once the drives are enabled
  double duration_s = 0.0;      // stop after this long (0: until a signal or end of stream)
  std::string record_path;      // input log to create; empty: a new file in config.runtime.log_dir
                                // when that is set, else no recording
  std::string profile_path;     // --profile: every latency histogram and counter written here
                                // (at start, on SIGUSR1, at exit; src/app/latency_profile.hpp)
  std::string config_text;      // the configuration as loaded (recorded); empty: re-read the file
  std::string version;          // relazy's version (recorded)
  // Test hook (hardware-in-the-loop tests only; the service never sets it): every estimate the
  // localization thread publishes from nan_estimate_from_s to nan_estimate_to_s after start-up
  // gets a NaN in T_qm while still claiming `safe`, so the test proves that the motor thread,
  // not the localizer's own flag, stops the robot. Both 0: off.
  double nan_estimate_from_s = 0.0;
  double nan_estimate_to_s = 0.0;
};

// Keeps runtime.log_dir within its budget: deletes the oldest relazy-*.rlog files of `dir` until
// the rest plus `reserve_bytes` (the coming log) fit in `max_bytes`. Returns how many it deleted.
int prune_input_logs(const std::string& dir, std::uint64_t max_bytes, std::uint64_t reserve_bytes);

// Runs until stopped; returns the process exit code. Errors at start-up (config, map, devices)
// are printed with their file/device and give exit code 2.
int run_runtime(const RelazyConfig& config, const RuntimeOptions& options);

}  // namespace relazy::app
