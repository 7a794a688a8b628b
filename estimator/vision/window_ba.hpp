#pragma once
// WindowBundleAdjuster: bundle adjustment over the last N keyframes of the VO, through relazy's
// solver.
//
// Unknowns: the poses T_k_world of every keyframe in the window except the oldest (a constant
// solver::PoseVar: the gauge), and the world positions (solver::PointVar) of landmarks tracked in
// at least two of the window's keyframes (same track_id). Cost: one
// solver::StereoReprojectionCost per observation, m - s(T_k_world p_world), whitened by the pixel
// noise sigma, DCS(k) on the whitened residual. Minimised by solver::Solver (Dogleg, the default
// steam constants) through solver::SchurSolver (landmarks eliminated; dense reduced camera system
// for the window sizes used here, CHOLMOD beyond). Keyframe landmarks themselves are not
// rewritten: the map keeps the triangulated points and covariances the keyframe was made with.
//
// Inputs: pointers to the window's keyframes, oldest first. Outputs: refined T_k_world of all but
// the oldest; returns ok == false (poses untouched) when there is nothing to adjust, the first
// linearisation fails or the system is singular.
// Memory: the variables, cost terms, problem and solver workspace are pooled and sized in the
// constructor; adjust() allocates only inside the Schur backend's structure analysis, which runs
// when the window's co-visibility differs from the previous call's (in the VO: every keyframe).
#include <cstdint>
#include <optional>
#include <vector>

#include "estimator/lie/se3.hpp"
#include "estimator/solver/problem.hpp"
#include "estimator/solver/schur_solver.hpp"
#include "estimator/solver/solver.hpp"
#include "estimator/solver/stereo_cost.hpp"
#include "estimator/vision/stereo_camera.hpp"
#include "estimator/solver/budget.hpp"

namespace relazy::vision {

struct Keyframe;

struct WindowBaConfig {
  int max_iterations = 8;
  int max_points = 2000;
  double pixel_sigma = 1.0;
  double dcs_k = 2.0;
  // Stop when an accepted step lowers the cost by less than this fraction (steam's default).
  double relative_cost_change = 1e-4;
};

struct WindowBaResult {
  bool ok = false;
  int points = 0;
  int observations = 0;
  int iterations = 0;
  double initial_cost = 0.0;
  double final_cost = 0.0;
  solver::StopReason stop_reason = solver::StopReason::kNotRun;
};

class WindowBundleAdjuster {
 public:
  WindowBundleAdjuster(const WindowBaConfig& config, const StereoCamera& camera, int max_keyframes,
                       int max_landmarks_per_keyframe);
  WindowBundleAdjuster(const WindowBundleAdjuster&) = delete;
  WindowBundleAdjuster& operator=(const WindowBundleAdjuster&) = delete;

  WindowBaResult adjust(Keyframe* const* window, int count);

  // Its solves are its frame's (solver/budget.hpp); not owned.
  void set_budget(solver::FrameBudget* b) { solver_.set_budget(b); }

 private:
  struct Obs {
    std::uint32_t track;
    int kf;        // position in the window (0 = oldest, fixed)
    int landmark;  // index in that keyframe
  };

  WindowBaConfig config_;
  solver::StereoCamera camera_;
  solver::Solver solver_;
  solver::SchurSolver linear_;
  solver::Problem problem_;
  std::vector<solver::PoseVar> poses_;    // one per window position
  std::vector<solver::PointVar> points_;  // one per adjusted landmark
  // One per observation; (re)constructed in place per call, so no allocation.
  std::vector<std::optional<solver::StereoReprojectionCost>> terms_;
  std::vector<Obs> obs_;
};

}  // namespace relazy::vision
