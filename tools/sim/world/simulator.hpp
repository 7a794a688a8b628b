#pragma once
// Simulator: relazy-sim's main loop — the robot relazy cannot tell from the real one.
//
// Each plant step (scenario plant.rate_hz, >= 100 Hz) it
//   1. receives CAN frames from relazy and hands them to the emulated CiA 402 drives
//      (tools/sim/drive_emulator.hpp), advances the drives;
//   2. takes the wheel speeds: in repeat from the drives' actual motor velocity (the only way
//      the vehicle moves), in teach from the autopilot driving the taught route;
//   3. integrates the skid-steer plant and logs the ground truth (t, x, y, yaw) to CSV;
//   4. at the GNSS rate computes an NMEA epoch for the state at its time tag, and writes into the
//      pseudo-terminal the bytes of earlier epochs whose time on the serial line has come
//      (latency 30-150 ms, then a burst at the baud rate);
//   5. at the camera rate renders the stereo pair and publishes it to the shared-memory ring.
//
// Time: run time t advances by the plant step; with realtime_factor F > 0 the loop sleeps so
// that t runs F times wall time (F = 1 for relazy in the loop), with F <= 0 it runs as fast as it
// can (tests). Timestamps given to the drives and the camera ring are CLOCK_MONOTONIC of the
// start plus t. Given the scenario, mode and seed, every output byte is reproducible (repeat:
// as long as relazy's commands are).
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "tools/sim/world/async_log.hpp"
#include "tools/sim/world/autopilot.hpp"
#include "tools/sim/world/bus_arbitration.hpp"
#include "tools/sim/world/faults.hpp"
#include "tools/sim/world/gnss_receiver.hpp"
#include "tools/sim/world/plant.hpp"
#include "tools/sim/world/route.hpp"
#include "tools/sim/world/scenario.hpp"
#include "tools/sim/world/serial_line.hpp"

namespace relazy::hal::can {
class CanBus;
}
namespace relazy::hal::camera {
class ShmFrameRingWriter;
}

namespace relazy::sim {

class DriveEmulator;
class DriveNetwork;
class PtyLink;
class StereoRenderer;

enum class SimMode : std::uint8_t { teach, repeat };

struct SimOptions {
  SimMode mode = SimMode::teach;
  std::uint64_t seed = 1;
  double realtime_factor = 1.0;  // <= 0: as fast as possible
  double duration_s = 0.0;       // 0: teach ends with the route (+ linger_s); repeat runs on
  double linger_s = 2.0;         // teach: keep publishing, standing still, after the route end
  double teach_wait_s = 0.0;     // teach (autopilot): stand still at the start this long first
  // teach: who drives. false: the autopilot follows the route (and back-drives the drives, a
  // person pushing the robot); true: the plant moves only by the wheel speeds relazy commands on
  // CAN, as in repeat (a person teaching with relazy's joystick), from the teach start pose.
  bool teach_from_can = false;
  std::string can_uri = "udp:20001:127.0.0.1:20000";  // "none": no CAN
  std::string gnss_link = "/tmp/relazy-sim-gnss";     // "none": no pty
  std::string camera_shm = "shm:relazy-sim";          // "none": no rendering
  std::string truth_csv;                              // empty: no ground-truth log
  std::string gnss_log;                               // copy of the NMEA bytes (tests)
  // Per epoch, what the receiver reported against the truth (CSV, header in simulator.cpp):
  // the error relazy's GNSS terms see, for tools/experiment/tracking.py. Empty: none.
  std::string gnss_truth_csv;
  double lighting_scale = 1.0;
  // UTC of t = 0 (s since 1970); NaN: the scenario's start_utc_s. The sky part of the GNSS
  // multipath and the NMEA time tags follow it.
  double start_utc_s = std::numeric_limits<double>::quiet_NaN();
  bool verbose = true;   // progress on stderr every 10 s of run time
  FaultSchedule faults;  // --fault: what the hardware does to relazy (faults.hpp)
};

struct SimStats {
  double t_s = 0.0;
  std::uint64_t steps = 0;
  std::uint64_t can_frames_rx = 0;
  std::uint64_t gnss_epochs = 0, gnss_no_fix = 0, gnss_float = 0, gnss_fixed = 0;
  std::uint64_t gnss_bytes = 0;                       // NMEA bytes out of the serial line so far
  std::uint64_t gnss_unplugs = 0;                     // gnss-unplug windows begun (the pty closed)
  std::uint64_t gnss_outage = 0, gnss_wrong_fix = 0;  // no fix outdoors; wrong fixes reported fixed
  std::uint64_t faults_applied = 0;     // fault events fired (boot, drive fault, future frame)
  std::uint64_t flood_frames_sent = 0;  // can-flood frames put on the bus
  std::uint64_t starved_rx = 0;  // relazy's frames that lost arbitration to a saturating flood
  std::uint64_t starved_tx = 0;  // the drives' frames that did
  std::uint64_t frames_rendered = 0;
  std::uint64_t frames_dropped = 0;  // real time: a capture replaced while the renderer was busy
  double render_ms_total = 0.0, render_ms_max = 0.0;
  double late_s_max = 0.0;  // worst lag behind the real-time schedule
  // Real time: lags over kMaxCatchUpS the clock slipped by instead of catching up (run()).
  std::uint64_t slips = 0;
  double slipped_s = 0.0;
  double distance_m = 0.0;
};

class Simulator {
 public:
  // Throws std::runtime_error (with the URI/path) when an output cannot be opened.
  Simulator(const Scenario& scenario, const SimOptions& options);
  ~Simulator();

