#pragma once
// RepeatSession: the localization thread's work during a repeat run (DESIGN.md section 1,
// "Repeat"), one call per stereo frame, plus the live GNSS fixes as they arrive.
//
// Consumes: rectified stereo frames (with optional wheel odometry) and GnssFix in timestamp order;
//           the teach run of a map (MapStore through a fixed VertexCache window).
// Produces: one msg::LocalizationEstimate per frame — T_qm of the current frame relative to the
//           teach vertex m nearest it, with covariance, source and `safe` — and, per live keyframe,
//           the details (VO, matching, path error, localizer report) for logs and tests.
//
// Per live keyframe q (paper, section III):
//   1. prior: the chain carries T_qm forward by the VO edge and along the teach edges to the
//      nearest vertex m (estimator/localization/localization_chain.hpp);
//   2. vision: the landmarks of the teach vertices m-k..m+k (k = window_vertices), brought into
//      m's left camera frame through the teach edges (camera frames, so no T_vehicle_camera
//      here), matched to q's (MapMatcher, prior-guided windows, RANSAC). Near a vertex boundary,
//      or where m's keyframe saw part of the scene only, q sees landmarks that m+1 or m-1 holds.
//      The buffer holds at most max_window_landmarks: m's own first, then the neighbours nearest
//      first (at equal distance, the side q is on first); a neighbour not in the cache window, or
//      beyond a missing edge, is skipped, never waited for. Copies of one point from two vertices
//      are told apart from rivals by the matcher (map_matcher.hpp). A neighbour's landmarks come
//      in with its edges' mean T_{m,n}, and its edges' error with them: an error (δρ, δφ) moves
//      all of them rigidly, a landmark at depth z by f(|δρ|/z + |δφ|) pixels. That is not
//      negligible: KITTI taught every 2.4 m has edges of σ up to 1.3 cm and 0.5 mrad, every
//      4.8 m up to 4 cm and 0.8 mrad, i.e. 1.4 px at 20 m plus 0.55 px at f = 707 px, against
//      the 1 px pixel_sigma (tests/src/app/repeat_window_test.cpp prints them). Inflating each
//      landmark's pixel noise would treat that common error as independent and let it average away
//      over hundreds of landmarks, so instead RepeatLocalizer estimates one correction of T_{m,n}
//      per neighbour with the edges' covariance (lie::compose / lie::inverse along the chain) as
//      its prior, and marginalises it out of T_qm's covariance.
//   3. GNSS: the teach fixes logged within ±width/2 of m along the teach edges and the live fixes
//      of the last `width` metres of repeat odometry give T̂_qm (estimator/gnss/path_error). With
//      path_error.window_model = odometry (the default) each window's fixes are aligned to the
//      antenna track its odometry predicts (motion_window.hpp): live, the repeat VO poses of the
//      frames around each fix carried to keyframe q; teach, the teach edges chained to vertex m
//      and interpolated at each fix's time. Position and heading are then those at t_q and t_m.
//      A live window without motion (a robot standing) gives a position-only term: its
//      antenna's mean position, the heading left to the prior (motion_window.hpp).
//   4. J_prior + J_vision + J_GNSS minimised by RepeatLocalizer (Dogleg, DCS), the GNSS term
//      weighted by the share of its fixes' information the prior does not hold yet
//      (estimator/gnss/information_ledger.hpp: consecutive windows share most of their fixes).
// Between keyframes the estimate is the keyframe's T_qm composed with VO's frame-to-keyframe
// motion, so the tracker sees a fresh estimate every frame.
//
// Baselines (config localization.method, issue 11), on the same frames and fixes, through the same
// tracker input:
//   vo_only        steps 2-4 skipped: T_qm is the chain's prior, carried by VO (or wheel odometry)
//                  along the teach edges from the start; source dead_reckoning.
//   gnss_only      step 2 skipped: prior + lazy GNSS term.
//   global_filter  steps 2-4 replaced by a global-frame EKF (estimator/global/global_filter.hpp):
//                  at construction the same filter is run over the teach run's edges and logged
//                  fixes, giving each teach vertex the UTM pose a navsat_transform user would have
//                  recorded (estimator/global/teach_track.hpp); live, the filter starts at the
//                  start vertex's recorded pose with the chain's start uncertainty, predicts with
//                  each keyframe's VO edge, and takes every fix (min_fix and better) at the next
//                  frame, standing or driving, with the antenna where the frames' VO poses put it
//                  at the fix's time relative to the keyframe (the state stays the keyframe's).
//                  T_qm is then the live UTM pose relative to the recorded UTM pose of the teach
//                  vertex nearest it, with the filter's covariance (x, y, yaw; z, roll, pitch given
//                  kGlobalFilterTiltSigma): a frame offset between teach and repeat, or a jump when
//                  GNSS returns, goes straight into T_qm. Source gnss from a frame where a fix was
//                  used; dead_reckoning from a keyframe where none was.
//
// Frames: map vertices and VO keyframes are left camera frames; T_qm, the chain, GNSS and the
// tracker use vehicle frames (x forward, y left, z up); config.T_vehicle_camera converts (the
// same camera mounting is assumed for teach and repeat).
// Time: frame and fix times must share one clock (the runtime uses CLOCK_MONOTONIC seconds).
// Memory: buffers, windows, the vertex cache and the solver are sized at construction; per frame
// the only heap use is inside VO (cv::FAST, see estimator/vision) and, without a map I/O loader,
// the map cache's SQLite reads when the window moves.
#include <array>
#include <atomic>
#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "estimator/global/global_filter.hpp"
#include "estimator/global/teach_track.hpp"
#include "estimator/gnss/gnss_window.hpp"
#include "estimator/gnss/information_ledger.hpp"
#include "estimator/gnss/motion_window.hpp"
#include "estimator/gnss/path_error.hpp"
#include "estimator/gnss/utm.hpp"
#include "estimator/localization/localization_chain.hpp"
#include "estimator/localization/map_matcher.hpp"
#include "estimator/localization/repeat_localizer.hpp"
#include "estimator/map/map_store.hpp"
#include "estimator/map/vertex_cache.hpp"
#include "estimator/vision/visual_odometry.hpp"
#include "src/msg/gnss_fix.hpp"
#include "src/msg/latency_histogram.hpp"
#include "src/msg/localization_estimate.hpp"
#include "estimator/solver/budget.hpp"

