#include "src/app/repeat_session.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>

#include "src/app/landmark_window.hpp"
#include "src/app/run_slip.hpp"

namespace relazy::app {
namespace {

lie::TransformWithCovariance to_vehicle(const lie::TransformWithCovariance& T_cam,
                                        const lie::Mat4& T_vc, const lie::Mat4& T_cv,
                                        const lie::Mat6& Ad_vc) {
  return {T_vc * T_cam.T * T_cv, Ad_vc * T_cam.cov * Ad_vc.transpose()};
}

bool uses_vision(LocalizationMethod m) {
  return m == LocalizationMethod::lazy;
}
bool uses_gnss_term(LocalizationMethod m) {
  return m == LocalizationMethod::lazy || m == LocalizationMethod::gnss_only;
}

// A vehicle pose as the global filter's planar [x, y, ψ] (ψ the heading of its x axis).
global::Vec3 planar(const lie::Mat4& T) {
  return {T(0, 3), T(1, 3), std::atan2(T(1, 0), T(0, 0))};
}

lie::Mat4 from_planar(const global::Vec3& x) {
  lie::Mat4 T = lie::Mat4::Identity();
  const double c = std::cos(x.z()), s = std::sin(x.z());
  T(0, 0) = c;
  T(0, 1) = -s;
  T(1, 0) = s;
  T(1, 1) = c;
  T(0, 3) = x.x();
  T(1, 3) = x.y();
  return T;
}

// The motion into a new frame as the filter's d (the new frame in the previous one) and Q, from
// T_new_prev with its covariance (vehicle frames, left perturbation). T_prev_new = T_new_prev⁻¹
// perturbed on the left, exp(ξ) T_prev_new, moves the new frame's position by ρ + φ × t and its
// heading by φ_z (ξ = [ρ; φ] in the previous frame): d's error is A [ρx ρy φz] with
// A = [1 0 -ty; 0 1 tx; 0 0 1].
bool planar_motion(const lie::TransformWithCovariance& T_new_prev, global::Vec3& d,
                   global::Mat3& Q) {
  const lie::TransformWithCovariance T = lie::inverse(T_new_prev);
  if (!T.T.allFinite() || !T.cov.allFinite()) return false;
  d = planar(T.T);
  global::Mat3 S;
  const int idx[3] = {0, 1, 5};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) S(i, j) = T.cov(idx[i], idx[j]);
  global::Mat3 A = global::Mat3::Identity();
  A(0, 2) = -d.y();
  A(1, 2) = d.x();
  Q = A * S * A.transpose();
  return true;
}

}  // namespace

RepeatSession::RepeatSession(const RepeatSessionConfig& config, map::MapStore& store,
                             std::uint32_t teach_run, const vision::StereoCamera& camera,
                             map::VertexLoader* loader)
    : config_(config),
      store_(store),
      run_(teach_run),
      teach_vertices_(store.vertex_count(teach_run)),
      cache_(loader ? map::VertexCache(*loader, config.cache_slots, config.max_landmarks,
                                       config.max_gnss_per_vertex, config.teach_window_vertices)
                    : map::VertexCache(store, config.cache_slots, config.max_landmarks,
                                       config.max_gnss_per_vertex)),
      localizer_([&] {
        localization::LocalizerConfig lc = config.localizer;
        lc.T_vehicle_camera = config.T_vehicle_camera;
        lc.camera = {camera.fx, camera.fy, camera.cx, camera.cy, camera.baseline_m};
        lc.max_matches = static_cast<int>(config.max_landmarks);
        return lc;
      }()),
      matcher_(config.matcher, camera, static_cast<int>(config.max_window_landmarks),
               config.vo.features.max_features),
      T_cv_(lie::se3_inverse(config.T_vehicle_camera)),
      T_vc_(config.T_vehicle_camera),
      Ad_vc_(lie::se3_adjoint(config.T_vehicle_camera)),
      utm_(store.utm_zone().zone, store.utm_zone().northp),
      gnss_ledger_(config.path_error, config.localizer.gnss.floor_correlation_m),
      map_points_(config.max_window_landmarks),
      map_desc_(config.max_window_landmarks),
      map_group_(config.max_window_landmarks),
      live_(config.vo.features.max_features),
      matches_(config.max_landmarks),
      teach_points_(gnss::GnssWindow::kCapacity * 4),
      vertex_t_(2 * config.teach_window_vertices + 1),
      vertex_s_(2 * config.teach_window_vertices + 1),
      teach_poses_(2 * config.teach_window_vertices + 1),
      live_poses_(kOdoHistory),
      teach_edge_cov_(2 * config.teach_window_vertices + 1, lie::Mat6::Zero()),
      live_filter_(config.global_filter) {
  if (teach_vertices_ == 0)
    throw std::runtime_error(store.path() + ": run " + std::to_string(teach_run) +
                             " has no vertices");
  if (2 * config.teach_window_vertices + 4 > config.cache_slots)
    throw std::runtime_error("repeat: cache_slots must exceed twice teach_window_vertices + 4");
  if (config.window_vertices > std::min(kMaxWindowVertices, config.teach_window_vertices))
    throw std::runtime_error("repeat: window_vertices must be at most " +
                             std::to_string(kMaxWindowVertices) + " and teach_window_vertices");
  if (config.max_window_landmarks == 0)
    throw std::runtime_error("repeat: max_window_landmarks must be at least 1");
  vision::VoConfig vo = config.vo;
  vo.T_vehicle_camera = config.T_vehicle_camera;
  vo_ = std::make_unique<vision::VisualOdometry>(vo, camera);
  if (const std::optional<map::RunSlip> slip = store.run_slip(teach_run))
    slip_restore_ = vo_->restore_slip(to_slip_statistics(*slip, vo.dead_reckoning),
                                      config.slip_carry_stretches);
  const std::uint32_t m = std::min(config.start_vertex, teach_vertices_ - 1);
  // Start on the taught path at vertex m, uncertain by a few decimetres and degrees: the first
  // localization pulls it in.
  lie::Mat6 cov0 = lie::Mat6::Zero();
  cov0.diagonal() << 0.25 * 0.25, 0.25 * 0.25, 0.1 * 0.1, 0.03 * 0.03, 0.03 * 0.03, 0.1 * 0.1;
  chain_.reset(m, lie::Mat4::Identity(), cov0);
  if (config.method == LocalizationMethod::global_filter) {
    build_teach_track();
    // The same start: on the taught path at vertex m (its recorded UTM pose), as uncertain.
    const global::Vec3 sd(cov0(0, 0), cov0(1, 1), cov0(5, 5));
    live_filter_.reset(teach_utm_[m], sd.asDiagonal());
  }
  cache_.prefetch(run_, m > config.teach_window_vertices ? m - config.teach_window_vertices : 0,
                  m + config.teach_window_vertices);
}

