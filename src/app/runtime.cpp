#include "src/app/runtime.hpp"

#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <systemd/sd-daemon.h>

#include <opencv2/core/utility.hpp>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <sstream>
#include <thread>
#include <vector>

#include "control/path_tracker/taught_path.hpp"
#include "estimator/map/map_store.hpp"
#include "hal/camera/stereo_source.hpp"
#include "hal/can/can_bus.hpp"
#include "src/app/camera_setup.hpp"
#include "src/app/control_socket.hpp"
#include "src/app/frame_stamp_gate.hpp"
#include "src/app/gnss_thread.hpp"
#include "src/app/input_recorder.hpp"
#include "src/app/joystick_thread.hpp"
#include "src/app/latency_profile.hpp"
#include "src/app/localization_pipeline.hpp"
#include "src/app/map_io_thread.hpp"
#include "src/app/motor_thread.hpp"
#include "src/app/odometry_age.hpp"
#include "src/app/signals.hpp"
#include "src/app/spsc_queue.hpp"

namespace relazy::app {
namespace {

constexpr unsigned kFrameQueueCapacity = 32;  // > any pool size: the pool is the back-pressure
// A frame and when the camera thread read it (the profile's camera and queue stages).
struct QueuedFrame {
  msg::StereoFrame frame;
  msg::MonoNs t_read = 0;
};
using FrameQueue = SpscQueue<QueuedFrame, kFrameQueueCapacity>;

void apply_thread_config(const ThreadConfig& t, const char* name) {
  if (t.cpu >= 0) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(t.cpu, &set);
    if (pthread_setaffinity_np(pthread_self(), sizeof set, &set) != 0)
      std::fprintf(stderr, "relazy: %s thread: cannot pin to CPU %d\n", name, t.cpu);
  }
  if (t.priority > 0) {
    sched_param p{};
    p.sched_priority = t.priority;
    if (pthread_setschedparam(pthread_self(), SCHED_FIFO, &p) != 0)
      std::fprintf(stderr, "relazy: %s thread: SCHED_FIFO %d refused (needs CAP_SYS_NICE)\n", name,
                   t.priority);
  }
}

// Threads that library classes start themselves (MotorThread, GnssThread) inherit the creating
// thread's scheduling: the main thread takes their configuration while starting them.
template <class F>
void start_with_thread_config(const ThreadConfig& t, const char* name, F&& start) {
  int policy = 0;
  sched_param saved{};
  cpu_set_t saved_cpus;
  pthread_getschedparam(pthread_self(), &policy, &saved);
  pthread_getaffinity_np(pthread_self(), sizeof saved_cpus, &saved_cpus);
  apply_thread_config(t, name);
  start();
  pthread_setschedparam(pthread_self(), policy, &saved);
  pthread_setaffinity_np(pthread_self(), sizeof saved_cpus, &saved_cpus);
}

lie::Mat4 T_vehicle_camera(const RelazyConfig& c) {
  return c.robot.T_vehicle_camera.matrix();
}

// The taught path in vehicle frames, composed from the teach run's privileged edges; the taught
// speed at each vertex from the vertex times.
bool load_taught_path(map::MapStore& store, std::uint32_t run, const lie::Mat4& T_vc,
                      control::TaughtPath& path, std::string& error) {
  const std::uint32_t n = store.vertex_count(run);
  const lie::Mat4 T_cv = lie::se3_inverse(T_vc);
  std::vector<lie::Mat4> edges(n, lie::Mat4::Identity());
  std::vector<double> speed(n, 0.0);
  map::Vertex v;
  double t_prev = 0.0;
  for (std::uint32_t k = 0; k < n; ++k) {
    if (!store.load_vertex({run, k}, v)) {
      error = store.last_error();
      return false;
    }
    if (k > 0) {
      const auto e = store.temporal_edge({run, k});
      if (!e) {
        error = "vertex " + std::to_string(k) + " has no privileged edge";
        return false;
      }
      edges[k] = T_vc * e->T * T_cv;
      const double dt = v.t_s - t_prev;
      speed[k] = dt > 1e-3 ? edges[k].topRightCorner<3, 1>().norm() / dt : 0.0;
    }
    t_prev = v.t_s;
  }
  // The first vertex has no edge to time: it gets the speed taught on the way out of it.
  if (n > 1) speed[0] = speed[1];
  for (std::uint32_t k = 0; k < n; ++k) {
    if (!path.append_edge(edges[k], speed[k])) {
      error = "taught path longer than its capacity";
      return false;
    }
  }
  return true;
}

control::Cia402MasterConfig master_config(const RelazyConfig& c) {
  control::Cia402MasterConfig m;
  m.n_drives = std::min(c.can.drives.size(), control::Cia402MasterConfig::kMaxDrives);
  for (std::size_t i = 0; i < m.n_drives; ++i) {
    m.drives[i].node_id = static_cast<std::uint8_t>(c.can.drives[i].node_id);
    m.drives[i].side =
        c.can.drives[i].side == "left" ? control::WheelSide::left : control::WheelSide::right;
    m.drives[i].inverted = c.can.drives[i].inverted;
  }
  m.period_ns = static_cast<std::int64_t>(c.can.period_ms * 1e6);
  m.heartbeat_ms = static_cast<std::uint16_t>(c.can.heartbeat_ms);
  m.drive_heartbeat_ms = static_cast<std::uint16_t>(c.can.drive_heartbeat_ms);
  m.gear_ratio = c.can.gear_ratio;
  m.wheel_radius_m = c.can.wheel_radius_m;
  m.velocity_units_per_rps = c.can.velocity_units_per_rps;
  m.effective_track_width_m = c.can.track_width_m;
  m.profile_accel_mps2 = c.can.profile_accel_mps2;
  m.profile_decel_mps2 = c.can.profile_decel_mps2;
  m.feedback_timeout_ns = std::int64_t{c.can.feedback_timeout_ms} * 1'000'000;
  return m;
}

}  // namespace