namespace relazy::app {

// config localization.method.
enum class LocalizationMethod : std::uint8_t { lazy, vo_only, gnss_only, global_filter };

struct RepeatSessionConfig {
  LocalizationMethod method = LocalizationMethod::lazy;
  global::GlobalFilterConfig global_filter;
  vision::VoConfig vo;
  localization::LocalizerConfig localizer;  // camera and T_vehicle_camera are filled in
  localization::MapMatcherConfig matcher;
  gnss::PathErrorConfig path_error;
  lie::Mat4 T_vehicle_camera = lie::Mat4::Identity();
  std::uint32_t cache_slots = 48;      // teach vertices held in memory around m
  std::uint32_t max_landmarks = 2000;  // per vertex
  std::uint32_t max_gnss_per_vertex = 64;
  std::uint32_t teach_window_vertices = 8;  // vertices either side of m searched for teach fixes
  // Vision: vertices either side of m whose landmarks are matched too (0..kMaxWindowVertices,
  // at most teach_window_vertices), and the landmark budget of that window (m's own first).
  std::uint32_t window_vertices = 1;
  std::uint32_t max_window_landmarks = 4000;
  std::uint32_t start_vertex = 0;  // where the robot starts on the teach path
  // A robot standing still makes no keyframe by the motion rules, and without a keyframe it is
  // never localized; the tracker will not move it until it is. So while the last keyframe's
  // estimate is not a correction (dead reckoning) or not safe, and the robot has moved less
  // than the keyframe spacing since, VO makes a keyframe every standing_keyframe_s (map.
  // keyframe_standing_s): at the start of a repeat in the dark the GNSS fixes that arrive then
  // localize it, and after a stop for σ it is pulled back in when a sensor returns. 0: never.
  double standing_keyframe_s = 1.0;
  // Dead reckoning's slip model starts from the teach run's slip statistics (map::RunSlip), as at
  // most this many stretches (vision::SlipCalibrator::restore; dead_reckoning.
  // refine_carry_stretches). 0: from the configuration.
  double slip_carry_stretches = 25.0;
};

struct KeyframeReport {
  vision::VoResult vo;
  localization::MapMatchResult match;
  gnss::PathError gnss;
  gnss::GnssTermShare gnss_share;  // the term's information new to the prior (step 4)
  localization::LocalizationResult localization;
  int teach_fixes = 0, live_fixes = 0;
  // global_filter: this keyframe's fixes used / refused by the gate / without a pose at their time,
  // and the largest normalised innovation squared of those used.
  int filter_fixes_used = 0, filter_fixes_gated = 0, filter_fixes_skipped = 0;
  double filter_max_nis = 0.0;
  int map_landmarks = 0;    // landmarks matched against (m's and its neighbours')
  int window_vertices = 0;  // vertices they came from, m included
};

class RepeatSession {
 public:
  static constexpr std::uint32_t kMaxWindowVertices = 3;  // the matcher tells 7 copies apart
  static_assert(2 * kMaxWindowVertices <= localization::kMaxLandmarkFrames);

