#include "src/app/localization_pipeline.hpp"

#include <cmath>

namespace relazy::app {

namespace {

// map.keyframe_*: when teach and repeat VO make a keyframe (a teach vertex).
vision::KeyframeRules keyframe_rules(const MapConfig& m) {
  constexpr double kDeg = M_PI / 180.0;
  vision::KeyframeRules r;
  r.min_translation_m = m.keyframe_min_translation_m;
  r.max_translation_m = m.keyframe_max_translation_m;
  r.min_rotation_rad = m.keyframe_min_rotation_deg * kDeg;
  r.max_rotation_rad = m.keyframe_max_rotation_deg * kDeg;
  return r;
}

vision::SlipModel slip_model(const DeadReckoningConfig& d) {
  vision::SlipModel m;
  m.sigma_longitudinal_m_per_sqrt_m = d.sigma_longitudinal_m_per_sqrt_m;
  m.sigma_lateral_m_per_sqrt_m = d.sigma_lateral_m_per_sqrt_m;
  m.sigma_vertical_m_per_sqrt_m = d.sigma_vertical_m_per_sqrt_m;
  m.sigma_yaw_rad_per_sqrt_rad = d.sigma_yaw_rad_per_sqrt_rad;
  m.sigma_yaw_rad_per_sqrt_m = d.sigma_yaw_rad_per_sqrt_m;
  m.sigma_tilt_rad_per_sqrt_m = d.sigma_tilt_rad_per_sqrt_m;
  m.no_wheels_sigma_translation_m_per_sqrt_s = d.no_wheels_sigma_translation_m_per_sqrt_s;
  m.no_wheels_sigma_rotation_rad_per_sqrt_s = d.no_wheels_sigma_rotation_rad_per_sqrt_s;
  return m;
}

vision::SlipCalibrationConfig slip_calibration(const DeadReckoningConfig& d) {
  vision::SlipCalibrationConfig c;
  c.enabled = d.refine_online;
  c.stretch_m = d.refine_stretch_m;
  c.prior_stretches = d.refine_prior_stretches;
  return c;
}

// gnss.min_fix (one of the names the configuration accepts).
msg::FixType fix_type(const std::string& name) {
  using msg::FixType;
  for (FixType t :
       {FixType::single, FixType::dgps, FixType::ppp, FixType::rtk_float, FixType::rtk_fixed})
    if (name == msg::to_string(t)) return t;
  throw ConfigError("gnss.min_fix: unknown fix type '" + name + "'");
}

}  // namespace

TeachSessionConfig teach_session_config(const RelazyConfig& cfg) {
  TeachSessionConfig tc;
  tc.T_vehicle_camera = cfg.robot.T_vehicle_camera.matrix();
  tc.source = cfg.camera.source;
  tc.vo.features.max_features = cfg.camera.max_features;
  tc.vo.keyframes = keyframe_rules(cfg.map);
  tc.vo.dead_reckoning = slip_model(cfg.dead_reckoning);
  tc.vo.slip_calibration = slip_calibration(cfg.dead_reckoning);
  // The vertices go to the map writer thread: the localization thread never syncs the disk.
  tc.writer_slots = kTeachWriterSlots;
  return tc;
}

RepeatSessionConfig repeat_session_config(const RelazyConfig& cfg) {
  RepeatSessionConfig rc;
  const std::string& method = cfg.localization.method;
  rc.method = method == "vo_only"         ? LocalizationMethod::vo_only
              : method == "gnss_only"     ? LocalizationMethod::gnss_only
              : method == "global_filter" ? LocalizationMethod::global_filter
                                          : LocalizationMethod::lazy;
  rc.T_vehicle_camera = cfg.robot.T_vehicle_camera.matrix();
  rc.vo.features.max_features = cfg.camera.max_features;
  rc.vo.keyframes = keyframe_rules(cfg.map);
  rc.vo.dead_reckoning = slip_model(cfg.dead_reckoning);
  rc.vo.slip_calibration = slip_calibration(cfg.dead_reckoning);
  rc.slip_carry_stretches = cfg.dead_reckoning.refine_carry_stretches;
  rc.path_error.min_fix = fix_type(cfg.gnss.min_fix);
  rc.path_error.width_m = cfg.gnss.window_width_m;
  rc.path_error.window_model = cfg.gnss.window_model == "constant_velocity"
                                   ? gnss::WindowModel::constant_velocity
                                   : gnss::WindowModel::odometry;
  for (msg::FixType t : {msg::FixType::single, msg::FixType::dgps, msg::FixType::ppp,
                         msg::FixType::rtk_float, msg::FixType::rtk_fixed})
    if (cfg.gnss.min_fix == msg::to_string(t)) rc.path_error.min_fix = t;
  rc.path_error.min_points = cfg.gnss.min_points;
  rc.path_error.min_speed_mps = cfg.gnss.min_speed_mps;
  rc.path_error.max_time_gap_s = cfg.gnss.max_gap_s;
  rc.path_error.bias_correlation_s = cfg.gnss.bias_correlation_s;
  rc.path_error.T_vehicle_antenna = cfg.robot.T_vehicle_antenna.matrix();
  for (int i = 0; i < 6; ++i)
    rc.localizer.gnss.sigma(i) =
        cfg.gnss.sigma[static_cast<std::size_t>(i)] * (i < 3 ? 1.0 : M_PI / 180.0);
  rc.localizer.gnss.floor_correlation_m = cfg.gnss.floor_correlation_m;
  rc.localizer.gnss.dcs_k = cfg.gnss.dcs_k;
  rc.localizer.max_position_sigma_m = cfg.safety.max_position_sigma_m;
  rc.cache_slots = static_cast<std::uint32_t>(cfg.map.cache_vertices);
  rc.standing_keyframe_s = cfg.map.keyframe_standing_s;
  rc.window_vertices = static_cast<std::uint32_t>(cfg.localization.window_vertices);
  rc.max_window_landmarks = static_cast<std::uint32_t>(cfg.localization.max_window_landmarks);
  return rc;
}

FrameHealthConfig frame_health_config(const RelazyConfig& cfg) {
  FrameHealthConfig h;
  h.freeze_frames = cfg.safety.camera_freeze_frames;
  h.window_s = cfg.safety.slip_window_s;
  h.slip_m = cfg.safety.max_slip_m;
  h.slip_fraction = cfg.safety.max_slip_fraction;
  return h;
}

LocalizationPipeline::LocalizationPipeline(const RelazyConfig& config, RunMode mode,
                                           map::MapStore& store, std::uint32_t teach_run,
                                           const vision::StereoCamera& camera,
                                           map::VertexLoader* loader)
    : mode_(mode), health_(frame_health_config(config)) {
  if (mode == RunMode::teach)
    teach_ = std::make_unique<TeachSession>(teach_session_config(config), store, camera);
  else
    repeat_ = std::make_unique<RepeatSession>(repeat_session_config(config), store, teach_run,
                                              camera, loader);
  if (teach_) teach_->set_budget(&budget_);
  if (repeat_) repeat_->set_budget(&budget_);
}

void LocalizationPipeline::replay_cuts(std::uint32_t sequence,
                                       std::span<const solver::SolveCut> cuts) {
  budget_.begin_replay(cuts);
  replay_sequence_ = sequence;
  have_replay_cuts_ = true;
}

void LocalizationPipeline::replay_misses(std::uint32_t sequence,
                                         std::span<const map::VertexMiss> misses) {
  if (!repeat_) return;
  repeat_->replay_map_misses(misses);
  replay_misses_sequence_ = sequence;
  have_replay_misses_ = true;
}

void LocalizationPipeline::add_gnss(const msg::GnssFix& fix) {
  if (recorder_) recorder_->record_gnss(fix);
  const double t_s = msg::ns_to_s(fix.t_mono);
  if (teach_)
    teach_->add_gnss(fix, t_s);
  else
    repeat_->add_gnss(fix, t_s);
}

FrameOutcome LocalizationPipeline::process(const msg::StereoFrame& frame, const cv::Mat& left,
                                           const cv::Mat& right, const msg::WheelOdometry* wheel) {
  // budget_ already holds the recorded cuts when replay_cuts() named this frame.
  const bool replayed = have_replay_cuts_ && replay_sequence_ == frame.sequence;
  have_replay_cuts_ = false;
  // The repeat session holds replayed misses for this frame, or for one that was not processed.
  if (have_replay_misses_ && replay_misses_sequence_ != frame.sequence)
    repeat_->cancel_replay_map_misses();
  have_replay_misses_ = false;
  if (!replayed) {
    if (budget_ns_ > 0)
      budget_.begin_live(msg::mono_now_ns() + budget_ns_);
    else
      budget_.begin_off();
  }
  // Recorded once the frame is processed, when its cuts are known; in the order consumed, since
  // nothing else is consumed meanwhile: wheel prior, cuts, misses, frame, then its vertex or
  // estimate.
  auto record_inputs = [&] {
    if (!recorder_) return;
    if (wheel) recorder_->record_wheel(*wheel);
    if (budget_.live() && !budget_.cuts().empty()) recorder_->record_cuts(frame, budget_.cuts());
    if (repeat_ && !repeat_->frame_map_misses().empty())
      recorder_->record_misses(frame, repeat_->frame_map_misses());
    recorder_->record_frame(frame, left, right);
  };
  vision::StereoInput in;
  in.left = &left;
  in.right = &right;
  in.t_s = msg::ns_to_s(frame.t_mono);
  in.t_mono = frame.t_mono;
  in.wheel = wheel;
  FrameOutcome out;
  if (teach_) {
    vision::VoResult r;
    out.keyframe = teach_->process(in, &r);
    record_inputs();
    out.vertex = teach_->vertices();
    if (out.keyframe && r.keyframe) {
      const vision::Keyframe& kf = *r.keyframe;
      out.teach_vertex.run = teach_->run();
      out.teach_vertex.index = teach_->vertices() - 1;
      out.teach_vertex.landmarks = static_cast<std::uint32_t>(kf.size);
      out.teach_vertex.has_edge = kf.has_edge;
      out.teach_vertex.T_k_km1 = kf.T_k_km1.T;
      out.teach_vertex.cov = kf.T_k_km1.cov;
      out.teach_vertex_t_mono = kf.t_mono;
      if (recorder_) recorder_->record_vertex(kf.t_mono, out.teach_vertex);
    }
  } else {
    out.estimate = repeat_->process(in, &out.keyframe, &report_);
    out.map_misses = static_cast<int>(repeat_->frame_map_misses().size());
    record_inputs();
    if (out.keyframe) {
      out.vision_inliers = report_.localization.vision_inliers;
      out.gnss_status = report_.gnss.status;
    }
    out.estimate.health = health_.update(frame.t_mono, pixel_signature(left),
                                         repeat_->travelled_m(), repeat_->vo_tracking(), wheel);
    out.vertex = out.estimate.vertex_index;
    if (recorder_) recorder_->record_estimate(out.estimate);
  }
  if (budget_.live()) {
    out.solves_cut = static_cast<int>(budget_.cuts().size());
    out.over_budget = msg::mono_now_ns() > budget_.deadline();
  }
  return out;
}

}  // namespace relazy::app
