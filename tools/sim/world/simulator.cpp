#include "tools/sim/world/simulator.hpp"

#include <time.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>

#include "hal/camera/shm_ring.hpp"
#include "hal/can/can_bus.hpp"
#include "tools/sim/drive_emulator.hpp"
#include "tools/sim/world/pty_link.hpp"
#include "tools/sim/world/renderer.hpp"

namespace relazy::sim {
namespace {

std::unique_ptr<AsyncFile> open_log(const char* option, const std::string& path, const char* mode) {
  try {
    return std::make_unique<AsyncFile>(path, mode);
  } catch (const std::runtime_error&) {
    throw std::runtime_error(std::string(option) + " " + path + ": cannot open for writing");
  }
}

std::int64_t mono_now_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000LL + ts.tv_nsec;
}

void sleep_until_ns(std::int64_t t) {
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(t / 1'000'000'000LL);
  ts.tv_nsec = static_cast<long>(t % 1'000'000'000LL);
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}

Pose2 compose(const Pose2& a, const Pose2& b) {
  const double c = std::cos(a.yaw), s = std::sin(a.yaw);
  return {a.x + c * b.x - s * b.y, a.y + s * b.x + c * b.y,
          std::remainder(a.yaw + b.yaw, 2 * M_PI)};
}

Pose2 start_pose(const Scenario& s, SimMode mode) {
  return mode == SimMode::repeat ? compose(s.start, s.repeat_start_offset) : s.start;
}

Scenario with_options(Scenario s, const SimOptions& o) {
  s.lighting.scale = o.lighting_scale;
  if (std::isfinite(o.start_utc_s)) s.start_utc_s = o.start_utc_s;
  return s;
}

AutopilotConfig autopilot_config(const Scenario& s) {
  AutopilotConfig c;
  c.speed_mps = s.teach_speed_mps;
  c.track_width_m = s.plant.track_width_m;
  return c;
}

}  // namespace

Simulator::Simulator(const Scenario& scenario, const SimOptions& options)
    : scenario_(with_options(scenario, options)),
      opt_(options),
      route_(scenario_.start, scenario_.route),
      plant_(scenario_.plant, start_pose(scenario_, options.mode), options.seed),
      autopilot_(route_, autopilot_config(scenario_)),
      gnss_(scenario_, options.seed),
      terrain_(scenario_.terrain, scenario_.world_seed),
      gnss_line_(scenario_.gnss.baud) {
  dt_ = 1.0 / scenario_.plant.rate_hz;
  if (opt_.can_uri != "none") {
    std::string err;
    bus_ = hal::can::open_can_bus(opt_.can_uri, &err);
    if (!bus_) throw std::runtime_error("--can " + opt_.can_uri + ": " + err);
    DriveEmulatorConfig l, r;
    l.node_id = scenario.drives.left_node;
    r.node_id = scenario.drives.right_node;
    l.time_constant_s = r.time_constant_s = scenario.drives.time_constant_s;
    left_drive_ = std::make_unique<DriveEmulator>(l);
    right_drive_ = std::make_unique<DriveEmulator>(r);
    // The drives see the bus through its arbitration (can-flood starves what a babbler beats).
    drive_bus_ = std::make_unique<ArbitratedBus>(*bus_);
    network_ = std::make_unique<DriveNetwork>(*drive_bus_);
    network_->add(*left_drive_);
    network_->add(*right_drive_);
  }
  if (opt_.gnss_link != "none") pty_ = std::make_unique<PtyLink>(opt_.gnss_link);
  if (opt_.camera_shm != "none") {
    std::string name = opt_.camera_shm;
    if (name.rfind("shm:", 0) == 0) name = name.substr(4);
    if (name.empty()) throw std::runtime_error("--camera-shm: empty ring name");
    renderer_ = std::make_unique<StereoRenderer>(scenario_, scenario_.world_seed);
    hal::camera::StereoCalibration calib;
    const CameraSimConfig& c = scenario.camera;
    calib.fx = c.fx;
    calib.fy = c.fy;
    calib.cx = c.cx;
    calib.cy = c.cy;
    calib.baseline_m = c.baseline_m;
    calib.width = c.width;
    calib.height = c.height;
    calib.T_body_left_rect = c.T_vehicle_camera;
    ring_ = std::make_unique<hal::camera::ShmFrameRingWriter>(name, calib,
                                                              static_cast<std::uint32_t>(c.slots));
    const auto px = static_cast<std::size_t>(c.width) * static_cast<std::size_t>(c.height);
    left_img_.assign(px, 0);
    right_img_.assign(px, 0);
  }
  if (!opt_.truth_csv.empty()) {
    truth_ = open_log("--truth", opt_.truth_csv, "w");
    // mono_s: the sample's time on relazy's clock, seconds after t0_mono_ns (t plus the slips).
    truth_->printf("t,x,y,yaw,mono_s\n");
    truth_->printf("%.4f,%.5f,%.5f,%.6f,%.4f\n", 0.0, plant_.pose().x, plant_.pose().y,
                   plant_.pose().yaw, 0.0);
  }
  if (!opt_.gnss_log.empty()) {
    gnss_log_ = open_log("--gnss-log", opt_.gnss_log, "wb");
  }
  if (!opt_.gnss_truth_csv.empty()) {
    gnss_truth_ = open_log("--gnss-truth", opt_.gnss_truth_csv, "w");
    // quality: 0 none, 4 RTK fixed, 5 RTK float (GGA); positions in the world frame of --truth.
    gnss_truth_->printf(
        "t,utc,quality,antenna_x,antenna_y,reported_x,reported_y,sigma_reported_m,"
        "sigma_true_m,latency_s,outlier,wrong_fix,outage\n");
  }
  t0_mono_ = mono_now_ns();
  // Drives boot with the simulator unless a drive-boot-late fault holds one back.
  if (network_) {
    if (opt_.faults.boot_time(0) <= 0.0) left_drive_->power_on(t0_mono_, *drive_bus_);
    if (opt_.faults.boot_time(1) <= 0.0) right_drive_->power_on(t0_mono_, *drive_bus_);
  }
  if (renderer_ && opt_.realtime_factor > 0.0)
    render_thread_ = std::thread([this] { render_loop(); });
}

Simulator::~Simulator() {
  if (render_thread_.joinable()) {
    {
      std::lock_guard<PiMutex> lock(render_mutex_);
      render_stop_ = true;
    }
    render_cv_.notify_one();
    render_thread_.join();
  }
}

std::int64_t Simulator::mono_at(double t) const {
  return t0_mono_ + slip_ns_ + static_cast<std::int64_t>(std::llround(t * 1e9));
}

void Simulator::wheel_speeds_from_drives(double& left, double& right) const {
  const DrivesConfig& d = scenario_.drives;
  // 0x606C units -> motor rev/s -> wheel rev/s -> surface speed.
  const double k = 2.0 * M_PI * d.wheel_radius_m / (d.velocity_units_per_rps * d.gear_ratio);
  left = left_drive_ ? k * left_drive_->velocity_units() * (d.left_inverted ? -1.0 : 1.0) : 0.0;
  right = right_drive_ ? k * right_drive_->velocity_units() * (d.right_inverted ? -1.0 : 1.0) : 0.0;
}

bool Simulator::done() const {
  if (opt_.duration_s > 0.0) return t_ >= opt_.duration_s - 1e-9;
  if (opt_.mode == SimMode::teach)
    return route_done_at_ >= 0.0 && t_ >= route_done_at_ + opt_.linger_s;
  return false;
}

void Simulator::step() {
  // Sensors sample the state at t (epoch k at exactly k / rate), then the plant moves to t + dt.
  const double gnss_period = 1.0 / scenario_.gnss.rate_hz;
  if (t_ + 1e-9 >= static_cast<double>(next_gnss_) * gnss_period) {
    gnss_epoch();
    ++next_gnss_;
  }
  const bool unplugged = opt_.faults.active(FaultKind::gnss_unplug, t_);
  const bool silent = unplugged || opt_.faults.active(FaultKind::gnss_silent, t_);
  if (opt_.gnss_link != "none" && unplugged == (pty_ != nullptr)) {
    // The cable: pulled, the pty closes and its path goes (relazy's reader gets a hangup);
    // plugged back, a new pty appears at the same path (a new /dev/pts number, as USB gives).
    if (unplugged) {
      pty_.reset();
      ++stats_.gnss_unplugs;
    } else {
      pty_ = std::make_unique<PtyLink>(opt_.gnss_link);
    }
  }
  gnss_line_.poll(t_, [this, silent](const char* bytes, std::size_t n) {
    if (silent) return;  // nothing reaches the pty
    if (pty_) pty_->write(bytes, n);
    if (gnss_log_) gnss_log_->append(bytes, n);
    stats_.gnss_bytes += n;
  });
  if (renderer_) {
    const double cam_period = 1.0 / scenario_.camera.rate_hz;
    if (t_ + 1e-9 >= static_cast<double>(next_frame_) * cam_period) {
      camera_frame();
      ++next_frame_;
    }
  }
  const std::int64_t now = mono_at(t_);
  if (!opt_.faults.empty()) apply_faults(now);
  if (network_) {
    stats_.can_frames_rx += network_->poll(now, 0);
    network_->step(now);
    stats_.starved_rx = drive_bus_->starved_rx();
    stats_.starved_tx = drive_bus_->starved_tx();
  }
  double left = 0.0, right = 0.0;
  if (opt_.mode == SimMode::teach && !opt_.teach_from_can) {
    // Standing at the start for teach_wait_s: relazy, started after the simulator, then sees the
    // whole route (its first vertex at the route's start, where a repeat is placed).
    const WheelCommand cmd =
        t_ < opt_.teach_wait_s ? WheelCommand{} : autopilot_.update(plant_.pose(), dt_);
    left = cmd.left_mps;
    right = cmd.right_mps;
    // The person teaching drives the wheels; the drives' encoders still measure them, so relazy
    // gets real wheel odometry in teach as on the robot.
    if (left_drive_ && right_drive_) {
      const DrivesConfig& d = scenario_.drives;
      const double units_per_mps =
          d.velocity_units_per_rps * d.gear_ratio / (2.0 * M_PI * d.wheel_radius_m);
      left_drive_->back_drive(units_per_mps * left * (d.left_inverted ? -1.0 : 1.0));
      right_drive_->back_drive(units_per_mps * right * (d.right_inverted ? -1.0 : 1.0));
    }
    if (autopilot_.finished() && route_done_at_ < 0.0) {
      route_done_at_ = t_;
      if (opt_.verbose) std::fprintf(stderr, "relazy-sim: teach route done at t=%.2f s\n", t_);
    }
  } else {
    wheel_speeds_from_drives(left, right);
  }
  plant_.step(left, right, dt_);
  t_ = static_cast<double>(++step_) * dt_;
  stats_.t_s = t_;
  stats_.steps = step_;
  stats_.distance_m = plant_.distance_travelled();
  if (truth_) {
    const Pose2& p = plant_.pose();
    truth_->printf("%.4f,%.5f,%.5f,%.6f,%.4f\n", t_, p.x, p.y, p.yaw,
                   static_cast<double>(mono_at(t_) - t0_mono_) * 1e-9);
  }
}

void Simulator::apply_faults(std::int64_t now) {
  for (Fault& f : opt_.faults.faults()) {
    if (f.fired || t_ < f.start_s) continue;
    DriveEmulator* d = f.arg == 0.0 ? left_drive_.get() : right_drive_.get();
    switch (f.kind) {
      case FaultKind::drive_boot_late:
        if (d && !d->powered()) d->power_on(now, *drive_bus_);
        break;
      case FaultKind::drive_fault:
        if (d) d->inject_fault(0x2310, now, *drive_bus_);  // CiA 402: continuous over-current
        break;
      default:
        continue;  // windows and camera events are applied where they act
    }
    f.fired = true;
    ++stats_.faults_applied;
    if (opt_.verbose)
      std::fprintf(stderr, "relazy-sim: fault %s (drive %d) at t=%.2f s\n", to_string(f.kind),
                   static_cast<int>(f.arg), t_);
  }
  if (left_drive_) left_drive_->set_tpdo_muted(opt_.faults.active(FaultKind::tpdo_loss, t_, 0));
  if (right_drive_) right_drive_->set_tpdo_muted(opt_.faults.active(FaultKind::tpdo_loss, t_, 1));
  if (bus_) {
    // A foreign node (0x21) chattering TPDO1s. Every node receives them (relazy's acceptance
    // filters keep them out of its queue); at the bus's capacity they also win every slot from
    // the frames they outrank (bus_arbitration.hpp).
    msg::CanFrame junk;
    junk.can_id = 0x1A1;
    junk.len = 8;
    const int flood = opt_.faults.flood_frames(t_);
    if (flood * scenario_.plant.rate_hz >= kCanBusFramesPerSecond)
      drive_bus_->saturate(junk);
    else
      drive_bus_->clear();
    for (int k = flood; k > 0; --k) {
      junk.data[0] = static_cast<std::uint8_t>(k);
      if (bus_->send(junk, 0) == hal::can::CanStatus::ok) ++stats_.flood_frames_sent;
    }
  }
}

void Simulator::gnss_epoch() {
  std::size_t n = 0;
  const char* bytes = gnss_.epoch(t_, plant_.pose(), plant_.velocity(), n);
  gnss_line_.send(bytes, n, t_ + gnss_.last_truth().latency_s);
  ++stats_.gnss_epochs;
  if (gnss_truth_) {
    const GnssEpochTruth& g = gnss_.last_truth();
    gnss_truth_->printf("%.3f,%.3f,%d,%.5f,%.5f,%.5f,%.5f,%.5f,%.5f,%.4f,%d,%d,%d\n", g.t_s,
                        g.utc_s, static_cast<int>(g.quality), g.antenna_x, g.antenna_y,
                        g.reported_x, g.reported_y, g.sigma_h_m, g.sigma_true_m, g.latency_s,
                        g.outlier ? 1 : 0, g.wrong_fix ? 1 : 0, g.outage ? 1 : 0);
  }
  stats_.gnss_outage += gnss_.last_truth().outage;
  stats_.gnss_wrong_fix += gnss_.last_truth().wrong_fix;
  switch (gnss_.last_truth().quality) {
    case SimFixQuality::none:
      ++stats_.gnss_no_fix;
      break;
    case SimFixQuality::rtk_float:
      ++stats_.gnss_float;
      break;
    case SimFixQuality::rtk_fixed:
      ++stats_.gnss_fixed;
      break;
  }
}

void Simulator::camera_frame() {
  const Pose2& p = plant_.pose();
  Eigen::Matrix4d T_wv = Eigen::Matrix4d::Identity();
  T_wv.block<3, 3>(0, 0) = terrain_.R_world_vehicle(p);
  T_wv(0, 3) = p.x;
  T_wv(1, 3) = p.y;
  RenderJob job;
  job.T_world_left = T_wv * scenario_.camera.T_vehicle_camera;
  job.light = scenario_.lighting.outdoor_at(t_);
  job.noise_seed = hash_combine(opt_.seed, 0x43414D00ull + next_frame_);
  job.t_mono = mono_at(t_);
  job.t_sensor = t_;
  job.frozen = opt_.faults.active(FaultKind::camera_freeze, t_);
  job.blind = opt_.faults.active(FaultKind::camera_blind, t_);
  for (Fault& f : opt_.faults.faults()) {
    if (f.kind != FaultKind::camera_future || f.fired || t_ < f.start_s) continue;
    job.t_mono += static_cast<std::int64_t>(std::llround(f.arg * 1e9));  // a clock gone wrong
    f.fired = true;
    ++stats_.faults_applied;
  }
  if (!render_thread_.joinable()) {
    render_and_publish(job);
    return;
  }
  {
    std::lock_guard<PiMutex> lock(render_mutex_);
    if (job_pending_) ++stats_.frames_dropped;
    pending_job_ = job;
    job_pending_ = true;
  }
  render_cv_.notify_one();
}

void Simulator::render_and_publish(const RenderJob& job) {
  const auto w0 = std::chrono::steady_clock::now();
  if (job.blind) {
    // A covered lens: dark noise (mean 4, sigma 2 grey levels), new in every frame, no image.
    Rng rng(job.noise_seed);
    for (auto* img : {&left_img_, &right_img_})
      for (auto& px : *img)
        px = static_cast<std::uint8_t>(std::clamp(std::lround(4.0 + 2.0 * rng.normal()), 0L, 255L));
  } else if (!job.frozen) {
    renderer_->render_stereo(job.T_world_left, job.light, job.noise_seed, left_img_.data(),
                             right_img_.data());
  }
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - w0).count();
  ring_->publish(left_img_.data(), right_img_.data(),
                 static_cast<std::size_t>(scenario_.camera.width), job.t_mono, job.t_sensor);
  std::lock_guard<PiMutex> lock(render_mutex_);
  ++stats_.frames_rendered;
  stats_.render_ms_total += ms;
  stats_.render_ms_max = std::max(stats_.render_ms_max, ms);
}

void Simulator::render_loop() {
  for (;;) {
    RenderJob job;
    {
      std::unique_lock<PiMutex> lock(render_mutex_);
      render_cv_.wait(lock, [&] { return job_pending_ || render_stop_; });
      if (render_stop_) return;
      job = pending_job_;
      job_pending_ = false;
    }
    render_and_publish(job);
  }
}

void Simulator::run(const std::atomic<bool>& stop) {
  const double F = opt_.realtime_factor;
  std::int64_t wall0 = mono_now_ns();
  double next_report = 10.0;
  while (!stop.load(std::memory_order_relaxed) && !done()) {
    if (F > 0.0) {
      const std::int64_t due = wall0 + static_cast<std::int64_t>(std::llround(t_ / F * 1e9));
      const std::int64_t now = mono_now_ns();
      if (now < due) {
        sleep_until_ns(due);
      } else {
        const std::int64_t late = now - due;
        stats_.late_s_max = std::max(stats_.late_s_max, static_cast<double>(late) * 1e-9);
        // A stall (the host busy, the thread preempted or blocked) is not caught up in a burst of
        // steps: the drives would take every CAN frame that arrived meanwhile at the burst's first
        // step and then see none for the stall's length, a heartbeat or RPDO "gap" relazy never
        // left (EMCY 0x8130 / 0x8250). The clock slips instead: the world pauses, and the stamps
        // of frames, CAN and truth move with relazy's clock (mono_at).
        if (late > static_cast<std::int64_t>(kMaxCatchUpS * 1e9)) {
          wall0 += late;
          slip_ns_ += late;
          ++stats_.slips;
          stats_.slipped_s += static_cast<double>(late) * 1e-9;
        }
      }
    }
    for (Fault& f : opt_.faults.faults()) {  // host-stall: the test of the slip above
      if (f.kind != FaultKind::host_stall || f.fired || t_ < f.start_s) continue;
      f.fired = true;
      ++stats_.faults_applied;
      sleep_until_ns(mono_now_ns() + static_cast<std::int64_t>(std::llround(f.duration_s * 1e9)));
    }
    step();
    if (opt_.verbose && t_ >= next_report) {
      next_report += 10.0;
      const RouteProjection pr = route_.project(plant_.pose().x, plant_.pose().y);
      const SimStats st = stats();
      std::fprintf(stderr,
                   "relazy-sim: t=%.0f s  route s=%.1f/%.1f m  lateral=%+.3f m  gnss "
                   "fixed/float/none=%llu/%llu/%llu  frames=%llu\n",
                   t_, pr.s, route_.length(), pr.lateral,
                   static_cast<unsigned long long>(st.gnss_fixed),
                   static_cast<unsigned long long>(st.gnss_float),
                   static_cast<unsigned long long>(st.gnss_no_fix),
                   static_cast<unsigned long long>(st.frames_rendered));
    }
  }
  if (truth_) truth_->flush();
  if (gnss_log_) gnss_log_->flush();
  if (gnss_truth_) gnss_truth_->flush();
}

SimStats Simulator::stats() const {
  std::lock_guard<PiMutex> lock(render_mutex_);
  return stats_;
}

void Simulator::print_summary(std::FILE* out) const {
  const SimStats st = stats();
  std::fprintf(
      out,
      "relazy-sim: %.2f s simulated, %llu steps, %.2f m driven, CAN frames in %llu, "
      "GNSS epochs %llu (fixed %llu of them wrong %llu, float %llu, none %llu of them outdoor "
      "outages %llu), frames %llu, dropped %llu (render mean %.1f ms, max %.1f ms), worst lag "
      "%.3f s, %llu slips of the clock (%.3f s in all)\n",
      st.t_s, static_cast<unsigned long long>(st.steps), st.distance_m,
      static_cast<unsigned long long>(st.can_frames_rx),
      static_cast<unsigned long long>(st.gnss_epochs),
      static_cast<unsigned long long>(st.gnss_fixed),
      static_cast<unsigned long long>(st.gnss_wrong_fix),
      static_cast<unsigned long long>(st.gnss_float),
      static_cast<unsigned long long>(st.gnss_no_fix),
      static_cast<unsigned long long>(st.gnss_outage),
      static_cast<unsigned long long>(st.frames_rendered),
      static_cast<unsigned long long>(st.frames_dropped),
      st.frames_rendered ? st.render_ms_total / static_cast<double>(st.frames_rendered) : 0.0,
      st.render_ms_max, st.late_s_max, static_cast<unsigned long long>(st.slips), st.slipped_s);
  if (!opt_.faults.empty()) {
    std::fprintf(out,
                 "relazy-sim: faults: %zu scheduled, %llu events fired, %llu flood frames; "
                 "lost arbitration to the flood: %llu of relazy's frames, %llu of the drives'\n",
                 opt_.faults.faults().size(), static_cast<unsigned long long>(st.faults_applied),
                 static_cast<unsigned long long>(st.flood_frames_sent),
                 static_cast<unsigned long long>(st.starved_rx),
                 static_cast<unsigned long long>(st.starved_tx));
  }
  if (pty_) {
    std::fprintf(out, "relazy-sim: gnss pty %s -> %s: %llu bytes written, %llu dropped unread\n",
                 pty_->link_path().c_str(), pty_->slave_path().c_str(),
                 static_cast<unsigned long long>(pty_->bytes_written()),
                 static_cast<unsigned long long>(pty_->bytes_dropped()));
  }
}

}  // namespace relazy::sim