  // Opens the teach run `teach_run` of `store` (which must outlive the session). Throws
  // std::runtime_error when the run has no vertices or the camera does not match. Vertices are
  // read from `store` on this thread, or through `loader` (e.g. the runtime's MapIoThread on the
  // same file, which must outlive the session) when one is given; the estimates are the same.
  RepeatSession(const RepeatSessionConfig& config, map::MapStore& store, std::uint32_t teach_run,
                const vision::StereoCamera& camera, map::VertexLoader* loader = nullptr);
  ~RepeatSession();
  RepeatSession(const RepeatSession&) = delete;
  RepeatSession& operator=(const RepeatSession&) = delete;

  // A live GNSS fix (time on the frames' clock). Fixes without a position are ignored.
  void add_gnss(const msg::GnssFix& fix, double t_s);
  // One stereo frame. Returns the estimate for this frame; *report (optional) is filled on
  // keyframes (returns true in *is_keyframe).
  msg::LocalizationEstimate process(const vision::StereoInput& in, bool* is_keyframe = nullptr,
                                    KeyframeReport* report = nullptr);

  std::uint32_t vertex() const { return chain_.vertex(); }
  std::uint32_t teach_vertices() const { return teach_vertices_; }
  const msg::LatencyHistogram& keyframe_latency() const { return keyframe_latency_; }
  // Estimates whose T_qm or covariance had a NaN/inf (published with safe = false).
  std::uint64_t non_finite_estimates() const { return non_finite_estimates_; }
  // Distance visual odometry says the robot has travelled (m), and whether VO tracked the last
  // frame (FrameHealth compares them with the wheels).
  double travelled_m() const { return s_now_; }
  bool vo_tracking() const { return last_vo_status_ == vision::VoStatus::kTracking; }
  const vision::VisualOdometry& vo() const { return *vo_; }
  // What became of the teach run's slip statistics at the start (restored, or why not; `empty`
  // also when the map holds none for the run).
  vision::SlipCalibrator::Restore slip_restore() const { return slip_restore_; }
  LocalizationMethod method() const { return config_.method; }
  // global_filter: the teach run's UTM track (one pose per teach vertex) and how it was made.
  std::span<const global::Vec3> teach_utm_track() const { return teach_utm_; }
  const global::TeachTrackReport& teach_track_report() const { return teach_track_report_; }
  const global::GlobalFilter& global_filter() const { return live_filter_; }
  // global_filter's live fixes so far: used, refused by the gate, without a VO pose at their time,
  // and dropped unread (kPendingFixes waiting). Readable from any thread.
  struct GlobalFilterCounts {
    std::uint64_t used = 0, gated = 0, skipped = 0, dropped = 0;
  };
  GlobalFilterCounts global_filter_counts() const {
    return {filter_used_.load(std::memory_order_relaxed),
            filter_gated_.load(std::memory_order_relaxed),
            filter_skipped_.load(std::memory_order_relaxed),
            pending_dropped_.load(std::memory_order_relaxed)};
  }

