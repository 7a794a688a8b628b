#pragma once
// The stages of `relazy run` (src/app/runtime.hpp), one per thread of DESIGN.md section 3, in the
// order the data flows:
//
//   CameraStage ──FrameQueue──► LocalizationStage ──EstimateMailbox──► MotorStage ──CAN──► drives
//   GnssStage ───GnssQueue────►   ▲   ▲      │                            │
//   MapStage (store, map I/O) ────┘   │      └──► RecorderStage ──► input log
//                                     └──────────── OdometryQueue ◄───────┘
//   side threads: Joysticks (read by the motor thread), ControlStage (`relazy ctl`).
//
// The hand-offs (FrameQueue, GnssQueue, EstimateMailbox, OdometryQueue) are owned by no stage:
// run_runtime's Run (runtime.cpp) holds them beside the stages, and each stage takes what it
// consumes and produces as arguments, so the wiring reads in run_runtime.
// Every stage has an open (start-up errors are printed here, with the file or device, and give
// false: run_runtime exits 2), a start (its thread runs), a stop (its thread joined), and the
// counters the closing report reads. The counters the camera and localization threads share
// with the main thread are in RunCounters (atomics and histograms: written by one thread only).
#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <thread>

#include "control/path_tracker/taught_path.hpp"
#include "estimator/map/map_store.hpp"
#include "hal/camera/stereo_source.hpp"
#include "hal/can/can_bus.hpp"
#include "src/app/config.hpp"
#include "src/app/control_socket.hpp"
#include "src/app/gnss_thread.hpp"
#include "src/app/input_recorder.hpp"
#include "src/app/joystick_thread.hpp"
#include "src/app/localization_pipeline.hpp"
#include "src/app/map_io_thread.hpp"
#include "src/app/motor_thread.hpp"
#include "src/app/runtime.hpp"
#include "src/app/spsc_queue.hpp"
#include "src/msg/latency_histogram.hpp"

namespace relazy::app {

constexpr unsigned kFrameQueueCapacity = 32;  // > any pool size: the pool is the back-pressure
// A frame and when the camera thread read it (the profile's camera and queue stages).
struct QueuedFrame {
  msg::StereoFrame frame;
  msg::MonoNs t_read = 0;
};
using FrameQueue = SpscQueue<QueuedFrame, kFrameQueueCapacity>;

// What the camera and localization threads count and time, read by the main thread (the
// supervisor, the report, the profile, `relazy ctl status`).
struct RunCounters {
  std::atomic<bool> running{true};
  std::atomic<bool> end_of_stream{false};
  std::atomic<std::uint64_t> frames{0}, pool_waits{0}, keyframes{0}, fixes_dropped{0}, skipped{0};
  std::atomic<std::uint64_t> stamps_future{0}, stamps_not_increasing{0};  // frames refused
  // Frames that had wheel odometry: fresh (used) or stale (odometry_age.hpp; not used).
  std::atomic<std::uint64_t> odometry_fresh{0}, odometry_stale{0};
  std::atomic<std::uint32_t> vertex{0};
  // The frame budget (localization.frame_budget_ms): frames with a solve its deadline stopped,
  // those solves, and frames that ended after their deadline all the same.
  std::atomic<std::uint64_t> budget_frames_cut{0}, budget_solves_cut{0}, budget_overruns{0};
  // The slip model refined online (dead_reckoning.refine_online): stretches used and the
  // variance scales of the configured longitudinal, lateral and yaw slip.
  std::atomic<std::uint32_t> slip_stretches{0};
  std::atomic<double> slip_longitudinal{1.0}, slip_lateral{1.0}, slip_yaw{1.0};
  std::atomic<msg::MonoNs> heartbeat{0};      // localization loop alive
  std::atomic<msg::MonoNs> estimate_sent{0};  // when the last estimate went to the motor thread
  // The camera thread's: a frame's capture (the driver's stamp) -> read by it (the camera's own
  // delivery: exposure, transfer; relazy-sim's rendering).
  msg::LatencyHistogram capture_to_read;
  // The localization thread's stages (it alone records them): a frame read -> taken from the
  // queue, the whole frame's processing, and capture (and read) -> its estimate in the mailbox
  // (repeat), capture -> its vertex stored (teach keyframes).
  msg::LatencyHistogram queue_wait, frame_time, capture_to_mailbox, read_to_mailbox,
      capture_to_vertex;
};

// Thread "relazy-camera" (runtime.camera's priority and CPU). Consumes the camera driver
// (StereoSource::read into the source's fixed frame pool); produces QueuedFrame -> FrameQueue.
// Refuses frames with a future or non-increasing stamp (FrameStampGate) and gives their slot
// back, as it does for a frame the full queue refuses. Runs until RunCounters::running falls
// (after the motor thread stopped the robot) or the source ends (end_of_stream).
struct CameraStage {
  std::unique_ptr<hal::camera::StereoSource> source;
  bool live = false;  // a live camera (no frame count): frames have a deadline, may be skipped
  std::thread thread;

  bool open(const RelazyConfig& c);
  void start(const ThreadConfig& tc, FrameQueue& out, RunCounters& t);
  void join() { thread.join(); }
};

// The map: the store the localization pipeline writes (teach) or reads (repeat), and in repeat
// the map I/O thread (MapIoThread, its own connection) reading the teach vertices ahead of the
// robot. The I/O thread outlives the pipeline, whose repeat session reads through it.
struct MapStage {
  std::string path;
  std::unique_ptr<map::MapStore> store;
  std::unique_ptr<MapIoThread> io;

