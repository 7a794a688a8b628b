#include "estimator/vision/visual_odometry.hpp"

#include <algorithm>
#include <climits>
#include <cmath>
#include <ctime>

#include "estimator/vision/pose_refinement.hpp"

namespace relazy::vision {
namespace {

thread_local bool t_thread_cpu_clock = false;

msg::MonoNs stage_clock_ns() {
  if (!t_thread_cpu_clock) return msg::mono_now_ns();
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<msg::MonoNs>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

struct ScopedTimer {
  explicit ScopedTimer(msg::LatencyHistogram& h) : h_(h), t0_(stage_clock_ns()) {}
  ~ScopedTimer() { h_.record_ns(stage_clock_ns() - t0_); }
  msg::LatencyHistogram& h_;
  msg::MonoNs t0_;
};

}  // namespace

const char* to_string(VoStatus s) {
  switch (s) {
    case VoStatus::kInitialized:
      return "initialized";
    case VoStatus::kTracking:
      return "tracking";
    case VoStatus::kLost:
      return "lost";
    case VoStatus::kBadInput:
      return "bad-input";
  }
  return "?";
}

void Keyframe::reserve(int capacity) {
  const auto n = static_cast<std::size_t>(capacity);
  p_k.resize(n);
  cov_k.resize(n);
  desc.resize(n);
  meas.resize(n);
  track_id.resize(n);
  size = 0;
}

VisualOdometry::VisualOdometry(const VoConfig& config, const StereoCamera& camera)
    : config_(config),
      camera_(camera),
      extractor_(config.features, camera.width, camera.height),
      stereo_(config.stereo, camera, config.features.max_features),
      ransac_(config.ransac, camera, config.features.max_features),
      refiner_(camera, config.features.max_features, config.pixel_sigma, config.dcs_k, 10),
      ba_(WindowBaConfig{config.ba_max_iterations, config.ba_max_points, config.pixel_sigma,
                         config.dcs_k},
          camera, std::clamp(config.window_keyframes, 2, 16), config.features.max_features),
      slip_(config.dead_reckoning, config.slip_calibration) {
  config_.keyframes = config_.keyframes.validated();
  config_.window_keyframes = std::clamp(config_.window_keyframes, 2, 16);
  const int cap = config_.features.max_features;
  left_features_.reserve(cap);
  right_features_.reserve(cap);
  cur_.reserve(cap);
  window_.resize(static_cast<std::size_t>(config_.window_keyframes));
  for (auto& kf : window_) kf.reserve(cap);
  window_order_.resize(window_.size());
  const auto n = static_cast<std::size_t>(cap);
  matches_.resize(n);
  feature_best_landmark_.resize(n);
  feature_best_distance_.resize(n);
  grid_cols_ = (camera.width + grid_cell_px_ - 1) / grid_cell_px_;
  grid_rows_ = (camera.height + grid_cell_px_ - 1) / grid_cell_px_;
  cell_start_.resize(static_cast<std::size_t>(grid_cols_ * grid_rows_ + 1));
  cell_items_.resize(n);
  corr_pk_.resize(n);
  corr_pc_.resize(n);
  corr_mc_.resize(n);
  corr_cov_k_.resize(n);
  inlier_.resize(n);
  chi2_.resize(n);
  cur_track_id_.resize(n);
  T_cv_ = lie::se3_inverse(config_.T_vehicle_camera);
  Ad_cv_ = lie::se3_adjoint(T_cv_);
}

VisualOdometry::~VisualOdometry() = default;

const Keyframe* VisualOdometry::last_keyframe() const {
  return window_head_ < 0 ? nullptr : &window_[static_cast<std::size_t>(window_head_)];
}

Keyframe& VisualOdometry::push_keyframe() {
  window_head_ = (window_head_ + 1) % config_.window_keyframes;
  window_count_ = std::min(window_count_ + 1, config_.window_keyframes);
  return window_[static_cast<std::size_t>(window_head_)];
}

lie::Mat4 VisualOdometry::predict_T_ck(const StereoInput& in, double dt, bool* used_wheel,
                                       bool* has_prior) const {
  *used_wheel = false;
  *has_prior = false;
  lie::Mat4 T_c_prev = lie::Mat4::Identity();
  if (in.wheel && in.wheel->valid && dt > 0.0) {
    // Constant body twist over dt: T_{v0,v1} = exp([v 0 0 0 0 w] dt); camera motion by conjugation.
    lie::Vec6 xi = lie::Vec6::Zero();
    xi(0) = in.wheel->v_mps * dt;
    xi(5) = in.wheel->omega_rps * dt;
    const lie::Mat4 T_v1_v0 = lie::se3_inverse(lie::se3_exp(xi));
    const lie::Mat4& T_vc = config_.T_vehicle_camera;
    T_c_prev = lie::se3_inverse(T_vc) * T_v1_v0 * T_vc;
    *used_wheel = true;
    *has_prior = true;
  } else if (has_velocity_ && dt > 0.0) {
    T_c_prev = lie::se3_exp(velocity_ * dt);
    *has_prior = true;
  }
  return T_c_prev * T_prev_k_;
}

// Projects every landmark of kf through T_ck_pred and takes the best descriptor match among the
// current stereo features within `radius` pixels; each current feature keeps only its best
// landmark (one-to-one).
int VisualOdometry::match_landmarks(const Keyframe& kf, const lie::Mat4& T_ck_pred, double radius) {
  const int nf = cur_.size;
  // Grid index of current features (counting sort by cell).
  std::fill(cell_start_.begin(), cell_start_.end(), 0);
  const auto cell_of = [&](double u, double v) {
    const int cx = std::clamp(static_cast<int>(u) / grid_cell_px_, 0, grid_cols_ - 1);
    const int cy = std::clamp(static_cast<int>(v) / grid_cell_px_, 0, grid_rows_ - 1);
    return cy * grid_cols_ + cx;
  };
  for (int j = 0; j < nf; ++j) {
    const Vec3& m = cur_.meas[static_cast<std::size_t>(j)];
    ++cell_start_[static_cast<std::size_t>(cell_of(m.x(), m.y()) + 1)];
  }
  const int n_cells = grid_cols_ * grid_rows_;
  for (int c = 0; c < n_cells; ++c)
    cell_start_[static_cast<std::size_t>(c + 1)] += cell_start_[static_cast<std::size_t>(c)];
  for (int j = 0; j < nf; ++j) {
    const Vec3& m = cur_.meas[static_cast<std::size_t>(j)];
    const int c = cell_of(m.x(), m.y());
    cell_items_[static_cast<std::size_t>(cell_start_[static_cast<std::size_t>(c)]++)] = j;
  }
  for (int c = n_cells; c > 0; --c)
    cell_start_[static_cast<std::size_t>(c)] = cell_start_[static_cast<std::size_t>(c - 1)];
  cell_start_[0] = 0;

  for (int j = 0; j < nf; ++j) {
    feature_best_landmark_[static_cast<std::size_t>(j)] = -1;
    feature_best_distance_[static_cast<std::size_t>(j)] = INT_MAX;
  }
  const Mat3 C = T_ck_pred.topLeftCorner<3, 3>();
  const Vec3 r = T_ck_pred.topRightCorner<3, 1>();
  const double r2 = radius * radius;
  for (int i = 0; i < kf.size; ++i) {
    const auto si = static_cast<std::size_t>(i);
    const Vec3 p = C * kf.p_k[si] + r;
    if (p.z() < 0.1) continue;
    const Vec3 s = stereo_project(camera_, p);
    if (s.x() < -radius || s.y() < -radius || s.x() > camera_.width + radius ||
        s.y() > camera_.height + radius) {
      continue;
    }
    const int cx0 =
        std::clamp(static_cast<int>((s.x() - radius) / grid_cell_px_), 0, grid_cols_ - 1);
    const int cx1 =
        std::clamp(static_cast<int>((s.x() + radius) / grid_cell_px_), 0, grid_cols_ - 1);
    const int cy0 =
        std::clamp(static_cast<int>((s.y() - radius) / grid_cell_px_), 0, grid_rows_ - 1);
    const int cy1 =
        std::clamp(static_cast<int>((s.y() + radius) / grid_cell_px_), 0, grid_rows_ - 1);
    int best = INT_MAX, second = INT_MAX, best_j = -1;
    for (int cy = cy0; cy <= cy1; ++cy) {
      for (int cx = cx0; cx <= cx1; ++cx) {
        const int c = cy * grid_cols_ + cx;
        for (int it = cell_start_[static_cast<std::size_t>(c)];
             it < cell_start_[static_cast<std::size_t>(c + 1)]; ++it) {
          const int j = cell_items_[static_cast<std::size_t>(it)];
          const Vec3& m = cur_.meas[static_cast<std::size_t>(j)];
          const double du = m.x() - s.x(), dv = m.y() - s.y();
          if (du * du + dv * dv > r2) continue;
          const int d = hamming(kf.desc[si], cur_.desc[static_cast<std::size_t>(j)]);
          if (d < best) {
            second = best;
            best = d;
            best_j = j;
          } else if (d < second) {
            second = d;
          }
        }
      }
    }
    if (best_j < 0 || best > config_.track_max_hamming) continue;
    if (second != INT_MAX && static_cast<double>(best) >= config_.track_ratio * second) continue;
    const auto sj = static_cast<std::size_t>(best_j);
    if (best < feature_best_distance_[sj]) {
      feature_best_distance_[sj] = best;
      feature_best_landmark_[sj] = i;
    }
  }
  n_matches_ = 0;
  for (int j = 0; j < nf; ++j) {
    const int i = feature_best_landmark_[static_cast<std::size_t>(j)];
    if (i < 0) continue;
    matches_[static_cast<std::size_t>(n_matches_++)] =
        Match{i, j, feature_best_distance_[static_cast<std::size_t>(j)]};
  }
  return n_matches_;
}

void VisualOdometry::make_keyframe(Keyframe& kf, const StereoInput& in, KeyframeReason reason) {
  kf.id = next_keyframe_id_++;
  kf.frame_index = frame_index_;
  kf.t_s = in.t_s;
  kf.t_mono = in.t_mono;
  kf.reason = reason;
  kf.size = std::min(cur_.size, kf.capacity());
  for (int j = 0; j < kf.size; ++j) {
    const auto sj = static_cast<std::size_t>(j);
    kf.p_k[sj] = cur_.p_c[sj];
    kf.cov_k[sj] = cur_.cov_c[sj];
    kf.desc[sj] = cur_.desc[sj];
    kf.meas[sj] = cur_.meas[sj];
    kf.track_id[sj] = cur_track_id_[sj];
  }
}

VoResult VisualOdometry::process(const StereoInput& in) {
  t_thread_cpu_clock = config_.timings_thread_cpu;
  ScopedTimer total(timings_.total);
  VoResult res;
  if (!in.left || !in.right || in.left->type() != CV_8UC1 || in.right->type() != CV_8UC1 ||
      in.left->cols != camera_.width || in.left->rows != camera_.height ||
      in.right->size() != in.left->size()) {
    res.status = VoStatus::kBadInput;
    return res;
  }
  const std::uint32_t frame = frame_index_;
  {
    ScopedTimer t(timings_.features);
    extractor_.extract(*in.left, left_features_);
    extractor_.extract(*in.right, right_features_);
  }
  {
    ScopedTimer t(timings_.stereo);
    stereo_.match(left_features_, right_features_, *in.left, *in.right, cur_);
  }
  res.features_left = left_features_.size;
  res.stereo_matches = cur_.size;
  for (int j = 0; j < cur_.size; ++j) cur_track_id_[static_cast<std::size_t>(j)] = UINT32_MAX;

  const auto assign_new_tracks = [&] {
    for (int j = 0; j < cur_.size; ++j) {
      auto& id = cur_track_id_[static_cast<std::size_t>(j)];
      if (id == UINT32_MAX) id = next_track_id_++;
    }
  };

  if (window_head_ < 0) {
    ScopedTimer t(timings_.keyframe);
    assign_new_tracks();
    Keyframe& kf = push_keyframe();
    make_keyframe(kf, in, KeyframeReason::kFirst);
    kf.has_edge = false;
    kf.T_k_km1 = {};
    kf.T_k_world = lie::Mat4::Identity();
    res.status = VoStatus::kInitialized;
    res.reference_keyframe_id = kf.id;
    res.new_keyframe = true;
    res.keyframe = &kf;
    has_prev_ = true;
    has_velocity_ = false;
    prev_t_s_ = in.t_s;
    T_prev_k_ = lie::Mat4::Identity();
    cov_prev_k_.setZero();
    ++frame_index_;
    return res;
  }

  Keyframe& ref = window_[static_cast<std::size_t>(window_head_)];
  res.reference_keyframe_id = ref.id;
  const double dt = in.t_s - prev_t_s_;
  bool used_wheel = false, has_prior = false;
  const lie::Mat4 T_ck_pred = predict_T_ck(in, dt, &used_wheel, &has_prior);
  res.used_wheel_prior = used_wheel;

  // Tracking: windows around the predicted projections; a wide search when there is no prior
  // or the prior found too little.
  {
    ScopedTimer t(timings_.tracking);
    const double radius = has_prior ? config_.search_radius_px : config_.search_radius_no_prior_px;
    match_landmarks(ref, T_ck_pred, radius);
    if (n_matches_ < 3 * config_.min_tracked && has_prior) {
      match_landmarks(ref, T_ck_pred, config_.search_radius_no_prior_px);
    }
    for (int m = 0; m < n_matches_; ++m) {
      const Match& mt = matches_[static_cast<std::size_t>(m)];
      const auto sm = static_cast<std::size_t>(m);
      corr_pk_[sm] = ref.p_k[static_cast<std::size_t>(mt.landmark)];
      corr_cov_k_[sm] = ref.cov_k[static_cast<std::size_t>(mt.landmark)];
      corr_pc_[sm] = cur_.p_c[static_cast<std::size_t>(mt.feature)];
      corr_mc_[sm] = cur_.meas[static_cast<std::size_t>(mt.feature)];
    }
  }
  res.candidates = n_matches_;

  RansacResult rr;
  {
    ScopedTimer t(timings_.ransac);
    rr = ransac_.run(
        corr_pk_.data(), corr_pc_.data(), corr_mc_.data(), n_matches_,
        config_.ransac_seed ^ (static_cast<std::uint64_t>(frame) * 0x9e3779b97f4a7c15ULL),
        inlier_.data());
  }
  res.ransac_iterations = rr.iterations;

  lie::TransformWithCovariance T_ck{T_ck_pred, lie::Mat6::Zero()};
  int tracked = 0;
  bool ok = false;
  if (rr.ok) {
    ScopedTimer t(timings_.refinement);
    // Refine on the RANSAC inliers, then re-admit every candidate consistent with the refined
    // pose and refine once more (DCS keeps the few remaining outliers harmless).
    PoseRefinementResult pr;
    const lie::Mat4 T0 = rr.T_ck;
    for (int round = 0; round < 2; ++round) {
      pr = refiner_.refine(round == 0 ? T0 : pr.T, corr_pk_.data(), corr_cov_k_.data(),
                           corr_mc_.data(), inlier_.data(), n_matches_, chi2_.data());
      if (!pr.ok) break;
      for (int m = 0; m < n_matches_; ++m) {
        inlier_[static_cast<std::size_t>(m)] =
            chi2_[static_cast<std::size_t>(m)] < config_.inlier_chi2;
      }
    }
    if (pr.ok) {
      tracked = 0;
      for (int m = 0; m < n_matches_; ++m) tracked += inlier_[static_cast<std::size_t>(m)];
      ok = tracked >= config_.min_tracked;
      T_ck = {pr.T, pr.cov};
    }
  }
  res.tracked = ok ? tracked : 0;

  // The slip model learns from the frames where both VO and the wheels measured the step:
  // T_{v,prev} = T_vc T_ck T_{prev,k}⁻¹ T_cv, VO's and the wheels' (the prior T_ck_pred).
  if (ok && used_wheel && dt > 0.0) {
    const lie::Mat4& T_vc = config_.T_vehicle_camera;
    const lie::Mat4 T_k_prev = lie::se3_inverse(T_prev_k_);
    slip_.add_step(std::abs(in.wheel->v_mps) * dt, in.wheel->omega_rps * dt,
                   T_vc * T_ck_pred * T_k_prev * T_cv_, T_vc * T_ck.T * T_k_prev * T_cv_, true);
  } else {
    slip_.break_stretch();
  }

  if (ok) {
    for (int m = 0; m < n_matches_; ++m) {
      if (!inlier_[static_cast<std::size_t>(m)]) continue;
      const Match& mt = matches_[static_cast<std::size_t>(m)];
      cur_track_id_[static_cast<std::size_t>(mt.feature)] =
          ref.track_id[static_cast<std::size_t>(mt.landmark)];
    }
  } else {
    // Lost: dead-reckon on the prior. T_ck = T_{c,prev} T_{prev,k}: the step's covariance from
    // the slip model (wheels) or the time model, plus the previous frame's carried through the
    // step (Σ = Σ_step + Ad(T_{c,prev}) Σ_{prev,k} Ad(T_{c,prev})ᵀ).
    const lie::Mat4 T_c_prev = T_ck_pred * lie::se3_inverse(T_prev_k_);
    const double step_dt = std::max(dt, 0.0);
    const lie::Mat6 step_v = used_wheel ? wheel_step_covariance(slip_.model(),
                                                                std::abs(in.wheel->v_mps) * step_dt,
                                                                in.wheel->omega_rps * step_dt)
                                        : time_step_covariance(config_.dead_reckoning, step_dt);
    const lie::Mat6 A = lie::se3_adjoint(T_c_prev);
    T_ck.T = T_ck_pred;
    T_ck.cov = Ad_cv_ * step_v * Ad_cv_.transpose() + A * cov_prev_k_ * A.transpose();
  }
  res.T_ck = T_ck;
  res.status = ok ? VoStatus::kTracking : VoStatus::kLost;

  // Constant-velocity state: T_{c,prev} = T_ck T_{prev,k}^-1.
  if (ok && dt > 0.0) {
    velocity_ = lie::se3_log(T_ck.T * lie::se3_inverse(T_prev_k_)) / dt;
    has_velocity_ = true;
  } else if (!ok) {
    has_velocity_ = has_velocity_ && used_wheel;
  }
  prev_t_s_ = in.t_s;

  // Lost: keyframes by the dead-reckoned motion (keyframe_rules.hpp); the frames in between carry
  // T_ck and go on trying to relock on the reference keyframe.
  KeyframeReason reason = ok ? keyframe_decision(config_.keyframes, T_ck.T, tracked)
                             : lost_keyframe_decision(config_.keyframes, T_ck.T, cur_.size,
                                                      ref.size, config_.min_tracked);
  if (keyframe_requested_ && reason == KeyframeReason::kNone)
    reason = ok ? KeyframeReason::kRequested : KeyframeReason::kLost;
  keyframe_requested_ = false;
  const lie::Mat4 T_k_world_ref = ref.T_k_world;
  res.T_c_world = T_ck.T * T_k_world_ref;
  if (reason == KeyframeReason::kNone) {
    T_prev_k_ = T_ck.T;
    cov_prev_k_ = T_ck.cov;
    ++frame_index_;
    return res;
  }

  {
    ScopedTimer t(timings_.keyframe);
    assign_new_tracks();
    Keyframe& kf = push_keyframe();  // may overwrite the oldest slot, never `ref` (window >= 2)
    make_keyframe(kf, in, reason);
    kf.has_edge = true;
    kf.T_k_km1 = T_ck;
    kf.T_k_world = T_ck.T * T_k_world_ref;
    res.new_keyframe = true;
    res.keyframe = &kf;
  }
  // A lost keyframe shares no landmark with the window: nothing for BA to refine it by.
  if (config_.bundle_adjustment && window_count_ >= 3 && reason != KeyframeReason::kLost) {
    ScopedTimer t(timings_.bundle_adjustment);
    // Oldest first; the newest is the keyframe just made.
    for (int k = 0; k < window_count_; ++k) {
      const int slot = (window_head_ - window_count_ + 1 + k + config_.window_keyframes) %
                       config_.window_keyframes;
      window_order_[static_cast<std::size_t>(k)] = &window_[static_cast<std::size_t>(slot)];
    }
    const WindowBaResult ba = ba_.adjust(window_order_.data(), window_count_);
    if (ba.ok) {
      Keyframe& kf = *window_order_[static_cast<std::size_t>(window_count_ - 1)];
      const Keyframe& prev = *window_order_[static_cast<std::size_t>(window_count_ - 2)];
      kf.T_k_km1.T = kf.T_k_world * lie::se3_inverse(prev.T_k_world);
      res.T_ck.T = kf.T_k_km1.T;
      res.T_c_world = kf.T_k_world;
      res.bundle_adjusted = true;
    }
  }
  T_prev_k_ = lie::Mat4::Identity();
  cov_prev_k_.setZero();
  ++frame_index_;
  return res;
}

}  // namespace relazy::vision
