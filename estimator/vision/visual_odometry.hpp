#pragma once
// VisualOdometry: frame-to-keyframe stereo visual odometry with windowed bundle adjustment.
//
// Consumes, per frame (process()):
//   - a rectified stereo pair (8-bit grayscale, the StereoCamera's size), its time;
//   - optionally wheel odometry (the motor thread's latest WheelOdometry), used as the motion
//     prior when valid; otherwise the prior is constant velocity.
// Produces, per frame (VoResult):
//   - T_ck: the current left camera frame c relative to the reference keyframe k it was tracked
//     against (T_ck maps points in k into c), with its 6x6 covariance (left perturbation, in c);
//   - T_c_world: the same frame relative to the first frame ("world"; VO drift included);
//   - whether a new keyframe was created at this frame and, if so, the Keyframe: its id and time,
//     its landmarks (3D points in the keyframe's left camera frame, 32-byte descriptors, 3x3
//     covariances, stereo measurements) and the privileged edge T_{k,k-1} (new keyframe relative
//     to the previous one) with its 6x6 covariance. This is what teach stores as a map vertex.
// All frames are left camera frames (x right, y down, z forward); the caller applies its own
// T_vehicle_camera. Poses follow DESIGN.md section 5 (Barfoot, left perturbations).
//
// Pipeline: grid FAST+BRIEF in both images -> stereo matching + triangulation -> projection of the
// keyframe's landmarks through the predicted T_ck, matching inside windows -> 3-point RANSAC ->
// pose refinement with the stereo reprojection cost under DCS (k = 2) -> keyframe rules
// (keyframe_rules.hpp) -> on a new keyframe, windowed bundle adjustment over the last
// `window_keyframes` keyframes (the oldest held fixed) refines the newest keyframe's pose.
//
// Failure: when too few landmarks survive (lost tracking, a blank image) the status is kLost:
// T_ck is the motion prior (dead reckoning: wheel odometry when valid, else constant velocity),
// never a made-up pose, and its covariance grows by the config's SlipModel (dead_reckoning.hpp):
// per metre driven and radian turned with wheel odometry (not at all at a standstill), per
// second without. Lost frames keep tracking against the reference keyframe (relocking when its
// landmarks are seen again); a new keyframe (kLost) comes by the dead-reckoned motion
// (lost_keyframe_decision in keyframe_rules.hpp). A wrongly sized or typed image gives
// kBadInput.
//
// Memory: all buffers are sized in the constructor (features, landmarks, keyframe window,
// solver workspaces). After the first frames, process() allocates only inside the solver (the
// window BA's structure, rebuilt per keyframe); see the README of tools/bench/vision for the
// measured counts. Not thread-safe: one VO per thread.
// The Keyframe pointer in a VoResult stays valid until the next process() call.
#include <cstdint>
#include <memory>
#include <vector>

#include <opencv2/core.hpp>

#include "estimator/lie/se3.hpp"
#include "estimator/vision/dead_reckoning.hpp"
#include "estimator/vision/slip_calibration.hpp"
#include "estimator/vision/features.hpp"
#include "estimator/vision/keyframe_rules.hpp"
#include "estimator/vision/pose_refinement.hpp"
#include "estimator/vision/stereo_camera.hpp"
#include "estimator/vision/stereo_matcher.hpp"
#include "estimator/vision/stereo_ransac.hpp"
#include "estimator/vision/vo_timings.hpp"
#include "estimator/vision/window_ba.hpp"
#include "src/msg/time.hpp"
#include "src/msg/wheel_odometry.hpp"
#include "estimator/solver/budget.hpp"

