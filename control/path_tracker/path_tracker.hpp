#pragma once
// PathTracker: turns the latest localization estimate and the taught path ahead into a
// DriveCommand (v, omega) for a skid-steer robot, once per motor cycle.
//
// Consumes: LocalizationEstimate (T_qm relative to vertex m, with covariance and time),
// WheelOdometry (to carry the estimate forward from its keyframe time to the control instant),
// the TaughtPath.
// Produces: DriveCommand{v, omega} and a TrackerStatus (errors, arc length, why it slowed).
//
// Control law (kinematic path following in the Frenet frame of the path; y lateral, left
// positive; theta heading error; kappa path curvature; all gains per metre travelled so the
// response is the same shape at any speed):
//   omega = v * ( kappa_ff cos(theta) / (1 - kappa y) - k_y y - k_theta sin(theta) - k_i I )
//   I = integral of y ds (bounded; removes the steady offset slip and track-width error cause)
// Linearised in arc length: y''' + k_theta y'' + k_y y' + k_i y = 0. kappa_ff is the path's
// curvature at v * preview_s ahead, which cancels the drives' lag. Speed: the taught speed, limited
// by lateral acceleration on the curvature ahead, scaled down as |y|, |theta| or the position
// uncertainty grow, ramped by accel/decel limits, and brought to rest at the end of the path.
// Beyond max_lateral_m or max_heading_rad the tracker refuses (off_path) and commands zero: the
// safety supervisor latches that.
// A non-finite estimate is refused (counted in rejected_estimates(), the previous one stands);
// a tracked pose that is not finite or does not project onto the path is mode invalid_pose
// (zero command, a tracker fault for the supervisor), and the next finite estimate snaps the
// tracked pose to itself, so the tracker recovers.
//
// Forward driving only. No allocation after construction.
#include <algorithm>
#include <array>
#include <cstdint>

#include "control/path_tracker/taught_path.hpp"
#include "src/msg/drive_command.hpp"
#include "src/msg/localization_estimate.hpp"
#include "src/msg/wheel_odometry.hpp"

namespace relazy::control {

struct PathTrackerConfig {
  double max_speed_mps = 1.0;
  double max_accel_mps2 = 0.5;
  double max_decel_mps2 = 1.0;
  double max_omega_rps = 1.0;
  double max_lateral_accel_mps2 = 0.6;
  // Gains place the three spatial poles of the linearised loop (below) at -a, a = 1 /m: a
  // disturbance is rejected within ~3-4 m of travel. k_theta = 3a, k_y = 3a^2, k_i = a^3.
  double k_heading = 3.0;   // 1/m
  double k_lateral = 3.0;   // 1/m^2
  double k_integral = 1.0;  // 1/m^3
  double integrate_within_m = 0.1, integrate_within_rad = 0.15;
  double integral_limit = 0.5;  // |k_i I| <= this * k_lateral * 0.1 m (bounded authority)
  double preview_s = 0.1;
  double slow_lateral_m = 0.10, max_lateral_m = 0.5;
  double slow_heading_rad = 0.25, max_heading_rad = 1.0;
  double slow_sigma_m = 0.10, max_sigma_m = 0.5;
  double min_speed_factor = 0.25;
  // A new estimate is blended in over this time constant (0: jump to it) unless it is farther
  // than the snap limits from the tracked pose.
  double smoothing_s = 0.2;
  double snap_distance_m = 0.3, snap_heading_rad = 0.2;
  double end_decel_mps2 = 0.4;
  double arrive_tolerance_m = 0.05;
};

struct TrackerStatus {
  enum class Mode : std::uint8_t {
    no_path = 0,
    no_estimate,
    tracking,
    off_path,
    finished,
    invalid_pose,  // the tracked pose is not finite / not on the path: commands zero
  };
  Mode mode = Mode::no_estimate;
  double lateral_m = 0.0;
  double heading_rad = 0.0;
  double s_m = 0.0;
  double remaining_m = 0.0;
  double curvature_ff = 0.0;
  double speed_limit_mps = 0.0;
  double x = 0.0, y = 0.0, yaw = 0.0;  // carried-forward pose in the path frame
  std::size_t segment = 0;
};
const char* to_string(TrackerStatus::Mode m);

class PathTracker {
 public:
  static constexpr std::size_t kOdometryHistory = 256;  // 5 s at 50 Hz

  PathTracker(const PathTrackerConfig& cfg, const TaughtPath& path);

  void add_odometry(const msg::WheelOdometry& o);
  // New estimate (or the same one again; it is used when newer than the last). false: refused
  // (not finite, no source, no path).
  bool set_estimate(const msg::LocalizationEstimate& e);
  msg::DriveCommand update(msg::MonoNs now, double dt_s);
  // The safety supervisor is holding the robot and actually commands v_commanded: the speed
  // state follows it down (never up), so after a resume the ramp starts from there — zero —
  // instead of from the speed the tracker would have reached meanwhile.
  void hold(double v_commanded) { v_cmd_ = std::clamp(v_commanded, 0.0, v_cmd_); }
  const TrackerStatus& status() const { return status_; }
  std::uint64_t rejected_estimates() const { return rejected_; }
  void reset();

  // Pose of q in the path frame from an estimate (vertex m's pose composed with T_mq).
  static void estimate_pose(const TaughtPath& path, const msg::LocalizationEstimate& e, double& x,
                            double& y, double& yaw);

 private:
  void carry_forward(msg::MonoNs from, msg::MonoNs to, double& x, double& y, double& yaw) const;

  PathTrackerConfig cfg_;
  const TaughtPath& path_;
  std::array<msg::WheelOdometry, kOdometryHistory> odo_{};
  std::size_t odo_head_ = 0;  // total pushed
  msg::LocalizationEstimate est_{};
  bool have_est_ = false;
  bool new_est_ = false;
  bool tracking_ = false;
  msg::MonoNs t_last_ = 0;
  double trk_x_ = 0, trk_y_ = 0, trk_yaw_ = 0;  // pose the controller uses
  double ref_x_ = 0, ref_y_ = 0, ref_yaw_ = 0;  // latest estimate carried forward
  double est_x_ = 0, est_y_ = 0, est_yaw_ = 0;
  double v_cmd_ = 0.0;
  double integral_ = 0.0;
  std::size_t hint_ = 0;
  std::uint64_t rejected_ = 0;
  TrackerStatus status_{};
};

}  // namespace relazy::control
