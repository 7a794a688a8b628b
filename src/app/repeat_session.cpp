#include "src/app/repeat_session.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>

namespace relazy::app {
namespace {

lie::TransformWithCovariance to_vehicle(const lie::TransformWithCovariance& T_cam,
                                        const lie::Mat4& T_vc, const lie::Mat4& T_cv,
                                        const lie::Mat6& Ad_vc) {
  return {T_vc * T_cam.T * T_cv, Ad_vc * T_cam.cov * Ad_vc.transpose()};
}

vision::Descriptor to_vision(const std::array<std::uint8_t, 32>& d) {
  vision::Descriptor out;
  std::memcpy(out.data(), d.data(), sizeof out);
  return out;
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
      matcher_(config.matcher, camera, static_cast<int>(config.max_landmarks),
               config.vo.features.max_features),
      T_cv_(lie::se3_inverse(config.T_vehicle_camera)),
      T_vc_(config.T_vehicle_camera),
      Ad_vc_(lie::se3_adjoint(config.T_vehicle_camera)),
      utm_(store.utm_zone().zone, store.utm_zone().northp),
      gnss_ledger_(config.path_error, config.localizer.gnss.floor_correlation_m),
      map_points_(config.max_landmarks),
      map_desc_(config.max_landmarks),
      live_(config.vo.features.max_features),
      matches_(config.max_landmarks),
      teach_points_(gnss::GnssWindow::kCapacity * 4),
      vertex_t_(2 * config.teach_window_vertices + 1),
      vertex_s_(2 * config.teach_window_vertices + 1),
      teach_poses_(2 * config.teach_window_vertices + 1),
      live_poses_(kOdoHistory) {
  if (teach_vertices_ == 0)
    throw std::runtime_error(store.path() + ": run " + std::to_string(teach_run) +
                             " has no vertices");
  if (2 * config.teach_window_vertices + 4 > config.cache_slots)
    throw std::runtime_error("repeat: cache_slots must exceed twice teach_window_vertices + 4");
  vision::VoConfig vo = config.vo;
  vo.T_vehicle_camera = config.T_vehicle_camera;
  vo_ = std::make_unique<vision::VisualOdometry>(vo, camera);
  const std::uint32_t m = std::min(config.start_vertex, teach_vertices_ - 1);
  // Start on the taught path at vertex m, uncertain by a few decimetres and degrees: the first
  // localization pulls it in.
  lie::Mat6 cov0 = lie::Mat6::Zero();
  cov0.diagonal() << 0.25 * 0.25, 0.25 * 0.25, 0.1 * 0.1, 0.03 * 0.03, 0.03 * 0.03, 0.1 * 0.1;
  chain_.reset(m, lie::Mat4::Identity(), cov0);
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
  for (std::uint32_t k = first; k <= last; ++k) {
    const map::CachedVertex* v = cache_.find({run_, k});
    if (!v) break;
    if (k > first && v->T_k_km1) s += v->T_k_km1->T.topRightCorner<3, 1>().norm();
    if (k > first) {
      if (v->T_k_km1) {
        T_first_k = T_first_k * lie::se3_inverse(T_vc_ * v->T_k_km1->T * T_cv_);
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
      gnss::PoseSample& p = teach_poses_[static_cast<std::size_t>(n_teach_poses_++)];
      p = teach_poses_[static_cast<std::size_t>(i)];
      p.T_key_vehicle = T_m_first * p.T_key_vehicle;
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
  gnss::predict_antenna_track(teach_window_, {teach_poses_.data(), std::size_t(n_teach_poses_)},
                              cfg.T_vehicle_antenna, max_vertex_gap, max_extrapolation,
                              teach_antenna_);
  const gnss::WindowFit teach = gnss::fit_window_odometry(
      teach_window_, {teach_antenna_.data(), std::size_t(teach_window_.size())}, t_m, cfg);
  if (teach.status != gnss::PathErrorStatus::ok) return gnss::combine_window_fits(teach, {});
  // Live: the frames' VO poses, oldest first, relative to keyframe q (the newest sample):
  // T_{q,v(t)} = T_{world,q}⁻¹ T_{world,v(t)}.
  const int n = odo_count_;
  const lie::Mat4 T_q_world =
      lie::se3_inverse(odo_[static_cast<std::size_t>(odo_head_)].T_world_vehicle);
  for (int i = 0; i < n; ++i) {
    const OdoSample& o =
        odo_[static_cast<std::size_t>((odo_head_ - (n - 1 - i) + kOdoHistory) % kOdoHistory)];
    live_poses_[static_cast<std::size_t>(i)] = {o.t, T_q_world * o.T_world_vehicle};
  }
  gnss::predict_antenna_track(live_window_, {live_poses_.data(), std::size_t(n)},
                              cfg.T_vehicle_antenna, max_gap, max_extrapolation, live_antenna_);
  const std::span<const Eigen::Vector2d> live_track(live_antenna_.data(),
                                                    std::size_t(live_window_.size()));
  const gnss::WindowFit live = gnss::fit_window_odometry(live_window_, live_track, t_q, cfg);
  if (live.status == gnss::PathErrorStatus::too_little_motion) {
    // Standing (or creeping): the antenna's position still counts; the heading is the prior's,
    // θ_q = θ_m − yaw(T_qm).
    const lie::Mat4& T = chain_.T_qm();
    const double theta_q = teach.theta - std::atan2(T(1, 0), T(0, 0));
    const gnss::WindowFit pos =
        gnss::fit_window_position(live_window_, live_track, t_q, theta_q, cfg);
    if (pos.status == gnss::PathErrorStatus::ok) return gnss::combine_position_only(teach, pos);
  }
  return gnss::combine_window_fits(teach, live);
}

void RepeatSession::localize_keyframe(const vision::VoResult& r, double t_q, KeyframeReport& rep) {
  const msg::MonoNs t0 = msg::mono_now_ns();
  const vision::Keyframe& kf = *r.keyframe;
  if (kf.has_edge) chain_.propagate(to_vehicle(kf.T_k_km1, T_vc_, T_cv_, Ad_vc_));
  chain_.advance_to_nearest(
      [this](std::uint32_t k, lie::TransformWithCovariance& e) { return teach_edge(k, e); });
  const std::uint32_t m = chain_.vertex();

  // Vision: vertex m's landmarks against the live keyframe's.
  int n_map = 0;
  if (const map::CachedVertex* v = cache_.find({run_, m})) {
    for (const map::Landmark& l : v->vertex.landmarks) {
      if (n_map >= static_cast<int>(map_points_.size())) break;
      map_points_[static_cast<std::size_t>(n_map)] = l.p_in_vertex;
      map_desc_[static_cast<std::size_t>(n_map)] = to_vision(l.descriptor);
      ++n_map;
    }
  }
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
  rep.match = matcher_.match({map_points_.data(), static_cast<std::size_t>(n_map)},
                             {map_desc_.data(), static_cast<std::size_t>(n_map)}, live_,
                             &T_cc_prior, matches_);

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

  localization::LocalizationInput in;
  in.T_qm_prior = chain_.T_qm();
  in.cov_prior = chain_.cov();
  in.matches = {matches_.data(), static_cast<std::size_t>(rep.match.inliers)};
  in.gnss = &rep.gnss;
  if (rep.gnss.valid())
    rep.gnss_share =
        gnss_ledger_.share(rep.gnss, teach_window_, live_window_, s_now_, in.cov_prior);
  in.gnss_share = rep.gnss_share;
  rep.localization = localizer_.localize(in);
  chain_.correct(rep.localization.T_qm, rep.localization.cov);
  if (rep.localization.gnss_used)
    gnss_ledger_.commit(rep.gnss, teach_window_, live_window_, s_now_, chain_.cov());
  last_source_ = rep.localization.source;
  last_safe_ = rep.localization.safe;
  keyframe_latency_.record_ns(msg::mono_now_ns() - t0);
}

msg::LocalizationEstimate RepeatSession::process(const vision::StereoInput& in, bool* is_keyframe,
                                                 KeyframeReport* report) {
  KeyframeReport local;
  KeyframeReport& rep = report ? *report : local;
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
    odo_head_ = (odo_head_ + 1) % kOdoHistory;
    odo_[static_cast<std::size_t>(odo_head_)] = {in.t_s, s_now_,
                                                 lie::se3_inverse(T_vc_ * r.T_c_world * T_cv_)};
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
    // This frame = the keyframe's estimate carried by VO's frame-to-keyframe motion.
    const lie::TransformWithCovariance T_fq = to_vehicle(r.T_ck, T_vc_, T_cv_, Ad_vc_);
    const auto T_fm = lie::compose(T_fq, {chain_.T_qm(), chain_.cov()});
    est.T_qm = T_fm.T;
    est.cov_T_qm = T_fm.cov;
  }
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