// Deletes the oldest relazy-*.rlog files of `dir` until the others and `reserve_bytes` fit in
// `max_bytes`. Returns how many it deleted.
int prune_input_logs(const std::string& dir, std::uint64_t max_bytes, std::uint64_t reserve_bytes) {
  namespace fs = std::filesystem;
  struct Log {
    fs::path path;
    fs::file_time_type time;
    std::uint64_t bytes;
  };
  std::vector<Log> logs;
  std::uint64_t total = 0;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    if (!e.is_regular_file(ec) || name.rfind("relazy-", 0) != 0 || e.path().extension() != ".rlog")
      continue;
    logs.push_back({e.path(), e.last_write_time(ec), static_cast<std::uint64_t>(e.file_size(ec))});
    total += logs.back().bytes;
  }
  std::sort(logs.begin(), logs.end(), [](const Log& a, const Log& b) { return a.time < b.time; });
  int deleted = 0;
  for (const Log& l : logs) {
    if (total + reserve_bytes <= max_bytes) break;
    if (fs::remove(l.path, ec)) {
      total -= l.bytes;
      ++deleted;
    }
  }
  return deleted;
}

namespace {

// Where this run records its inputs: --record, else a new file in runtime.log_dir (after making
// room under runtime.log_dir_max_mb), else nowhere.
std::string record_path(const RelazyConfig& c, const RuntimeOptions& o) {
  if (!o.record_path.empty() || c.runtime.log_dir.empty()) return o.record_path;
  std::filesystem::create_directories(c.runtime.log_dir);
  const int pruned = prune_input_logs(c.runtime.log_dir,
                                      static_cast<std::uint64_t>(c.runtime.log_dir_max_mb * 1e6),
                                      static_cast<std::uint64_t>(c.runtime.log_max_mb * 1e6));
  if (pruned > 0)
    std::fprintf(stderr,
                 "relazy: deleted the %d oldest input logs in %s (runtime.log_dir_max_mb)\n",
                 pruned, c.runtime.log_dir.c_str());
  const std::time_t now = std::time(nullptr);
  std::tm utc{};
  gmtime_r(&now, &utc);
  char name[64];
  std::strftime(name, sizeof name, "%Y%m%dT%H%M%SZ", &utc);
  return c.runtime.log_dir + "/relazy-" + (o.mode == RunMode::teach ? "teach-" : "repeat-") + name +
         ".rlog";
}

LogHeader log_header(const RelazyConfig& c, const RuntimeOptions& o,
                     const hal::camera::StereoCalibration& cal, const std::string& map_path) {
  LogHeader h;
  h.mode = o.mode == RunMode::teach ? 0 : 1;
  h.teach_run = o.teach_run;
  h.start_unix_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                        std::chrono::system_clock::now().time_since_epoch())
                        .count();
  h.fx = cal.fx;
  h.fy = cal.fy;
  h.cx = cal.cx;
  h.cy = cal.cy;
  h.baseline_m = cal.baseline_m;
  h.width = static_cast<std::uint32_t>(cal.width);
  h.height = static_cast<std::uint32_t>(cal.height);
  h.relazy_version = o.version;
  h.config_name = c.source_file;
  h.config_text = o.config_text;
  if (h.config_text.empty()) {
    std::ifstream in(c.source_file);
    if (!in) throw InputLogError(c.source_file + ": cannot re-read the configuration to record it");
    std::stringstream ss;
    ss << in.rdbuf();
    h.config_text = ss.str();
  }
  h.camera_source = c.camera.source;
  h.map_path = std::filesystem::absolute(map_path).string();
  return h;
}

