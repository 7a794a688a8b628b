#include "estimator/global/teach_track.hpp"

namespace relazy::global {

Mat3 unknown_motion() {
  return Eigen::Vector3d(4.0, 4.0, 0.25).asDiagonal();
}

bool teach_utm_track(std::span<const TrackVertex> vertices, std::span<const TrackFix> fixes,
                     const Vec2& lever, const GlobalFilterConfig& config, std::span<Vec3> poses,
                     std::span<Mat3> covs, TeachTrackReport* report) {
  TeachTrackReport rep;
  const std::size_t n = vertices.size();
  if (n == 0 || poses.size() != n || covs.size() != n) {
    if (report) *report = rep;
    return false;
  }
  GlobalFilter filter(config);
  std::size_t j = 0;
  while (j < fixes.size() && fixes[j].t_s < vertices[0].t_s - kMaxExtrapolationS) {
    ++rep.fixes_skipped;
    ++j;
  }
  // Odometry pose of each vertex in vertex 0's frame, for the vertices before the first pose;
  // kept in `poses` until then (overwritten as the filter tracks).
  Vec3 odometry = Vec3::Zero();
  Vec3 odometry_first = Vec3::Zero();
  for (std::size_t k = 0; k < n; ++k) {
    const TrackVertex& v = vertices[k];
    if (k > 0) {
      const Vec3 d = v.has_edge ? v.d : Vec3::Zero();
      const Mat3 Q = v.has_edge ? v.Q : unknown_motion();
      filter.predict(d, Q);
      odometry = compose(odometry, d);
    }
    const double t_prev = k > 0 ? vertices[k - 1].t_s : v.t_s;
    const Vec3 prev_in_k = k > 0 && v.has_edge ? between(v.d, Vec3::Zero()) : Vec3::Zero();
    while (j < fixes.size() && fixes[j].t_s <= v.t_s) {
      const TrackFix& f = fixes[j++];
      // The vehicle at the fix's time in vertex k's frame: the edge interpolated in time.
      const double b = f.t_s > t_prev && v.t_s > t_prev ? (v.t_s - f.t_s) / (v.t_s - t_prev) : 0.0;
      const Vec2 antenna = antenna_in_reference(b * prev_in_k, lever);
      const UpdateResult r = filter.update(f.z, f.sigma_m, antenna);
      if (r.status == UpdateStatus::used || r.status == UpdateStatus::initialised)
        ++rep.fixes_used;
      else if (r.status == UpdateStatus::gated)
        ++rep.fixes_gated;
      else if (r.status == UpdateStatus::waiting)
        ++rep.fixes_startup;
    }
    if (filter.tracking()) {
      if (rep.first_tracked_vertex < 0) {
        rep.first_tracked_vertex = static_cast<int>(k);
        odometry_first = odometry;
      }
      poses[k] = filter.x();
      covs[k] = filter.P();
    } else {
      poses[k] = odometry;
    }
  }
  rep.fixes_skipped += static_cast<int>(fixes.size() - j);
  if (report) *report = rep;
  if (rep.first_tracked_vertex < 0) return false;
  // The vertices before the first pose: carried back from it along the odometry.
  const auto first = static_cast<std::size_t>(rep.first_tracked_vertex);
  for (std::size_t k = 0; k < first; ++k) {
    poses[k] = compose(poses[first], between(odometry_first, poses[k]));
    covs[k] = covs[first];
  }
  return true;
}

}  // namespace relazy::global
