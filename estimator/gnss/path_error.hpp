#pragma once
// The lazy GNSS path-tracking error (paper, section III-B/C; DESIGN.md section 4).
//
// In:  the teach window (GNSS points within ±width/2 of map vertex m along the teach edges) with
// the
//      vertex time t_m, the live window (the last `width` metres of repeat odometry) with the
//      keyframe time t_q, the driving direction in each window (sign of the odometry speed), and
//      the antenna lever arm T_vehicle_antenna.
// Out: T̂_qm (eq. 8), the pose of the map vertex's vehicle frame m in the live vehicle frame q,
//      planar (zero z, roll, pitch), with the 3x3 covariance of (x, y, yaw) propagated from the
//      two regressions; or, when there is no GNSS term this time, the reason and the window.
//
// Per window: seeded, deterministic RANSAC on the constant-velocity model (x(t), y(t) jointly;
// minimal sample: two fixes, one from each half of the window in time), inlier threshold
// `inlier_sigma_multiple` times each fix's σ; then σ-weighted least squares on the inliers,
// x̂ = x̄ + β_x (t − t̄), ŷ = ȳ + β_y (t − t̄) (eqs. 3-4, t̄ the weighted mean time), refined until
// the inlier set is stable; extrapolation to the keyframe time; heading θ = atan2(β_y, β_x)
// (eq. 5), plus π when reversing; the antenna position moved to the vehicle origin.
// Then r_q^{mq} = C_q0 (p_m − p_q) (eq. 7) and θ_qm from the two headings.
//
// Sign conventions (UTM: x east, y north, θ from east towards north; vehicle: x forward, y left):
// x, y = C_q0 (p_m − p_q) is the map vertex's position in the live vehicle frame, and
// yaw = θ_m − θ_q wrapped to (−π, π], so that C_qm = Rz(yaw) (the paper's θ_qm in eq. 8 is −yaw).
//
// Pure computation: no I/O, no allocation, fixed-size Eigen.
#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <limits>

#include "estimator/gnss/gnss_window.hpp"

