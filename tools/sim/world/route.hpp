#pragma once
// Route: the taught path of a scenario (lines and arcs from a start pose), sampled densely by
// arc length. The autopilot follows it during teach; tests measure the true path-tracking error
// of a repeat against it.
#include <cstddef>
#include <vector>

#include "tools/sim/world/scenario.hpp"

namespace relazy::sim {

// Where a point lies relative to the route.
struct RouteProjection {
  double s = 0.0;        // arc length of the closest route point
  double lateral = 0.0;  // signed distance, > 0 left of the route direction
  double heading = 0.0;  // route direction at s
};

class Route {
 public:
  // spacing_m: sampling step along the route.
  Route(const Pose2& start, const std::vector<RouteSegment>& segments, double spacing_m = 0.02);

  double length() const { return length_; }
  // Pose on the route at arc length s (clamped to [0, length]); yaw is the route direction.
  Pose2 at(double s) const;
  // Closest route point to (x, y). Searches the whole route, or only s_hint +- window_m when
  // window_m > 0 (routes that come close to themselves).
  RouteProjection project(double x, double y, double s_hint = 0.0, double window_m = -1.0) const;
  const std::vector<Pose2>& samples() const { return samples_; }
  double spacing() const { return spacing_; }

 private:
  std::vector<Pose2> samples_;
  double spacing_;
  double length_ = 0.0;
};

}  // namespace relazy::sim
