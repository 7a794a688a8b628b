#pragma once
// SafetySupervisor: the last word on every drive command (DESIGN.md section 3, issue 6).
//
// Consumes, every motor cycle: the command the tracker (or joystick) asks for, and the facts
// that make driving unsafe — estimate age and its `safe` flag, position uncertainty, drive
// fault, drive heartbeat lost, bus-off, the dead-man button.
// Produces: the command to send. While any stop reason is active, and after it until an
// explicit resume, the output ramps down at the configured deceleration (keeping the path's
// curvature while it slows) and then holds zero. A stop is *latched*: a reason going away
// does not restart the robot; resume() does, and only when no reason is active any more, and
// then the output ramps up from zero (resume_accel) instead of jumping to the request.
// No allocation, no exceptions: reasons are bits.
#include <cstdint>
#include <limits>

#include "src/msg/drive_command.hpp"

namespace relazy::control {

namespace stop_reason {
constexpr std::uint32_t kEstimateStale = 1u << 0;   // no estimate for estimate_timeout
constexpr std::uint32_t kEstimateUnsafe = 1u << 1;  // the localizer says unsafe / sigma too big
constexpr std::uint32_t kDriveFault = 1u << 2;
constexpr std::uint32_t kHeartbeatLost = 1u << 3;  // a drive's heartbeat
constexpr std::uint32_t kBusOff = 1u << 4;
constexpr std::uint32_t kDeadmanReleased = 1u << 5;
constexpr std::uint32_t kOperatorStop = 1u << 6;
constexpr std::uint32_t kTrackerFault = 1u << 7;       // off the path, end of path reached
constexpr std::uint32_t kEstimateInvalid = 1u << 8;    // T_qm or its covariance not finite
constexpr std::uint32_t kDrivesNotReady = 1u << 9;     // not every drive Operation Enabled
constexpr std::uint32_t kShutdown = 1u << 10;          // relazy is stopping: no resume any more
constexpr std::uint32_t kCanSendFailed = 1u << 11;     // max_send_failures frames in a row failed
constexpr std::uint32_t kCanFlood = 1u << 12;          // rx frame bound hit for flood_cycles cycles
constexpr std::uint32_t kNotLocalized = 1u << 13;      // vision/GNSS never matched yet (repeat)
constexpr std::uint32_t kFeedbackLost = 1u << 14;      // an enabled drive's TPDO stopped
constexpr std::uint32_t kCameraFrozen = 1u << 15;      // repeated frames (localization thread)
constexpr std::uint32_t kOdometryMismatch = 1u << 16;  // VO vs wheels: slip or kidnap
constexpr std::uint32_t kCount = 17;                   // reasons defined (bits 0 .. kCount-1)
}  // namespace stop_reason
// "estimate-stale|drive-fault" into buf (no allocation).
int format_stop_reasons(std::uint32_t reasons, char* buf, std::size_t size);

struct SafetyConfig {
  double estimate_timeout_s = 1.0;
  double max_position_sigma_m = 0.5;
  double stop_decel_mps2 = 1.0;
  double stop_yaw_decel_rps2 = 2.0;  // for turning on the spot (v ~ 0)
  bool deadman_required = false;
  bool start_latched = true;  // after power-up the robot waits for a resume
  // After a resume the output ramps up from where the stop left it (zero) at most this fast,
  // keeping the requested curvature, until it has caught up with the request (the tracker's
  // max_accel_mps2; also limits a joystick that is pushed hard at the moment of the resume).
  double resume_accel_mps2 = 0.5;
  double resume_yaw_accel_rps2 = 1.0;
};

struct SafetyInputs {
  msg::MonoNs now = 0;
  // When the newest accepted estimate arrived, on the motor thread's own clock (0: none yet);
  // the writer's stamp is never trusted for its age.
  msg::MonoNs estimate_t = 0;
  bool estimate_safe = false;
  bool estimate_valid = false;  // the newest estimate offered was finite
  // Vision or GNSS has matched at least once (an estimate with source vision, gnss or
  // vision_gnss was accepted): the vertex-0 prior alone is not a localization.
  bool localized = false;
  bool camera_frozen = false;  // the newest estimate's frame health (repeat only)
  bool odometry_mismatch = false;
  double position_sigma_m = std::numeric_limits<double>::infinity();
  bool need_estimate = true;  // false in manual (joystick) driving
  bool drives_ready = false;  // every drive enabled (one booting late or re-enabling: false)
  bool drive_fault = false;
  bool drive_heartbeat_lost = false;
  bool drive_feedback_lost = false;  // a drive's TPDO (statusword, velocity) stopped
  bool bus_off = false;
  bool can_send_failed = false;  // the last max_send_failures frames all failed to send
  bool can_flood = false;        // more frames than the per-cycle bound, cycle after cycle
  bool deadman_pressed = false;
  bool tracker_fault = false;
};

class SafetySupervisor {
 public:
  explicit SafetySupervisor(const SafetyConfig& cfg) : cfg_(cfg) {
    if (cfg_.start_latched) latched_ = stop_reason::kOperatorStop;
  }

  // One cycle: evaluates the inputs, latches any reason, returns the command to send.
  msg::DriveCommand apply(const msg::DriveCommand& requested, const SafetyInputs& in, double dt_s);

  // Explicit resume: accepted (true) only when no reason is active right now.
  bool resume();
  void stop() { latched_ |= stop_reason::kOperatorStop; }
  // The process is shutting down: kShutdown stays active from now on, so resume() is refused.
  void shutdown() { shutdown_ = true; }

  std::uint32_t active() const { return active_; }    // reasons true this cycle
  std::uint32_t latched() const { return latched_; }  // reasons since the last resume
  bool stopping() const { return latched_ != 0; }
  bool standstill() const { return out_.v_mps == 0.0 && out_.omega_rps == 0.0; }

 private:
  std::uint32_t evaluate(const SafetyInputs& in) const;

  SafetyConfig cfg_;
  std::uint32_t active_ = 0;
  std::uint32_t latched_ = 0;
  bool shutdown_ = false;
  bool ramp_up_ = false;  // released after a stop, still below the request
  msg::DriveCommand out_{};
};

}  // namespace relazy::control
