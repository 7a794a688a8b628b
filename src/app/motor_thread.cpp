#include "src/app/motor_thread.hpp"

#include <pthread.h>
#include <time.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

namespace relazy::app {
namespace {
MotorThreadConfig with_period(MotorThreadConfig c) {
  c.master.period_ns = c.period_ns;  // the master's PDO cycle is the motor loop
  c.safety.resume_accel_mps2 = c.tracker.max_accel_mps2;  // a resume ramps like a start
  return c;
}
}  // namespace

void publish_estimate(EstimateMailbox& box, const msg::LocalizationEstimate& e) {
  EstimateMail m;
  m.t_mono = e.t_mono;
  m.t_published = msg::mono_now_ns();
  m.run_id = e.run_id;
  m.vertex_index = e.vertex_index;
  std::memcpy(m.T_qm, e.T_qm.data(), sizeof m.T_qm);
  std::memcpy(m.cov_T_qm, e.cov_T_qm.data(), sizeof m.cov_T_qm);
  m.source = e.source;
  m.safe = e.safe;
  m.health = e.health;
  box.write(m);
}

bool read_estimate(const EstimateMailbox& box, msg::LocalizationEstimate& out,
                   msg::MonoNs* t_published) {
  EstimateMail m;
  if (!box.read(m)) return false;
  if (t_published) *t_published = m.t_published;
  out.t_mono = m.t_mono;
  out.run_id = m.run_id;
  out.vertex_index = m.vertex_index;
  std::memcpy(out.T_qm.data(), m.T_qm, sizeof m.T_qm);
  std::memcpy(out.cov_T_qm.data(), m.cov_T_qm, sizeof m.cov_T_qm);
  out.source = m.source;
  out.safe = m.safe;
  out.health = m.health;
  return true;
}

MotorThread::MotorThread(const MotorThreadConfig& config, hal::can::CanBus& bus,
                         const control::TaughtPath& path, const EstimateMailbox& estimates,
                         OdometryQueue& odometry_out, const Mailbox<msg::DriveCommand>* manual,
                         const Mailbox<hal::JoystickState>* joystick,
                         const Mailbox<hal::JoystickState>* deadman)
    : cfg_(with_period(config)),
      bus_(bus),
      estimates_(estimates),
      odometry_out_(odometry_out),
      manual_(manual),
      joystick_(joystick),
      deadman_(deadman),
      master_(cfg_.master),
      tracker_(config.tracker, path),
      safety_(cfg_.safety),
      kin_(config.master.effective_track_width_m) {}

MotorThread::~MotorThread() {
  stop();
}

std::size_t drive_acceptance_filters(const control::Cia402MasterConfig& m,
                                     std::span<hal::can::CanFilter> out) {
  std::size_t n = 0;
  for (std::size_t i = 0; i < m.n_drives && n < out.size(); ++i) {
    out[n].id = m.drives[i].node_id;
    out[n].mask = 0x7Fu | msg::CanFrame::kEffFlag | msg::CanFrame::kRtrFlag;
    ++n;
  }
  return n;
}

void MotorThread::begin(msg::MonoNs now) {
  std::array<hal::can::CanFilter, control::Cia402MasterConfig::kMaxDrives> filters{};
  const std::size_t n = drive_acceptance_filters(cfg_.master, filters);
  if (n > 0 && bus_.set_filters(std::span<const hal::can::CanFilter>(filters.data(), n)))
    stats_.rx_filters.store(static_cast<std::uint32_t>(n), std::memory_order_relaxed);
  master_.start(now);
  flush();
  last_cycle_ = now;
}

void MotorThread::flush() {
  for (const auto& f : master_.outbox()) {
    // Try once: a full OS queue is counted, never waited on inside the cycle.
    if (bus_.send(f, 0) == hal::can::CanStatus::ok) {
      stats_.frames_tx.fetch_add(1, std::memory_order_relaxed);
      tx_fail_streak_ = 0;
    } else {
      stats_.tx_failures.fetch_add(1, std::memory_order_relaxed);
      if (tx_fail_streak_ < cfg_.max_send_failures) ++tx_fail_streak_;
    }
  }
  master_.clear_outbox();
}

void MotorThread::decide_resume(msg::MonoNs now) {
  namespace sr = control::stop_reason;
  // While drives re-enable after a fault reset these are expected, and clear by themselves.
  constexpr std::uint32_t kReenabling =
      sr::kDriveFault | sr::kDrivesNotReady | sr::kFeedbackLost | sr::kHeartbeatLost;
  std::uint32_t refused = 0;
  if (safety_.resume()) {
    refused = 0;
  } else if ((safety_.active() & ~kReenabling) != 0 || now >= resume_until_) {
    // Refused: a resume the operator was told failed must not take effect later, when the
    // reason happens to clear (a localization arriving, the dead-man pressed): that needs a
    // new resume.
    refused = safety_.active() != 0 ? safety_.active() : safety_.latched();
  } else {
    return;  // drives still re-enabling: try again next cycle
  }
  resume_pending_ = false;
  stats_.resume_refused.store(refused, std::memory_order_relaxed);
  stats_.resume_decisions.fetch_add(1, std::memory_order_release);
}

void MotorThread::cycle(msg::MonoNs now) {
  const double dt = last_cycle_
                        ? std::clamp(static_cast<double>(now - last_cycle_) * 1e-9, 1e-4, 0.2)
                        : static_cast<double>(cfg_.period_ns) * 1e-9;
  last_cycle_ = now;

  // Bounded: a flood (a babbling node, a hostile UDP peer) cannot take the cycle over.
  msg::CanFrame f;
  int rx = 0;
  while (rx < cfg_.max_rx_frames && bus_.receive(f, 0) == hal::can::CanStatus::ok) {
    master_.handle_frame(f, now);
    ++rx;
  }
  stats_.frames_rx.fetch_add(static_cast<std::uint64_t>(rx), std::memory_order_relaxed);
  stats_.rx_filtered.store(bus_.stats().rx_filtered, std::memory_order_relaxed);
  if (rx >= cfg_.max_rx_frames) {
    stats_.rx_limited_cycles.fetch_add(1, std::memory_order_relaxed);
    if (flood_streak_ < cfg_.flood_cycles) ++flood_streak_;
  } else {
    flood_streak_ = 0;
  }

  const msg::WheelOdometry odo = master_.wheel_odometry(now);
  if (odo.valid) {
    tracker_.add_odometry(odo);
    if (!odometry_out_.push(odo)) stats_.odometry_dropped.fetch_add(1, std::memory_order_relaxed);
  }

  bool new_est = false;
  const std::uint64_t version = estimates_.version();
  msg::LocalizationEstimate mail;
  msg::MonoNs t_published = 0, t_taken = 0;
  if (version != est_version_ && read_estimate(estimates_, mail, &t_published)) {
    if (measure_latency_) t_taken = msg::mono_now_ns();
    est_version_ = version;
    const auto timeout = static_cast<msg::MonoNs>(cfg_.safety.estimate_timeout_s * 1e9);
    if (!msg::is_finite(mail)) {
      // Never driven on: the supervisor stops (estimate-invalid) until a finite one comes.
      est_invalid_ = true;
      stats_.estimates_invalid.fetch_add(1, std::memory_order_relaxed);
    } else if (mail.t_mono > now || mail.t_mono < now - timeout) {
      // A stamp from the future would never age (and would make the tracker ignore every
      // honest estimate after it); one older than the timeout cannot be carried forward.
      stats_.estimates_refused.fetch_add(1, std::memory_order_relaxed);
    } else {
      est_ = mail;
      est_rx_ = now;
      have_est_ = true;
      if (msg::is_correction(mail.source) || cfg_.start_prior_is_localization) localized_ = true;
      est_invalid_ = false;
      new_est = true;
      tracker_.set_estimate(est_);
      stats_.estimates.fetch_add(1, std::memory_order_relaxed);
    }
  }

  MotorMode mode = mode_.load(std::memory_order_acquire);
  // Joysticks: the latest state their reader threads published (a read that meets a write in
  // progress keeps the last copy); one never written, stale or disconnected reads as released
  // (hal::joystick_live: a copy older than stale_ns is not live).
  if (joystick_) joystick_->read(js_);
  if (deadman_) deadman_->read(deadman_state_);
  const bool have_js = joystick_ != nullptr;
  const bool deadman = deadman_ && hal::deadman_pressed(deadman_state_, cfg_.deadman, now);
  // Manual moves in repeat (e.g. back onto the path before a resume): with the robot held at a
  // standstill, pushing a stick with the joystick's dead-man button held hands the drives to the
  // sticks, driving as in teach (after an explicit resume). Letting go of the button latches an
  // operator stop and gives the robot back to the tracker, which again waits for a resume. (The
  // button alone, sticks centred, is the supervisor's dead-man when both are one button.)
  const bool stick_held = have_js && hal::deadman_pressed(js_, cfg_.joystick, now);
  const msg::DriveCommand stick =
      have_js ? hal::joystick_command(js_, cfg_.joystick, now) : msg::DriveCommand{};
  const bool stick_pushed = stick.v_mps != 0.0 || stick.omega_rps != 0.0;
  if (mode == MotorMode::repeat && !manual_override_ && stick_held && stick_pushed &&
      safety_.stopping() && safety_.standstill()) {
    manual_override_ = true;
    stats_.manual_overrides.fetch_add(1, std::memory_order_relaxed);
  }
  if (manual_override_ && (mode != MotorMode::repeat || !stick_held)) {
    manual_override_ = false;
    safety_.stop();
  }
  if (manual_override_) mode = MotorMode::manual;
  msg::DriveCommand wanted;
  if (mode == MotorMode::repeat) {
    wanted = tracker_.update(now, dt);
  } else if (manual_ && manual_->read(wanted)) {
    if (now - wanted.t_mono > 3 * cfg_.period_ns + 200'000'000)
      wanted = msg::DriveCommand{};  // stale
  } else if (have_js) {
    wanted = stick;
  }

  control::SafetyInputs in;
  in.now = now;
  in.need_estimate = mode == MotorMode::repeat;
  in.estimate_t = have_est_ ? est_rx_ : 0;
  in.estimate_safe = have_est_ && est_.safe;
  in.estimate_valid = !est_invalid_;
  in.localized = localized_;
  in.camera_frozen = have_est_ && (est_.health & msg::kHealthCameraFrozen);
  in.odometry_mismatch = have_est_ && (est_.health & msg::kHealthOdometryMismatch);
  in.position_sigma_m =
      have_est_ ? msg::horizontal_sigma_m(est_) : std::numeric_limits<double>::infinity();
  in.drives_ready = master_.all_enabled();
  in.drive_fault = master_.any_fault();
  in.drive_heartbeat_lost = false;
  for (std::size_t i = 0; i < master_.drive_count(); ++i) {
    if (master_.drive(i).fault == control::DriveFault::heartbeat_lost)
      in.drive_heartbeat_lost = true;
    if (master_.drive(i).fault == control::DriveFault::feedback_lost) in.drive_feedback_lost = true;
  }
  in.bus_off = bus_.state() == hal::can::BusState::bus_off;
  in.can_send_failed = tx_fail_streak_ >= cfg_.max_send_failures;
  in.can_flood = flood_streak_ >= cfg_.flood_cycles;
  in.deadman_pressed = deadman;
  in.tracker_fault = mode == MotorMode::repeat &&
                     (tracker_.status().mode == control::TrackerStatus::Mode::off_path ||
                      tracker_.status().mode == control::TrackerStatus::Mode::invalid_pose);
  if (stop_.exchange(false, std::memory_order_acq_rel)) safety_.stop();
  if (!shutting_down_ && shutdown_.load(std::memory_order_acquire)) {
    shutting_down_ = true;
    safety_.shutdown();
    ramp_deadline_ = now + cfg_.shutdown_timeout_ns;
  }
  last_cmd_ = safety_.apply(wanted, in, dt);
  if (safety_.stopping()) tracker_.hold(last_cmd_.v_mps);  // no ramping up while held
  // Motors first: the drives are disabled only once the ramp has reached zero (or its bound).
  if (shutting_down_ && !master_shut_down_ && (safety_.standstill() || now > ramp_deadline_)) {
    master_.request_shutdown(now);
    master_shut_down_ = true;
  }
  if (resume_.exchange(false, std::memory_order_acq_rel)) {
    // An explicit resume also clears latched drive faults (the master re-enables the drives,
    // which takes a few heartbeats); otherwise it is decided now.
    const bool reenable = master_.any_fault();
    if (reenable) master_.reset_faults(now);
    resume_pending_ = true;
    resume_until_ = reenable ? now + kResumeWindowNs : now;
  }
  if (resume_pending_) decide_resume(now);
  stats_.stop_reasons.store(safety_.latched(), std::memory_order_relaxed);

  master_.set_wheel_speeds(
      kin_.wheels_limited(last_cmd_.v_mps, last_cmd_.omega_rps, cfg_.max_wheel_mps));
  const std::uint64_t rpdo_before = master_.rpdo_sent();
  master_.update(now);
  flush();
  if (new_est && measure_latency_ && master_.rpdo_sent() != rpdo_before) {
    const msg::MonoNs t_can = msg::mono_now_ns();
    est_to_can_.record_ns(t_can - est_.t_mono);
    mailbox_.record_ns(t_taken - t_published);
    take_to_can_.record_ns(t_can - t_taken);
  }
  stats_.drives_enabled.store(master_.all_enabled(), std::memory_order_relaxed);
  stats_.drive_fault.store(master_.any_fault(), std::memory_order_relaxed);
  stats_.cycles.fetch_add(1, std::memory_order_relaxed);
}

void MotorThread::run() {
  const std::int64_t period = cfg_.period_ns;
  msg::MonoNs next = msg::mono_now_ns();
  begin(next);
  msg::MonoNs prev = 0;
  bool stopping = false;
  msg::MonoNs shutdown_deadline = 0;
  for (;;) {
    next += period;
    timespec ts{static_cast<time_t>(next / 1'000'000'000), static_cast<long>(next % 1'000'000'000)};
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
    }
    const msg::MonoNs start = msg::mono_now_ns();
    wakeup_.record_ns(start - next);
    if (prev) jitter_.record_ns(std::abs((start - prev) - period));
    prev = start;
    if (start - next > period) {  // a whole period late: do not try to catch up in a burst
      stats_.overruns.fetch_add(1, std::memory_order_relaxed);
      next = start;
    }
    if (!run_.load(std::memory_order_acquire) && !stopping) {
      stopping = true;
      shutdown_deadline = start + shutdown_bound_ns();
      request_shutdown();  // cycle() ramps to zero, then shuts the drives down
    }
    cycle(start);
    cycle_time_.record_ns(msg::mono_now_ns() - start);
    if (stopping && (master_.shutdown_complete() || start > shutdown_deadline)) break;
  }
}