namespace relazy::vision {

struct VoConfig {
  FeatureConfig features;
  StereoMatchConfig stereo;
  RansacConfig ransac;
  KeyframeRules keyframes;
  // Tracking windows: radius around the predicted projection of each landmark.
  double search_radius_px = 24.0;            // with a motion prior (constant velocity / wheels)
  double search_radius_no_prior_px = 160.0;  // first tracked frame, or after the prior failed
  int track_max_hamming = 64;
  double track_ratio = 0.9;
  int min_tracked = 20;  // fewer inliers: lost
  // Refinement: stereo reprojection noise (px) and the DCS constant on whitened residuals.
  double pixel_sigma = 1.0;
  double dcs_k = 2.0;
  double inlier_chi2 = 16.0;  // whitened squared residual gate after refinement
  int window_keyframes = 5;   // windowed BA size (5-10), including the fixed oldest
  int ba_max_iterations = 5;
  int ba_max_points = 800;  // landmarks tracked in >= 2 window keyframes
  bool bundle_adjustment = true;
  // Wheel odometry prior: the camera's pose in the vehicle frame (x forward, z up).
  lie::Mat4 T_vehicle_camera =
      (lie::Mat4() << 0, 0, 1, 0, -1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 0, 1).finished();
  // Covariance of the dead-reckoned motion while tracking is lost (dead_reckoning.hpp): per metre
  // and radian of wheel odometry, per second without it.
  SlipModel dead_reckoning;
  // That model refined online from the stretches where VO tracked while the wheels drove
  // (slip_calibration.hpp); the refined model is the one dead reckoning uses.
  SlipCalibrationConfig slip_calibration;
  std::uint64_t ransac_seed = 0x1e1a2ULL;
  // Stage timings: CLOCK_MONOTONIC latency (default), or this thread's CPU time (benchmarks on a
  // shared machine, where wall time includes waiting for the CPU).
  bool timings_thread_cpu = false;
};

// One keyframe: a teach map vertex in the making. Landmarks are parallel arrays of size `size`.
struct Keyframe {
  std::uint64_t id = 0;           // 0, 1, 2, ... in creation order
  std::uint32_t frame_index = 0;  // index of the input frame it was made from
  double t_s = 0.0;
  msg::MonoNs t_mono = 0;
  bool has_edge = false;                 // false for the first keyframe
  lie::TransformWithCovariance T_k_km1;  // privileged edge: this keyframe relative to the previous
  lie::Mat4 T_k_world = lie::Mat4::Identity();  // VO's estimate relative to the first frame
  KeyframeReason reason = KeyframeReason::kNone;

  int size = 0;
  std::vector<Vec3> p_k;                // landmark in this keyframe's left camera frame, m
  std::vector<Mat3> cov_k;              // its covariance, m^2 (triangulation from pixel noise)
  std::vector<Descriptor> desc;         // 256-bit BRIEF
  std::vector<Vec3> meas;               // stereo measurement (u_l, v, u_r) in this keyframe
  std::vector<std::uint32_t> track_id;  // same id = same physical point seen in several keyframes

  void reserve(int capacity);
  int capacity() const { return static_cast<int>(p_k.size()); }
};

enum class VoStatus { kInitialized, kTracking, kLost, kBadInput };
const char* to_string(VoStatus s);

struct VoResult {
  VoStatus status = VoStatus::kBadInput;
  std::uint64_t reference_keyframe_id = 0;  // k of T_ck
  lie::TransformWithCovariance T_ck;
  lie::Mat4 T_c_world = lie::Mat4::Identity();
  bool new_keyframe = false;
  const Keyframe* keyframe = nullptr;  // the new keyframe (valid until the next process())
  int features_left = 0;
  int stereo_matches = 0;
  int tracked = 0;     // landmarks of k re-observed after refinement (inliers)
  int candidates = 0;  // window matches fed to RANSAC
  int ransac_iterations = 0;
  bool used_wheel_prior = false;
  bool bundle_adjusted = false;
};

struct StereoInput {
  const cv::Mat* left = nullptr;   // CV_8UC1, rectified
  const cv::Mat* right = nullptr;  // CV_8UC1, rectified
  double t_s = 0.0;                // sensor time (seconds) of the pair
  msg::MonoNs t_mono = 0;
  const msg::WheelOdometry* wheel = nullptr;  // optional motion prior (used when valid)
};

class VisualOdometry {
 public:
  VisualOdometry(const VoConfig& config, const StereoCamera& camera);
  ~VisualOdometry();
  VisualOdometry(const VisualOdometry&) = delete;
  VisualOdometry& operator=(const VisualOdometry&) = delete;

