#pragma once
// RepeatLocalizer: estimates T_qm, the live vehicle frame q relative to map vertex m, once per
// live keyframe (DESIGN.md section 1 "Repeat"; paper eqs. (1)-(2), (10)).
//
//   J = J_prior + J_vision + J_GNSS, minimised with relazy's Dogleg Gauss-Newton solver:
//   - J_prior:  the last T_qm carried forward by repeat VO and the teach edges (LocalizationChain),
//               a pose prior with its propagated covariance;
//   - J_vision: map landmarks of vertex m (3D, in m's camera frame) matched to live stereo
//               measurements (u_l, v, u_r) in q's camera, stereo reprojection under DCS;
//               landmarks of neighbour vertices, brought into m's frame by the teach edges,
//               through one correction E_g per neighbour with the edges' covariance as its prior:
//               the edges' error is common to all of that neighbour's landmarks, so it is one
//               more unknown (marginalised in the covariance of T_qm), not pixel noise that
//               would average out over many landmarks;
//   - J_GNSS:   the lazy path-tracking error T̂_qm (estimator/gnss/path_error) as
//               e = ln(T̂_qm T_qm⁻¹)^∨ under DCS, with Σ_GNSS = the configured floor (what the
//               windows cannot see; liberal on z, roll, pitch) plus the windows' fit covariances,
//               each divided by the share of it that is new to the prior (input.gnss_share).
// Either sensor alone suffices. With neither, the prior is returned unchanged (dead reckoning) and
// its covariance grows with the VO edges until `safe` goes false.
//
// Frames: the solver's state is T_{c_q c_m} (live camera from map camera) so the vision terms
// are plain stereo landmark costs; the prior and GNSS terms, given between vehicle frames, are
// moved into camera frames with T_vehicle_camera: T_cc = T_cv T_qm T_vc, and their square-root
// information with L_c = L_v Ad(T_vc) (because ln(T̂_qm T_qm⁻¹) = Ad(T_vc) ln(T̂_cc T_cc⁻¹)), which
// leaves every whitened residual — and so every robust weight — unchanged.
//
// Inputs per call: LocalizationInput (prior, matches, optional path error). Outputs:
// LocalizationResult (T_qm, 6x6 covariance on the left perturbation of T_qm, what was used,
// vision inliers, solver report). Fixed memory: capacity for max_matches terms is reserved at
// construction; localize() does not allocate after the first call.
#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "estimator/gnss/gnss_cost.hpp"
#include "estimator/gnss/information_ledger.hpp"
#include "estimator/gnss/path_error.hpp"
#include "estimator/lie/se3.hpp"
#include "estimator/solver/dense_solver.hpp"
#include "estimator/solver/pose_costs.hpp"
#include "estimator/solver/problem.hpp"
#include "estimator/solver/solver.hpp"
#include "estimator/solver/stereo_cost.hpp"
#include "src/msg/localization_estimate.hpp"
#include "estimator/solver/budget.hpp"

