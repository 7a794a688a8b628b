#pragma once
// LocalizationEstimate: the repeat localizer's output, read by the motor thread through a seqlock
// mailbox. T_qm is the pose of the live vehicle frame q relative to map vertex m (Barfoot's
// convention: T_qm maps points in m into q), with its 6x6 covariance on the left perturbation
// xi = [rho; phi].
#include <cstdint>

#include <Eigen/Core>

#include "src/msg/time.hpp"

namespace relazy::msg {

enum class LocalizationSource : std::uint8_t {
  none = 0,      // no estimate yet
  dead_reckoning,  // VO / prior only
  vision,
  gnss,
  vision_gnss,
};

struct LocalizationEstimate {
  MonoNs t_mono = 0;               // time of the live keyframe q
  std::uint32_t run_id = 0;        // map run of vertex m
  std::uint32_t vertex_index = 0;  // map vertex m
  Eigen::Matrix4d T_qm = Eigen::Matrix4d::Identity();
  Eigen::Matrix<double, 6, 6> cov_T_qm = Eigen::Matrix<double, 6, 6>::Identity();
  LocalizationSource source = LocalizationSource::none;
  bool safe = false;               // false: uncertainty above threshold; the tracker must stop
};

}  // namespace relazy::msg
