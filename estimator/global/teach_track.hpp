#pragma once
// The teach run's UTM track as a navsat_transform + EKF user would have recorded it while
// teaching (issue 11's global-frame baseline): GlobalFilter run causally over the taught
// vertices' odometry edges and the GNSS fixes logged with them, each vertex given the filter's
// pose and covariance once it had one.
//
// In:  the vertices in order, each with its time and the odometry motion into it (the vertex in
//      the previous vertex's vehicle frame, planar, with its covariance; a vertex without an
//      edge — VO lost while teaching — is an unknown motion of kUnknownMotion); the fixes in time
//      order (UTM antenna positions with 1-σ), the antenna's lever arm in the vehicle frame.
// Out: a planar UTM pose [x, y, ψ] and its covariance per vertex. The filter initialises its
//      heading from the GNSS course (global_filter.hpp); the vertices before that get the first
//      tracked vertex's pose carried back along their edges (dead reckoning, as a user's map
//      would show them) and its covariance.
// A fix between vertices k−1 and k is applied at vertex k with the antenna where it was at the
// fix's time: the edge interpolated linearly in time. Fixes outside the vertices' times (by more
// than kMaxExtrapolationS) are not used. Runs once, before a repeat: allocates nothing itself.
#include <span>

#include "estimator/global/global_filter.hpp"

namespace relazy::global {

struct TrackVertex {
  double t_s = 0.0;
  bool has_edge = false;  // false for the first vertex, or when the teach had no motion for it
  Vec3 d = Vec3::Zero();  // this vertex in the previous vertex's frame
  Mat3 Q = Mat3::Zero();
};

struct TrackFix {
  double t_s = 0.0;
  Vec2 z = Vec2::Zero();  // antenna, UTM easting/northing
  double sigma_m = 0.0;
};

struct TeachTrackReport {
  int fixes_used = 0, fixes_gated = 0, fixes_skipped = 0;
  int fixes_startup = 0;  // held for the heading initialisation (the one completing it is used)
  int first_tracked_vertex = -1;  // -1: the filter never had a pose (too few fixes)
};

constexpr double kMaxExtrapolationS = 0.5;
// What a vertex without an edge moved: 2 m and 0.5 rad (1 σ), as LocalizationChain assumes.
Mat3 unknown_motion();

// The antenna's position in the vehicle frame at time t, given the vehicle pose at t relative to
// the reference frame: where the filter must put the lever arm for a fix taken at t.
inline Vec2 antenna_in_reference(const Vec3& T_ref_vehicle_t, const Vec2& lever) {
  return compose(T_ref_vehicle_t, Vec3(lever.x(), lever.y(), 0.0)).head<2>();
}

// Fills poses[k], covs[k] for every vertex (sizes equal to vertices'). False when no vertex got
// a pose (report->first_tracked_vertex = -1): the outputs then hold no UTM track.
bool teach_utm_track(std::span<const TrackVertex> vertices, std::span<const TrackFix> fixes,
                     const Vec2& lever, const GlobalFilterConfig& config, std::span<Vec3> poses,
                     std::span<Mat3> covs, TeachTrackReport* report = nullptr);

}  // namespace relazy::global