void MotorThread::start() {
  if (thread_.joinable()) return;
  measure_latency_ = true;
  run_.store(true, std::memory_order_release);
  thread_ = std::thread([this] {
    pthread_setname_np(pthread_self(), "relazy-motor");
    run();
  });
}

void MotorThread::stop() {
  run_.store(false, std::memory_order_release);
  if (thread_.joinable()) thread_.join();
}

void MotorThread::print_stats(std::FILE* out) const {
  char line[160];
  jitter_.format("motor period jitter", line, sizeof line);
  std::fprintf(out, "%s\n", line);
  cycle_time_.format("motor cycle time", line, sizeof line);
  std::fprintf(out, "%s\n", line);
  wakeup_.format("motor wake-up latency", line, sizeof line);
  std::fprintf(out, "%s\n", line);
  mailbox_.format("estimate mailbox -> motor", line, sizeof line);
  std::fprintf(out, "%s\n", line);
  take_to_can_.format("estimate taken -> CAN", line, sizeof line);
  std::fprintf(out, "%s\n", line);
  est_to_can_.format("capture -> CAN", line, sizeof line);
  std::fprintf(out, "%s\n", line);
  char reasons[128];
  control::format_stop_reasons(stats_.stop_reasons.load(), reasons, sizeof reasons);
  std::fprintf(out,
               "motor: cycles=%llu overruns=%llu estimates=%llu estimates_invalid=%llu "
               "estimates_refused=%llu rx=%llu rx_limited_cycles=%llu rx_filters=%u "
               "rx_filtered=%llu tx=%llu tx_failures=%llu odometry_dropped=%llu enabled=%d "
               "fault=%d stop=[%s]\n",
               static_cast<unsigned long long>(stats_.cycles.load()),
               static_cast<unsigned long long>(stats_.overruns.load()),
               static_cast<unsigned long long>(stats_.estimates.load()),
               static_cast<unsigned long long>(stats_.estimates_invalid.load()),
               static_cast<unsigned long long>(stats_.estimates_refused.load()),
               static_cast<unsigned long long>(stats_.frames_rx.load()),
               static_cast<unsigned long long>(stats_.rx_limited_cycles.load()),
               stats_.rx_filters.load(), static_cast<unsigned long long>(stats_.rx_filtered.load()),
               static_cast<unsigned long long>(stats_.frames_tx.load()),
               static_cast<unsigned long long>(stats_.tx_failures.load()),
               static_cast<unsigned long long>(stats_.odometry_dropped.load()),
               stats_.drives_enabled.load() ? 1 : 0, stats_.drive_fault.load() ? 1 : 0, reasons);
}

}  // namespace relazy::app
