#pragma once
// The one CSV schema of per-frame repeat estimates, written by `relazy replay --estimates` and
// `relazy repeat --estimates` alike (README "Recording and replay"), read by tools/experiment:
//
//   t_mono_ns       the frame's CLOCK_MONOTONIC stamp (ns)
//   keyframe        1 when the frame was a live keyframe (a localization), else 0
//   vertex          the teach vertex m the estimate is relative to
//   x, y, z, yaw    T_qm: the live vehicle frame q seen from vertex m's (m, rad; yaw from R_qm)
//   sigma_xy        sqrt(var x + var y) of T_qm's covariance (m)
//   source          what corrected the latest keyframe (msg::LocalizationSource): 0 none,
//                   1 dead_reckoning, 2 vision, 3 gnss, 4 vision_gnss
//   safe            1 when the estimate may be driven on (finite, sigma within the limit)
//   vision_inliers  keyframes: the vision matches the localizer kept; 0 between keyframes
//   gnss            keyframes: the lazy GNSS term's status (gnss::to_string(PathErrorStatus):
//                   ok, too_few_points, ...); empty between keyframes
// Numbers are printed with %.17g, so a row read back is the double that was computed.
#include <cstdio>

#include "estimator/gnss/path_error.hpp"
#include "src/msg/localization_estimate.hpp"

namespace relazy::app {

void write_estimates_header(std::FILE* f);
// One frame; keyframe diagnostics are used only when `keyframe`.
void write_estimate_row(std::FILE* f, const msg::LocalizationEstimate& e, bool keyframe,
                        int vision_inliers, gnss::PathErrorStatus gnss_status);

}  // namespace relazy::app
