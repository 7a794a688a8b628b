#pragma once
// TaughtPath: the teach run's vertices as planar poses in one local frame (vertex 0's), built
// by composing the privileged edges, with arc length, taught speed and curvature per vertex.
// Only local consistency matters (the tracker looks a few metres around the robot), which is
// exactly what composed teach edges give.
//
// Between vertices the path is a circular arc through both vertices (constant curvature from
// the heading change), so the reference is continuous in position *and* heading; the chord
// would be 6 mm off a 5 m-radius turn with 0.5 m spacing.
//
// Capacity is fixed at construction (a window of vertices, refilled outside the motor loop).
#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

namespace relazy::control {

struct PathVertex {
  double x = 0.0, y = 0.0, yaw = 0.0;  // pose of the teach vehicle frame in the path frame
  double s = 0.0;                      // arc length from vertex 0
  double speed_mps = 0.0;              // taught speed at this vertex
  double curvature = 0.0;              // 1/m, left turns positive
};

// Closest point of the path to a pose. valid is false when there is none: fewer than two
// vertices, or a pose that is not finite (never "zero error at the start of the path").
struct PathProjection {
  bool valid = false;
  std::size_t segment = 0;  // between vertex `segment` and `segment + 1`
  double t = 0.0;           // 0..1 along it
  double s = 0.0;
  double lateral_m = 0.0;    // vehicle left of the path: positive
  double heading_rad = 0.0;  // vehicle yaw minus path yaw, wrapped to (-pi, pi]
  double curvature = 0.0;    // of the segment
  double path_yaw = 0.0;
};

class TaughtPath {
 public:
  explicit TaughtPath(std::size_t capacity) { v_.reserve(capacity); }

  void clear() { v_.clear(); }
  // Appends vertex k given the privileged edge T_{k,k-1} (points in k-1 into k). The first
  // call places vertex 0 at the origin (its edge is ignored). false when full.
  bool append_edge(const Eigen::Matrix4d& T_k_km1, double speed_mps);
  // Appends a vertex by its planar pose in the path frame. false when full.
  bool append_pose(double x, double y, double yaw, double speed_mps);

  std::size_t size() const { return v_.size(); }
  const PathVertex& vertex(std::size_t i) const { return v_[i]; }
  double length() const { return v_.empty() ? 0.0 : v_.back().s; }

  // Projects (x, y, yaw) onto the path, searching segments within `window` of `hint`.
  PathProjection project(double x, double y, double yaw, std::size_t hint,
                         std::size_t window = 16) const;
  // Interpolated along the path at arc length s (clamped to the ends).
  double speed_at(double s) const;
  double curvature_at(double s) const;
  // Largest |curvature| over [s0, s1].
  double max_abs_curvature(double s0, double s1) const;

 private:
  std::size_t segment_at(double s) const;
  std::vector<PathVertex> v_;
};

double wrap_angle(double a);

}  // namespace relazy::control