  // z, roll and pitch of the global filter's T_qm, which its planar state does not estimate: as
  // liberal as the GNSS term's defaults (m, rad).
  static constexpr double kGlobalFilterZSigma = 1.0, kGlobalFilterTiltSigma = 0.1745;

  // Map reads that missed the loader's read deadline (map.read_deadline_ms, VertexCache): this
  // frame's (after process(), for the input log) and all so far. A missed vertex is left out of
  // the window: the landmarks of the others are matched, the chain stays at the vertex it has
  // while the next is missing, the GNSS teach window stops at (or starts after) the gap, and with
  // m itself missing there is neither vision nor a GNSS term — the keyframe is then
  // dead-reckoned, as any keyframe that finds nothing to localize against.
  std::span<const map::VertexMiss> frame_map_misses() const { return cache_.frame_misses(); }
  std::uint64_t map_misses() const { return cache_.misses(); }
  // Replay: the next process() misses the loads these recorded misses name (VertexCache).
  void replay_map_misses(std::span<const map::VertexMiss> misses) { cache_.arm_replay(misses); }
  void cancel_replay_map_misses() { cache_.disarm_replay(); }

  // Every solve of a frame (VO and localizer) is the frame's (solver/budget.hpp); not owned.
  void set_budget(solver::FrameBudget* b) {
    vo_->set_budget(b);
    localizer_.set_budget(b);
  }

 private:
  bool teach_edge(std::uint32_t k, lie::TransformWithCovariance& out);  // T_{k+1,k}, vehicle
  void localize_keyframe(const vision::VoResult& r, double t_q, KeyframeReport& rep);
  void match_vision(const vision::Keyframe& kf, std::uint32_t m, KeyframeReport& rep);
  void gnss_path_error(std::uint32_t m, double t_q, KeyframeReport& rep);
  void build_teach_track();
  void localize_global(const vision::VoResult& r, double t_q, KeyframeReport& rep);
  int apply_pending_fixes(double t_now, KeyframeReport& rep);  // fixes used
  void publish_global(bool corrected, KeyframeReport& rep);    // the filter's pose as T_qm
  bool vehicle_at(double t, global::Vec3& T_q_vehicle) const;  // planar, in keyframe q's frame
  void build_teach_window(std::uint32_t m, double* t_m);
  gnss::PathError odometry_path_error(double t_m, double t_q);
  double live_distance_at(double t) const;

  RepeatSessionConfig config_;
  map::MapStore& store_;
  std::uint32_t run_;
  std::uint32_t teach_vertices_ = 0;
  map::VertexCache cache_;
  vision::SlipCalibrator::Restore slip_restore_ = vision::SlipCalibrator::Restore::empty;
  std::unique_ptr<vision::VisualOdometry> vo_;
  localization::RepeatLocalizer localizer_;
  localization::MapMatcher matcher_;
  localization::LocalizationChain chain_;
  lie::Mat4 T_cv_, T_vc_;
  lie::Mat6 Ad_vc_;
  gnss::UtmProjection utm_;  // the map's zone
  gnss::GnssInformationLedger gnss_ledger_;