struct Threads {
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

// `relazy run --profile`: every histogram and counter of the run, the estimate chain first
// (src/app/latency_profile.hpp gives the format).
LatencyProfile build_profile(const Threads& t, const LocalizationPipeline& pipeline,
                             const MotorThread* motor, const GnssThread* gnss,
                             const InputRecorder* recorder, const hal::camera::StereoSource& camera,
                             std::int64_t period_ns) {
  LatencyProfile p;
  const bool teach = pipeline.mode() == RunMode::teach;
  if (motor && !teach)
    p.add("e2e.capture_to_can",
          "a frame's capture -> the RPDO carrying the command from its estimate handed to the "
          "CAN bus",
          motor->capture_to_can());
  if (teach)
    p.add("e2e.capture_to_vertex", "a keyframe's capture -> its map vertex stored",
          t.capture_to_vertex);
  else {
    p.add("e2e.capture_to_mailbox", "a frame's capture -> its estimate written into the mailbox",
          t.capture_to_mailbox);
    p.add("e2e.read_to_mailbox",
          "a frame read by the camera thread -> its estimate written into the mailbox (relazy's "
          "share of the chain before the motor thread)",
          t.read_to_mailbox);
  }
  p.add("camera.capture_to_read", "a frame's capture -> read by the camera thread",
        t.capture_to_read);
  p.add("localization.queue_wait", "a frame read by the camera thread -> taken by localization",
        t.queue_wait);
  const vision::VisualOdometry& vo = teach ? pipeline.teach()->vo() : pipeline.repeat()->vo();
  vo.timings().for_each([&](const char* name, const msg::LatencyHistogram& h) {
    p.add(std::string("vo.") + name, std::string("visual odometry, ") + name, h);
  });
  if (!teach)
    p.add("localization.keyframe", "a live keyframe's localization against the map (after VO)",
          pipeline.repeat()->keyframe_latency());
  p.add("localization.frame", "a frame's whole processing on the localization thread",
        t.frame_time);
  if (motor) {
    if (!teach) {
      p.add("motor.mailbox_to_take", "an estimate written into the mailbox -> taken by motor",
            motor->mailbox_latency());
      p.add("motor.take_to_can", "an estimate taken -> the RPDO reflecting it handed to the bus",
            motor->take_to_can());
    }
    p.add("motor.wakeup_latency",
          "a motor cycle's start - its absolute deadline (cyclictest's measure)",
          motor->wakeup_latency());
    p.add("motor.period_jitter", "|a motor cycle's period - the nominal period|",
          motor->period_jitter());
    p.add("motor.cycle_time", "a motor cycle's work", motor->cycle_time());
  }
  if (gnss)
    p.add("gnss.epoch_to_fix", "the last byte of a GNSS epoch received -> its fix queued",
          gnss->latency());
  if (recorder)
    p.add("recorder.frame_write", "one frame record's write to the input log",
          recorder->stats().frame_write);

  auto atomic = [](const std::atomic<std::uint64_t>& a) {
    return [&a] { return a.load(std::memory_order_relaxed); };
  };
  p.add_counter("run.frames", atomic(t.frames));
  p.add_counter("run.keyframes", atomic(t.keyframes));
  p.add_counter("run.skipped", atomic(t.skipped));
  p.add_counter("run.pool_waits", atomic(t.pool_waits));
  p.add_counter("run.stamps_refused", [&t] {
    return t.stamps_future.load(std::memory_order_relaxed) +
           t.stamps_not_increasing.load(std::memory_order_relaxed);
  });
  p.add_counter("run.budget_frames_cut", atomic(t.budget_frames_cut));
  p.add_counter("run.budget_overruns", atomic(t.budget_overruns));
  p.add_counter("camera.dropped", [&camera] { return camera.frames_dropped(); });
  if (motor) {
    const MotorThreadStats& m = motor->stats();
    p.add_counter("motor.period_ns", [period_ns] { return static_cast<std::uint64_t>(period_ns); });
    p.add_counter("motor.cycles", atomic(m.cycles));
    p.add_counter("motor.overruns", atomic(m.overruns));
    p.add_counter("motor.estimates", atomic(m.estimates));
    p.add_counter("motor.estimates_refused", atomic(m.estimates_refused));
    p.add_counter("motor.estimates_invalid", atomic(m.estimates_invalid));
    p.add_counter("motor.frames_tx", atomic(m.frames_tx));
    p.add_counter("motor.tx_failures", atomic(m.tx_failures));
  }
  if (gnss) {
    p.add_counter("gnss.fixes", atomic(gnss->stats().fixes));
    p.add_counter("gnss.fixes_dropped", [gnss, &t] {
      return gnss->stats().fixes_dropped.load(std::memory_order_relaxed) +
             t.fixes_dropped.load(std::memory_order_relaxed);
    });
  }
  if (recorder) {
    p.add_counter("recorder.records", atomic(recorder->stats().records));
    p.add_counter("recorder.dropped", atomic(recorder->stats().dropped));
  }
  return p;
}

hal::JoystickMapping joystick_mapping(const JoystickConfig& j) {
  hal::JoystickMapping m;
  m.axis_forward = j.axis_forward;
  m.axis_turn = j.axis_turn;
  m.invert_forward = j.invert_forward;
  m.invert_turn = j.invert_turn;
  m.deadman_button = j.deadman_button;
  m.max_speed_mps = j.max_speed_mps;
  m.max_omega_rps = j.max_omega_rps;
  m.deadzone = j.deadzone;
  m.event_timeout_ns = static_cast<std::int64_t>(j.event_timeout_s * 1e9);
  return m;
}

// The joystick and dead-man readers: one thread per device (the dead-man may be the joystick).
struct Joysticks {
  JoystickMailbox joystick_box, deadman_box;
  std::unique_ptr<JoystickThread> joystick, deadman;
  const JoystickMailbox* joystick_state() const { return joystick ? &joystick_box : nullptr; }
  const JoystickMailbox* deadman_state() const {
    if (deadman) return &deadman_box;
    return shared ? &joystick_box : nullptr;
  }
  bool shared = false;  // safety.deadman_device is joystick.device
};

void open_joysticks(const RelazyConfig& c, Joysticks& j) {
  if (!c.joystick.device.empty()) {
    JoystickThreadConfig jc;
    jc.device = c.joystick.device;
    j.joystick = std::make_unique<JoystickThread>(jc, j.joystick_box);
  }
  const std::string& dm = c.safety.deadman_device;
  if (dm.empty()) return;
  if (dm == c.joystick.device) {
    j.shared = true;
    return;
  }
  JoystickThreadConfig dc;
  dc.device = dm;
  j.deadman = std::make_unique<JoystickThread>(dc, j.deadman_box);
}

std::string status_text(const RelazyConfig& c, bool teach, const Threads& t,
                        const MotorThread* motor, const Joysticks& j) {
  const msg::MonoNs now = msg::mono_now_ns();
  char line[256];
  std::string s;
  std::snprintf(line, sizeof line, "mode %s, vertex %u, %llu frames, %llu keyframes\n",
                teach ? "teach" : "repeat", t.vertex.load(),
                static_cast<unsigned long long>(t.frames.load()),
                static_cast<unsigned long long>(t.keyframes.load()));
  s += line;
  if (!motor) return s + "drive: off (--no-drive)\n";
  const MotorThreadStats& m = motor->stats();
  char reasons[160];
  control::format_stop_reasons(m.stop_reasons.load(), reasons, sizeof reasons);
  std::snprintf(line, sizeof line, "stop reasons (latched): %s\n", reasons[0] ? reasons : "none");
  s += line;
  std::snprintf(line, sizeof line, "drives: %zu, %s, %s; motor cycles %llu, overruns %llu\n",
                c.can.drives.size(), m.drives_enabled.load() ? "all enabled" : "not all enabled",
                m.drive_fault.load() ? "FAULT" : "no fault",
                static_cast<unsigned long long>(m.cycles.load()),
                static_cast<unsigned long long>(m.overruns.load()));
  s += line;
  const msg::MonoNs sent = t.estimate_sent.load();
  if (teach) {
    s += "estimate: none needed (teach)\n";
  } else if (sent == 0) {
    s += "estimate: none yet\n";
  } else {
    std::snprintf(line, sizeof line, "estimate age: %.3f s (limit %.3f s)\n",
                  msg::ns_to_s(now - sent), c.safety.estimate_timeout_s);
    s += line;
  }
  auto stick = [&](const char* what, const JoystickThread* th) {
    if (!th) return;
    std::snprintf(line, sizeof line, "%s %s: %s, %llu events, %llu disconnects\n", what,
                  th->device().c_str(), th->stats().connected.load() ? "connected" : "DISCONNECTED",
                  static_cast<unsigned long long>(th->stats().events.load()),
                  static_cast<unsigned long long>(th->stats().disconnects.load()));
    s += line;
  };
  stick(j.shared ? "joystick (and dead-man)" : "joystick", j.joystick.get());
  stick("dead-man", j.deadman.get());
  return s;
}

// Where a repeat's slip model starts: from its teach's statistics, or the configuration and why.
void print_slip_start(const RepeatSession& repeat, const map::MapStore& store,
                      std::uint32_t teach_run, const DeadReckoningConfig& d) {
  using Restore = vision::SlipCalibrator::Restore;
  const vision::SlipCalibrator& slip = repeat.vo().slip_calibration();
  const std::optional<map::RunSlip> stored = store.run_slip(teach_run);
  switch (repeat.slip_restore()) {
    case Restore::restored:
      std::printf(
          "relazy: slip model: from teach run %u's %u stretches (as %u), variances x %.2f "
          "longitudinal, x %.2f lateral, x %.2f yaw of the configured\n",
          teach_run, stored ? stored->stretches : 0u, slip.stretches(), slip.scales().longitudinal,
          slip.scales().lateral, slip.scales().yaw);
      break;
    case Restore::other_model:
      std::printf(
          "relazy: slip model: from the configuration; teach run %u's slip statistics were "
          "measured against other dead_reckoning sigmas\n",
          teach_run);
      break;
    case Restore::invalid:
      std::printf("relazy: slip model: from the configuration; teach run %u's slip statistics "
                  "are unusable\n",
                  teach_run);
      break;
    case Restore::empty:
      std::printf("relazy: slip model: from the configuration (%s)\n",
                  d.refine_carry_stretches < 1.0 ? "dead_reckoning.refine_carry_stretches 0"
                  : stored ? "the teach measured no stretch"
                           : "the map holds no slip statistics for the teach run");
      break;
    case Restore::disabled:
      break;
  }
}

// `relazy ctl resume`: ask, then wait for the motor thread's decision (at once, or once the
// drives re-enabled after a fault reset: its resume window) and report it as it stands.
std::string resume_and_wait(MotorThread& motor) {
  const MotorThreadStats& s = motor.stats();
  const std::uint64_t before = s.resume_decisions.load(std::memory_order_acquire);
  motor.request_resume();
  // The window plus a few cycles; a motor thread that decides nothing in that time is stuck.
  for (int i = 0; i < 80 && s.resume_decisions.load(std::memory_order_acquire) == before; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  if (s.resume_decisions.load(std::memory_order_acquire) == before)
    return "resume requested; the motor thread has not decided it (is it running?)\n";
  const std::uint32_t refused = s.resume_refused.load(std::memory_order_relaxed);
  if (refused == 0) return "resumed\n";
  char reasons[160];
  control::format_stop_reasons(refused, reasons, sizeof reasons);
  return std::string("resume refused; still stopped: ") + reasons +
         " (clear the cause, then resume again)\n";
}

}  // namespace

int run_runtime(const RelazyConfig& cfg, const RuntimeOptions& opt) {
  install_signal_handlers();
  // No OpenCV worker pool: its threads would inherit the creating thread's SCHED_FIFO priority
  // and CPU pinning (competing with the motor thread on its core), make frame timing depend on
  // the pool, and are not in the thread layout (DESIGN.md section 3). Every OpenCV call runs on
  // the thread that makes it.
  cv::setNumThreads(0);
  const msg::MonoNs t_launch = msg::mono_now_ns();
  const msg::MonoNs nan_hook_from =
      t_launch + static_cast<msg::MonoNs>(opt.nan_estimate_from_s * 1e9);
  const msg::MonoNs nan_hook_to =
      opt.nan_estimate_to_s > 0 ? t_launch + static_cast<msg::MonoNs>(opt.nan_estimate_to_s * 1e9)
                                : 0;
  if (nan_hook_to > 0)
    std::fprintf(stderr, "relazy: TEST HOOK: estimates from %.1f s to %.1f s are made NaN\n",
                 opt.nan_estimate_from_s, opt.nan_estimate_to_s);
  // Maps, input logs and the control socket: owner read-write, group read, others nothing.
  ::umask(027);
  if (cfg.runtime.mlockall && mlockall(MCL_CURRENT | MCL_FUTURE) != 0)
    std::fprintf(stderr, "relazy: mlockall failed (needs CAP_IPC_LOCK); continuing unlocked\n");
  const std::string map_path = opt.map_path.empty() ? cfg.map.path : opt.map_path;
  const bool teach = opt.mode == RunMode::teach;

  // ---- devices and map (errors here are start-up errors: exit code 2)
  hal::camera::SourceOptions so;
  so.pool_slots = static_cast<std::uint16_t>(cfg.camera.pool_frames);
  so.calibration_path = cfg.camera.calibration;
  std::unique_ptr<hal::camera::StereoSource> camera;
  std::unique_ptr<map::MapStore> store;
  try {
    camera = hal::camera::open_stereo_source(cfg.camera.source, so);
    store = std::make_unique<map::MapStore>(
        map_path, teach ? map::MapStore::Mode::create : map::MapStore::Mode::read_write);
    if (const std::string no = teach ? teach_map_refusal(*store, opt.append) : std::string();
        !no.empty())
      throw std::runtime_error(no);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "relazy: %s\n", e.what());
    return 2;
  }
  const auto& cal = camera->calibration();
  const vision::StereoCamera cam = stereo_camera(cal);