  VoResult process(const StereoInput& in);
  // The next frame that is not bad input becomes a keyframe, whatever the keyframe rules say
  // (reason kRequested; kLost while tracking is lost). Repeat uses it to localize a robot that
  // stands still, which the motion rules would never give a keyframe.
  void request_keyframe() { keyframe_requested_ = true; }

  const VoTimings& timings() const { return timings_; }
  VoTimings& timings() { return timings_; }
  const VoConfig& config() const { return config_; }
  const StereoCamera& camera() const { return camera_; }
  // The slip model dead reckoning uses, refined from the stretches VO measured.
  const SlipCalibrator& slip_calibration() const { return slip_; }
  // Starts the slip model from another run's statistics (a repeat from its teach's; see
  // SlipCalibrator::restore). Before the first frame.
  SlipCalibrator::Restore restore_slip(const SlipStatistics& s, double max_stretches) {
    return slip_.restore(s, max_stretches);
  }
  // The last keyframe (nullptr before the first frame).
  const Keyframe* last_keyframe() const;

  // The pose refinement's and the window bundle adjustment's solves are the frame's
  // (solver/budget.hpp); not owned.
  void set_budget(solver::FrameBudget* b) {
    refiner_.set_budget(b);
    ba_.set_budget(b);
  }

 private:
  struct Match {
    int landmark;  // index into the reference keyframe
    int feature;   // index into cur_
    int distance;
  };

  lie::Mat4 predict_T_ck(const StereoInput& in, double dt, bool* used_wheel, bool* has_prior) const;
  int match_landmarks(const Keyframe& kf, const lie::Mat4& T_ck_pred, double radius);
  Keyframe& push_keyframe();
  void make_keyframe(Keyframe& kf, const StereoInput& in, KeyframeReason reason);

  VoConfig config_;
  StereoCamera camera_;
  FeatureExtractor extractor_;
  StereoMatcher stereo_;
  StereoRansac ransac_;
  PoseRefiner refiner_;
  WindowBundleAdjuster ba_;
  std::vector<Keyframe*> window_order_;

  FeatureSet left_features_, right_features_;
  StereoFeatureSet cur_;

  // Keyframe window: a ring of window_keyframes preallocated keyframes.
  std::vector<Keyframe> window_;
  int window_count_ = 0;  // keyframes in the ring
  int window_head_ = -1;  // slot of the newest
  std::uint64_t next_keyframe_id_ = 0;
  bool keyframe_requested_ = false;
  std::uint32_t next_track_id_ = 0;
  std::uint32_t frame_index_ = 0;

  // Tracking buffers (capacity = max_features).
  std::vector<Match> matches_;
  int n_matches_ = 0;
  std::vector<int> feature_best_landmark_, feature_best_distance_;
  std::vector<int> cell_start_, cell_items_;
  int grid_cols_ = 0, grid_rows_ = 0, grid_cell_px_ = 32;
  std::vector<Vec3> corr_pk_, corr_pc_, corr_mc_;
  std::vector<Mat3> corr_cov_k_;
  std::vector<std::uint8_t> inlier_;
  std::vector<double> chi2_;
  std::vector<std::uint32_t> cur_track_id_;

  // Motion state for the constant-velocity prior.
  bool has_prev_ = false;
  bool has_velocity_ = false;
  double prev_t_s_ = 0.0;
  lie::Mat4 T_prev_k_ = lie::Mat4::Identity();  // previous frame relative to the keyframe
  lie::Mat6 cov_prev_k_ = lie::Mat6::Zero();    // its covariance (left perturbation, in prev)
  lie::Mat6 Ad_cv_ = lie::Mat6::Identity();     // Ad(T_vehicle_camera⁻¹): vehicle to camera
  lie::Mat4 T_cv_ = lie::Mat4::Identity();      // T_vehicle_camera⁻¹
  SlipCalibrator slip_;
  lie::Vec6 velocity_ = lie::Vec6::Zero();      // log(T_{c,c-1}) / dt, in the camera frame

  VoTimings timings_;
};

}  // namespace relazy::vision