  // Working buffers, sized once.
  std::vector<lie::Vec3> map_points_;
  std::vector<vision::Descriptor> map_desc_;
  std::vector<std::uint8_t> map_group_;  // which window vertex each landmark came from
  std::array<lie::Mat6, 2 * kMaxWindowVertices + 1> group_cov_{};  // of each one's T_{m,n}
  vision::StereoFeatureSet live_;
  std::vector<localization::VisionMatch> matches_;
  std::vector<gnss::GnssPoint> teach_points_;
  std::vector<double> vertex_t_, vertex_s_;
  gnss::GnssWindow teach_window_, live_window_;
  // Odometry model: pose samples in the key frame and each window point's predicted antenna.
  std::vector<gnss::PoseSample> teach_poses_, live_poses_;
  std::vector<lie::Mat6> teach_edge_cov_;  // per teach window vertex: its edge's, vehicle frame
  int n_teach_poses_ = 0;
  std::array<Eigen::Vector2d, gnss::GnssWindow::kCapacity> teach_antenna_{}, live_antenna_{};
  // The windows' odometry errors (motion_window.hpp): the fits' covariance holds them.
  std::array<gnss::AntennaOdometryError, gnss::GnssWindow::kCapacity> teach_antenna_err_{},
      live_antenna_err_{};

  // Repeat odometry, sampled per frame: distance travelled (for the live GNSS window) and the
  // vehicle pose in VO's world frame (for the motion-compensated live window).
  // W: the covariance VO's (or the wheels') steps add up to, left perturbation of
  // T_world_vehicle in the world frame, so that the pose of sample i relative to keyframe q has
  // Ad(T_q,world) (W_q − W_i) Ad(T_q,world)ᵀ (motion_window.hpp's random walk from the key).
  struct OdoSample {
    double t = 0.0, s = 0.0;
    lie::Mat4 T_world_vehicle = lie::Mat4::Identity();
    lie::Mat6 W = lie::Mat6::Zero();
  };
  static constexpr int kOdoHistory = 256;
  std::array<OdoSample, kOdoHistory> odo_{};
  int odo_head_ = -1, odo_count_ = 0;
  lie::Mat6 W_reference_ = lie::Mat6::Zero();  // W of VO's reference keyframe
  double s_keyframe_ = 0.0;  // distance travelled at the last live keyframe
  double s_now_ = 0.0;
  double speed_sign_ = 1.0;  // +1 forward, -1 reverse (vehicle x)
  lie::Mat4 T_q_c_prev_ = lie::Mat4::Identity();
  msg::LocalizationSource last_source_ = msg::LocalizationSource::dead_reckoning;
  bool last_safe_ = true;
  bool gnss_information_held_ = false;  // LocalizationInput::gnss_held
  double last_t_q_ = 0.0;
  std::uint64_t non_finite_estimates_ = 0;
  vision::VoStatus last_vo_status_ = vision::VoStatus::kBadInput;

  msg::LatencyHistogram keyframe_latency_;

  // global_filter: the teach vertices' UTM poses, the live filter, and the fixes not yet used
  // (arrived since the last keyframe), a fixed ring.
  std::vector<global::Vec3> teach_utm_;
  global::TeachTrackReport teach_track_report_;
  global::GlobalFilter live_filter_;
  struct PendingFix {
    double t = 0.0;
    global::Vec2 z = global::Vec2::Zero();
    double sigma = 0.0;
  };
  static constexpr int kPendingFixes = 64;
  std::array<PendingFix, kPendingFixes> pending_{};
  int n_pending_ = 0;
  std::atomic<std::uint64_t> pending_dropped_{0};  // the oldest, when kPendingFixes wait
  std::atomic<std::uint64_t> filter_used_{0}, filter_gated_{0}, filter_skipped_{0};
  lie::Mat4 T_world_q_ = lie::Mat4::Identity();  // keyframe q in VO's world frame
  bool q_pose_valid_ = false;
};

}  // namespace relazy::app