RepeatSession::~RepeatSession() = default;

bool RepeatSession::teach_edge(std::uint32_t k, lie::TransformWithCovariance& out) {
  if (k + 1 >= teach_vertices_) return false;
  const map::CachedVertex* v = cache_.find({run_, k + 1});
  if (!v) {
    const std::uint32_t w = config_.teach_window_vertices;
    if (!cache_.prefetch(run_, k > w ? k - w : 0, k + 1 + w)) return false;
    v = cache_.find({run_, k + 1});
  }
  if (!v || !v->T_k_km1) return false;
  out = to_vehicle(*v->T_k_km1, T_vc_, T_cv_, Ad_vc_);
  return true;
}

double RepeatSession::live_distance_at(double t) const {
  if (odo_count_ == 0) return s_now_;
  // Newest first; linear interpolation between the two samples around t.
  const OdoSample* newer = nullptr;
  for (int i = 0; i < odo_count_; ++i) {
    const OdoSample& o =
        odo_[static_cast<std::size_t>((odo_head_ - i + kOdoHistory) % kOdoHistory)];
    if (o.t <= t) {
      if (!newer || newer->t <= o.t) return o.s;
      const double a = (t - o.t) / (newer->t - o.t);
      return o.s + a * (newer->s - o.s);
    }
    newer = &o;
  }
  return newer ? newer->s : s_now_;
}

void RepeatSession::add_gnss(const msg::GnssFix& fix, double t_s) {
  if (fix.fix == msg::FixType::none || !std::isfinite(fix.lat_deg) || !std::isfinite(fix.lon_deg))
    return;
  gnss::GnssPoint p;
  if (!utm_.forward(fix.lat_deg, fix.lon_deg, p.x, p.y)) return;
  p.t = t_s;
  p.sigma = fix.sigma_h_m;
  p.fix = fix.fix;
  p.s = live_distance_at(t_s);
  live_window_.push_live(p, config_.path_error.width_m);
  if (config_.method == LocalizationMethod::global_filter &&
      gnss::fix_quality_rank(fix.fix) >= gnss::fix_quality_rank(config_.path_error.min_fix) &&
      std::isfinite(fix.sigma_h_m) && fix.sigma_h_m > 0.0) {
    if (n_pending_ == kPendingFixes) {  // full (frames stopped coming): the oldest goes
      std::move(pending_.begin() + 1, pending_.end(), pending_.begin());
      --n_pending_;
      pending_dropped_.fetch_add(1, std::memory_order_relaxed);
    }
    pending_[static_cast<std::size_t>(n_pending_++)] = {t_s, {p.x, p.y}, fix.sigma_h_m};
  }
}

