#include "estimator/gnss/gnss_window.hpp"

#include <algorithm>
#include <cmath>

namespace relazy::gnss {

int fix_quality_rank(msg::FixType t) {
  switch (t) {
    case msg::FixType::none:
    case msg::FixType::dead_reckoning:
    case msg::FixType::manual:
      return 0;
    case msg::FixType::single:
      return 1;
    case msg::FixType::dgps:
      return 2;
    case msg::FixType::ppp:
      return 3;
    case msg::FixType::rtk_float:
      return 4;
    case msg::FixType::rtk_fixed:
    case msg::FixType::simulated:
      return 5;
  }
  return 0;
}

double path_distance_at(double t, std::span<const double> vertex_t,
                        std::span<const double> vertex_s) {
  const std::size_t n = std::min(vertex_t.size(), vertex_s.size());
  if (n == 0) return 0.0;
  if (n == 1) return vertex_s[0];
  // The edge [k, k+1] containing t (binary search), or the first / last edge to extrapolate.
  std::size_t lo = 0, hi = n - 1;
  while (hi - lo > 1) {
    const std::size_t mid = (lo + hi) / 2;
    if (vertex_t[mid] <= t) {
      lo = mid;
    } else {
      hi = mid;
    }
  }
  const double dt = vertex_t[hi] - vertex_t[lo];
  if (!(dt > 0.0)) return vertex_s[lo];
  return vertex_s[lo] + (vertex_s[hi] - vertex_s[lo]) * (t - vertex_t[lo]) / dt;
}

void assign_path_distance(std::span<GnssPoint> fixes, std::span<const double> vertex_t,
                          std::span<const double> vertex_s, double s_origin) {
  for (GnssPoint& p : fixes) p.s = path_distance_at(p.t, vertex_t, vertex_s) - s_origin;
}

void GnssWindow::insert_sorted_by_time(const GnssPoint& p) {
  // Fixes arrive in time order, so this is an append in the common case.
  int i = size_;
  while (i > 0 && points_[static_cast<std::size_t>(i - 1)].t > p.t) {
    points_[static_cast<std::size_t>(i)] = points_[static_cast<std::size_t>(i - 1)];
    --i;
  }
  points_[static_cast<std::size_t>(i)] = p;
  ++size_;
}

void GnssWindow::erase_front(int n) {
  if (n <= 0) return;
  for (int i = n; i < size_; ++i) {
    points_[static_cast<std::size_t>(i - n)] = points_[static_cast<std::size_t>(i)];
  }
  size_ -= n;
}

void GnssWindow::recall_teach(std::span<const GnssPoint> points, double half_width) {
  clear();
  for (const GnssPoint& p : points) {
    if (!(std::abs(p.s) <= half_width)) continue;
    if (size_ < kCapacity) {
      insert_sorted_by_time(p);
      continue;
    }
    // Full: keep the kCapacity points nearest the vertex.
    truncated_ = true;
    int far = 0;
    for (int i = 1; i < size_; ++i) {
      if (std::abs(points_[static_cast<std::size_t>(i)].s) >
          std::abs(points_[static_cast<std::size_t>(far)].s)) {
        far = i;
      }
    }
    if (std::abs(p.s) >= std::abs(points_[static_cast<std::size_t>(far)].s)) continue;
    for (int i = far + 1; i < size_; ++i) {
      points_[static_cast<std::size_t>(i - 1)] = points_[static_cast<std::size_t>(i)];
    }
    --size_;
    insert_sorted_by_time(p);
  }
}

void GnssWindow::push_live(const GnssPoint& p, double width) {
  if (size_ == kCapacity) {
    truncated_ = true;
    erase_front(1);
  }
  insert_sorted_by_time(p);
  trim_live(points_[static_cast<std::size_t>(size_ - 1)].s, width);
}

void GnssWindow::trim_live(double s_now, double width) {
  // Points are in time order and s is non-decreasing in time, so the stale ones are a prefix.
  int n = 0;
  while (n < size_ && points_[static_cast<std::size_t>(n)].s < s_now - width) ++n;
  erase_front(n);
}

}  // namespace relazy::gnss
