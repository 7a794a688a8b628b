#include "estimator/gnss/gnss_window.hpp"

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