void RepeatSession::build_teach_track() {
  // Every teach vertex's time, fixes and edge, read once (before the repeat drives).
  std::vector<global::TrackVertex> vertices(teach_vertices_);
  std::vector<global::TrackFix> fixes;
  map::Vertex v;
  const int min_rank = gnss::fix_quality_rank(config_.path_error.min_fix);
  for (std::uint32_t k = 0; k < teach_vertices_; ++k) {
    if (!store_.load_vertex({run_, k}, v))
      throw std::runtime_error("global_filter: " + store_.last_error());
    global::TrackVertex& tv = vertices[k];
    tv.t_s = v.t_s;
    if (k > 0) {
      if (const auto e = store_.temporal_edge({run_, k}))
        tv.has_edge = planar_motion(to_vehicle(*e, T_vc_, T_cv_, Ad_vc_), tv.d, tv.Q);
    }
    for (const map::GnssPoint& g : v.gnss)
      if (gnss::fix_quality_rank(g.fix) >= min_rank && g.sigma_m > 0.0)
        fixes.push_back({g.t_s, {g.x_m, g.y_m}, g.sigma_m});
  }
  std::stable_sort(
      fixes.begin(), fixes.end(),
      [](const global::TrackFix& a, const global::TrackFix& b) { return a.t_s < b.t_s; });
  teach_utm_.assign(teach_vertices_, global::Vec3::Zero());
  std::vector<global::Mat3> covs(teach_vertices_);
  const lie::Vec3 lever = config_.path_error.T_vehicle_antenna.topRightCorner<3, 1>();
  if (!global::teach_utm_track(vertices, fixes, lever.head<2>(), config_.global_filter, teach_utm_,
                               covs, &teach_track_report_))
    throw std::runtime_error(
        "localization.method global_filter: teach run " + std::to_string(run_) + " has " +
        std::to_string(fixes.size()) +
        " usable GNSS fixes, too few to give its vertices UTM poses (the heading needs " +
        std::to_string(config_.global_filter.init_distance_m) + " m of GNSS course)");
}

bool RepeatSession::vehicle_at(double t, global::Vec3& T_q_vehicle) const {
  if (odo_count_ == 0 || !q_pose_valid_) return false;
  const lie::Mat4 T_q_world = lie::se3_inverse(T_world_q_);
  const double max_gap = config_.path_error.max_time_gap_s;
  const OdoSample& head = odo_[static_cast<std::size_t>(odo_head_)];
  if (t >= head.t) {
    if (t - head.t > max_gap) return false;
    T_q_vehicle = planar(T_q_world * head.T_world_vehicle);
    return true;
  }
  // Newest first: the two samples around t, linear in x, y and ψ between them.
  const OdoSample* newer = &head;
  for (int i = 1; i < odo_count_; ++i) {
    const OdoSample& o =
        odo_[static_cast<std::size_t>((odo_head_ - i + kOdoHistory) % kOdoHistory)];
    if (o.t <= t) {
      if (newer->t - o.t > max_gap) return false;
      const global::Vec3 a = planar(T_q_world * o.T_world_vehicle);
      const global::Vec3 b = planar(T_q_world * newer->T_world_vehicle);
      const double w = newer->t > o.t ? (t - o.t) / (newer->t - o.t) : 0.0;
      T_q_vehicle = a + w * (b - a);
      T_q_vehicle.z() = a.z() + w * global::wrap_angle(b.z() - a.z());
      return true;
    }
    newer = &o;
  }
  return false;  // older than the odometry history
}

int RepeatSession::apply_pending_fixes(double t_now, KeyframeReport& rep) {
  // Each fix measures keyframe q's pose through the antenna where the frames' VO poses put it
  // at the fix's time (relative to q): the filter's state stays q's until the next keyframe.
  const lie::Vec3 lever3 = config_.path_error.T_vehicle_antenna.topRightCorner<3, 1>();
  const global::Vec2 lever(lever3.x(), lever3.y());
  int kept = 0, used = 0;
  for (int i = 0; i < n_pending_; ++i) {
    const PendingFix f = pending_[static_cast<std::size_t>(i)];
    if (f.t > t_now) {
      pending_[static_cast<std::size_t>(kept++)] = f;  // not yet: the odometry has not got there
      continue;
    }
    global::Vec3 T_q_v = global::Vec3::Zero();
    if (!vehicle_at(f.t, T_q_v)) {
      ++rep.filter_fixes_skipped;
      filter_skipped_.fetch_add(1, std::memory_order_relaxed);
      continue;
    }
    const global::UpdateResult u =
        live_filter_.update(f.z, f.sigma, global::antenna_in_reference(T_q_v, lever));
    if (u.status == global::UpdateStatus::used) {
      ++used;
      ++rep.filter_fixes_used;
      filter_used_.fetch_add(1, std::memory_order_relaxed);
      rep.filter_max_nis = std::max(rep.filter_max_nis, u.nis);
    } else if (u.status == global::UpdateStatus::gated) {
      ++rep.filter_fixes_gated;
      filter_gated_.fetch_add(1, std::memory_order_relaxed);
    }
  }
  n_pending_ = kept;
  return used;
}

