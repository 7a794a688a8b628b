#include "control/safety/safety_supervisor.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iterator>

namespace relazy::control {

int format_stop_reasons(std::uint32_t r, char* buf, std::size_t size) {
  // Bit i of a reason set is kNames[i] (the README's "Safety: stop conditions" table uses them).
  static constexpr const char* kNames[] = {
      "estimate-stale",   "estimate-unsafe",  "drive-fault",   "heartbeat-lost",
      "bus-off",          "deadman-released", "operator-stop", "tracker-fault",
      "estimate-invalid", "drives-not-ready", "shutdown",      "can-send-failed",
      "can-flood",        "not-localized",    "feedback-lost", "camera-frozen",
      "odometry-mismatch"};
  static_assert(std::size(kNames) == stop_reason::kCount);
  int n = 0;
  if (size) buf[0] = '\0';
  for (std::uint32_t i = 0; i < stop_reason::kCount; ++i) {
    if (!(r & (1u << i))) continue;
    const int w =
        std::snprintf(buf + n, size - static_cast<std::size_t>(n), "%s%s", n ? "|" : "", kNames[i]);
    if (w < 0 || static_cast<std::size_t>(n + w) >= size) break;
    n += w;
  }
  return n;
}

std::uint32_t SafetySupervisor::evaluate(const SafetyInputs& in) const {
  std::uint32_t r = 0;
  if (in.need_estimate) {
    const auto timeout = static_cast<msg::MonoNs>(cfg_.estimate_timeout_s * 1e9);
    // An arrival time in the future is as unusable as an old one (a negative age is no age).
    if (in.estimate_t == 0 || in.estimate_t > in.now || in.now - in.estimate_t > timeout)
      r |= stop_reason::kEstimateStale;
    if (!in.estimate_valid) r |= stop_reason::kEstimateInvalid;
    if (!in.localized) r |= stop_reason::kNotLocalized;
    if (in.camera_frozen) r |= stop_reason::kCameraFrozen;
    if (in.odometry_mismatch) r |= stop_reason::kOdometryMismatch;
    // Written so that a NaN sigma fails the comparison and stops.
    if (!in.estimate_safe || !(in.position_sigma_m <= cfg_.max_position_sigma_m)) {
      r |= stop_reason::kEstimateUnsafe;
    }
  }
  if (!in.drives_ready) r |= stop_reason::kDrivesNotReady;
  if (in.drive_fault) r |= stop_reason::kDriveFault;
  if (in.drive_heartbeat_lost) r |= stop_reason::kHeartbeatLost;
  if (in.drive_feedback_lost) r |= stop_reason::kFeedbackLost;
  if (in.bus_off) r |= stop_reason::kBusOff;
  if (in.can_send_failed) r |= stop_reason::kCanSendFailed;
  if (in.can_flood) r |= stop_reason::kCanFlood;
  if (cfg_.deadman_required && !in.deadman_pressed) r |= stop_reason::kDeadmanReleased;
  if (in.tracker_fault) r |= stop_reason::kTrackerFault;
  if (shutdown_) r |= stop_reason::kShutdown;
  return r;
}

bool SafetySupervisor::resume() {
  if (active_ != 0) return false;
  latched_ = 0;
  return true;
}

msg::DriveCommand SafetySupervisor::apply(const msg::DriveCommand& requested,
                                          const SafetyInputs& in, double dt_s) {
  active_ = evaluate(in);
  latched_ |= active_;
  if (latched_ == 0) {
    if (!ramp_up_) {
      out_ = requested;
      return out_;
    }
    // Ramp up from the last output, both v and omega scaled by one factor (same curvature).
    const double v_max = std::abs(out_.v_mps) + cfg_.resume_accel_mps2 * dt_s;
    const double w_max = std::abs(out_.omega_rps) + cfg_.resume_yaw_accel_rps2 * dt_s;
    double k = 1.0;
    if (std::abs(requested.v_mps) > v_max) k = v_max / std::abs(requested.v_mps);
    if (std::abs(requested.omega_rps) * k > w_max) k = w_max / std::abs(requested.omega_rps);
    out_ = requested;
    out_.v_mps *= k;
    out_.omega_rps *= k;
    if (k >= 1.0) ramp_up_ = false;
    return out_;
  }
  ramp_up_ = true;
  // Ramp down: v at stop_decel, omega keeping the curvature it had (so the robot stays on the
  // arc it was following); with v ~ 0, omega ramps on its own limit.
  const double v0 = out_.v_mps, w0 = out_.omega_rps;
  const double dv = cfg_.stop_decel_mps2 * dt_s;
  const double v1 = std::abs(v0) <= dv ? 0.0 : v0 - std::copysign(dv, v0);
  double w1 = 0.0;
  if (std::abs(v0) > 1e-3) {
    w1 = w0 * (v1 / v0);
  } else {
    const double dw = cfg_.stop_yaw_decel_rps2 * dt_s;
    w1 = std::abs(w0) <= dw ? 0.0 : w0 - std::copysign(dw, w0);
  }
  out_.t_mono = in.now;
  out_.v_mps = v1;
  out_.omega_rps = w1;
  out_.source = msg::CommandSource::safety_stop;
  return out_;
}

}  // namespace relazy::control
