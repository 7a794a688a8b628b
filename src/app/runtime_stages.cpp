#include "src/app/runtime_stages.hpp"

#include <pthread.h>
#include <sched.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <vector>

#include "src/app/camera_setup.hpp"
#include "src/app/frame_stamp_gate.hpp"
#include "src/app/odometry_age.hpp"

namespace relazy::app {
namespace {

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

// `relazy ctl status`: the mode, progress, the motor thread's stop reasons and drives, the
// estimate's age and the joysticks, read from their atomics.
std::string status_text(const RelazyConfig& c, bool teach, const RunCounters& t,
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

// ---- camera

bool CameraStage::open(const RelazyConfig& c) {
  hal::camera::SourceOptions so;
  so.pool_slots = static_cast<std::uint16_t>(c.camera.pool_frames);
  so.calibration_path = c.camera.calibration;
  try {
    source = hal::camera::open_stereo_source(c.camera.source, so);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "relazy: %s\n", e.what());
    return false;
  }
  live = source->frame_count() < 0;
  return true;
}

void CameraStage::start(const ThreadConfig& tc, FrameQueue& frames, RunCounters& t) {
  thread = std::thread([this, &tc, &frames, &t] {
    pthread_setname_np(pthread_self(), "relazy-camera");  // what top, ps -L, the HIL test see
    apply_thread_config(tc, "camera");
    hal::camera::StereoSource& camera = *source;
    msg::StereoFrame f;
    FrameStampGate stamp_gate;
    // Runs until the motor thread has stopped the robot (not on the signal itself): while it
    // ramps down the estimates must stay fresh.
    while (t.running.load(std::memory_order_relaxed)) {
      const auto st = camera.read(f);
      if (st == hal::camera::ReadStatus::ok) {
        // The stamp is checked before anything is computed from it; a refused frame, and one a
        // full queue refuses (counted by the queue), gives its pool slot back.
        const msg::MonoNs t_read = msg::mono_now_ns();
        const auto verdict = stamp_gate.check(f.t_mono, live ? t_read : 0);
        if (verdict == FrameStampGate::Verdict::ok) {
          t.capture_to_read.record_ns(t_read - f.t_mono);
          if (!frames.push({f, t_read})) camera.pool().release(f.pool_slot);
        } else {
          camera.pool().release(f.pool_slot);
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
        std::fprintf(stderr, "relazy: camera: %s\n", camera.last_error());
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
      }
    }
  });
}

// ---- map

bool MapStage::open(const std::string& map_path, bool teach, bool append) {
  path = map_path;
  try {
    store = std::make_unique<map::MapStore>(
        path, teach ? map::MapStore::Mode::create : map::MapStore::Mode::read_write);
    if (const std::string no = teach ? teach_map_refusal(*store, append) : std::string();
        !no.empty())
      throw std::runtime_error(no);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "relazy: %s\n", e.what());
    return false;
  }
  return true;
}

void MapStage::start_read_ahead(const RelazyConfig& c) {
  // The map I/O thread reads the teach vertices ahead of the robot on its own connection.
  const RepeatSessionConfig rc = repeat_session_config(c);
  MapIoConfig mc;
  mc.path = path;
  mc.max_landmarks = rc.max_landmarks;
  mc.max_gnss = rc.max_gnss_per_vertex;
  mc.slots = std::min(MapIoThread::kMaxSlots, 2 * rc.teach_window_vertices + 4);
  mc.read_deadline_ms = c.map.read_deadline_ms;
  io = std::make_unique<MapIoThread>(mc);
  io->start();
}

// ---- localization

bool LocalizationStage::open(const RelazyConfig& c, const RuntimeOptions& o, MapStage& map,
                             const vision::StereoCamera& cam) {
  try {
    if (o.mode != RunMode::teach) map.start_read_ahead(c);
    pipeline = std::make_unique<LocalizationPipeline>(c, o.mode, *map.store, o.teach_run, cam,
                                                      map.io.get());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "relazy: %s\n", e.what());
    return false;
  }
  return true;
}

void LocalizationStage::start(const RelazyConfig& c, CameraStage& camera, FrameQueue& frames,
                              GnssQueue& fixes, OdometryQueue& odometry, EstimateMailbox& estimates,
                              RunCounters& t) {
  // Only a live camera's frames have a deadline: a recorded source keeps every frame and every
  // solve runs to convergence, so its estimates do not depend on the machine (as replay's).
  if (camera.live)
    pipeline->set_frame_budget(static_cast<std::int64_t>(c.localization.frame_budget_ms * 1e6));
  odometry_max_age = odometry_max_age_ns(static_cast<std::int64_t>(c.can.period_ms * 1e6));
  thread = std::thread([this, &c, &camera, &frames, &fixes, &odometry, &estimates, &t] {
    pthread_setname_np(pthread_self(), "relazy-localize");
    apply_thread_config(c.runtime.localization, "localization");
    loop(camera, frames, fixes, odometry, estimates, t);
  });
}

void LocalizationStage::loop(CameraStage& camera, FrameQueue& frames, GnssQueue& fixes,
                             OdometryQueue& odometry, EstimateMailbox& estimates, RunCounters& t) {
  const bool teach = pipeline->mode() == RunMode::teach;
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
    if (camera.live) {
      QueuedFrame newer;
      while (frames.pop(newer)) {
        camera.source->pool().release(f.pool_slot);
        t.skipped.fetch_add(1, std::memory_order_relaxed);
        q = newer;
      }
    }
    const msg::MonoNs t_taken = msg::mono_now_ns();
    t.queue_wait.record_ns(t_taken - q.t_read);
    hand_over_fixes(f.t_mono);  // the fixes received before this frame first
    const cv::Mat& left = camera.source->pool().left(f.pool_slot);
    const cv::Mat& right = camera.source->pool().right(f.pool_slot);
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
      if (nan_to > 0 && t_pub >= nan_from && t_pub < nan_to) {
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
    camera.source->pool().release(f.pool_slot);
    t.frames.fetch_add(1, std::memory_order_relaxed);
  }
  // Teach ends: the fixes that came after the last frame belong to the route too (they are
  // appended to the last vertex, as relazy teach does).
  if (teach) {
    take_fixes();
    hand_over_fixes(std::numeric_limits<msg::MonoNs>::max());
  }
}

// ---- recorder

bool RecorderStage::open(const RelazyConfig& c, const RuntimeOptions& o,
                         const hal::camera::StereoCalibration& cal, const std::string& map_path,
                         LocalizationPipeline& pipeline) {
  try {
    const std::string log = record_path(c, o);
    if (!log.empty()) {
      InputRecorderConfig rc;
      rc.path = log;
      rc.frame_width = cal.width;
      rc.frame_height = cal.height;
      rc.max_bytes = static_cast<std::uint64_t>(c.runtime.log_max_mb * 1e6);
      recorder = std::make_unique<InputRecorder>(rc, log_header(c, o, cal, map_path));
      recorder->start();
      pipeline.set_recorder(recorder.get());
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "relazy: input log: %s\n", e.what());
    return false;
  }
  return true;
}

// ---- joysticks

void Joysticks::open(const RelazyConfig& c) {
  if (!c.joystick.device.empty()) {
    JoystickThreadConfig jc;
    jc.device = c.joystick.device;
    joystick = std::make_unique<JoystickThread>(jc, joystick_box);
  }
  const std::string& dm = c.safety.deadman_device;
  if (dm.empty()) return;
  if (dm == c.joystick.device) {
    shared = true;
    return;
  }
  JoystickThreadConfig dc;
  dc.device = dm;
  deadman = std::make_unique<JoystickThread>(dc, deadman_box);
}

// ---- motor and CAN bus

bool MotorStage::open(const RelazyConfig& c, const RuntimeOptions& o, MapStage& map,
                      EstimateMailbox& estimates, OdometryQueue& odometry) {
  const bool teach = o.mode == RunMode::teach;
  path =
      std::make_unique<control::TaughtPath>(teach ? 1 : map.store->vertex_count(o.teach_run) + 1);
  if (!o.drive) return true;
  std::string err;
  bus = hal::can::open_can_bus(c.can.bus, &err);
  if (!bus) {
    std::fprintf(stderr, "relazy: CAN bus %s: %s\n", c.can.bus.c_str(), err.c_str());
    return false;
  }
  if (!teach && !load_taught_path(*map.store, o.teach_run, T_vehicle_camera(c), *path, err)) {
    std::fprintf(stderr, "relazy: %s: %s\n", map.path.c_str(), err.c_str());
    return false;
  }
  MotorThreadConfig mc;
  mc.master = master_config(c);
  mc.period_ns = mc.master.period_ns;
  mc.tracker.max_speed_mps = c.tracker.max_speed_mps;
  mc.tracker.max_accel_mps2 = c.tracker.max_accel_mps2;
  mc.tracker.max_omega_rps = c.tracker.max_omega_rps;
  mc.tracker.max_lateral_m = c.tracker.max_lateral_error_m;
  mc.tracker.preview_s = c.tracker.preview_s;
  mc.safety.estimate_timeout_s = c.safety.estimate_timeout_s;
  mc.safety.max_position_sigma_m = c.safety.max_position_sigma_m;
  mc.safety.stop_decel_mps2 = c.safety.stop_decel_mps2;
  mc.max_send_failures = c.can.max_send_failures;
  mc.max_rx_frames = c.can.max_rx_frames_per_cycle;
  mc.flood_cycles = c.can.flood_cycles;
  mc.start_prior_is_localization =
      c.localization.method == "vo_only" || c.localization.method == "gnss_only";
  // The dead-man (safety.deadman_device): held, or the robot stops, in teach and repeat.
  mc.safety.deadman_required = !c.safety.deadman_device.empty();
  mc.joystick = joystick_mapping(c.joystick);
  mc.deadman = joystick_mapping(c.joystick);
  mc.deadman.deadman_button = c.safety.deadman_button;
  joysticks.open(c);
  motor = std::make_unique<MotorThread>(mc, *bus, *path, estimates, odometry, nullptr,
                                        joysticks.joystick_state(), joysticks.deadman_state());
  motor->set_mode(teach ? MotorMode::manual : MotorMode::repeat);
  return true;
}

void MotorStage::start(const RelazyConfig& c) {
  if (motor) start_with_thread_config(c.runtime.motor, "motor", [&] { motor->start(); });
}

// ---- gnss

void GnssStage::open(const RelazyConfig& c, GnssQueue& out) {
  if (!c.gnss.enabled || c.gnss.device.empty()) return;
  GnssThreadConfig gc;
  gc.serial.device = c.gnss.device;
  gc.serial.baud = c.gnss.baud;
  gnss = std::make_unique<GnssThread>(gc, out);
}

void GnssStage::start(const RelazyConfig& c) {
  if (gnss) start_with_thread_config(c.runtime.gnss, "gnss", [&] { gnss->start(); });
}

// ---- control socket

bool ControlStage::open(const RelazyConfig& c, bool teach, const RunCounters& t,
                        MotorStage& motor_stage) {
  if (c.runtime.control_socket.empty()) return true;
  MotorThread* const motor = motor_stage.motor.get();
  const Joysticks& joysticks = motor_stage.joysticks;
  auto handle = [&c, teach, &t, motor, &joysticks](ControlCommand cmd,
                                                   const ControlPeer& peer) -> std::string {
    if (cmd == ControlCommand::status) return status_text(c, teach, t, motor, joysticks);
    if (!motor) throw std::runtime_error("not driving (relazy run --no-drive)");
    if (cmd == ControlCommand::stop) {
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
    server = std::make_unique<ControlServer>(
        ControlServerConfig{c.runtime.control_socket, c.runtime.control_group}, handle);
  } catch (const ControlSocketError& e) {
    std::fprintf(stderr, "relazy: %s\n", e.what());
    return false;
  }
  return true;
}

}  // namespace relazy::app