void RepeatSession::publish_global(bool corrected, KeyframeReport& rep) {
  // The teach vertex nearest the live UTM pose, searched along the path from the current one.
  const global::Vec3& x = live_filter_.x();
  auto dist2 = [&](std::uint32_t k) {
    return (teach_utm_[k].head<2>() - x.head<2>()).squaredNorm();
  };
  std::uint32_t m = chain_.vertex();
  for (int step = 0; step < 64 && m + 1 < teach_vertices_ && dist2(m + 1) < dist2(m); ++step) ++m;
  if (m == chain_.vertex())
    for (int step = 0; step < 64 && m > 0 && dist2(m - 1) < dist2(m); ++step) --m;

  // T_qm = T_{utm,q}⁻¹ T_{utm,m}; its left perturbation is minus the live pose's error in q's
  // frame: Σ = B P Bᵀ, B = blockdiag(R(ψ_q)ᵀ, 1).
  const lie::Mat4 T_qm = from_planar(global::between(x, teach_utm_[m]));
  global::Mat3 B = global::Mat3::Identity();
  const double c = std::cos(x.z()), s = std::sin(x.z());
  B.topLeftCorner<2, 2>() << c, s, -s, c;
  const global::Mat3 P = B * live_filter_.P() * B.transpose();
  lie::Mat6 cov = lie::Mat6::Zero();
  const int idx[3] = {0, 1, 5};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) cov(idx[i], idx[j]) = P(i, j);
  cov(2, 2) = kGlobalFilterZSigma * kGlobalFilterZSigma;
  cov(3, 3) = cov(4, 4) = kGlobalFilterTiltSigma * kGlobalFilterTiltSigma;
  chain_.reset(m, T_qm, cov);

  rep.localization = {};
  rep.localization.T_qm = T_qm;
  rep.localization.cov = cov;
  rep.localization.source =
      corrected ? msg::LocalizationSource::gnss : msg::LocalizationSource::dead_reckoning;
  rep.localization.gnss_used = corrected;
  rep.localization.non_finite = !T_qm.allFinite() || !cov.allFinite();
  rep.localization.safe =
      !rep.localization.non_finite &&
      localization::position_sigma(cov) <= config_.localizer.max_position_sigma_m;
  last_source_ = rep.localization.source;
  last_safe_ = rep.localization.safe;
}

void RepeatSession::localize_global(const vision::VoResult& r, double t_q, KeyframeReport& rep) {
  const vision::Keyframe& kf = *r.keyframe;
  rep.match = {};
  rep.map_landmarks = rep.window_vertices = 0;
  rep.gnss = {};
  rep.gnss_share = {};
  rep.filter_fixes_used = rep.filter_fixes_gated = rep.filter_fixes_skipped = 0;
  rep.filter_max_nis = 0.0;
  if (kf.has_edge) {
    global::Vec3 d;
    global::Mat3 Q;
    if (planar_motion(to_vehicle(kf.T_k_km1, T_vc_, T_cv_, Ad_vc_), d, Q))
      live_filter_.predict(d, Q);
    else  // a non-finite edge: the motion is unknown, only bounded (as the chain does)
      live_filter_.predict(global::Vec3::Zero(), global::unknown_motion());
  }
  // The filter's state is now keyframe q's pose; q's pose in VO's world frame relates the fixes'
  // antenna positions to it (none when VO had no pose for this frame: fixes wait or are skipped).
  q_pose_valid_ = odo_count_ > 0 && odo_[static_cast<std::size_t>(odo_head_)].t == t_q;
  if (q_pose_valid_) T_world_q_ = odo_[static_cast<std::size_t>(odo_head_)].T_world_vehicle;
  publish_global(apply_pending_fixes(t_q, rep) > 0, rep);
}

