#include "control/path_tracker/taught_path.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace relazy::control {

double wrap_angle(double a) {
  a = std::fmod(a + std::numbers::pi, 2.0 * std::numbers::pi);
  if (a <= 0.0) a += 2.0 * std::numbers::pi;
  return a - std::numbers::pi;
}

bool TaughtPath::append_edge(const Eigen::Matrix4d& T_k_km1, double speed_mps) {
  if (v_.empty()) return append_pose(0.0, 0.0, 0.0, speed_mps);
  // T_0k = T_0,k-1 * T_{k-1,k} with T_{k-1,k} = inverse(T_{k,k-1}); planar part only.
  const Eigen::Matrix3d C = T_k_km1.topLeftCorner<3, 3>().transpose();  // C_{k-1,k}
  const Eigen::Vector3d r = -C * T_k_km1.topRightCorner<3, 1>();        // r_{k-1}^{k,k-1}
  const PathVertex& p = v_.back();
  const double c = std::cos(p.yaw), s = std::sin(p.yaw);
  const double x = p.x + c * r.x() - s * r.y();
  const double y = p.y + s * r.x() + c * r.y();
  const double yaw = p.yaw + std::atan2(C(1, 0), C(0, 0));
  return append_pose(x, y, yaw, speed_mps);
}

bool TaughtPath::append_pose(double x, double y, double yaw, double speed_mps) {
  if (v_.size() == v_.capacity()) return false;
  PathVertex n;
  n.x = x;
  n.y = y;
  n.speed_mps = speed_mps;
  if (v_.empty()) {
    n.yaw = yaw;
  } else {
    PathVertex& p = v_.back();
    n.yaw = p.yaw + wrap_angle(yaw - p.yaw);  // unwrapped, so differences are small
    const double chord = std::hypot(x - p.x, y - p.y);
    const double dyaw = n.yaw - p.yaw;
    // Arc through both vertices: chord = 2 R sin(dyaw/2), length = R dyaw.
    const double half = 0.5 * dyaw;
    const double len = std::abs(half) < 1e-9 ? chord : chord * half / std::sin(half);
    n.s = p.s + len;
    p.curvature = len > 1e-9 ? dyaw / len : 0.0;  // segment curvature stored at its start
    n.curvature = p.curvature;
  }
  v_.push_back(n);
  return true;
}

std::size_t TaughtPath::segment_at(double s) const {
  if (v_.size() < 2) return 0;
  const auto it = std::upper_bound(v_.begin(), v_.end(), s,
                                   [](double val, const PathVertex& p) { return val < p.s; });
  const auto i = static_cast<std::size_t>(std::max<std::ptrdiff_t>(it - v_.begin() - 1, 0));
  return std::min(i, v_.size() - 2);
}

double TaughtPath::speed_at(double s) const {
  if (v_.empty()) return 0.0;
  if (v_.size() == 1) return v_[0].speed_mps;
  const std::size_t i = segment_at(s);
  const double L = v_[i + 1].s - v_[i].s;
  const double t = L > 0 ? std::clamp((s - v_[i].s) / L, 0.0, 1.0) : 0.0;
  return v_[i].speed_mps + t * (v_[i + 1].speed_mps - v_[i].speed_mps);
}

double TaughtPath::curvature_at(double s) const {
  if (v_.size() < 2) return 0.0;
  return v_[segment_at(s)].curvature;
}

double TaughtPath::max_abs_curvature(double s0, double s1) const {
  if (v_.size() < 2) return 0.0;
  double m = 0.0;
  for (std::size_t i = segment_at(s0); i + 1 < v_.size() && v_[i].s <= s1; ++i) {
    m = std::max(m, std::abs(v_[i].curvature));
  }
  return m;
}

PathProjection TaughtPath::project(double x, double y, double yaw, std::size_t hint,
                                   std::size_t window) const {
  PathProjection best;
  if (v_.size() < 2 || !std::isfinite(x) || !std::isfinite(y) || !std::isfinite(yaw)) return best;
  const std::size_t lo = hint > window ? hint - window : 0;
  const std::size_t hi = std::min(v_.size() - 2, hint + window);
  double best_d2 = 1e300;
  for (std::size_t i = lo; i <= hi; ++i) {
    const PathVertex& a = v_[i];
    const PathVertex& b = v_[i + 1];
    const double dx = b.x - a.x, dy = b.y - a.y;
    const double L2 = dx * dx + dy * dy;
    double t = L2 > 0 ? ((x - a.x) * dx + (y - a.y) * dy) / L2 : 0.0;
    t = std::clamp(t, 0.0, 1.0);
    // Point and tangent on the arc at parameter t (arc length fraction ~ chord fraction).
    const double L = b.s - a.s;
    const double k = a.curvature;
    const double sag =
        0.5 * k * L * L * t * (1.0 - t);  // arc lies right of the chord on a left turn
    const double cy = std::sqrt(L2) > 0 ? 1.0 / std::sqrt(L2) : 0.0;
    const double nx = -dy * cy, ny = dx * cy;  // chord's left normal
    const double px = a.x + t * dx - sag * nx, py = a.y + t * dy - sag * ny;
    const double d2 = (x - px) * (x - px) + (y - py) * (y - py);
    if (d2 < best_d2) {
      best_d2 = d2;
      best.valid = true;
      best.segment = i;
      best.t = t;
      best.s = a.s + t * L;
      best.path_yaw = a.yaw + t * (b.yaw - a.yaw);
      best.curvature = k;
      best.lateral_m = -std::sin(best.path_yaw) * (x - px) + std::cos(best.path_yaw) * (y - py);
      best.heading_rad = wrap_angle(yaw - best.path_yaw);
    }
  }
  return best;
}

}  // namespace relazy::control
