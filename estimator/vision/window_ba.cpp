#include "estimator/vision/window_ba.hpp"

#include <algorithm>
#include <cmath>

#include "estimator/vision/visual_odometry.hpp"

namespace relazy::vision {
namespace {

double dcs_weight(double u2, double k) {
  const double k2 = k * k;
  if (u2 <= k2) return 1.0;
  const double d = k2 + u2;
  return 4.0 * k2 * k2 / (d * d);
}

double dcs_cost(double u2, double k) {
  const double k2 = k * k;
  if (u2 <= k2) return 0.5 * u2;
  return 2.0 * k2 * u2 / (k2 + u2) - 0.5 * k2;
}

}  // namespace

WindowBundleAdjuster::WindowBundleAdjuster(const WindowBaConfig& config, const StereoCamera& camera,
                                           int max_keyframes, int max_landmarks_per_keyframe)
    : config_(config), camera_(camera) {
  const auto n_obs = static_cast<std::size_t>(max_keyframes * max_landmarks_per_keyframe);
  obs_.resize(n_obs);
  const auto n_pts = static_cast<std::size_t>(config_.max_points);
  point_begin_.resize(n_pts + 1);
  p_world_.resize(n_pts);
  p_world_trial_.resize(n_pts);
  T_.resize(static_cast<std::size_t>(max_keyframes));
  T_trial_.resize(static_cast<std::size_t>(max_keyframes));
  block_sizes_.reserve(static_cast<std::size_t>(max_keyframes) + n_pts);
  eliminable_.reserve(static_cast<std::size_t>(max_keyframes) + n_pts);
  pairs_.reserve(n_obs + static_cast<std::size_t>(max_keyframes * max_keyframes));
  rhs_.reserve(static_cast<std::size_t>(6 * max_keyframes) + 3 * n_pts);
  dx_.reserve(rhs_.capacity());
}

// Cost of the current (build: also accumulates H and the gradient into the solver) state.
double WindowBundleAdjuster::evaluate(Keyframe* const* window, bool build) {
  (void)window;
  const double isig = 1.0 / config_.pixel_sigma;
  const int n_pose_blocks = n_kf_ - 1;
  if (build) {
    solver_.set_zero();
    std::fill(rhs_.begin(), rhs_.end(), 0.0);
  }
  double cost = 0.0;
  for (int p = 0; p < n_points_; ++p) {
    const Vec3& pw = p_world_[static_cast<std::size_t>(p)];
    const int pb = n_pose_blocks + p;
    for (int o = point_begin_[static_cast<std::size_t>(p)];
         o < point_begin_[static_cast<std::size_t>(p + 1)]; ++o) {
      const Obs& ob = obs_[static_cast<std::size_t>(o)];
      const lie::Mat4& T = T_[static_cast<std::size_t>(ob.kf)];
      const Mat3 C = T.topLeftCorner<3, 3>();
      const Vec3 pc = C * pw + T.topRightCorner<3, 1>();
      if (pc.z() < 0.1) continue;
      const Vec3& m = window[ob.kf]->meas[static_cast<std::size_t>(ob.landmark)];
      const Vec3 e = isig * (m - stereo_project(camera_, pc));
      const double u2 = e.squaredNorm();
      cost += dcs_cost(u2, config_.dcs_k);
      if (!build) continue;
      const double w = dcs_weight(u2, config_.dcs_k);
      const Mat3 S = -isig * stereo_project_jacobian(camera_, pc);
      const Mat3 Jl = S * C;
      const Eigen::Matrix3d Hll = w * Jl.transpose() * Jl;
      {
        auto blk = solver_.hessian_block(pb, pb);
        Eigen::Map<Eigen::Matrix3d, 0, Eigen::OuterStride<>>(
            blk.data, 3, 3, Eigen::OuterStride<>(blk.stride)) += Hll;
      }
      const int lo = 6 * n_pose_blocks + 3 * p;
      Eigen::Map<Eigen::Vector3d>(rhs_.data() + lo) -= w * Jl.transpose() * e;
      if (ob.kf == 0) continue;  // the oldest pose is fixed
      Eigen::Matrix<double, 3, 6> dp;
      dp.leftCols<3>().setIdentity();
      dp.rightCols<3>() << 0.0, pc.z(), -pc.y(), -pc.z(), 0.0, pc.x(), pc.y(), -pc.x(), 0.0;
      const Eigen::Matrix<double, 3, 6> Jc = S * dp;
      const int cb = ob.kf - 1;
      {
        auto blk = solver_.hessian_block(cb, cb);
        Eigen::Map<Eigen::Matrix<double, 6, 6>, 0, Eigen::OuterStride<>>(
            blk.data, 6, 6, Eigen::OuterStride<>(blk.stride)) += w * Jc.transpose() * Jc;
      }
      {
        auto blk = solver_.hessian_block(cb, pb);
        Eigen::Map<Eigen::Matrix<double, 6, 3>, 0, Eigen::OuterStride<>>(
            blk.data, 6, 3, Eigen::OuterStride<>(blk.stride)) += w * Jc.transpose() * Jl;
      }
      Eigen::Map<Eigen::Matrix<double, 6, 1>>(rhs_.data() + 6 * cb) -= w * Jc.transpose() * e;
    }
  }
  return cost;
}

WindowBaResult WindowBundleAdjuster::adjust(Keyframe* const* window, int count) {
  WindowBaResult res;
  n_kf_ = std::min(count, static_cast<int>(T_.size()));
  if (n_kf_ < 2) return res;
  // Observations of every landmark of the window, grouped by track.
  n_obs_ = 0;
  for (int k = 0; k < n_kf_; ++k) {
    const Keyframe& kf = *window[k];
    T_[static_cast<std::size_t>(k)] = kf.T_k_world;
    for (int i = 0; i < kf.size && n_obs_ < static_cast<int>(obs_.size()); ++i) {
      obs_[static_cast<std::size_t>(n_obs_++)] =
          Obs{kf.track_id[static_cast<std::size_t>(i)], k, i};
    }
  }
  std::sort(obs_.begin(), obs_.begin() + n_obs_, [](const Obs& a, const Obs& b) {
    return a.track < b.track || (a.track == b.track && a.kf < b.kf);
  });
  // Keep tracks with >= 2 observations, compacted in place.
  n_points_ = 0;
  int write = 0;
  for (int i = 0; i < n_obs_;) {
    int j = i;
    while (j < n_obs_ &&
           obs_[static_cast<std::size_t>(j)].track == obs_[static_cast<std::size_t>(i)].track)
      ++j;
    if (j - i >= 2 && n_points_ < config_.max_points) {
      point_begin_[static_cast<std::size_t>(n_points_)] = write;
      const Obs& first = obs_[static_cast<std::size_t>(i)];
      const Keyframe& kf = *window[first.kf];
      p_world_[static_cast<std::size_t>(n_points_)] =
          lie::se3_inverse(kf.T_k_world).topLeftCorner<3, 3>() *
              kf.p_k[static_cast<std::size_t>(first.landmark)] +
          lie::se3_inverse(kf.T_k_world).topRightCorner<3, 1>();
      for (int k = i; k < j; ++k)
        obs_[static_cast<std::size_t>(write++)] = obs_[static_cast<std::size_t>(k)];
      ++n_points_;
    }
    i = j;
  }
  point_begin_[static_cast<std::size_t>(n_points_)] = write;
  res.points = n_points_;
  res.observations = write;
  if (n_points_ < 10) return res;

  // Structure: poses 1..n-1 (6), then points (3, eliminable).
  const int n_pose_blocks = n_kf_ - 1;
  block_sizes_.assign(static_cast<std::size_t>(n_pose_blocks), 6);
  eliminable_.assign(static_cast<std::size_t>(n_pose_blocks), 0);
  block_sizes_.resize(static_cast<std::size_t>(n_pose_blocks + n_points_), 3);
  eliminable_.resize(static_cast<std::size_t>(n_pose_blocks + n_points_), 1);
  pairs_.clear();
  for (int p = 0; p < n_points_; ++p) {
    for (int o = point_begin_[static_cast<std::size_t>(p)];
         o < point_begin_[static_cast<std::size_t>(p + 1)]; ++o) {
      const int kf = obs_[static_cast<std::size_t>(o)].kf;
      if (kf > 0) pairs_.push_back({kf - 1, n_pose_blocks + p});
    }
  }
  if (!solver_.set_structure(block_sizes_, eliminable_, pairs_)) return res;
  const int dim = 6 * n_pose_blocks + 3 * n_points_;
  rhs_.assign(static_cast<std::size_t>(dim), 0.0);
  dx_.assign(static_cast<std::size_t>(dim), 0.0);

  double cost = evaluate(window, true);
  res.initial_cost = cost;
  double lambda = 1e-4;
  for (int it = 0; it < config_.max_iterations; ++it) {
    bool stepped = false;
    for (int attempt = 0; attempt < 10 && !stepped; ++attempt) {
      if (!solver_.factorize(lambda) || !solver_.solve(rhs_, dx_)) {
        lambda *= 10.0;
        continue;
      }
      // Trial state.
      for (int k = 0; k < n_kf_; ++k)
        T_trial_[static_cast<std::size_t>(k)] = T_[static_cast<std::size_t>(k)];
      for (int c = 0; c < n_pose_blocks; ++c) {
        const lie::Vec6 d = Eigen::Map<const lie::Vec6>(dx_.data() + 6 * c);
        T_[static_cast<std::size_t>(c + 1)] = lie::se3_exp(d) * T_[static_cast<std::size_t>(c + 1)];
      }
      for (int p = 0; p < n_points_; ++p) {
        p_world_trial_[static_cast<std::size_t>(p)] = p_world_[static_cast<std::size_t>(p)];
        p_world_[static_cast<std::size_t>(p)] +=
            Eigen::Map<const Vec3>(dx_.data() + 6 * n_pose_blocks + 3 * p);
      }
      const double trial = evaluate(window, false);
      if (trial < cost) {
        stepped = true;
        lambda = std::max(lambda * 0.3, 1e-9);
        const double rel = (cost - trial) / cost;
        cost = trial;
        res.iterations = it + 1;
        if (rel < 1e-5)
          it = config_.max_iterations;  // converged
        else
          evaluate(window, true);
      } else {
        // Undo.
        for (int k = 0; k < n_kf_; ++k)
          T_[static_cast<std::size_t>(k)] = T_trial_[static_cast<std::size_t>(k)];
        for (int p = 0; p < n_points_; ++p)
          p_world_[static_cast<std::size_t>(p)] = p_world_trial_[static_cast<std::size_t>(p)];
        lambda *= 10.0;
      }
    }
    if (!stepped) break;
  }
  res.final_cost = cost;
  for (int k = 1; k < n_kf_; ++k)
    window[k]->T_k_world = lie::se3_reorthonormalize(T_[static_cast<std::size_t>(k)]);
  res.ok = true;
  return res;
}

}  // namespace relazy::vision