namespace relazy::gnss {

// How a window's fixes become the vehicle pose at the key time: the paper's constant-velocity
// regression (fit_window, eqs. 3-5), or the fixes aligned to the odometry-predicted antenna track
// (fit_window_odometry, motion_window.hpp), which has no lag on curves.
enum class WindowModel : std::uint8_t { odometry = 0, constant_velocity };

// Why there is no GNSS term (ok when there is one).
enum class PathErrorStatus : std::uint8_t {
  ok = 0,
  too_few_points,             // fewer than min_points usable fixes in a window
  too_little_motion,          // distance travelled or fitted speed below the minimum: no heading
  all_outliers,               // RANSAC found no consensus of min_points fixes
  fix_quality_below_minimum,  // enough fixes, but too few of at least min_fix quality
  time_gap_too_large,         // a gap between fixes, or keyframe time too far outside the window
};
const char* to_string(PathErrorStatus s);

enum class WindowSide : std::uint8_t { none = 0, teach, live };
const char* to_string(WindowSide s);

// Direction of travel relative to the vehicle's x axis, from the sign of the odometry speed.
enum class DriveDirection : std::int8_t { forward = 1, reverse = -1 };
inline DriveDirection drive_direction_from_speed(double odometry_speed_mps) {
  return odometry_speed_mps < 0.0 ? DriveDirection::reverse : DriveDirection::forward;
}

struct PathErrorConfig {
  // Window width W for whoever fills the windows (GnssWindow::recall_teach with W/2, push_live /
  // trim_live with W); compute_path_error() takes the windows as given.
  double width_m = 1.0;
  WindowModel window_model = WindowModel::odometry;  // for whoever picks the fit (RepeatSession)
  int min_points = 4;                                // usable fixes per window (and RANSAC inliers)
  double min_travel_m = 0.3;    // distance spanned by a window, odometry and fitted
  double min_speed_mps = 0.05;  // fitted speed, below which the heading is noise
  msg::FixType min_fix = msg::FixType::rtk_float;  // weakest fix type used
  double max_time_gap_s = 1.0;                     // between consecutive usable fixes
  double max_extrapolation_s = 1.0;                // keyframe time outside the window's time span
  double default_sigma_m = 0.05;                   // σ of fixes that report none
  double min_sigma_m = 0.005;                      // floor on a reported σ
  // Fixes below RTK fixed (float, DGPS, single point): their error is mostly a bias that wanders
  // slowly (unresolved ambiguities, atmosphere, multipath), not noise that a window averages
  // away. Their reported σ is taken as that bias (WindowFit::cov_bias), correlated over this
  // time, s (Gauss-Markov: exp(−Δt/τ)); a longer time is the cautious side. 0: white, as fixed.
  double bias_correlation_s = 60.0;
  double inlier_sigma_multiple = 3.5;              // 2-dof χ² at 99.8 %: 3.5 σ
  int ransac_max_iterations = 64;
  double ransac_confidence = 0.999;
  std::uint64_t ransac_seed = 0x9E3779B97F4A7C15ull;
  double fit_dcs_k = 3.0;  // odometry model: DCS on the whitened inlier residuals after RANSAC
  Eigen::Matrix4d T_vehicle_antenna = Eigen::Matrix4d::Identity();
};

// One window's regression and the vehicle pose it implies at the keyframe time.
struct WindowFit {
  PathErrorStatus status = PathErrorStatus::too_few_points;
  int points = 0;   // usable fixes (quality at least min_fix)
  int inliers = 0;  // RANSAC + least-squares consensus
  std::array<std::uint8_t, GnssWindow::kCapacity> inlier{};  // per window point, 1 = inlier
  // eqs. (3)-(4) in UTM: x̂(t) = x_bar + beta_x (t − t_bar), ŷ(t) = y_bar + beta_y (t − t_bar).
  double t_bar = 0.0, x_bar = 0.0, y_bar = 0.0, beta_x = 0.0, beta_y = 0.0;
  // Covariance of (x_bar, y_bar, beta_x, beta_y) from the fixes' σ, scaled up by the reduced χ²
  // when the residuals exceed the σ (block-diagonal: x̄ and β are uncorrelated about t̄).
  Eigen::Matrix4d cov_fit = Eigen::Matrix4d::Zero();
  // The vehicle frame at t_key (lever arm removed): UTM position and heading (eq. 5).
  double t_key = 0.0, x = 0.0, y = 0.0, theta = 0.0;
  Eigen::Matrix3d cov_pose = Eigen::Matrix3d::Zero();  // (x, y, theta)
  // The part of cov_pose that the odometry's error across the window gives (motion_window.hpp;
  // zero for the constant-velocity model and for odometry taken as exact).
  Eigen::Matrix3d cov_odometry = Eigen::Matrix3d::Zero();
  // false: a window without heading (fit_window_position, motion_window.hpp): x, y are the mean
  // ANTENNA position (UTM) and antenna_key its mean predicted position in the key frame; theta is
  // the hint it was given, and cov_pose has only its x, y block.
  bool heading_observed = true;
  Eigen::Vector2d antenna_key = Eigen::Vector2d::Zero();
  // The part of the vehicle position's error (UTM x, y) that the window's fixes share: the bias
  // of its inliers below RTK fixed (bias_correlation_s), not in cov_pose, which holds what the
  // fit sees of the fixes' own scatter. (W_c / W)² σ_b² I, W the inliers' weights, W_c those of
  // the biased ones, σ_b² their mean reported σ²: a common bias b moves the Procrustes (and the
  // regression's) position by (W_c / W) b and leaves its heading as it is. Zero and t_bias NaN
  // when every inlier is RTK fixed (or bias_correlation_s is 0).
  Eigen::Matrix2d cov_bias = Eigen::Matrix2d::Zero();
  double t_bias = std::numeric_limits<double>::quiet_NaN();  // weighted mean time of those fixes
  bool has_bias() const { return t_bias == t_bias; }
};

struct PathError {
  PathErrorStatus status = PathErrorStatus::too_few_points;
  WindowSide side = WindowSide::none;  // the window that failed (none when ok)
  WindowFit teach, live;
  // Valid when status == ok:
  Eigen::Matrix4d T_qm = Eigen::Matrix4d::Identity();  // eq. (8)
  double x = 0.0, y = 0.0, yaw = 0.0;                  // r_q^{mq} (eq. 7) and θ_m − θ_q
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();       // (x, y, yaw) = cov_teach + cov_live
  // The two windows' parts of cov (independent fix noise): a recursive estimate that already
  // holds some of a window's fixes weighs each part by its new share (information_ledger.hpp).
  Eigen::Matrix3d cov_teach = Eigen::Matrix3d::Zero(), cov_live = Eigen::Matrix3d::Zero();
  // The windows' shared biases (WindowFit::cov_bias) carried into (x, y, yaw): position only.
  // Terms that follow each other within bias_correlation_s share them (information_ledger.hpp);
  // cov includes them.
  Eigen::Matrix3d cov_teach_bias = Eigen::Matrix3d::Zero(),
                  cov_live_bias = Eigen::Matrix3d::Zero();
  // Position only (combine_position_only): the live window had no heading. Then T_qm, yaw are
  // unset; the constraint is T_qm⁻¹ antenna_in_q = antenna_in_m (x, y), its covariance the x, y
  // blocks of cov_teach and cov_live, and the localizer takes the heading from its prior.
  bool position_only = false;
  Eigen::Vector2d antenna_in_m = Eigen::Vector2d::Zero();  // live antenna mean, m's frame
  Eigen::Vector2d antenna_in_q = Eigen::Vector2d::Zero();  // its mean predicted position in q
  bool valid() const { return status == PathErrorStatus::ok; }
};

// Fits one window and extrapolates it to t_key. Deterministic: the same inputs give the same
// result (the RANSAC generator is re-seeded from cfg.ransac_seed on every call).
WindowFit fit_window(const GnssWindow& window, double t_key, DriveDirection direction,
                     const PathErrorConfig& cfg);

// The path-tracking error from two fitted windows (eqs. 7-8), whichever window model fitted
// them (the constant-velocity fit_window here, or fit_window_odometry in motion_window.hpp):
// the teach window's failure first, then the live one's.
PathError combine_window_fits(const WindowFit& teach, const WindowFit& live);

// A stationary (or creeping) robot: the teach window's fit and a live window without heading
// (fit_window_position). g = C_m0 (f̄ − p_m), the live antenna's mean in m's frame, with its
// covariance from the teach pose's (x, y, θ) and the live mean's; teach failure first.
PathError combine_position_only(const WindowFit& teach, const WindowFit& live);

// The σ the fits give a fix: its reported σ (default_sigma_m when it reports none), at least
// min_sigma_m.
double fix_sigma(const GnssPoint& p, const PathErrorConfig& cfg);

// Sets f.cov_bias and f.t_bias from the window's inliers (f.inlier) below RTK fixed; every fit
// calls it on success.
void set_window_bias(const GnssWindow& window, const PathErrorConfig& cfg, WindowFit& f);

// The path-tracking error between map vertex m (teach time t_m) and live keyframe q (time t_q),
// both windows by the constant-velocity model.
PathError compute_path_error(const GnssWindow& teach, double t_m, DriveDirection teach_direction,
                             const GnssWindow& live, double t_q, DriveDirection live_direction,
                             const PathErrorConfig& cfg);

// Wraps an angle to (−π, π].
double wrap_angle(double a);

}  // namespace relazy::gnss
