#pragma once
// GnssWindow: a fixed-capacity window of planar GNSS points (UTM x, y, time, σ, fix type), recalled
// by distance along the path (paper, section III-B; DESIGN.md section 4, step 1).
//
// In:  teach points with their signed distance s along the teach edges from the map vertex m
//      (recall_teach), or live fixes with the repeat odometry's distance travelled (push_live /
//      trim_live).
// Out: the points of one window, in time order, for fit_window() in path_error.hpp.
//
// Capacity is a compile-time constant; nothing allocates. A teach recall that finds more than
// kCapacity points keeps the kCapacity nearest the vertex; a live window that fills up drops its
// oldest point. Both report it through truncated().
#include <array>
#include <limits>
#include <span>

#include "src/msg/gnss_fix.hpp"

namespace relazy::gnss {

struct GnssPoint {
  double t = 0.0;  // receiver time, s (one time base for teach and live windows of one map)
  double x = 0.0;  // UTM easting, m
  double y = 0.0;  // UTM northing, m
  double sigma = std::numeric_limits<double>::quiet_NaN();  // 1-σ horizontal, m; NaN: unknown
  msg::FixType fix = msg::FixType::none;
  // Distance along the path, m. Teach: signed distance from the map vertex measured along the teach
  // edges (negative before the vertex). Live: repeat odometry's distance travelled (non-decreasing,
  // also while reversing).
  double s = 0.0;
};

// Ranks fix types by position quality, 0 (no position) .. 5 (RTK fixed), so that a configured
// minimum can be compared. `manual` and `dead_reckoning` rank 0: they carry no GNSS information.
int fix_quality_rank(msg::FixType t);

// Distance along the teach path at time t, from the teach vertices' times (ascending) and their
// distances along the path (the cumulative lengths of the privileged edges' translations),
// interpolated linearly in time between vertices and extrapolated at the ends with the nearest
// edge's speed. With a single vertex, every time maps to its distance. Sets each fix's s to this
// distance minus s_origin (the map vertex m's distance), ready for recall_teach().
double path_distance_at(double t, std::span<const double> vertex_t,
                        std::span<const double> vertex_s);
void assign_path_distance(std::span<GnssPoint> fixes, std::span<const double> vertex_t,
                          std::span<const double> vertex_s, double s_origin);

class GnssWindow {
 public:
  static constexpr int kCapacity = 128;

  void clear() {
    size_ = 0;
    truncated_ = false;
  }

  // Teach window: the points of `points` with |s| <= half_width, sorted by time.
  void recall_teach(std::span<const GnssPoint> points, double half_width);

  // Live window: appends a fix (time order expected; a point older than the newest is inserted in
  // place), then drops the points more than `width` behind it in distance travelled.
  void push_live(const GnssPoint& p, double width);
  // Live window: drops the points with s < s_now - width (call with the keyframe's odometry
  // distance before fitting).
  void trim_live(double s_now, double width);

  int size() const { return size_; }
  bool empty() const { return size_ == 0; }
  const GnssPoint& operator[](int i) const { return points_[static_cast<std::size_t>(i)]; }
  std::span<const GnssPoint> points() const {
    return {points_.data(), static_cast<std::size_t>(size_)};
  }
  // True when points were dropped for lack of capacity since the last clear().
  bool truncated() const { return truncated_; }

 private:
  void insert_sorted_by_time(const GnssPoint& p);
  void erase_front(int n);

  std::array<GnssPoint, kCapacity> points_{};
  int size_ = 0;
  bool truncated_ = false;
};

}  // namespace relazy::gnss