  bool open(const std::string& map_path, bool teach, bool append);
  void start_read_ahead(const RelazyConfig& c);  // repeat; throws on a map it cannot open
};

// Thread "relazy-localize" (runtime.localization). Consumes QueuedFrame <- FrameQueue (returning
// each pool slot), GnssFix <- GnssQueue (held until a frame at least as new is taken: fixes go
// to the estimator in timestamp order) and WheelOdometry <- OdometryQueue (the odometry of each
// frame's time, if fresh). Produces through the LocalizationPipeline a vertex per teach keyframe,
// or a LocalizationEstimate per repeat frame -> EstimateMailbox; every input to the recorder.
// Heartbeat, counters and stage latencies in RunCounters. Runs until running falls, or the
// source ended and the queue is empty; in teach the fixes after the last frame join the route.
struct LocalizationStage {
  std::unique_ptr<LocalizationPipeline> pipeline;
  std::thread thread;
  // The test hook of RuntimeOptions: estimates published in [nan_from, nan_to) get a NaN.
  msg::MonoNs nan_from = 0, nan_to = 0;
  std::int64_t odometry_max_age = 0;  // wheel odometry older than this is not used (start)

  bool open(const RelazyConfig& c, const RuntimeOptions& o, MapStage& map,
            const vision::StereoCamera& cam);
  void start(const RelazyConfig& c, CameraStage& camera, FrameQueue& frames, GnssQueue& fixes,
             OdometryQueue& odometry, EstimateMailbox& estimates, RunCounters& t);
  void join() { thread.join(); }

 private:
  void loop(CameraStage& camera, FrameQueue& frames, GnssQueue& fixes, OdometryQueue& odometry,
            EstimateMailbox& estimates, RunCounters& t);
};

// The recorder thread (InputRecorder: fixed slots, a lock-free queue, a writer doing the file
// I/O). Consumes what the localization thread feeds its estimator; produces the input log
// (--record, or a new file in runtime.log_dir; none when neither). Stopped after the
// localization thread, its only producer.
struct RecorderStage {
  std::unique_ptr<InputRecorder> recorder;

  bool open(const RelazyConfig& c, const RuntimeOptions& o,
            const hal::camera::StereoCalibration& cal, const std::string& map_path,
            LocalizationPipeline& pipeline);
  void stop() {
    if (recorder) recorder->stop();
  }
};

// The joystick and dead-man readers: one thread per device (the dead-man may be the joystick).
// Each produces a JoystickState mailbox the motor thread reads.
struct Joysticks {
  JoystickMailbox joystick_box, deadman_box;
  std::unique_ptr<JoystickThread> joystick, deadman;
  bool shared = false;  // safety.deadman_device is joystick.device

  void open(const RelazyConfig& c);
  const JoystickMailbox* joystick_state() const { return joystick ? &joystick_box : nullptr; }
  const JoystickMailbox* deadman_state() const {
    if (deadman) return &deadman_box;
    return shared ? &joystick_box : nullptr;
  }
  void start() {
    if (joystick) joystick->start();
    if (deadman) deadman->start();
  }
  void stop() {
    if (joystick) joystick->stop();
    if (deadman) deadman->stop();
  }
};

// The motor thread (MotorThread, runtime.motor; repeat: the tracker on the taught path, teach:
// manual commands / joystick) and the CAN bus it owns the master of. Consumes the latest
// LocalizationEstimate <- EstimateMailbox, the joysticks' mailboxes and the drives' feedback;
// produces CAN frames -> the bus and WheelOdometry -> OdometryQueue. Only with --drive (the
// default); without it every pointer is null. The joysticks outlive the motor thread.
struct MotorStage {
  std::unique_ptr<hal::can::CanBus> bus;
  std::unique_ptr<control::TaughtPath> path;
  Joysticks joysticks;
  std::unique_ptr<MotorThread> motor;

  bool open(const RelazyConfig& c, const RuntimeOptions& o, MapStage& map,
            EstimateMailbox& estimates, OdometryQueue& odometry);
  void start(const RelazyConfig& c);
  // The orderly stop: a latched stop (ramp down), then the CANopen shutdown, thread joined.
  void stop() {
    if (!motor) return;
    motor->request_stop();
    motor->stop();
  }
};

// The gnss thread (GnssThread, runtime.gnss): the receiver's serial port -> GnssFix -> GnssQueue.
// Only with gnss.enabled and a gnss.device.
struct GnssStage {
  std::unique_ptr<GnssThread> gnss;

  void open(const RelazyConfig& c, GnssQueue& out);
  void start(const RelazyConfig& c);
  void stop() {
    if (gnss) gnss->stop();
  }
};

// The control socket (runtime.control_socket, `relazy ctl stop|resume|status`), served on its
// own thread; it talks to the motor thread only through its atomics.
struct ControlStage {
  std::unique_ptr<ControlServer> server;

  bool open(const RelazyConfig& c, bool teach, const RunCounters& t, MotorStage& motor);
  void start() {
    if (server) server->start();
  }
  void stop() {
    if (server) server->stop();
  }
};

}  // namespace relazy::app
