#include "src/app/teach_session.hpp"

#include <chrono>
#include <cmath>
#include <cstring>
#include <stdexcept>

namespace relazy::app {

TeachSession::TeachSession(const TeachSessionConfig& config, map::MapStore& store,
                           const vision::StereoCamera& camera)
    : config_(config),
      store_(store),
      utm_(store.utm_zone().zone, store.utm_zone().northp) {
  map::RunInfo info;
  info.kind = map::RunKind::teach;
  info.started_unix_s =
      std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
  info.source = config.source;
  info.camera = {camera.fx,       camera.fy,    camera.cx,     camera.cy,
                 camera.baseline_m, camera.width, camera.height, config.T_vehicle_camera};
  if (!store_.begin_run(info, run_)) throw std::runtime_error(store_.path() + ": " + store_.last_error());
  vision::VoConfig vo = config.vo;
  vo.T_vehicle_camera = config.T_vehicle_camera;
  vo_ = std::make_unique<vision::VisualOdometry>(vo, camera);
  pending_.reserve(config.max_gnss_per_vertex);
  vertex_.landmarks.reserve(static_cast<std::size_t>(config.vo.features.max_features));
  vertex_.gnss.reserve(config.max_gnss_per_vertex);
}

TeachSession::~TeachSession() = default;

void TeachSession::add_gnss(const msg::GnssFix& fix, double t_s) {
  if (fix.fix == msg::FixType::none || !std::isfinite(fix.lat_deg) || !std::isfinite(fix.lon_deg))
    return;
  const bool had_zone = utm_.has_zone();
  map::GnssPoint p;
  if (!utm_.forward(fix.lat_deg, fix.lon_deg, p.x_m, p.y_m)) return;
  if (!had_zone) store_.set_utm_zone({utm_.zone(), utm_.north()});
  p.t_s = t_s;
  p.sigma_m = std::isfinite(fix.sigma_h_m) ? fix.sigma_h_m : 0.0;
  p.fix = fix.fix;
  if (pending_.size() < config_.max_gnss_per_vertex) pending_.push_back(p);
}

bool TeachSession::process(const vision::StereoInput& in, vision::VoResult* result) {
  const vision::VoResult r = vo_->process(in);
  if (result) *result = r;
  if (!r.new_keyframe || !r.keyframe) return false;
  const vision::Keyframe& kf = *r.keyframe;
  vertex_.id = {run_, next_index_};
  vertex_.t_s = kf.t_s;
  vertex_.t_mono = kf.t_mono;
  vertex_.landmarks.resize(static_cast<std::size_t>(kf.size));
  for (int i = 0; i < kf.size; ++i) {
    const auto u = static_cast<std::size_t>(i);
    vertex_.landmarks[u].p_in_vertex = kf.p_k[u];
    vertex_.landmarks[u].cov = kf.cov_k[u];
    static_assert(sizeof(vision::Descriptor) == sizeof(vertex_.landmarks[u].descriptor));
    std::memcpy(vertex_.landmarks[u].descriptor.data(), kf.desc[u].data(), sizeof(vision::Descriptor));
  }
  // The fixes received since the previous keyframe are logged with this one.
  vertex_.gnss.assign(pending_.begin(), pending_.end());
  const bool first = next_index_ == 0;
  if (!store_.add_vertex(vertex_, first ? nullptr : &kf.T_k_km1)) {
    ++store_failures_;
    error_ = store_.last_error();
    return false;
  }
  gnss_logged_ += pending_.size();
  pending_.clear();
  ++next_index_;
  return true;
}

}  // namespace relazy::app
