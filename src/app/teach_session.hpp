#pragma once
// TeachSession: the localization thread's work during a teach run (DESIGN.md section 1, "Teach").
//
// Consumes: rectified stereo frames (with optional wheel odometry) and GnssFix, in timestamp
//           order on one clock (the runtime uses CLOCK_MONOTONIC seconds).
// Produces: map vertices, one per VO keyframe, each committed to the MapStore in its own
//           transaction the moment the keyframe exists: landmarks (points in the keyframe's left
//           camera frame, covariances, descriptors), the privileged edge T_{k,k-1} with
//           covariance, the keyframe time, and the GNSS fixes received since the previous
//           keyframe (UTM in the map's one zone, set by the first fix). Nothing is made consistent
//           with GNSS and nothing is optimised afterwards: the route can be repeated at once.
// Fails softly: a vertex the store refuses is counted and reported (last_error()); VO keeps
// running. Fixes without a position (quality 0) are not logged.
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "estimator/gnss/utm.hpp"
#include "estimator/map/map_store.hpp"
#include "estimator/vision/visual_odometry.hpp"
#include "src/msg/gnss_fix.hpp"

namespace relazy::app {

struct TeachSessionConfig {
  vision::VoConfig vo;
  lie::Mat4 T_vehicle_camera = lie::Mat4::Identity();
  std::string source;              // camera URI, recorded with the run
  std::uint32_t max_gnss_per_vertex = 64;
};

class TeachSession {
 public:
  // Starts a new teach run in `store` (opened read_write or create). Throws std::runtime_error.
  TeachSession(const TeachSessionConfig& config, map::MapStore& store,
               const vision::StereoCamera& camera);
  ~TeachSession();
  TeachSession(const TeachSession&) = delete;
  TeachSession& operator=(const TeachSession&) = delete;

  void add_gnss(const msg::GnssFix& fix, double t_s);
  // One frame; true when it became a vertex.
  bool process(const vision::StereoInput& in, vision::VoResult* result = nullptr);

  std::uint32_t run() const { return run_; }
  std::uint32_t vertices() const { return next_index_; }
  std::uint64_t gnss_logged() const { return gnss_logged_; }
  std::uint64_t store_failures() const { return store_failures_; }
  const std::string& last_error() const { return error_; }
  const vision::VisualOdometry& vo() const { return *vo_; }

 private:
  TeachSessionConfig config_;
  map::MapStore& store_;
  std::uint32_t run_ = 0;
  std::uint32_t next_index_ = 0;
  std::unique_ptr<vision::VisualOdometry> vo_;
  gnss::UtmProjection utm_;
  std::vector<map::GnssPoint> pending_;  // fixes since the last vertex (capacity fixed)
  map::Vertex vertex_;                   // reused
  std::uint64_t gnss_logged_ = 0, store_failures_ = 0;
  std::string error_;
};

}  // namespace relazy::app
