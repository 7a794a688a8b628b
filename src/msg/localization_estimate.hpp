#pragma once
// LocalizationEstimate: the repeat localizer's output, read by the motor thread through a seqlock
// mailbox. T_qm is the pose of the live vehicle frame q relative to map vertex m (Barfoot's
// convention: T_qm maps points in m into q), with its 6x6 covariance on the left perturbation
// xi = [rho; phi].
#include <cmath>
#include <cstdint>
#include <limits>

#include <Eigen/Core>

#include "src/msg/time.hpp"

namespace relazy::msg {

enum class LocalizationSource : std::uint8_t {
  none = 0,        // no estimate yet
  dead_reckoning,  // VO / prior only
  vision,
  gnss,
  vision_gnss,
};

// Whether the source is a correction by a sensor (vision, GNSS or both), not VO or the prior.
constexpr bool is_correction(LocalizationSource s) {
  return s == LocalizationSource::vision || s == LocalizationSource::gnss ||
         s == LocalizationSource::vision_gnss;
}

// Health of the frame an estimate came from (src/app/frame_health.hpp); each flag stops the robot.
constexpr std::uint8_t kHealthCameraFrozen = 1u << 0;      // repeated frames / times
constexpr std::uint8_t kHealthOdometryMismatch = 1u << 1;  // VO and wheels disagree (slip, kidnap)

struct LocalizationEstimate {
  MonoNs t_mono = 0;               // time of the live keyframe q
  std::uint32_t run_id = 0;        // map run of vertex m
  std::uint32_t vertex_index = 0;  // map vertex m
  Eigen::Matrix4d T_qm = Eigen::Matrix4d::Identity();
  Eigen::Matrix<double, 6, 6> cov_T_qm = Eigen::Matrix<double, 6, 6>::Identity();
  LocalizationSource source = LocalizationSource::none;
  bool safe = false;        // false: uncertainty above threshold; the tracker must stop
  std::uint8_t health = 0;  // kHealth* flags (0: nothing wrong seen)
};

// Every entry of T_qm and of its covariance is a finite number. A non-finite estimate is never
// driven on (issue 16, item 1): not by the localizer's `safe`, the supervisor, or the tracker.
inline bool is_finite(const LocalizationEstimate& e) {
  return e.T_qm.allFinite() && e.cov_T_qm.allFinite();
}

// Horizontal position sigma (m) the motor loop compares with max_position_sigma_m: the larger
// of the x and y standard deviations. +infinity (never "certain") when the estimate is not
// finite or a variance is negative, so a NaN can only make the robot stop.
inline double horizontal_sigma_m(const LocalizationEstimate& e) {
  const double vx = e.cov_T_qm(0, 0), vy = e.cov_T_qm(1, 1);
  if (!is_finite(e) || !(vx >= 0.0) || !(vy >= 0.0)) return std::numeric_limits<double>::infinity();
  return std::sqrt(vx > vy ? vx : vy);
}

}  // namespace relazy::msg
