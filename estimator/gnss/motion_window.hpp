#pragma once
// Motion-compensated GNSS windows (DESIGN.md section 4, "beyond the paper"): a window's fixes
// aligned to the odometry-predicted antenna track, which gives the vehicle's position and heading
// AT the keyframe time, with no lag on curves.
//
// In:  the window's fixes (GnssWindow, time order), and for each of them the antenna position
//      the odometry predicts at the fix's time in the key vehicle frame (x, y, m): live side, the
//      repeat odometry carried to keyframe q; teach side, the teach edges around vertex m
//      (predict_antenna_track below builds it from pose samples and the lever arm).
// Out: WindowFit (path_error.hpp) with the vehicle frame's UTM position and heading at the key
//      time and their 3x3 covariance; or the reason there is none.
//
// Model: fix_i = p + R(θ) a_i + n_i, n_i ~ N(0, σ_i² I), with a_i the predicted antenna position
// (lever arm included) and (p, θ) the key vehicle frame in UTM. Solved by
//   1. RANSAC (seeded, deterministic): minimal sample two fixes, one from each half of the window,
//      θ = ∠(f_j − f_i) − ∠(a_j − a_i); MSAC cost with the threshold inlier_sigma_multiple σ_i;
//   2. σ-weighted 2-D Procrustes on the consensus (closed form: θ = atan2 of the weighted cross
//      and dot sums of the centred tracks, p = f̄ − R ā), re-classified until stable;
//   3. DCS-reweighted Procrustes (k = fit_dcs_k on the whitened residual) over the inliers.
// Covariance: (Σ w_i J_iᵀ J_i)⁻¹, J_i = [I₂, R J a_i] (J the 90° rotation), with the final
// weights, scaled by the reduced χ² (2m − 3 degrees of freedom) when it exceeds one; plus the
// odometry's own error over the window (WindowFit::cov_odometry) when the caller gives it:
//   The predicted track is odometry relative to the key time, so its error δ_i (the left
//   perturbation of T_key,vehicle(t_i), covariance Σ_i, zero at the key) is a random walk away
//   from the key: δ_far = δ_near + an independent increment, so Cov(δ_i, δ_j) = Σ_nearer for two
//   points on the same side of the key and 0 across it. An antenna error δa_i = G_i δ_i
//   (G_i = ∂(T a)/∂δ = [I | −[a_i]×], x, y rows) moves the fit as a fix error −R δa_i would:
//   δx̂ = −Σ_i A_i δ_i with A_i = H⁻¹ w_i J_iᵀ R G_i. Ordering each side by |t_i − t_key|,
//   Cov = Σ_i Σ_j A_i Σ_min(i,j) A_jᵀ = Σ_k S_k (Σ_k − Σ_{k−1}) S_kᵀ, S_k = Σ_{j ≥ k} A_j:
//   the consider covariance of this estimator (the weights stay the fixes'), linear in the
//   window. Wheel odometry in the dark (3 cm per √m along) errs over a 1 m window as much as the
//   fixes; VO by millimetres (tests/estimator/localization/gnss_information_test.cpp).
//
// On a straight line at constant speed this is exactly the paper's eqs. (3)-(5): the centred
// antenna track is v (t_i − t̄) along x, so θ = atan2(Σw Δt Δy, Σw Δt Δx) = atan2(β_y, β_x) and
// p = x̄ + β (t_key − t̄) − R lever (tests/estimator/gnss/motion_window_test.cpp). Reverse driving
// needs no special case: the odometry says which way the antenna moved.
//
// Pure computation: no I/O, no allocation, fixed-size Eigen.
#include <Eigen/Core>
#include <span>

#include "estimator/gnss/gnss_window.hpp"
#include "estimator/gnss/path_error.hpp"

namespace relazy::gnss {

// The vehicle pose (in the key vehicle frame) at time t, from odometry, and its covariance: the
// left perturbation of T_key_vehicle in the key frame (zero at the key time; zero throughout:
// the odometry taken as exact).
struct PoseSample {
  double t = 0.0;
  Eigen::Matrix4d T_key_vehicle = Eigen::Matrix4d::Identity();
  Eigen::Matrix<double, 6, 6> cov = Eigen::Matrix<double, 6, 6>::Zero();
};

// The odometry's error at one window point: δa = G δ, δ ~ N(0, cov) the pose's left perturbation
// at the point's time (key frame), G = ∂a/∂δ = [I | −[a]×] (x, y rows).
struct AntennaOdometryError {
  Eigen::Matrix<double, 2, 6> G = Eigen::Matrix<double, 2, 6>::Zero();
  Eigen::Matrix<double, 6, 6> cov = Eigen::Matrix<double, 6, 6>::Zero();
};

// For each point of `window`, the antenna position at the point's time in the key frame (x, y),
// interpolated on SE(3) between the two pose samples around it (`poses` ascending in time).
// A point outside the samples' time span by more than max_extrapolation_s, or between two
// samples more than max_gap_s apart, gets NaN (unusable). Returns the number of usable points.
// When `errors` is not empty (parallel to antenna_in_key), also each point's odometry error:
// the samples' covariances interpolated linearly in time.
int predict_antenna_track(const GnssWindow& window, std::span<const PoseSample> poses,
                          const Eigen::Matrix4d& T_vehicle_antenna, double max_gap_s,
                          double max_extrapolation_s, std::span<Eigen::Vector2d> antenna_in_key,
                          std::span<AntennaOdometryError> errors = {});

// Fits one window (antenna_in_key parallel to window's points; NaN entries are unusable) and
// returns the key vehicle frame's UTM pose. Checks, in order: usable fixes of at least min_fix
// quality (too_few_points / fix_quality_below_minimum), gaps between fixes (time_gap_too_large),
// the predicted track's extent below min_travel_m (too_little_motion: no heading), the consensus
// (all_outliers). Deterministic.
// `errors` (empty, or parallel to antenna_in_key): the track's odometry error, which then enters
// cov_pose (and cov_odometry) as described at the top.
WindowFit fit_window_odometry(const GnssWindow& window,
                              std::span<const Eigen::Vector2d> antenna_in_key, double t_key,
                              const PathErrorConfig& cfg,
                              std::span<const AntennaOdometryError> errors = {});

// A window whose antenna barely moved (too_little_motion above: a robot standing or creeping)
// still says where the antenna was: the σ-weighted mean of its fixes f̄ = p + R(θ) ā, exact for
// any motion (ā the mean predicted antenna position), though it says nothing about θ. Outliers:
// fixes farther than inlier_sigma_multiple σ from the others' vehicle position under
// theta_hint (the heading the caller's prior gives; it only sorts out outliers), from the
// component-wise median, then the inliers' mean, until stable. Out: heading_observed = false,
// x, y = f̄ (UTM), antenna_key = ā, cov_pose's x, y block = (Σ w)⁻¹ I, scaled by the reduced χ²
// (2m − 2 degrees of freedom) when it exceeds one, plus the odometry's error of ā through
// R(θ_hint) (cov_odometry, as above with A_i = (w_i / Σ w) R G_i); the same checks as
// fit_window_odometry but the motion's.
WindowFit fit_window_position(const GnssWindow& window,
                              std::span<const Eigen::Vector2d> antenna_in_key, double t_key,
                              double theta_hint, const PathErrorConfig& cfg,
                              std::span<const AntennaOdometryError> errors = {});

}  // namespace relazy::gnss
