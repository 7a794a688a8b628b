#include "src/app/runtime.hpp"

#include <sys/mman.h>
#include <sys/stat.h>
#include <systemd/sd-daemon.h>

#include <opencv2/core/utility.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "src/app/camera_setup.hpp"
#include "src/app/latency_profile.hpp"
#include "src/app/runtime_stages.hpp"
#include "src/app/signals.hpp"

namespace relazy::app {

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

// `relazy run --profile`: every histogram and counter of the run, the estimate chain first
// (src/app/latency_profile.hpp gives the format).
LatencyProfile build_profile(const RunCounters& t, const LocalizationPipeline& pipeline,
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
      std::printf(
          "relazy: slip model: from the configuration; teach run %u's slip statistics "
          "are unusable\n",
          teach_run);
      break;
    case Restore::empty:
      std::printf("relazy: slip model: from the configuration (%s)\n",
                  d.refine_carry_stretches < 1.0 ? "dead_reckoning.refine_carry_stretches 0"
                  : stored                       ? "the teach measured no stretch"
                           : "the map holds no slip statistics for the teach run");
      break;
    case Restore::disabled:
      break;
  }
}

// The test hook of RuntimeOptions (nan_estimate_from_s, nan_estimate_to_s), from the launch.
void set_nan_hook(const RuntimeOptions& opt, LocalizationStage& localization) {
  const msg::MonoNs t_launch = msg::mono_now_ns();
  localization.nan_from = t_launch + static_cast<msg::MonoNs>(opt.nan_estimate_from_s * 1e9);
  localization.nan_to = opt.nan_estimate_to_s > 0
                            ? t_launch + static_cast<msg::MonoNs>(opt.nan_estimate_to_s * 1e9)
                            : 0;
  if (localization.nan_to > 0)
    std::fprintf(stderr, "relazy: TEST HOOK: estimates from %.1f s to %.1f s are made NaN\n",
                 opt.nan_estimate_from_s, opt.nan_estimate_to_s);
}

// One run: the hand-offs between the threads and the stages around them (runtime_stages.hpp),
// in the order the data flows. Members are destroyed in reverse: the control socket first, the
// camera last; the hand-offs outlive every thread.
struct Run {
  FrameQueue frames;          // camera -> localization (pool slot indices)
  GnssQueue fixes;            // gnss -> localization
  EstimateMailbox estimates;  // localization -> motor (latest value)
  OdometryQueue odometry;     // motor -> localization (wheel odometry)
  RunCounters t;

  CameraStage camera;
  MapStage map;
  LocalizationStage localization;
  RecorderStage recorder;
  MotorStage motor;
  GnssStage gnss;
  ControlStage control;

  bool teach() const { return localization.pipeline->mode() == RunMode::teach; }
};

// The main thread's reports: the statistics (on SIGUSR1 and at exit), the --profile file (at
// start, on SIGUSR1, at exit: written by this thread; the real-time threads only record), and
// the closing report of the drives and the teach's map.
class Report {
 public:
  Report(const RelazyConfig& cfg, const RuntimeOptions& opt, const Run& run)
      : cfg_(cfg),
        opt_(opt),
        run_(run),
        profile_(build_profile(run.t, *run.localization.pipeline, run.motor.motor.get(),
                               run.gnss.gnss.get(), run.recorder.recorder.get(), *run.camera.source,
                               static_cast<std::int64_t>(cfg.can.period_ms * 1e6))) {}

  bool write_profile(const char* why, double elapsed_s) const {
    if (opt_.profile_path.empty()) return true;
    std::string err;
    if (profile_.write(opt_.profile_path, {run_.teach() ? "teach" : "repeat", why, elapsed_s}, err))
      return true;
    std::fprintf(stderr, "relazy: --profile: %s\n", err.c_str());
    return false;
  }

  void print_stats() const;
  // After every thread stopped: the statistics, the profile, the drives, the teach's last
  // fixes and failures. Returns the exit code.
  int close(msg::MonoNs t_start) const;

 private:
  const RelazyConfig& cfg_;
  const RuntimeOptions& opt_;
  const Run& run_;
  const LatencyProfile profile_;
};

void Report::print_stats() const {
  const RelazyConfig& cfg = cfg_;
  const RunCounters& t = run_.t;
  const bool teach = run_.teach();
  const bool live_camera = run_.camera.live;
  const hal::camera::StereoSource* camera = run_.camera.source.get();
  const MotorThread* motor = run_.motor.motor.get();
  const GnssThread* gnss = run_.gnss.gnss.get();
  const MapIoThread* map_io = run_.map.io.get();
  const InputRecorder* recorder = run_.recorder.recorder.get();
  const RepeatSession* repeat_session = run_.localization.pipeline->repeat();
  const TeachSession* teach_session = run_.localization.pipeline->teach();
  const std::int64_t odometry_max_age = run_.localization.odometry_max_age;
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
}