  // Runs until `stop` is set, the duration passes, or (teach) the route is done.
  void run(const std::atomic<bool>& stop);
  // One plant step (the loop body without the pacing).
  void step();
  bool done() const;

  const SkidSteerPlant& plant() const { return plant_; }
  const Route& route() const { return route_; }
  const GnssReceiverSim& gnss() const { return gnss_; }
  SimStats stats() const;  // a consistent copy (the camera thread updates its part)
  double time() const { return t_; }
  // CLOCK_MONOTONIC-based time of the current step (what the drives and the camera are given).
  std::int64_t mono_now() const { return mono_at(t_); }
  std::int64_t mono_origin() const { return t0_mono_; }  // t = 0 on CLOCK_MONOTONIC, ns
  // Real time: a step later than this behind its schedule is not caught up (see run()).
  static constexpr double kMaxCatchUpS = 0.02;
  void print_summary(std::FILE* out) const;

 private:
  std::int64_t mono_at(double t) const;
  void wheel_speeds_from_drives(double& left, double& right) const;
  void gnss_epoch();
  void apply_faults(std::int64_t now);
  void camera_frame();
  // One capture for the renderer: the pose and light at the capture time.
  struct RenderJob {
    Eigen::Matrix4d T_world_left = Eigen::Matrix4d::Identity();
    double light = 1.0;
    std::uint64_t noise_seed = 0;
    std::int64_t t_mono = 0;
    double t_sensor = 0.0;
    bool frozen = false;  // camera-freeze: the last image again, with this job's stamps
    bool blind = false;   // camera-blind: the lens covered, the sensor's dark noise only
  };
  void render_and_publish(const RenderJob& job);
  void render_loop();

  Scenario scenario_;  // own copy: the GNSS model and renderer refer to it
  SimOptions opt_;
  Route route_;
  SkidSteerPlant plant_;
  TeachAutopilot autopilot_;
  GnssReceiverSim gnss_;
  TerrainField terrain_;  // tilts the camera as the vehicle rolls and pitches
  SerialLine gnss_line_;  // the epochs leave with the receiver's latency, at the baud rate
  std::unique_ptr<hal::can::CanBus> bus_;
  std::unique_ptr<DriveEmulator> left_drive_, right_drive_;
  std::unique_ptr<ArbitratedBus> drive_bus_;  // bus_ as the drives see it (arbitration)
  std::unique_ptr<DriveNetwork> network_;
  std::unique_ptr<PtyLink> pty_;
  std::unique_ptr<StereoRenderer> renderer_;
  std::unique_ptr<hal::camera::ShmFrameRingWriter> ring_;
  std::vector<std::uint8_t> left_img_, right_img_;
  // Real time (realtime_factor > 0): the camera renders on its own thread, so a slow frame never
  // delays the CAN loop; a capture that arrives while the last one is still rendering replaces
  // the waiting one (counted). As fast as possible: frames render inline, none is dropped.
  std::thread render_thread_;
  // Priority inheritance: the stepping thread (SCHED_FIFO in relazy-sim) shares it with the
  // renderer (normal priority) and must not wait behind whatever preempts the renderer.
  mutable PiMutex render_mutex_;
  std::condition_variable_any render_cv_;
  RenderJob pending_job_;
  bool job_pending_ = false;
  bool render_stop_ = false;
  // Written on their own threads: the stepping thread never waits for the disk (async_log.hpp).
  std::unique_ptr<AsyncFile> truth_, gnss_log_, gnss_truth_;
  std::int64_t t0_mono_ = 0;
  std::int64_t slip_ns_ = 0;  // real time: how far the clock slipped behind t0_mono_ + t
  double dt_ = 0.005;
  double t_ = 0.0;
  std::uint64_t step_ = 0;
  std::uint64_t next_gnss_ = 0, next_frame_ = 0;
  double route_done_at_ = -1.0;
  SimStats stats_;
};

}  // namespace relazy::sim