void RepeatSession::build_teach_window(std::uint32_t m, double* t_m) {
  const std::uint32_t w = config_.teach_window_vertices;
  const std::uint32_t first = m > w ? m - w : 0;
  const std::uint32_t last = std::min(teach_vertices_ - 1, m + w);
  cache_.prefetch(run_, first, last);
  // Distance along the teach path of each vertex (cumulative edge lengths), s = 0 at `first`;
  // and each vertex's vehicle pose relative to m, T_{m,k} = T_{m,k-1} T_{k,k-1}⁻¹ (vehicle
  // frames), for the odometry window model: valid from the first vertex whose chain to m is
  // unbroken (pose_from) on.
  int nv = 0, np = 0, pose_from = 0, m_index = -1;
  double s = 0.0, s_m = 0.0;
  lie::Mat4 T_first_k = lie::Mat4::Identity();  // T_{first',k}, first' = pose_from's vertex
  bool linked = false;  // vertex k-1 is in the window: k's edge continues it
  for (std::uint32_t k = first; k <= last; ++k) {
    const map::CachedVertex* v = cache_.find({run_, k});
    if (!v) {
      // Not in the cache (its read missed the deadline): past m the window ends here; before m
      // nothing earlier relates to m any more, so the window starts again after it.
      if (m_index >= 0 || k == m) break;
      nv = np = pose_from = 0;
      s = 0.0;
      T_first_k.setIdentity();
      linked = false;
      continue;
    }
    if (linked && v->T_k_km1) s += v->T_k_km1->T.topRightCorner<3, 1>().norm();
    teach_edge_cov_[static_cast<std::size_t>(nv)].setZero();
    if (linked) {
      if (v->T_k_km1) {
        const lie::TransformWithCovariance e = to_vehicle(*v->T_k_km1, T_vc_, T_cv_, Ad_vc_);
        T_first_k = T_first_k * lie::se3_inverse(e.T);
        if (e.cov.allFinite()) teach_edge_cov_[static_cast<std::size_t>(nv)] = e.cov;
      } else if (m_index < 0) {
        pose_from = nv;  // chain broken before m: start again here
        T_first_k.setIdentity();
      } else {
        break;  // broken after m: the vertices beyond have no pose relative to m
      }
    }
    if (k == m) {
      s_m = s;
      *t_m = v->vertex.t_s;
      m_index = nv;
    }
    linked = true;
    vertex_t_[static_cast<std::size_t>(nv)] = v->vertex.t_s;
    vertex_s_[static_cast<std::size_t>(nv)] = s;
    teach_poses_[static_cast<std::size_t>(nv)] = {v->vertex.t_s, T_first_k};
    ++nv;
    for (const map::GnssPoint& g : v->vertex.gnss) {
      if (np >= static_cast<int>(teach_points_.size())) break;
      teach_points_[static_cast<std::size_t>(np++)] =
          gnss::GnssPoint{g.t_s, g.x_m, g.y_m, g.sigma_m, g.fix, 0.0};
    }
  }
  if (m_index < 0) {  // m itself is not in the cache: no teach window, so no GNSS term
    teach_window_.clear();
    n_teach_poses_ = 0;
    return;
  }
  std::span<gnss::GnssPoint> pts(teach_points_.data(), static_cast<std::size_t>(np));
  gnss::assign_path_distance(pts, {vertex_t_.data(), static_cast<std::size_t>(nv)},
                             {vertex_s_.data(), static_cast<std::size_t>(nv)}, s_m);
  teach_window_.clear();
  teach_window_.recall_teach(pts, 0.5 * config_.path_error.width_m);
  // Poses relative to m: T_{m,k} = T_{first',m}⁻¹ T_{first',k}, moved to the front of the buffer.
  n_teach_poses_ = 0;
  if (m_index >= pose_from) {
    const lie::Mat4 T_m_first =
        lie::se3_inverse(teach_poses_[static_cast<std::size_t>(m_index)].T_key_vehicle);
    for (int i = pose_from; i < nv; ++i) {
      gnss::PoseSample& p = teach_poses_[static_cast<std::size_t>(n_teach_poses_)];
      p = teach_poses_[static_cast<std::size_t>(i)];
      p.T_key_vehicle = T_m_first * p.T_key_vehicle;
      teach_edge_cov_[static_cast<std::size_t>(n_teach_poses_++)] =
          teach_edge_cov_[static_cast<std::size_t>(i)];
    }
    // Their covariances, a random walk out from m along the edges (left perturbation in m's
    // frame): Σ_k = Σ_{k∓1} + Ad(T_{m,j}) Σ(T_{j,j−1}) Ad(T_{m,j})ᵀ, j the later of the two.
    const int km = m_index - pose_from;
    teach_poses_[static_cast<std::size_t>(km)].cov.setZero();
    for (int k = km + 1; k < n_teach_poses_; ++k) {
      gnss::PoseSample& p = teach_poses_[static_cast<std::size_t>(k)];
      const lie::Mat6 A = lie::se3_adjoint(p.T_key_vehicle);
      p.cov = teach_poses_[static_cast<std::size_t>(k - 1)].cov +
              A * teach_edge_cov_[static_cast<std::size_t>(k)] * A.transpose();
    }
    for (int k = km - 1; k >= 0; --k) {
      const gnss::PoseSample& later = teach_poses_[static_cast<std::size_t>(k + 1)];
      const lie::Mat6 A = lie::se3_adjoint(later.T_key_vehicle);
      teach_poses_[static_cast<std::size_t>(k)].cov =
          later.cov + A * teach_edge_cov_[static_cast<std::size_t>(k + 1)] * A.transpose();
    }
  }
}

