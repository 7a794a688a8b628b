#include "src/app/teach_session.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>

#include "src/app/run_slip.hpp"

namespace relazy::app {

std::string teach_map_refusal(const map::MapStore& store, bool append) {
  const std::uint32_t runs = store.summary().runs;
  if (runs == 0 || append) return {};
  return store.path() + " already holds " + std::to_string(runs) +
         " run(s); teaching into it adds run " + std::to_string(runs) +
         " beside them: pass --append to do that, or teach into a new map file";
}

TeachSession::TeachSession(const TeachSessionConfig& config, map::MapStore& store,
                           const vision::StereoCamera& camera)
    : config_(config), store_(store), utm_(store.utm_zone().zone, store.utm_zone().northp) {
  info_.kind = map::RunKind::teach;
  info_.started_unix_s =
      std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
  info_.source = config.source;
  info_.camera = {camera.fx,         camera.fy,    camera.cx,     camera.cy,
                  camera.baseline_m, camera.width, camera.height, config.T_vehicle_camera};
  run_ = store_.summary().runs;  // the id begin_run() will give it
  vision::VoConfig vo = config.vo;
  vo.T_vehicle_camera = config.T_vehicle_camera;
  vo_ = std::make_unique<vision::VisualOdometry>(vo, camera);
  pending_.reserve(config.max_gnss_per_vertex);
  vertex_.landmarks.reserve(static_cast<std::size_t>(config.vo.features.max_features));
  vertex_.gnss.reserve(config.max_gnss_per_vertex);
  MapWriterConfig wc;
  wc.slots = config.writer_slots;
  wc.max_landmarks = static_cast<std::size_t>(config.vo.features.max_features);
  wc.max_gnss = config.max_gnss_per_vertex;
  writer_ = std::make_unique<MapWriter>(wc, store_, info_, run_);
  writer_->start();
}

TeachSession::~TeachSession() {
  if (gnss_pending() > 0 && !finish())
    std::fprintf(stderr, "relazy: teach: GNSS after the last vertex not stored: %s\n",
                 last_error().c_str());
  writer_->stop();  // commits every vertex still queued
}

void TeachSession::add_gnss(const msg::GnssFix& fix, double t_s) {
  if (fix.fix == msg::FixType::none || !std::isfinite(fix.lat_deg) || !std::isfinite(fix.lon_deg) ||
      !std::isfinite(t_s))
    return;
  map::GnssPoint p;
  if (!utm_.forward(fix.lat_deg, fix.lon_deg, p.x_m, p.y_m)) return;
  p.t_s = t_s;
  p.sigma_m = std::isfinite(fix.sigma_h_m) ? fix.sigma_h_m : 0.0;
  p.fix = fix.fix;
  ++gnss_accepted_;
  if (pending_.size() < config_.max_gnss_per_vertex)
    pending_.push_back(p);
  else
    ++gnss_dropped_;
}

bool TeachSession::process(const vision::StereoInput& in, vision::VoResult* result) {
  const vision::VoResult r = vo_->process(in);
  if (result) *result = r;
  if (!r.new_keyframe || !r.keyframe) return false;
  const vision::Keyframe& kf = *r.keyframe;
  const bool first = next_index_ == 0;
  // The privileged edge to the last vertex handed over: T_{k,s} = T_{k,k-1} T_{k-1,s} when the
  // writer's queue refused keyframe k-1.
  lie::TransformWithCovariance edge;
  if (!first) {
    if (!kf.has_edge) {  // VO restarted: nothing relates this keyframe to the map
      ++store_failures_;
      error_ = "keyframe " + std::to_string(kf.id) + " has no privileged edge";
      return false;
    }
    edge = carrying_ ? lie::compose(kf.T_k_km1, carry_) : kf.T_k_km1;
  }
  vertex_.id = {run_, next_index_};
  vertex_.t_s = kf.t_s;
  vertex_.t_mono = kf.t_mono;
  vertex_.landmarks.resize(static_cast<std::size_t>(kf.size));
  for (int i = 0; i < kf.size; ++i) {
    const auto u = static_cast<std::size_t>(i);
    vertex_.landmarks[u].p_in_vertex = kf.p_k[u];
    vertex_.landmarks[u].cov = kf.cov_k[u];
    static_assert(sizeof(vision::Descriptor) == sizeof(vertex_.landmarks[u].descriptor));
    std::memcpy(vertex_.landmarks[u].descriptor.data(), kf.desc[u].data(),
                sizeof(vision::Descriptor));
  }
  // The fixes received since the previous vertex are logged with this one.
  vertex_.gnss.assign(pending_.begin(), pending_.end());
  const map::UtmZone zone{utm_.zone(), utm_.north()};
  // The slip statistics go with the vertex when a stretch has ended since they last did.
  const vision::SlipCalibrator& slip = vo_->slip_calibration();
  const std::uint64_t slip_seen = std::uint64_t{slip.stretches()} + slip.rejected();
  map::RunSlip run_slip;
  if (slip_seen != slip_submitted_) run_slip = to_run_slip(slip.statistics());
  if (!writer_->submit_vertex(vertex_, first ? nullptr : &edge, zone,
                              slip_seen != slip_submitted_ ? &run_slip : nullptr)) {
    if (writer_->threaded()) {
      // The writer's queue is full: the keyframe is not handed over. Its fixes wait here for the
      // next vertex and its edge is carried into the next one's (see map_writer.hpp).
      ++store_failures_;
      error_ = "the map writer's queue is full (the disk is " +
               std::to_string(config_.writer_slots) + " vertices behind)";
      if (!first) {
        carry_ = edge;
        carrying_ = true;
      }
      return false;
    }
    // Synchronous and refused by the store: the writer keeps the fixes and carries the edge.
    pending_.clear();
    return false;
  }
  carrying_ = false;
  slip_submitted_ = slip_seen;
  pending_.clear();
  ++next_index_;
  return true;
}

bool TeachSession::finish() {
  writer_->flush();  // a free slot for the fixes, and the writer's counts final
  const vision::SlipCalibrator& slip = vo_->slip_calibration();
  const std::uint64_t slip_seen = std::uint64_t{slip.stretches()} + slip.rejected();
  bool slip_ok = true;
  if (slip_seen != slip_submitted_) {  // the stretches since the last vertex
    slip_ok = writer_->submit_slip(to_run_slip(slip.statistics()));
    writer_->flush();
    slip_ok = slip_ok && writer_->last_job_ok();
    if (slip_ok) slip_submitted_ = slip_seen;
  }
  if (pending_.empty() && writer_->stats().gnss_waiting.load() == 0) return slip_ok;
  const map::UtmZone zone{utm_.zone(), utm_.north()};
  const bool taken = writer_->submit_gnss(pending_, zone);
  pending_.clear();
  writer_->flush();
  return slip_ok && taken && writer_->last_job_ok();
}

}  // namespace relazy::app