namespace relazy::localization {

struct LocalizerConfig {
  lie::Mat4 T_vehicle_camera = lie::Mat4::Identity();
  solver::StereoCamera camera;
  double pixel_sigma = 1.0;  // stereo measurement noise (px)
  double vision_dcs_k = 2.0;
  int min_vision_inliers = 12;  // fewer: vision is not counted as a correction
  // Σ_GNSS (vehicle frame, liberal on z, roll, pitch) and its DCS k. The regression's own
  // (x, y, yaw) covariance is added on top of this configured floor.
  gnss::GnssCostConfig gnss;
  double max_position_sigma_m = 0.5;  // beyond: estimate not safe to drive on
  int max_matches = 1024;
};

// A map landmark matched to a live stereo measurement.
struct VisionMatch {
  lie::Vec3 p_in_map_camera;  // landmark in vertex m's left camera frame
  lie::Vec3 uvu;              // live measurement (u_l, v, u_r), pixels
  // 0: vertex m's own landmark. g >= 1: brought into m's frame by the uncertain transform g of
  // LocalizationInput::frame_cov (a neighbour vertex's landmark through the teach edges).
  int frame = 0;
  int map_index = -1;  // index of the landmark in the matcher's input
};

// Transforms that bring neighbour landmarks into m's frame, at most this many per call.
inline constexpr int kMaxLandmarkFrames = 6;

struct LocalizationInput {
  lie::Mat4 T_qm_prior = lie::Mat4::Identity();  // vehicle frames
  lie::Mat6 cov_prior = lie::Mat6::Identity();
  std::span<const VisionMatch> matches;
  // frame_cov[g]: covariance (camera frame m, left perturbation) of the transform that brought
  // the matches with frame g into m's frame; entry 0 unused. A match whose g has no finite,
  // positive-definite entry here (or g > kMaxLandmarkFrames) counts as m's own.
  std::span<const lie::Mat6> frame_cov;
  const gnss::PathError* gnss = nullptr;  // null or !valid(): no GNSS term
  // The share of the term's information that is new to the prior (gnss/information_ledger.hpp):
  // the term enters with Σ_floor / floor + cov_teach / teach + cov_live / live. All 1: whole;
  // any 0: nothing new, no GNSS term.
  gnss::GnssTermShare gnss_share;
  // The GNSS windows are valid but bring nothing the estimate lacks (a share of 0), and their
  // fixes' information entered, not rejected by DCS, at an earlier keyframe: the estimate is
  // still held by GNSS, and its source says so (`gnss_held` in the result), though no term is
  // added. Keyframes come faster than fixes at night (every 0.1-0.2 m), so most of them are so.
  bool gnss_held = false;
};

struct LocalizationResult {
  lie::Mat4 T_qm = lie::Mat4::Identity();
  lie::Mat6 cov = lie::Mat6::Identity();
  msg::LocalizationSource source = msg::LocalizationSource::none;
  bool vision_used = false;  // at least min_vision_inliers inliers after the solve
  bool gnss_used = false;    // GNSS term present and not rejected by DCS (u < k)
  bool gnss_held = false;    // no term (nothing new), the information an earlier one brought
  int vision_inliers = 0;
  double gnss_whitened_error = 0.0;  // |L e| of the GNSS term at the solution
  bool safe = false;                 // finite, and position_sigma(cov) <= max_position_sigma_m
  bool non_finite = false;           // the prior or the solution had a NaN/inf (the prior stands)
  solver::SolverReport report;
};

class RepeatLocalizer {
 public:
  explicit RepeatLocalizer(const LocalizerConfig& config);
  RepeatLocalizer(const RepeatLocalizer&) = delete;
  RepeatLocalizer& operator=(const RepeatLocalizer&) = delete;

  LocalizationResult localize(const LocalizationInput& input);
  const LocalizerConfig& config() const { return config_; }

  // Its solves are its frame's (solver/budget.hpp); not owned.
  void set_budget(solver::FrameBudget* b) { solver_.set_budget(b); }

 private:
  LocalizerConfig config_;
  lie::Mat4 T_cv_, T_vc_;
  lie::Mat6 Ad_vc_, Ad_cv_;
  solver::PoseVar T_cc_;
  solver::PosePriorCost prior_;
  solver::PosePriorCost gnss_;
  std::vector<solver::StereoLandmarkCost> vision_;  // pool, sized once
  // Neighbour landmarks: one correction E_g per transform g (prior: identity, frame_cov[g]) and
  // the terms through it (estimator/solver/stereo_cost.hpp, StereoRelayLandmarkCost).
  std::array<solver::PoseVar, kMaxLandmarkFrames + 1> frame_corr_;
  std::vector<solver::PosePriorCost> frame_prior_;
  std::vector<solver::StereoRelayLandmarkCost> relay_;
  int n_vision_ = 0, n_relay_ = 0;  // terms of each pool in the current problem
  solver::Problem problem_;
  solver::DenseSolver linear_;
  solver::Solver solver_;
};

// Position sigma (m): sqrt of the largest eigenvalue of the horizontal (x, y) block — what the
// path tracker steers by; height does not steer a ground robot, and GNSS is liberal on z, so a
// z that only vision pins down must not make a GNSS-held estimate unsafe (the motor thread's
// msg::horizontal_sigma_m bounds the same block); +infinity when the covariance has a NaN or inf
// entry (so it is never "certain").
double position_sigma(const lie::Mat6& cov);

}  // namespace relazy::localization
