#include "tools/sim/world/route.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace relazy::sim {
namespace {

double wrap(double a) {
  return std::remainder(a, 2.0 * M_PI);
}

// Exact pose after travelling distance d along a segment from p.
Pose2 advance(const Pose2& p, const RouteSegment& seg, double d) {
  if (seg.kind == RouteSegment::Kind::line) {
    return {p.x + d * std::cos(p.yaw), p.y + d * std::sin(p.yaw), p.yaw};
  }
  const double k = std::copysign(1.0 / seg.radius_m, seg.angle_rad);  // curvature
  const double dth = k * d;
  // Chord of the arc: centre at p + (1/k) * left normal.
  return {p.x + (std::sin(p.yaw + dth) - std::sin(p.yaw)) / k,
          p.y - (std::cos(p.yaw + dth) - std::cos(p.yaw)) / k, wrap(p.yaw + dth)};
}

double segment_length(const RouteSegment& seg) {
  return seg.kind == RouteSegment::Kind::line ? seg.length_m
                                              : seg.radius_m * std::abs(seg.angle_rad);
}

}  // namespace

Route::Route(const Pose2& start, const std::vector<RouteSegment>& segments, double spacing_m)
    : spacing_(spacing_m) {
  for (const auto& seg : segments) length_ += segment_length(seg);
  const auto n = static_cast<std::size_t>(std::ceil(length_ / spacing_)) + 1;
  samples_.reserve(n);
  Pose2 seg_start = start;
  double seg_s0 = 0.0;
  std::size_t k = 0;
  for (const auto& seg : segments) {
    const double L = segment_length(seg);
    for (; k < n; ++k) {
      const double s = std::min(static_cast<double>(k) * spacing_, length_);
      if (s > seg_s0 + L + 1e-12) break;
      samples_.push_back(advance(seg_start, seg, s - seg_s0));
    }
    seg_start = advance(seg_start, seg, L);
    seg_s0 += L;
  }
  while (samples_.size() < n) samples_.push_back(seg_start);
}

Pose2 Route::at(double s) const {
  s = std::clamp(s, 0.0, length_);
  const double f = s / spacing_;
  const auto i = std::min(static_cast<std::size_t>(f), samples_.size() - 1);
  if (i + 1 >= samples_.size()) return samples_.back();
  // Sample i sits at i * spacing, the last one at the route length (a shorter last interval).
  const double s0 = static_cast<double>(i) * spacing_;
  const double s1 = std::min(s0 + spacing_, length_);
  const double u = s1 > s0 ? std::clamp((s - s0) / (s1 - s0), 0.0, 1.0) : 0.0;
  const Pose2& a = samples_[i];
  const Pose2& b = samples_[i + 1];
  return {a.x + u * (b.x - a.x), a.y + u * (b.y - a.y), wrap(a.yaw + u * wrap(b.yaw - a.yaw))};
}

RouteProjection Route::project(double x, double y, double s_hint, double window_m) const {
  std::size_t lo = 0, hi = samples_.size() - 1;
  if (window_m > 0.0) {
    lo = static_cast<std::size_t>(std::max(0.0, (s_hint - window_m) / spacing_));
    hi = std::min(hi, static_cast<std::size_t>(std::max(0.0, (s_hint + window_m) / spacing_)));
  }
  // Closest segment between consecutive samples.
  double best = std::numeric_limits<double>::infinity();
  RouteProjection out;
  for (std::size_t i = lo; i < hi || i == lo; ++i) {
    const Pose2& a = samples_[i];
    const Pose2& b = samples_[std::min(i + 1, samples_.size() - 1)];
    const double ex = b.x - a.x, ey = b.y - a.y;
    const double L2 = ex * ex + ey * ey;
    const double u = L2 > 0 ? std::clamp(((x - a.x) * ex + (y - a.y) * ey) / L2, 0.0, 1.0) : 0.0;
    const double px = a.x + u * ex, py = a.y + u * ey;
    const double d2 = (x - px) * (x - px) + (y - py) * (y - py);
    if (d2 < best) {
      best = d2;
      const double heading = L2 > 0 ? std::atan2(ey, ex) : a.yaw;
      out.s = static_cast<double>(i) * spacing_ + u * std::sqrt(L2);
      out.heading = heading;
      // Left of the direction is positive: cross(direction, point - foot).
      out.lateral = std::cos(heading) * (y - py) - std::sin(heading) * (x - px);
    }
    if (i >= hi) break;
  }
  out.s = std::min(out.s, length_);
  return out;
}

}  // namespace relazy::sim