int Report::close(msg::MonoNs t_start) const {
  const MotorThread* motor = run_.motor.motor.get();
  TeachSession* teach_session = run_.localization.pipeline->teach();
  int exit_code = 0;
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

// The main thread while the others run: the systemd watchdog (fed only while the localization
// loop is alive) and status, SIGUSR1's report, the journal's stop and resume lines, SIGUSR2's
// resume, --auto-resume, --duration and the end of a recorded source. Returns when the run ends.
void supervise(const RuntimeOptions& opt, const Run& run, const Report& report,
               msg::MonoNs t_start) {
  const RunCounters& t = run.t;
  const bool teach = run.teach();
  MotorThread* const motor = run.motor.motor.get();
  const FrameQueue& frames = run.frames;
  bool resumed = false;
  msg::MonoNs last_resume_ns = t_start;
  std::uint32_t reported_reasons = 0;
  std::uint64_t reported_resumes = 0;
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
      report.print_stats();
      report.write_profile("signal", msg::ns_to_s(now - t_start));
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
}

}  // namespace

int run_runtime(const RelazyConfig& cfg, const RuntimeOptions& opt) {
  install_signal_handlers();
  // No OpenCV worker pool: its threads would inherit the creating thread's SCHED_FIFO priority
  // and CPU pinning (competing with the motor thread on its core), make frame timing depend on
  // the pool, and are not in the thread layout (DESIGN.md section 3). Every OpenCV call runs on
  // the thread that makes it.
  cv::setNumThreads(0);
  Run run;
  set_nan_hook(opt, run.localization);
  // Maps, input logs and the control socket: owner read-write, group read, others nothing.
  ::umask(027);
  if (cfg.runtime.mlockall && mlockall(MCL_CURRENT | MCL_FUTURE) != 0)
    std::fprintf(stderr, "relazy: mlockall failed (needs CAP_IPC_LOCK); continuing unlocked\n");
  const std::string map_path = opt.map_path.empty() ? cfg.map.path : opt.map_path;
  const bool teach = opt.mode == RunMode::teach;

  // ---- start-up, every stage opened in the order the data flows (errors: exit code 2)
  if (!run.camera.open(cfg) || !run.map.open(map_path, teach, opt.append)) return 2;
  const hal::camera::StereoCalibration& cal = run.camera.source->calibration();
  if (!run.localization.open(cfg, opt, run.map, stereo_camera(cal))) return 2;
  if (const RepeatSession* r = run.localization.pipeline->repeat();
      r && cfg.dead_reckoning.refine_online)
    print_slip_start(*r, *run.map.store, opt.teach_run, cfg.dead_reckoning);
  if (!run.recorder.open(cfg, opt, cal, map_path, *run.localization.pipeline)) return 2;
  if (!run.motor.open(cfg, opt, run.map, run.estimates, run.odometry)) return 2;
  run.gnss.open(cfg, run.fixes);
  if (!run.control.open(cfg, teach, run.t, run.motor)) return 2;
  const Report report(cfg, opt, run);
  if (!report.write_profile("start", 0.0)) return 2;  // a path that cannot be written

  // ---- the threads: camera -> frames -> localization -> estimates -> motor -> bus, then the
  // side threads (gnss before the joysticks, the motor thread, the control socket)
  run.camera.start(cfg.runtime.camera, run.frames, run.t);
  run.localization.start(cfg, run.camera, run.frames, run.fixes, run.odometry, run.estimates,
                         run.t);
  run.gnss.start(cfg);
  run.motor.joysticks.start();
  run.motor.start(cfg);
  run.control.start();

  sd_notify(0, "READY=1");
  const msg::MonoNs t_start = msg::mono_now_ns();
  supervise(opt, run, report, t_start);

  sd_notify(0, "STOPPING=1");
  // The motors first: latch a stop (the supervisor ramps down at safety.stop_decel_mps2 and the
  // tracker's command is no longer used), let the motor thread finish the CANopen shutdown, and
  // only then stop the threads that feed it, so nothing it still reads goes stale meanwhile.
  run.control.stop();
  run.motor.stop();
  run.motor.joysticks.stop();
  run.t.running = false;
  run.camera.join();
  run.localization.join();
  run.recorder.stop();  // after the localization thread, its only producer
  run.gnss.stop();
  return report.close(t_start);
}

}  // namespace relazy::app
