#pragma once
// An analytic test route of straights and circular arcs: sampled into teach vertices, and an
// independent signed distance for measuring the tracker (no use of TaughtPath's geometry).
#include <algorithm>
#include <cmath>
#include <vector>

namespace relazy::test {

struct RouteSegment {
  double length;     // m
  double curvature;  // 1/m, left positive
};

struct RoutePose {
  double x, y, yaw;
};

class Route {
 public:
  explicit Route(std::vector<RouteSegment> segs) : segs_(std::move(segs)) {
    RoutePose p{0, 0, 0};
    for (const auto& s : segs_) {
      starts_.push_back(p);
      p = advance(p, s, s.length);
    }
    end_ = p;
  }
  double length() const {
    double L = 0;
    for (const auto& s : segs_) L += s.length;
    return L;
  }
  RoutePose at(double s) const {
    for (std::size_t i = 0; i < segs_.size(); ++i) {
      if (s <= segs_[i].length || i + 1 == segs_.size())
        return advance(starts_[i], segs_[i], std::min(s, segs_[i].length));
      s -= segs_[i].length;
    }
    return end_;
  }
  double curvature_at(double s) const {
    for (const auto& g : segs_) {
      if (s <= g.length) return g.curvature;
      s -= g.length;
    }
    return segs_.back().curvature;
  }
  // Signed distance (left of the route positive) from (x, y) to the nearest segment.
  double signed_distance(double x, double y) const {
    double best = 1e300, sign = 1;
    for (std::size_t i = 0; i < segs_.size(); ++i) {
      const RoutePose a = starts_[i];
      const auto& g = segs_[i];
      double d, sg;
      if (std::abs(g.curvature) < 1e-12) {
        const double c = std::cos(a.yaw), s = std::sin(a.yaw);
        const double u = std::clamp((x - a.x) * c + (y - a.y) * s, 0.0, g.length);
        const double px = a.x + u * c, py = a.y + u * s;
        d = std::hypot(x - px, y - py);
        sg = (-(x - px) * s + (y - py) * c) >= 0 ? 1 : -1;
      } else {
        const double R = 1.0 / g.curvature;  // signed
        const double cx = a.x - R * std::sin(a.yaw), cy = a.y + R * std::cos(a.yaw);
        const double ang0 = std::atan2(a.y - cy, a.x - cx);
        double ang = std::atan2(y - cy, x - cx) - ang0;
        const double span = g.length * g.curvature;  // signed sweep
        // bring ang into the sweep's direction
        while (span > 0 && ang < -1e-9) ang += 2 * M_PI;
        while (span < 0 && ang > 1e-9) ang -= 2 * M_PI;
        const double frac = ang / span;
        if (frac >= 0 && frac <= 1) {
          const double r = std::hypot(x - cx, y - cy);
          d = std::abs(r - std::abs(R));
          // left of the path is towards the centre on a left turn
          sg = (g.curvature > 0) == (r < std::abs(R)) ? 1 : -1;
        } else {
          const RoutePose e = advance(a, g, g.length);
          const double d0 = std::hypot(x - a.x, y - a.y), d1 = std::hypot(x - e.x, y - e.y);
          d = std::min(d0, d1);
          sg = 1;
        }
      }
      if (d < best) {
        best = d;
        sign = sg;
      }
    }
    return sign * best;
  }
  std::size_t segments() const { return segs_.size(); }

 private:
  static RoutePose advance(RoutePose p, const RouteSegment& g, double s) {
    if (std::abs(g.curvature) < 1e-12)
      return {p.x + s * std::cos(p.yaw), p.y + s * std::sin(p.yaw), p.yaw};
    const double R = 1.0 / g.curvature;
    const double th = p.yaw + s * g.curvature;
    return {p.x + R * (std::sin(th) - std::sin(p.yaw)), p.y - R * (std::cos(th) - std::cos(p.yaw)),
            th};
  }
  std::vector<RouteSegment> segs_;
  std::vector<RoutePose> starts_;
  RoutePose end_{};
};

}  // namespace relazy::test
