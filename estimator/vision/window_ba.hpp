#pragma once
// WindowBundleAdjuster: bundle adjustment over the last N keyframes of the VO.
//
// Unknowns: the poses T_k_world of every keyframe in the window except the oldest (held fixed:
// the gauge), and the world positions of landmarks tracked in at least two of the window's
// keyframes (same track_id). Cost: stereo reprojection of every such landmark into every
// keyframe that observed it, m - s(T_k_world p_world), pixel noise sigma, DCS (k) on the whitened
// residual. Minimised by Levenberg-Marquardt on the normal equations through relazy's
// solver::SchurComplementSolver (the landmarks eliminated; dense reduced camera system for the
// window sizes used here, CHOLMOD beyond). Keyframe landmarks themselves are not rewritten: the
// map keeps the triangulated points and covariances the keyframe was made with.
//
// Inputs: pointers to the window's keyframes, oldest first. Outputs: refined T_k_world of all but
// the oldest; returns false (poses untouched) when there is nothing to adjust or the system is
// singular. Buffers are sized at construction; the solver's structure is rebuilt per call (the
// co-visibility changes with every keyframe), which allocates inside the solver.
#include <cstdint>
#include <vector>

#include "estimator/lie/se3.hpp"
#include "estimator/solver/schur_complement.hpp"
#include "estimator/vision/stereo_camera.hpp"

namespace relazy::vision {

struct Keyframe;

struct WindowBaConfig {
  int max_iterations = 8;
  int max_points = 2000;
  double pixel_sigma = 1.0;
  double dcs_k = 2.0;
};

struct WindowBaResult {
  bool ok = false;
  int points = 0;
  int observations = 0;
  int iterations = 0;
  double initial_cost = 0.0;
  double final_cost = 0.0;
};

class WindowBundleAdjuster {
 public:
  WindowBundleAdjuster(const WindowBaConfig& config, const StereoCamera& camera, int max_keyframes,
                       int max_landmarks_per_keyframe);

  WindowBaResult adjust(Keyframe* const* window, int count);

 private:
  struct Obs {
    std::uint32_t track;
    int kf;        // position in the window (0 = oldest, fixed)
    int landmark;  // index in that keyframe
  };
  double evaluate(Keyframe* const* window, bool build);

  WindowBaConfig config_;
  StereoCamera camera_;
  solver::SchurComplementSolver solver_;
  std::vector<Obs> obs_;
  std::vector<int> point_begin_;  // observations of point p: obs_[point_begin_[p] .. [p+1])
  std::vector<Vec3> p_world_, p_world_trial_;
  std::vector<lie::Mat4> T_, T_trial_;
  std::vector<int> block_sizes_;
  std::vector<std::uint8_t> eliminable_;
  std::vector<solver::BlockPair> pairs_;
  std::vector<double> rhs_, dx_;
  int n_obs_ = 0, n_points_ = 0, n_kf_ = 0;
};

}  // namespace relazy::vision