gnss::PathError RepeatSession::odometry_path_error(double t_m, double t_q) {
  const gnss::PathErrorConfig& cfg = config_.path_error;
  // A fix between two frames further apart than the fixes may be has no trustworthy pose; teach
  // vertices are 0.3-2 m apart (seconds at a slow teach), and the twist between two of them is
  // the arc driven, so a fix between them is interpolated unless the teach stopped there.
  const double max_gap = cfg.max_time_gap_s;
  const double max_vertex_gap = 10.0;
  const double max_extrapolation = 0.2;  // s beyond the first / last pose sample
  const std::size_t nt = static_cast<std::size_t>(teach_window_.size());
  gnss::predict_antenna_track(teach_window_, {teach_poses_.data(), std::size_t(n_teach_poses_)},
                              cfg.T_vehicle_antenna, max_vertex_gap, max_extrapolation,
                              teach_antenna_, teach_antenna_err_);
  const gnss::WindowFit teach = gnss::fit_window_odometry(
      teach_window_, {teach_antenna_.data(), nt}, t_m, cfg, {teach_antenna_err_.data(), nt});
  if (teach.status != gnss::PathErrorStatus::ok) return gnss::combine_window_fits(teach, {});
  // Live: the frames' VO poses, oldest first, relative to keyframe q (the newest sample):
  // T_{q,v(t)} = T_{world,q}⁻¹ T_{world,v(t)}.
  // Their covariances relative to q: Ad(T_q,world) (W_q − W_i) Ad(T_q,world)ᵀ.
  const int n = odo_count_;
  const OdoSample& q = odo_[static_cast<std::size_t>(odo_head_)];
  const lie::Mat4 T_q_world = lie::se3_inverse(q.T_world_vehicle);
  const lie::Mat6 Ad_q_world = lie::se3_adjoint(T_q_world);
  for (int i = 0; i < n; ++i) {
    const OdoSample& o =
        odo_[static_cast<std::size_t>((odo_head_ - (n - 1 - i) + kOdoHistory) % kOdoHistory)];
    live_poses_[static_cast<std::size_t>(i)] = {
        o.t, T_q_world * o.T_world_vehicle, Ad_q_world * (q.W - o.W) * Ad_q_world.transpose()};
  }
  const std::size_t nl = static_cast<std::size_t>(live_window_.size());
  gnss::predict_antenna_track(live_window_, {live_poses_.data(), std::size_t(n)},
                              cfg.T_vehicle_antenna, max_gap, max_extrapolation, live_antenna_,
                              live_antenna_err_);
  const std::span<const Eigen::Vector2d> live_track(live_antenna_.data(), nl);
  const std::span<const gnss::AntennaOdometryError> live_err(live_antenna_err_.data(), nl);
  const gnss::WindowFit live =
      gnss::fit_window_odometry(live_window_, live_track, t_q, cfg, live_err);
  if (live.status == gnss::PathErrorStatus::too_little_motion) {
    // Standing (or creeping): the antenna's position still counts; the heading is the prior's,
    // θ_q = θ_m − yaw(T_qm).
    const lie::Mat4& T = chain_.T_qm();
    const double theta_q = teach.theta - std::atan2(T(1, 0), T(0, 0));
    const gnss::WindowFit pos =
        gnss::fit_window_position(live_window_, live_track, t_q, theta_q, cfg, live_err);
    if (pos.status == gnss::PathErrorStatus::ok) return gnss::combine_position_only(teach, pos);
  }
  return gnss::combine_window_fits(teach, live);
}