  std::unique_ptr<MapIoThread>
      map_io;  // outlives the pipeline, whose repeat session reads through it
  std::unique_ptr<LocalizationPipeline> pipeline;
  try {
    if (!teach) {
      // The map I/O thread reads the teach vertices ahead of the robot on its own connection.
      const RepeatSessionConfig rc = repeat_session_config(cfg);
      MapIoConfig mc;
      mc.path = map_path;
      mc.max_landmarks = rc.max_landmarks;
      mc.max_gnss = rc.max_gnss_per_vertex;
      mc.slots = std::min(MapIoThread::kMaxSlots, 2 * rc.teach_window_vertices + 4);
      mc.read_deadline_ms = cfg.map.read_deadline_ms;
      map_io = std::make_unique<MapIoThread>(mc);
      map_io->start();
    }
    pipeline = std::make_unique<LocalizationPipeline>(cfg, opt.mode, *store, opt.teach_run, cam,
                                                      map_io.get());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "relazy: %s\n", e.what());
    return 2;
  }
  TeachSession* teach_session = pipeline->teach();
  RepeatSession* repeat_session = pipeline->repeat();
  if (repeat_session && cfg.dead_reckoning.refine_online)
    print_slip_start(*repeat_session, *store, opt.teach_run, cfg.dead_reckoning);

  // ---- input log (replay): fixed slots sized for this camera, written by its own thread
  std::unique_ptr<InputRecorder> recorder;
  try {
    const std::string log = record_path(cfg, opt);
    if (!log.empty()) {
      InputRecorderConfig rc;
      rc.path = log;
      rc.frame_width = cal.width;
      rc.frame_height = cal.height;
      rc.max_bytes = static_cast<std::uint64_t>(cfg.runtime.log_max_mb * 1e6);
      recorder = std::make_unique<InputRecorder>(rc, log_header(cfg, opt, cal, map_path));
      recorder->start();
      pipeline->set_recorder(recorder.get());
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "relazy: input log: %s\n", e.what());
    return 2;
  }

  // ---- motor thread (repeat: tracker on the taught path; teach: manual commands / joystick)
  std::unique_ptr<hal::can::CanBus> bus;
  control::TaughtPath path(teach ? 1 : store->vertex_count(opt.teach_run) + 1);
  EstimateMailbox estimates;
  OdometryQueue odometry;
  std::unique_ptr<MotorThread> motor;
  Joysticks joysticks;  // outlives the motor thread, which reads their mailboxes
  if (opt.drive) {
    std::string err;
    bus = hal::can::open_can_bus(cfg.can.bus, &err);
    if (!bus) {
      std::fprintf(stderr, "relazy: CAN bus %s: %s\n", cfg.can.bus.c_str(), err.c_str());
      return 2;
    }
    if (!teach && !load_taught_path(*store, opt.teach_run, T_vehicle_camera(cfg), path, err)) {
      std::fprintf(stderr, "relazy: %s: %s\n", map_path.c_str(), err.c_str());
      return 2;
    }
    MotorThreadConfig mc;
    mc.master = master_config(cfg);
    mc.period_ns = mc.master.period_ns;
    mc.tracker.max_speed_mps = cfg.tracker.max_speed_mps;
    mc.tracker.max_accel_mps2 = cfg.tracker.max_accel_mps2;
    mc.tracker.max_omega_rps = cfg.tracker.max_omega_rps;
    mc.tracker.max_lateral_m = cfg.tracker.max_lateral_error_m;
    mc.tracker.preview_s = cfg.tracker.preview_s;
    mc.safety.estimate_timeout_s = cfg.safety.estimate_timeout_s;
    mc.safety.max_position_sigma_m = cfg.safety.max_position_sigma_m;
    mc.safety.stop_decel_mps2 = cfg.safety.stop_decel_mps2;
    mc.max_send_failures = cfg.can.max_send_failures;
    mc.max_rx_frames = cfg.can.max_rx_frames_per_cycle;
    mc.flood_cycles = cfg.can.flood_cycles;
    mc.start_prior_is_localization =
        cfg.localization.method == "vo_only" || cfg.localization.method == "gnss_only";
    // The dead-man (safety.deadman_device): held, or the robot stops, in teach and repeat.
    mc.safety.deadman_required = !cfg.safety.deadman_device.empty();
    mc.joystick = joystick_mapping(cfg.joystick);
    mc.deadman = joystick_mapping(cfg.joystick);
    mc.deadman.deadman_button = cfg.safety.deadman_button;
    open_joysticks(cfg, joysticks);
    motor = std::make_unique<MotorThread>(mc, *bus, path, estimates, odometry, nullptr,
                                          joysticks.joystick_state(), joysticks.deadman_state());
    motor->set_mode(teach ? MotorMode::manual : MotorMode::repeat);
  }

  // ---- gnss thread
  GnssQueue fixes;
  std::unique_ptr<GnssThread> gnss;
  if (cfg.gnss.enabled && !cfg.gnss.device.empty()) {
    GnssThreadConfig gc;
    gc.serial.device = cfg.gnss.device;
    gc.serial.baud = cfg.gnss.baud;
    gnss = std::make_unique<GnssThread>(gc, fixes);
  }

  Threads t;

  // ---- control socket (`relazy ctl`): served on its own thread, talks to the motor thread
  // only through its atomics
  std::unique_ptr<ControlServer> control;
  if (!cfg.runtime.control_socket.empty()) {
    auto handle = [&](ControlCommand c, const ControlPeer& peer) -> std::string {
      if (c == ControlCommand::status) return status_text(cfg, teach, t, motor.get(), joysticks);
      if (!motor) throw std::runtime_error("not driving (relazy run --no-drive)");
      if (c == ControlCommand::stop) {
        motor->request_stop();
        std::fprintf(stderr, "relazy: operator stop (relazy ctl, uid %u pid %d)\n",
                     static_cast<unsigned>(peer.uid), static_cast<int>(peer.pid));
        return "stopping: the robot ramps down and holds until `relazy ctl resume`\n";
      }
      std::fprintf(stderr, "relazy: operator resume (relazy ctl, uid %u pid %d)\n",
                   static_cast<unsigned>(peer.uid), static_cast<int>(peer.pid));
      return resume_and_wait(*motor);
    };
    try {
      control = std::make_unique<ControlServer>(
          ControlServerConfig{cfg.runtime.control_socket, cfg.runtime.control_group}, handle);
    } catch (const ControlSocketError& e) {
      std::fprintf(stderr, "relazy: %s\n", e.what());
      return 2;
    }
  }

  // --profile: written once now (so a path that cannot be written is a start-up error), on
  // SIGUSR1, and at exit, by this thread; the real-time threads only record.
  const LatencyProfile profile =
      build_profile(t, *pipeline, motor.get(), gnss.get(), recorder.get(), *camera,
                    static_cast<std::int64_t>(cfg.can.period_ms * 1e6));
  auto write_profile = [&](const char* why, double elapsed_s) {
    if (opt.profile_path.empty()) return true;
    std::string err;
    if (profile.write(opt.profile_path, {teach ? "teach" : "repeat", why, elapsed_s}, err))
      return true;
    std::fprintf(stderr, "relazy: --profile: %s\n", err.c_str());
    return false;
  };
  if (!write_profile("start", 0.0)) return 2;

  FrameQueue frames;
  const bool live_camera = camera->frame_count() < 0;
  // Only a live camera's frames have a deadline: a recorded source keeps every frame and every
  // solve runs to convergence, so its estimates do not depend on the machine (as replay's).
  if (live_camera)
    pipeline->set_frame_budget(static_cast<std::int64_t>(cfg.localization.frame_budget_ms * 1e6));
  std::thread camera_thread([&] {
    pthread_setname_np(pthread_self(), "relazy-camera");  // what top, ps -L, the HIL test see
    apply_thread_config(cfg.runtime.camera, "camera");
    msg::StereoFrame f;
    FrameStampGate stamp_gate;
    // Runs until the motor thread has stopped the robot (not on the signal itself): while it
    // ramps down the estimates must stay fresh.
    while (t.running.load(std::memory_order_relaxed)) {
      const auto st = camera->read(f);
      if (st == hal::camera::ReadStatus::ok) {
        // The stamp is checked before anything is computed from it; a refused frame, and one a
        // full queue refuses (counted by the queue), gives its pool slot back.
        const msg::MonoNs t_read = msg::mono_now_ns();
        const auto verdict = stamp_gate.check(f.t_mono, live_camera ? t_read : 0);
        if (verdict == FrameStampGate::Verdict::ok) {
          t.capture_to_read.record_ns(t_read - f.t_mono);
          if (!frames.push({f, t_read})) camera->pool().release(f.pool_slot);
        } else {
          camera->pool().release(f.pool_slot);
          (verdict == FrameStampGate::Verdict::future ? t.stamps_future : t.stamps_not_increasing)
              .fetch_add(1, std::memory_order_relaxed);
        }
      } else if (st == hal::camera::ReadStatus::no_free_slot) {
        t.pool_waits.fetch_add(1, std::memory_order_relaxed);
        std::this_thread::sleep_for(std::chrono::milliseconds(2));
      } else if (st == hal::camera::ReadStatus::end_of_stream) {
        t.end_of_stream = true;
        return;
      } else if (st == hal::camera::ReadStatus::error) {
        std::fprintf(stderr, "relazy: camera: %s\n", camera->last_error());
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
      }
    }
  });

  const std::int64_t odometry_max_age =
      odometry_max_age_ns(static_cast<std::int64_t>(cfg.can.period_ms * 1e6));
  std::thread localization_thread([&] {
    pthread_setname_np(pthread_self(), "relazy-localize");
    apply_thread_config(cfg.runtime.localization, "localization");
    QueuedFrame q;
    msg::StereoFrame& f = q.frame;
    // Fixes wait here (not in the thread queue) until a frame at least as new has been taken:
    // when localization runs behind the camera, the GNSS queue must not overflow meanwhile.
    constexpr int kPendingFixes = 512;
    static std::array<msg::GnssFix, kPendingFixes> pending;
    int pending_head = 0, pending_count = 0;
    auto take_fixes = [&] {
      msg::GnssFix g;
      while (fixes.pop(g)) {
        if (pending_count == kPendingFixes) {  // oldest out: hours behind is a fault anyway
          pending_head = (pending_head + 1) % kPendingFixes;
          --pending_count;
          t.fixes_dropped.fetch_add(1, std::memory_order_relaxed);
        }
        pending[static_cast<std::size_t>((pending_head + pending_count++) % kPendingFixes)] = g;
      }
    };
    // In timestamp order, the waiting fixes up to `until`. The recorder sees each input just
    // before the estimator does (replay feeds them back in this order).
    auto hand_over_fixes = [&](msg::MonoNs until) {
      while (pending_count > 0) {
        const msg::GnssFix& fix = pending[static_cast<std::size_t>(pending_head)];
        if (fix.t_mono > until) break;
        pipeline->add_gnss(fix);
        pending_head = (pending_head + 1) % kPendingFixes;
        --pending_count;
      }
    };
    OdometryHistory wheel(odometry_max_age);
    while (t.running.load(std::memory_order_relaxed)) {
      t.heartbeat.store(msg::mono_now_ns(), std::memory_order_relaxed);
      msg::WheelOdometry o;
      while (odometry.pop(o)) wheel.push(o);
      take_fixes();
      if (!frames.pop(q)) {
        if (t.end_of_stream && frames.empty()) break;
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
        continue;
      }
      // A live camera: when localization has fallen behind, take the newest frame and drop the
      // older ones, so estimates stay fresh (bounded latency). Recorded sources keep every frame
      // (replay is deterministic).
      if (live_camera) {
        QueuedFrame newer;
        while (frames.pop(newer)) {
          camera->pool().release(f.pool_slot);
          t.skipped.fetch_add(1, std::memory_order_relaxed);
          q = newer;
        }
      }
      const msg::MonoNs t_taken = msg::mono_now_ns();
      t.queue_wait.record_ns(t_taken - q.t_read);
      hand_over_fixes(f.t_mono);  // the fixes received before this frame first
      const cv::Mat& left = camera->pool().left(f.pool_slot);
      const cv::Mat& right = camera->pool().right(f.pool_slot);
      // The wheel odometry of this frame's time, if there is any within odometry_max_age of it
      // (drives that went quiet do not dead-reckon every later frame on their last twist).
      const msg::WheelOdometry* odo = wheel.at(f.t_mono);
      if (!wheel.empty())
        (odo ? t.odometry_fresh : t.odometry_stale).fetch_add(1, std::memory_order_relaxed);
      const FrameOutcome out = pipeline->process(f, left, right, odo);
      t.frame_time.record_ns(msg::mono_now_ns() - t_taken);
      if (out.solves_cut > 0) {
        t.budget_frames_cut.fetch_add(1, std::memory_order_relaxed);
        t.budget_solves_cut.fetch_add(static_cast<std::uint64_t>(out.solves_cut),
                                      std::memory_order_relaxed);
      }
      if (out.over_budget) t.budget_overruns.fetch_add(1, std::memory_order_relaxed);
      if (const auto& slip = pipeline->slip_calibration();
          slip.stretches() != t.slip_stretches.load(std::memory_order_relaxed)) {
        t.slip_longitudinal.store(slip.scales().longitudinal, std::memory_order_relaxed);
        t.slip_lateral.store(slip.scales().lateral, std::memory_order_relaxed);
        t.slip_yaw.store(slip.scales().yaw, std::memory_order_relaxed);
        t.slip_stretches.store(slip.stretches(), std::memory_order_relaxed);
      }
      if (teach) {
        if (out.keyframe) {
          t.capture_to_vertex.record_ns(msg::mono_now_ns() - f.t_mono);
          t.keyframes.fetch_add(1, std::memory_order_relaxed);
          t.vertex.store(out.vertex, std::memory_order_relaxed);
        }
      } else {
        const msg::MonoNs t_pub = msg::mono_now_ns();
        if (nan_hook_to > 0 && t_pub >= nan_hook_from && t_pub < nan_hook_to) {
          msg::LocalizationEstimate e = out.estimate;  // test hook: see RuntimeOptions
          e.T_qm(0, 3) = std::numeric_limits<double>::quiet_NaN();
          e.safe = true;
          publish_estimate(estimates, e);
        } else {
          publish_estimate(estimates, out.estimate);
        }
        const msg::MonoNs t_sent = msg::mono_now_ns();
        t.capture_to_mailbox.record_ns(t_sent - f.t_mono);
        t.read_to_mailbox.record_ns(t_sent - q.t_read);
        t.estimate_sent.store(t_sent, std::memory_order_relaxed);
        t.keyframes.fetch_add(out.keyframe ? 1 : 0, std::memory_order_relaxed);
        t.vertex.store(out.vertex, std::memory_order_relaxed);
      }
      camera->pool().release(f.pool_slot);
      t.frames.fetch_add(1, std::memory_order_relaxed);
    }
    // Teach ends: the fixes that came after the last frame belong to the route too (they are
    // appended to the last vertex, as relazy teach does).
    if (teach) {
      take_fixes();
      hand_over_fixes(std::numeric_limits<msg::MonoNs>::max());
    }
  });

  if (gnss) start_with_thread_config(cfg.runtime.gnss, "gnss", [&] { gnss->start(); });
  if (joysticks.joystick) joysticks.joystick->start();
  if (joysticks.deadman) joysticks.deadman->start();
  if (motor) start_with_thread_config(cfg.runtime.motor, "motor", [&] { motor->start(); });
  if (control) control->start();

  auto print_stats = [&] {
    std::printf(
        "relazy %s: %llu frames (%llu skipped to stay current, %llu waits for a free pool "
        "slot, %llu dropped by the source, %llu refused for a future and %llu for a repeated or "
        "reordered stamp), %llu keyframes, vertex %u\n",
        teach ? "teach" : "repeat", static_cast<unsigned long long>(t.frames.load()),
        static_cast<unsigned long long>(t.skipped.load()),
        static_cast<unsigned long long>(t.pool_waits.load()),
        static_cast<unsigned long long>(camera->frames_dropped()),
        static_cast<unsigned long long>(t.stamps_future.load()),
        static_cast<unsigned long long>(t.stamps_not_increasing.load()),
        static_cast<unsigned long long>(t.keyframes.load()), t.vertex.load());
    if (live_camera)
      std::printf(
          "  frame budget %.0f ms: %llu frames had %llu solves stopped at their deadline, %llu "
          "ended after it\n",
          cfg.localization.frame_budget_ms,
          static_cast<unsigned long long>(t.budget_frames_cut.load()),
          static_cast<unsigned long long>(t.budget_solves_cut.load()),
          static_cast<unsigned long long>(t.budget_overruns.load()));
    if (motor && cfg.dead_reckoning.refine_online)
      std::printf(
          "  slip model: refined from %u stretches of %.1f m that VO measured, variances x %.2f "
          "longitudinal, x %.2f lateral, x %.2f yaw of the configured\n",
          t.slip_stretches.load(), cfg.dead_reckoning.refine_stretch_m, t.slip_longitudinal.load(),
          t.slip_lateral.load(), t.slip_yaw.load());
    if (motor)
      std::printf(
          "  wheel odometry: %llu frames with odometry of their time, %llu without (none within "
          "%.0f ms)\n",
          static_cast<unsigned long long>(t.odometry_fresh.load()),
          static_cast<unsigned long long>(t.odometry_stale.load()),
          static_cast<double>(odometry_max_age) * 1e-6);
    char line[200];
    if (repeat_session) {
      repeat_session->keyframe_latency().format("  localization per keyframe", line, sizeof line);
      std::printf("%s\n", line);
      if (repeat_session->method() == LocalizationMethod::global_filter) {
        const global::TeachTrackReport& tr = repeat_session->teach_track_report();
        const RepeatSession::GlobalFilterCounts fc = repeat_session->global_filter_counts();
        std::printf(
            "  global filter: teach track from %d fixes (%d for the heading's start-up, heading "
            "known from vertex %d, %d gated, %d outside the vertices' times); live fixes %llu "
            "used, %llu gated, %llu without a pose at their time, %llu dropped unread\n",
            tr.fixes_used, tr.fixes_startup, tr.first_tracked_vertex, tr.fixes_gated,
            tr.fixes_skipped, static_cast<unsigned long long>(fc.used),
            static_cast<unsigned long long>(fc.gated), static_cast<unsigned long long>(fc.skipped),
            static_cast<unsigned long long>(fc.dropped));
      }
    }
    if (teach_session) {
      const MapWriterStats& ws = teach_session->writer().stats();
      std::printf(
          "  map writer: %llu vertices committed, %llu refused with its queue full, %llu refused "
          "by the store; longest commit %.1f ms, at most %u queued\n",
          static_cast<unsigned long long>(ws.committed.load()),
          static_cast<unsigned long long>(ws.queue_full.load()),
          static_cast<unsigned long long>(ws.store_failures.load()),
          static_cast<double>(ws.max_commit_ns.load()) * 1e-6, ws.max_queued.load());
    }
    if (map_io) {
      const MapIoStats& ms = map_io->stats();
      std::printf(
          "  map I/O: %llu vertices read ahead, %llu taken, %llu discarded, %llu waits "
          "(longest %.1f ms), %llu missed the %.0f ms read deadline\n",
          static_cast<unsigned long long>(ms.reads.load()),
          static_cast<unsigned long long>(ms.taken.load()),
          static_cast<unsigned long long>(ms.discarded.load()),
          static_cast<unsigned long long>(ms.waits.load()), ms.max_wait_ns.load() * 1e-6,
          static_cast<unsigned long long>(ms.misses.load()), cfg.map.read_deadline_ms);
    }
    if (gnss) {
      std::printf("  gnss: %llu fixes, %llu dropped, %llu disconnects, %llu opens\n",
                  static_cast<unsigned long long>(gnss->stats().fixes.load()),
                  static_cast<unsigned long long>(gnss->stats().fixes_dropped.load() +
                                                  t.fixes_dropped.load()),
                  static_cast<unsigned long long>(gnss->stats().disconnects.load()),
                  static_cast<unsigned long long>(gnss->stats().opens.load()));
    }
    if (motor) motor->print_stats(stdout);
    if (recorder) recorder->print_stats(stdout);
    std::fflush(stdout);
  };

  sd_notify(0, "READY=1");
  const msg::MonoNs t_start = msg::mono_now_ns();
  bool resumed = false;
  msg::MonoNs last_resume_ns = t_start;
  std::uint32_t reported_reasons = 0;
  std::uint64_t reported_resumes = 0;
  int exit_code = 0;
  while (!stop_requested()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    const msg::MonoNs now = msg::mono_now_ns();
    // The watchdog is fed only while the localization loop is alive.
    if (now - t.heartbeat.load(std::memory_order_relaxed) < 2'000'000'000)
      sd_notify(0, "WATCHDOG=1");
    // Formatted here, not by sd_notifyf (vasprintf: two allocations every 100 ms).
    char status[96];
    std::snprintf(status, sizeof status, "STATUS=%s, vertex %u, %llu frames",
                  teach ? "teach" : "repeat", t.vertex.load(),
                  static_cast<unsigned long long>(t.frames.load()));
    sd_notify(0, status);
    if (take_stats_request()) {
      print_stats();
      write_profile("signal", msg::ns_to_s(now - t_start));
    }
    if (motor) {  // every change of the latched stop reasons, for the journal
      const std::uint32_t r = motor->stats().stop_reasons.load(std::memory_order_relaxed);
      if (r != reported_reasons) {
        char reasons[160];
        control::format_stop_reasons(r, reasons, sizeof reasons);
        std::fprintf(stderr, "relazy: %s%s\n", r ? "stopped: " : "driving (resumed)",
                     r ? reasons : "");
        reported_reasons = r;
      }
    }
    if (motor) {  // every resume decision (SIGUSR2, relazy ctl, --auto-resume), for the journal
      const MotorThreadStats& st = motor->stats();
      const std::uint64_t n = st.resume_decisions.load(std::memory_order_acquire);
      if (n != reported_resumes) {
        const std::uint32_t refused = st.resume_refused.load(std::memory_order_relaxed);
        char reasons[160];
        control::format_stop_reasons(refused, reasons, sizeof reasons);
        if (refused != 0) std::fprintf(stderr, "relazy: resume refused: %s\n", reasons);
        reported_resumes = n;
      }
    }
    if (take_resume_request() && motor) motor->request_resume();
    // --auto-resume (simulation): the operator's resume, repeated every 2 s until it has taken
    // effect once — the drives enabled (a drive that booted before relazy may report a heartbeat
    // loss first) and the robot localized (not-localized holds until vision or GNSS matched);
    // any stop after that waits for a real resume (SIGUSR2).
    if (opt.auto_resume && motor && !resumed) {
      if (motor->stats().drives_enabled.load() && motor->stats().stop_reasons.load() == 0) {
        resumed = true;
      } else if (now - last_resume_ns > 2'000'000'000) {
        motor->request_resume();
        last_resume_ns = now;
      }
    }
    if (opt.duration_s > 0 && msg::ns_to_s(now - t_start) >= opt.duration_s) break;
    if (t.end_of_stream && frames.empty() && t.frames.load() > 0) {
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
      break;
    }
  }

  sd_notify(0, "STOPPING=1");
  // The motors first: latch a stop (the supervisor ramps down at safety.stop_decel_mps2 and the
  // tracker's command is no longer used), let the motor thread finish the CANopen shutdown, and
  // only then stop the threads that feed it, so nothing it still reads goes stale meanwhile.
  if (control) control->stop();
  if (motor) {
    motor->request_stop();
    motor->stop();
  }
  if (joysticks.joystick) joysticks.joystick->stop();
  if (joysticks.deadman) joysticks.deadman->stop();
  t.running = false;
  camera_thread.join();
  localization_thread.join();
  if (recorder) recorder->stop();  // after the localization thread, its only producer
  if (gnss) gnss->stop();
  print_stats();
  if (!write_profile("exit", msg::ns_to_s(msg::mono_now_ns() - t_start))) exit_code = 1;
  if (motor) {
    const auto& m = motor->master();
    for (std::size_t i = 0; i < m.drive_count(); ++i) {
      const control::DriveStatus& d = m.drive(i);
      std::printf("  drive %zu: link %s, state %s, fault %s (sdo abort 0x%08x, emcy 0x%04x x%u)\n",
                  i, control::to_string(d.link), control::canopen::to_string(d.state),
                  control::to_string(d.fault), d.sdo_abort, d.emcy_code, d.emcy_count);
    }
  }
  if (teach_session && !teach_session->finish()) {
    std::fprintf(stderr, "relazy: the last GNSS fixes were not stored: %s\n",
                 teach_session->last_error().c_str());
    exit_code = 1;
  }
  if (teach_session)
    std::printf("  teach GNSS: %llu fixes taken, %llu stored with the vertices, %llu dropped\n",
                static_cast<unsigned long long>(teach_session->gnss_accepted()),
                static_cast<unsigned long long>(teach_session->gnss_logged()),
                static_cast<unsigned long long>(teach_session->gnss_dropped()));
  if (teach_session && teach_session->store_failures() > 0) {
    std::fprintf(stderr, "relazy: %llu vertices not stored: %s\n",
                 static_cast<unsigned long long>(teach_session->store_failures()),
                 teach_session->last_error().c_str());
    exit_code = 1;
  }
  return exit_code;
}

}  // namespace relazy::app
