#pragma once
// LocalizationPipeline: the localization thread's per-message work, built from the configuration
// — shared by `relazy run` (src/app/runtime.cpp, real-time threads) and `relazy replay`
// (src/app/replay.cpp, no threads), so that both construct the estimator and feed it identically
// (the same session configuration, times on the same clock, the same wheel prior). That sameness
// is what makes a replayed estimate bit-identical to the recorded one.
//
// Consumes: GnssFix (add_gnss, in timestamp order, before the frame they precede) and rectified
//           stereo frames with their CLOCK_MONOTONIC time and the wheel odometry current then.
// Produces: per frame, in repeat mode, a msg::LocalizationEstimate (RepeatSession) with its frame's
//           health (FrameHealth: frozen camera, VO disagreeing with the wheels); in teach mode,
//           whether the frame became a map vertex (TeachSession commits it to the MapStore).
// Time: the sessions see CLOCK_MONOTONIC seconds (t_mono * 1e-9) for frames and fixes alike.
// Recording (set_recorder): each input is handed to the InputRecorder just before the estimator
// gets it — fix; wheel prior, frame; then the estimate or vertex it gave — so the log holds what
// was consumed in the order it was consumed. The recorder never blocks or allocates here.
#include <cstdint>
#include <memory>
#include <span>

#include <opencv2/core.hpp>

#include "estimator/map/map_store.hpp"
#include "estimator/map/vertex_cache.hpp"
#include "estimator/solver/budget.hpp"
#include "estimator/vision/stereo_camera.hpp"
#include "src/app/config.hpp"
#include "src/app/frame_health.hpp"
#include "src/app/input_log.hpp"
#include "src/app/input_recorder.hpp"
#include "src/app/repeat_session.hpp"
#include "src/app/teach_session.hpp"
#include "src/msg/gnss_fix.hpp"
#include "src/msg/localization_estimate.hpp"
#include "src/msg/wheel_odometry.hpp"

namespace relazy::app {

enum class RunMode : std::uint8_t { teach, repeat };

// Teach vertices the map writer thread may be behind the localization thread (16 m of teach at
// the 1 m keyframe spacing; see map_writer.hpp for what a full queue does).
inline constexpr std::uint32_t kTeachWriterSlots = 16;
TeachSessionConfig teach_session_config(const RelazyConfig& config);
RepeatSessionConfig repeat_session_config(const RelazyConfig& config);
FrameHealthConfig frame_health_config(const RelazyConfig& config);

struct FrameOutcome {
  bool keyframe = false;               // repeat: a live keyframe; teach: a new map vertex
  msg::LocalizationEstimate estimate;  // repeat only
  std::uint32_t vertex = 0;            // repeat: vertex m; teach: vertices so far
  int vision_inliers = 0;              // repeat keyframes: the localizer's vision inliers
  gnss::PathErrorStatus gnss_status = gnss::PathErrorStatus::too_few_points;  //   its GNSS term
  VertexRecord teach_vertex;            // teach, when keyframe: the vertex just stored
  msg::MonoNs teach_vertex_t_mono = 0;  //   and its keyframe's time
  // The frame budget (set_frame_budget): solves its deadline stopped, and whether the frame
  // ended after its deadline all the same.
  int solves_cut = 0;
  bool over_budget = false;
  // Repeat: map reads of this frame that missed map.read_deadline_ms (recorded as a misses
  // record; the keyframe localized against the vertices that were cached).
  int map_misses = 0;
};

class LocalizationPipeline {
 public:
  // Teach: starts a new teach run in `store` (create / read_write). Repeat: follows `teach_run`,
  // reading vertices from `store` on this thread or through `loader` (the runtime's MapIoThread;
  // the estimates are the same either way). `store` and `loader` must outlive the pipeline.
  // Throws std::runtime_error (map, camera mismatch).
  LocalizationPipeline(const RelazyConfig& config, RunMode mode, map::MapStore& store,
                       std::uint32_t teach_run, const vision::StereoCamera& camera,
                       map::VertexLoader* loader = nullptr);

  // Records every input and result from now on (nullptr: stop). Not owned.
  void set_recorder(InputRecorder* recorder) { recorder_ = recorder; }

  // A live camera's frames: each frame's solves stop budget_ns after its processing began
  // (localization.frame_budget_ms; solver/budget.hpp), each cut is counted in the FrameOutcome
  // and recorded (a cuts record before the frame's). From the start of processing, not from the
  // capture: the camera's own delivery time is not the localization's to save (relazy-sim's
  // renderer takes ~80 ms), and a live camera's queue is kept to the newest frame anyway.
  // 0: no deadline (recorded sources and replay: every solve runs to convergence, so the
  // estimates do not depend on the machine).
  void set_frame_budget(std::int64_t budget_ns) { budget_ns_ = budget_ns; }
  // Replay: the recorded frame with this sequence number stops its solves where the cuts say
  // (the next frame processed, if it is that frame; otherwise they are dropped).
  void replay_cuts(std::uint32_t sequence, std::span<const solver::SolveCut> cuts);
  // Replay: the recorded frame with this sequence number misses the map reads the record names
  // (the next frame processed, if it is that frame; otherwise they are dropped). Repeat only.
  void replay_misses(std::uint32_t sequence, std::span<const map::VertexMiss> misses);

  void add_gnss(const msg::GnssFix& fix);
  // One frame: `frame` gives its times (t_mono is the estimator's clock), `left`/`right` its
  // pixels; `wheel` the latest valid wheel odometry, or nullptr.
  FrameOutcome process(const msg::StereoFrame& frame, const cv::Mat& left, const cv::Mat& right,
                       const msg::WheelOdometry* wheel);

  RunMode mode() const { return mode_; }
  TeachSession* teach() { return teach_.get(); }
  RepeatSession* repeat() { return repeat_.get(); }
  const TeachSession* teach() const { return teach_.get(); }
  const RepeatSession* repeat() const { return repeat_.get(); }
  // The session's VO's slip model, as refined so far (localization thread only).
  const vision::SlipCalibrator& slip_calibration() const {
    return teach_ ? teach_->vo().slip_calibration() : repeat_->vo().slip_calibration();
  }

 private:
  RunMode mode_;
  InputRecorder* recorder_ = nullptr;
  std::unique_ptr<TeachSession> teach_;
  std::unique_ptr<RepeatSession> repeat_;
  FrameHealth health_;
  solver::FrameBudget budget_;  // shared by every solve of a frame (the sessions' solvers)
  std::int64_t budget_ns_ = 0;
  std::uint32_t replay_sequence_ = 0;  // the frame budget_ holds replayed cuts for
  bool have_replay_cuts_ = false;
  std::uint32_t replay_misses_sequence_ = 0;  // the frame the repeat session holds misses for
  bool have_replay_misses_ = false;
  KeyframeReport report_;  // repeat: the last keyframe's details (FrameOutcome's diagnostics)  //
                           // repeat: frozen camera, VO vs wheels (estimate.health)
};

}  // namespace relazy::app