void RepeatSession::localize_keyframe(const vision::VoResult& r, double t_q, KeyframeReport& rep) {
  const msg::MonoNs t0 = msg::mono_now_ns();
  if (config_.method == LocalizationMethod::global_filter) {
    localize_global(r, t_q, rep);
    keyframe_latency_.record_ns(msg::mono_now_ns() - t0);
    return;
  }
  const vision::Keyframe& kf = *r.keyframe;
  if (kf.has_edge) chain_.propagate(to_vehicle(kf.T_k_km1, T_vc_, T_cv_, Ad_vc_));
  chain_.advance_to_nearest(
      [this](std::uint32_t k, lie::TransformWithCovariance& e) { return teach_edge(k, e); });
  const std::uint32_t m = chain_.vertex();
  // The baselines leave out vision (gnss_only, vo_only) or the GNSS term (vo_only).
  rep.map_landmarks = rep.window_vertices = 0;
  if (uses_vision(config_.method))
    match_vision(kf, m, rep);
  else
    rep.match = {};
  if (uses_gnss_term(config_.method)) {
    gnss_path_error(m, t_q, rep);
  } else {
    rep.gnss = {};
    rep.gnss_share = {};
  }

  localization::LocalizationInput in;
  in.T_qm_prior = chain_.T_qm();
  in.cov_prior = chain_.cov();
  in.matches = {matches_.data(), static_cast<std::size_t>(rep.match.inliers)};
  in.frame_cov = {group_cov_.data(), static_cast<std::size_t>(rep.window_vertices)};
  in.gnss = &rep.gnss;
  if (rep.gnss.valid())
    rep.gnss_share =
        gnss_ledger_.share(rep.gnss, teach_window_, live_window_, s_now_, in.cov_prior);
  in.gnss_share = rep.gnss_share;
  in.gnss_held = gnss_information_held_;
  rep.localization = localizer_.localize(in);
  chain_.correct(rep.localization.T_qm, rep.localization.cov);
  if (rep.localization.gnss_used)
    gnss_ledger_.commit(rep.gnss, teach_window_, live_window_, s_now_, chain_.cov());
  // Held from here on while the windows stay valid and bring nothing new; a rejected term, an
  // invalid window (no fixes) or a non-finite chain ends it.
  if (rep.gnss.valid() && rep.gnss_share.any())
    gnss_information_held_ = rep.localization.gnss_used;
  else if (!rep.gnss.valid() || rep.localization.non_finite)
    gnss_information_held_ = false;
  last_source_ = rep.localization.source;
  last_safe_ = rep.localization.safe;
  keyframe_latency_.record_ns(msg::mono_now_ns() - t0);
}

void RepeatSession::match_vision(const vision::Keyframe& kf, std::uint32_t m, KeyframeReport& rep) {
  // Vision: the window's landmarks (in m's camera frame) against the live keyframe's.
  // q ahead of m: x of q's position in m's vehicle frame (the translation of T_mq = T_qm⁻¹).
  const bool q_ahead = lie::se3_inverse(chain_.T_qm())(0, 3) >= 0.0;
  const LandmarkWindowResult win =
      gather_landmark_window(cache_, run_, teach_vertices_, m, config_.window_vertices, q_ahead,
                             map_points_, map_desc_, map_group_, group_cov_);
  const int n_map = win.landmarks;
  rep.map_landmarks = win.landmarks;
  rep.window_vertices = win.vertices;
  live_.size = std::min(kf.size, live_.capacity());
  for (int i = 0; i < live_.size; ++i) {
    const auto u = static_cast<std::size_t>(i);
    live_.meas[u] = kf.meas[u];
    live_.p_c[u] = kf.p_k[u];
    live_.cov_c[u] = kf.cov_k[u];
    live_.desc[u] = kf.desc[u];
    live_.left_index[u] = i;
  }
  const lie::Mat4 T_cc_prior = T_cv_ * chain_.T_qm() * T_vc_;
  rep.match =
      matcher_.match({map_points_.data(), static_cast<std::size_t>(n_map)},
                     {map_desc_.data(), static_cast<std::size_t>(n_map)}, live_, &T_cc_prior,
                     matches_, {map_group_.data(), static_cast<std::size_t>(n_map)});

  // Which vertex of the window each match came from (its transform's covariance: group_cov_).
  for (int i = 0; i < rep.match.inliers; ++i) {
    localization::VisionMatch& vm = matches_[static_cast<std::size_t>(i)];
    vm.frame = map_group_[static_cast<std::size_t>(vm.map_index)];
  }
}

void RepeatSession::gnss_path_error(std::uint32_t m, double t_q, KeyframeReport& rep) {
  // GNSS: teach window around m, live window of the last width metres.
  double t_m = 0.0;
  build_teach_window(m, &t_m);
  live_window_.trim_live(s_now_, config_.path_error.width_m);
  rep.teach_fixes = teach_window_.size();
  rep.live_fixes = live_window_.size();
  if (config_.path_error.window_model == gnss::WindowModel::odometry) {
    rep.gnss = odometry_path_error(t_m, t_q);
  } else {
    rep.gnss = gnss::compute_path_error(
        teach_window_, t_m, gnss::DriveDirection::forward, live_window_, t_q,
        speed_sign_ < 0 ? gnss::DriveDirection::reverse : gnss::DriveDirection::forward,
        config_.path_error);
  }
}

