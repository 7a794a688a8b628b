#pragma once
// TeachSession: the work of a teach run (DESIGN.md section 1, "Teach"), shared by the live runtime
// (`relazy run --mode teach`) and the offline tool (`relazy teach`).
//
// Consumes: rectified stereo frames (with optional wheel odometry) and GnssFix, in timestamp
//           order on one clock (the runtime uses CLOCK_MONOTONIC seconds; `relazy teach` the
//           camera's clock, with a capture file's receiver times moved onto it).
// Produces: map vertices, one per VO keyframe, each committed to the MapStore in its own
//           transaction (src/app/map_writer.hpp) — on this thread the moment the keyframe exists,
//           or, with writer_slots > 0 (relazy run), handed to the map writer thread through a
//           fixed queue so that this thread never waits on the disk: landmarks (points in the keyframe's left
//           camera frame, covariances, descriptors), the privileged edge T_{k,k-1} with
//           covariance, the keyframe time, and the GNSS fixes given (add_gnss) since the previous
//           keyframe, i.e. those at times in (t_{k-1}, t_k] when fed in time order (UTM in the
//           map's one zone, set by the first fix). finish() logs the fixes given after the last
//           keyframe with the last vertex. Nothing is made consistent with GNSS and nothing is
//           optimised afterwards: the route can be repeated at once.
// The run exists in the store only from its first vertex on: a teach that stops (or fails) before
// its first keyframe leaves the map as it was, with no empty run.
// Fails softly: a vertex the store refuses, or the writer's queue refuses (full: the disk is
// writer_slots vertices behind), is counted and reported (store_failures(), last_error()); VO
// keeps running, the refused keyframe's fixes wait for the next vertex, and the next vertex's
// privileged edge spans the refused keyframe(s) (their edges composed), so the chain stays true.
// With the writer thread, vertices() counts the vertices handed over and the store's answers
// (route_m, gnss_logged, store failures, last_error) are final after finish().
// GNSS: fixes without a position (fix type none) are not logged; the receiver's horizontal sigma
// is stored as given, 0 when it reported none (map::GnssPoint). At most max_gnss_per_vertex
// fixes per vertex (RepeatSession's cache slots hold that many); later ones are dropped and
// counted (gnss_dropped()).
// Capacity: the vertex, the pending fixes and the writer's slots are reused with capacity fixed
// at construction; VO and MapStore (while writing a vertex, on the writer's thread) allocate on
// their own.
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "estimator/gnss/utm.hpp"
#include "estimator/map/map_store.hpp"
#include "estimator/vision/visual_odometry.hpp"
#include "src/msg/gnss_fix.hpp"
#include "estimator/solver/budget.hpp"
#include "src/app/map_writer.hpp"

namespace relazy::app {

struct TeachSessionConfig {
  vision::VoConfig vo;
  lie::Mat4 T_vehicle_camera = lie::Mat4::Identity();
  std::string source;  // camera URI, recorded with the run
  std::uint32_t max_gnss_per_vertex = 64;
  // 0: vertices are committed on the calling thread; else the map writer thread's queue of this
  // many vertices (<= MapWriter::kMaxSlots; see map_writer.hpp for a full queue).
  std::uint32_t writer_slots = 0;
};

// Teaching into a map that already holds runs adds a route to it, and a later repeat could follow
// either: it is done only on purpose. Returns an empty string when `store` may take a new teach
// run (it holds none, or `append` was asked for), else the message refusing it.
std::string teach_map_refusal(const map::MapStore& store, bool append);

class TeachSession {
 public:
  // Prepares a new teach run in `store` (opened read_write or create); the run is stored with its
  // first vertex (a store that refuses it counts in store_failures(), as a refused vertex does).
  // With writer_slots > 0 the store is the writer thread's from here on.
  TeachSession(const TeachSessionConfig& config, map::MapStore& store,
               const vision::StereoCamera& camera);
  // Calls finish() when it was not called (errors then go to stderr).
  ~TeachSession();
  TeachSession(const TeachSession&) = delete;
  TeachSession& operator=(const TeachSession&) = delete;

  // A fix at time t_s (the frames' clock). It is logged with the next vertex.
  void add_gnss(const msg::GnssFix& fix, double t_s);
  // One frame; true when it became a vertex.
  bool process(const vision::StereoInput& in, vision::VoResult* result = nullptr);
  // The run ends: the fixes given since the last vertex are appended to it (one transaction),
  // and every vertex handed to the writer thread is committed (this waits for it). False when
  // the store refuses the fixes (last_error()). Either way none is pending afterwards: fixes that
  // could not be logged (refused, over the per-vertex limit, or no vertex at all) count in
  // gnss_dropped(). Later add_gnss/process calls continue the run.
  bool finish();

  // The run's id (before the first vertex: the id it will get).
  std::uint32_t run() const { return run_; }
  std::uint32_t vertices() const { return next_index_; }  // stored, or handed to the writer
  // The vertex just stored (after process() returned true, until the next process()).
  const map::Vertex& last_vertex() const { return vertex_; }
  // Length of the route: the translations of the stored privileged edges, m.
  double route_m() const { return writer_->stats().route_m.load(); }
  std::uint64_t gnss_logged() const { return writer_->stats().gnss_logged.load(); }
  // Fixes taken by add_gnss (with a position): each ends logged, dropped, or still pending.
  std::uint64_t gnss_accepted() const { return gnss_accepted_; }
  std::uint64_t gnss_pending() const {
    return pending_.size() + writer_->stats().gnss_waiting.load();  // (+ the writer's queue)
  }
  std::uint64_t gnss_dropped() const {
    return gnss_dropped_ + writer_->stats().gnss_dropped.load();
  }
  // Keyframes that did not become vertices: refused here (no edge, the writer's queue full) or
  // by the store.
  std::uint64_t store_failures() const {
    return store_failures_ + writer_->stats().store_failures.load();
  }
  const std::string& last_error() const {
    return writer_->last_error().empty() ? error_ : writer_->last_error();
  }
  const MapWriter& writer() const { return *writer_; }
  const vision::VisualOdometry& vo() const { return *vo_; }

  // Every solve of a frame is the frame's (solver/budget.hpp); not owned.
  void set_budget(solver::FrameBudget* b) { vo_->set_budget(b); }

 private:

  TeachSessionConfig config_;
  map::MapStore& store_;
  map::RunInfo info_;  // stored by the writer with the first vertex
  std::uint32_t run_ = 0;
  std::uint32_t next_index_ = 0;
  std::unique_ptr<vision::VisualOdometry> vo_;
  gnss::UtmProjection utm_;
  std::vector<map::GnssPoint> pending_;  // fixes since the last vertex (capacity fixed)
  map::Vertex vertex_;                   // reused
  // T_{j,s}: the last keyframe j relative to the last vertex s handed over, when the writer's
  // queue refused j (a store refusal the writer carries itself).
  lie::TransformWithCovariance carry_;
  bool carrying_ = false;
  // Stretches (used + rejected) of the slip statistics last handed to the writer.
  std::uint64_t slip_submitted_ = 0;
  std::uint64_t gnss_dropped_ = 0, store_failures_ = 0, gnss_accepted_ = 0;
  std::string error_;
  std::unique_ptr<MapWriter> writer_;
};

}  // namespace relazy::app
