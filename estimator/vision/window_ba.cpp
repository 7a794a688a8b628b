#include "estimator/vision/window_ba.hpp"

#include <algorithm>
#include <cmath>

#include "estimator/vision/visual_odometry.hpp"

namespace relazy::vision {
namespace {

// Observations closer than this (in the initial estimate) are left out; a step that moves a
// point this close to a camera is rejected by the solver (the term cannot be evaluated).
constexpr double kMinDepthM = 0.1;

solver::SolverOptions options_of(const WindowBaConfig& config) {
  solver::SolverOptions o;  // Dogleg with the steam constants (DESIGN.md section 5)
  o.max_iterations = config.max_iterations;
  o.relative_cost_change = config.relative_cost_change;
  return o;
}

}  // namespace

WindowBundleAdjuster::WindowBundleAdjuster(const WindowBaConfig& config, const StereoCamera& camera,
                                           int max_keyframes, int max_landmarks_per_keyframe)
    : config_(config),
      solver_(options_of(config)),
      poses_(static_cast<std::size_t>(std::max(max_keyframes, 0))),
      points_(static_cast<std::size_t>(std::max(config.max_points, 0))) {
  camera_ = camera;  // the projection model, without the image size
  camera_.min_depth = kMinDepthM;
  const int n_obs = std::max(max_keyframes, 0) * std::max(max_landmarks_per_keyframe, 0);
  obs_.resize(static_cast<std::size_t>(n_obs));
  terms_.resize(static_cast<std::size_t>(n_obs));
  const int n_vars = static_cast<int>(poses_.size() + points_.size());
  problem_.reserve(n_vars, n_obs, 2 * n_obs);
}

WindowBaResult WindowBundleAdjuster::adjust(Keyframe* const* window, int count) {
  WindowBaResult res;
  const int n_kf = std::min(count, static_cast<int>(poses_.size()));
  if (n_kf < 2) return res;
  // Observations of every landmark of the window, grouped by track.
  int n_obs = 0;
  for (int k = 0; k < n_kf; ++k) {
    const Keyframe& kf = *window[k];
    for (int i = 0; i < kf.size && n_obs < static_cast<int>(obs_.size()); ++i) {
      obs_[static_cast<std::size_t>(n_obs++)] = Obs{kf.track_id[static_cast<std::size_t>(i)], k, i};
    }
  }
  std::sort(obs_.begin(), obs_.begin() + n_obs, [](const Obs& a, const Obs& b) {
    return a.track < b.track || (a.track == b.track && a.kf < b.kf);
  });

  problem_.clear();
  for (int k = 0; k < n_kf; ++k) {
    solver::PoseVar& T = poses_[static_cast<std::size_t>(k)];
    T.set_value(window[k]->T_k_world);
    T.set_constant(k == 0);  // the gauge
    problem_.add_variable(&T);
  }
  const Mat3 sqrt_info = Mat3::Identity() / config_.pixel_sigma;
  const solver::RobustLoss loss = solver::RobustLoss::dcs(config_.dcs_k);
  const int max_points = static_cast<int>(points_.size());
  int n_points = 0, n_terms = 0;
  for (int i = 0; i < n_obs && n_points < max_points;) {
    const std::uint32_t track = obs_[static_cast<std::size_t>(i)].track;
    int j = i;
    while (j < n_obs && obs_[static_cast<std::size_t>(j)].track == track) ++j;
    if (j - i >= 2) {
      // Initial position from the oldest observation's triangulation.
      const Obs& first = obs_[static_cast<std::size_t>(i)];
      const Keyframe& kf0 = *window[first.kf];
      const lie::Mat4 T_world_k = lie::se3_inverse(kf0.T_k_world);
      const Vec3 p_world =
          T_world_k.topLeftCorner<3, 3>() * kf0.p_k[static_cast<std::size_t>(first.landmark)] +
          T_world_k.topRightCorner<3, 1>();
      // Observations where the point projects at the initial estimate.
      int usable = 0;
      for (int o = i; o < j; ++o) {
        const lie::Mat4& T = window[obs_[static_cast<std::size_t>(o)].kf]->T_k_world;
        const double z = T.row(2).head<3>().dot(p_world) + T(2, 3);
        if (z >= kMinDepthM)
          obs_[static_cast<std::size_t>(i + usable++)] = obs_[static_cast<std::size_t>(o)];
      }
      if (usable >= 2) {
        solver::PointVar& p = points_[static_cast<std::size_t>(n_points++)];
        p.set_value(p_world);
        p.set_constant(false);
        problem_.add_variable(&p);
        for (int o = i; o < i + usable; ++o) {
          const Obs& ob = obs_[static_cast<std::size_t>(o)];
          auto& term = terms_[static_cast<std::size_t>(n_terms++)];
          term.emplace(&poses_[static_cast<std::size_t>(ob.kf)], &p, camera_,
                       window[ob.kf]->meas[static_cast<std::size_t>(ob.landmark)], sqrt_info, loss);
          problem_.add_cost_term(&*term);
        }
      }
    }
    i = j;
  }
  res.points = n_points;
  res.observations = n_terms;
  if (n_points < 10) return res;

  const solver::SolverReport rep = solver_.solve(problem_, linear_);
  res.iterations = rep.iterations;
  res.initial_cost = rep.initial_cost;
  res.final_cost = rep.final_cost;
  res.stop_reason = rep.stop_reason;
  // The variables hold the best accepted values whatever the stop reason; a failed first
  // linearisation or a singular system at the start leaves them at the input.
  const bool started =
      rep.linearizations > 0 && std::isfinite(rep.final_cost) &&
      !(rep.stop_reason == solver::StopReason::kEvaluationFailed && rep.iterations == 0);
  const bool improved = rep.final_cost < rep.initial_cost || rep.converged();
  if (!started || !improved) return res;
  for (int k = 1; k < n_kf; ++k) {
    window[k]->T_k_world = lie::se3_reorthonormalize(poses_[static_cast<std::size_t>(k)].value());
  }
  res.ok = true;
  return res;
}

}  // namespace relazy::vision