msg::LocalizationEstimate RepeatSession::process(const vision::StereoInput& in, bool* is_keyframe,
                                                 KeyframeReport* report) {
  KeyframeReport local;
  KeyframeReport& rep = report ? *report : local;
  cache_.begin_frame();  // this frame's map reads: its read deadline, its misses
  const vision::VoResult r = vo_->process(in);
  rep.vo = r;
  last_vo_status_ = r.status;

  // Repeat odometry: distance travelled (for the live GNSS window) and the driving direction.
  const lie::Mat4 T_v_frame_kf = T_vc_ * r.T_ck.T * T_cv_;  // this frame from the keyframe, vehicle
  const lie::Vec3 d = lie::se3_inverse(T_v_frame_kf).topRightCorner<3, 1>();  // frame in kf frame
  const double s_frame = s_keyframe_ + d.norm();
  if (std::abs(d.x()) > 0.02) speed_sign_ = d.x() < 0 ? -1.0 : 1.0;
  s_now_ = std::max(s_now_, s_frame);
  if (r.new_keyframe && r.keyframe) {
    const lie::Vec3 e =
        lie::se3_inverse(T_vc_ * r.keyframe->T_k_km1.T * T_cv_).topRightCorner<3, 1>();
    // A non-finite edge (refused by the chain below) must not poison the distance for good.
    if (r.keyframe->has_edge && std::isfinite(e.norm())) s_keyframe_ += e.norm();
    s_now_ = std::max(s_now_, s_keyframe_);
  }
  if (r.T_c_world.allFinite()) {  // the GNSS windows' odometry: only poses that exist
    const lie::Mat4 T_world_v = lie::se3_inverse(T_vc_ * r.T_c_world * T_cv_);
    // W of this frame: its reference keyframe's plus the frame-to-keyframe step's (VO's, or
    // the dead-reckoned one while lost), T_world,k = T_world,v T_v,k; a new keyframe is the
    // reference of the frames after it.
    lie::Mat6 W = W_reference_;
    const lie::TransformWithCovariance T_vk = to_vehicle(r.T_ck, T_vc_, T_cv_, Ad_vc_);
    if (T_vk.T.allFinite() && T_vk.cov.allFinite()) {
      const lie::TransformWithCovariance T_kv = lie::inverse(T_vk);
      const lie::Mat6 A = lie::se3_adjoint(T_world_v * T_vk.T);
      W += A * T_kv.cov * A.transpose();
    }
    if (r.new_keyframe) W_reference_ = W;
    odo_head_ = (odo_head_ + 1) % kOdoHistory;
    odo_[static_cast<std::size_t>(odo_head_)] = {in.t_s, s_now_, T_world_v, W};
    odo_count_ = std::min(odo_count_ + 1, kOdoHistory);
  }

  const bool kf = r.new_keyframe && r.keyframe != nullptr;
  if (is_keyframe) *is_keyframe = kf;
  msg::LocalizationEstimate est;
  est.t_mono = in.t_mono;
  est.run_id = run_;
  if (kf) {
    localize_keyframe(r, in.t_s, rep);
    last_t_q_ = in.t_s;
    est.T_qm = chain_.T_qm();
    est.cov_T_qm = chain_.cov();
  } else {
    // global_filter: the fixes that arrived since, as robot_localization takes each fix.
    if (config_.method == LocalizationMethod::global_filter && n_pending_ > 0 &&
        apply_pending_fixes(in.t_s, rep) > 0)
      publish_global(true, rep);
    // This frame = the keyframe's estimate carried by VO's frame-to-keyframe motion.
    const lie::TransformWithCovariance T_fq = to_vehicle(r.T_ck, T_vc_, T_cv_, Ad_vc_);
    const auto T_fm = lie::compose(T_fq, {chain_.T_qm(), chain_.cov()});
    est.T_qm = T_fm.T;
    est.cov_T_qm = T_fm.cov;
  }
  // Not localized and standing (see RepeatSessionConfig::standing_keyframe_s): the next frame
  // becomes a keyframe, so the chain is corrected again with what vision and GNSS say now.
  if (!kf && config_.standing_keyframe_s > 0.0 &&
      (!msg::is_correction(last_source_) || !last_safe_) &&
      in.t_s - last_t_q_ + 1e-9 >= config_.standing_keyframe_s &&
      s_now_ - s_keyframe_ < config_.vo.keyframes.min_translation_m)
    vo_->request_keyframe();
  est.vertex_index = chain_.vertex();
  est.source = last_source_;  // what the latest keyframe's correction used
  // position_sigma is +inf for a non-finite covariance; T_qm is checked too, so a NaN anywhere
  // is published as unsafe (and counted), never as a certain estimate.
  const bool finite = msg::is_finite(est);
  if (!finite) ++non_finite_estimates_;
  est.safe = finite &&
             localization::position_sigma(est.cov_T_qm) <= config_.localizer.max_position_sigma_m &&
             r.status != vision::VoStatus::kBadInput;
  return est;
}

}  // namespace relazy::app
