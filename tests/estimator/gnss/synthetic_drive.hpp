#pragma once
// Synthetic teach and live GNSS windows whose truth is known: a vehicle following a straight line
// or a circular arc at constant speed, forwards or in reverse, with an antenna lever arm, and fixes
// with optional bias, Gaussian noise and gross outliers.
#include <Eigen/Core>
#include <cmath>
#include <random>
#include <vector>

#include "estimator/gnss/gnss_window.hpp"

namespace relazy::gnss::test {

struct Pose2 {
  Eigen::Vector2d p;  // vehicle origin in UTM
  double theta;       // vehicle x axis from east towards north
};

// Constant speed along a straight line or an arc (curvature 0: straight). `direction` −1 means the
// vehicle drives backwards: its velocity is opposite to its x axis.
struct Drive {
  Eigen::Vector2d p0{500000.0, 5000000.0};  // path point at t = t0
  double heading0 = 0.0;                    // direction of travel at t0
  double speed = 1.0;                       // m/s, > 0
  double curvature = 0.0;                   // 1/m, left turns positive (along the travel direction)
  double t0 = 0.0;
  int direction = 1;

  // Path point and direction of travel at t.
  Eigen::Vector2d position(double t) const {
    const double u = speed * (t - t0);  // arc length
    if (std::abs(curvature) < 1e-12) {
      return p0 + u * Eigen::Vector2d(std::cos(heading0), std::sin(heading0));
    }
    const double a = curvature * u;
    const double r = 1.0 / curvature;
    // Centre of curvature on the left of the travel direction.
    const Eigen::Vector2d c = p0 + r * Eigen::Vector2d(-std::sin(heading0), std::cos(heading0));
    return c + r * Eigen::Vector2d(std::sin(heading0 + a), -std::cos(heading0 + a));
  }
  double travel_heading(double t) const { return heading0 + curvature * speed * (t - t0); }
  Pose2 pose(double t) const {
    const double th = travel_heading(t) + (direction < 0 ? M_PI : 0.0);
    return {position(t), th};
  }
};

struct FixModel {
  Eigen::Vector3d lever = Eigen::Vector3d::Zero();  // antenna in the vehicle frame
  Eigen::Vector2d bias = Eigen::Vector2d::Zero();   // added to every fix
  double sigma = 0.02;                              // reported 1-σ
  double noise = 0.0;                               // actual noise std-dev per axis
  double outlier_probability = 0.0;
  double outlier_min = 1.0, outlier_max = 5.0;  // outlier displacement, m
  double rate_hz = 10.0;
  double phase_s = 0.037;  // fix times are offset from the keyframe times
};

inline GnssPoint make_fix(const Drive& d, double t, double s, const FixModel& m,
                          std::mt19937_64* rng) {
  const Pose2 v = d.pose(t);
  const Eigen::Vector2d lever(m.lever.x(), m.lever.y());
  Eigen::Matrix2d C;
  C << std::cos(v.theta), -std::sin(v.theta), std::sin(v.theta), std::cos(v.theta);
  Eigen::Vector2d a = v.p + C * lever + m.bias;
  if (rng != nullptr) {
    std::normal_distribution<double> n(0.0, 1.0);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    a += m.noise * Eigen::Vector2d(n(*rng), n(*rng));
    if (u(*rng) < m.outlier_probability) {
      const double r = m.outlier_min + (m.outlier_max - m.outlier_min) * u(*rng);
      const double phi = 2.0 * M_PI * u(*rng);
      a += r * Eigen::Vector2d(std::cos(phi), std::sin(phi));
    }
  }
  GnssPoint p;
  p.t = t;
  p.x = a.x();
  p.y = a.y();
  p.sigma = m.sigma;
  p.fix = msg::FixType::rtk_fixed;
  p.s = s;
  return p;
}

// Teach fixes logged within ±half_width of the vertex at time t_m (s: signed distance along the
// path from the vertex).
inline std::vector<GnssPoint> teach_fixes(const Drive& d, double t_m, double half_width,
                                          const FixModel& m, std::mt19937_64* rng) {
  std::vector<GnssPoint> out;
  const double dt = 1.0 / m.rate_hz;
  const double span = (half_width + 0.5) / d.speed;
  for (double t = t_m - span + m.phase_s; t <= t_m + span; t += dt) {
    out.push_back(make_fix(d, t, d.speed * (t - t_m), m, rng));
  }
  return out;
}

// Live fixes up to the keyframe time t_q, with s the odometry distance travelled since t = 0.
inline std::vector<GnssPoint> live_fixes(const Drive& d, double t_q, double width,
                                         const FixModel& m, std::mt19937_64* rng) {
  std::vector<GnssPoint> out;
  const double dt = 1.0 / m.rate_hz;
  double t = t_q - m.phase_s;
  while (t > t_q - (width + 0.5) / d.speed) t -= dt;
  for (; t <= t_q; t += dt) out.push_back(make_fix(d, t, d.speed * t, m, rng));
  return out;
}

inline GnssWindow teach_window(const std::vector<GnssPoint>& fixes, double half_width) {
  GnssWindow w;
  w.recall_teach(fixes, half_width);
  return w;
}

inline GnssWindow live_window(const std::vector<GnssPoint>& fixes, double s_q, double width) {
  GnssWindow w;
  for (const GnssPoint& p : fixes) w.push_live(p, width);
  w.trim_live(s_q, width);
  return w;
}

// The true path-tracking error: the vertex's vehicle frame m in the live vehicle frame q.
struct TruePathError {
  double x, y, yaw;
};
inline TruePathError true_path_error(const Pose2& m, const Pose2& q) {
  const Eigen::Vector2d d = m.p - q.p;
  const double c = std::cos(q.theta), s = std::sin(q.theta);
  return {c * d.x() + s * d.y(), -s * d.x() + c * d.y(),
          std::remainder(m.theta - q.theta, 2 * M_PI)};
}

}  // namespace relazy::gnss::test
