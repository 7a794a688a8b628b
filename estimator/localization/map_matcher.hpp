#pragma once
// MapMatcher: data association for repeat localization — the landmarks of map vertex m matched
// to the stereo features of the live keyframe q, outliers removed, as VisionMatch correspondences
// for RepeatLocalizer (DESIGN.md section 1, "vision: live features matched to the landmarks of
// vertex m").
//
// In:  map landmarks (3D points in m's left camera frame, 256-bit descriptors), the live
//      keyframe's StereoFeatureSet (measurements (u_l, v, u_r), triangulated points, descriptors),
//      and optionally a prior T_{c_q c_m} (live camera from map camera) with a search radius.
// Out: VisionMatch pairs (map point, live measurement) consistent with one rigid motion, and
//      the RANSAC estimate of T_{c_q c_m}.
//
// Method: for each live feature, the nearest map descriptor by Hamming distance, accepted below
// max_hamming, passing a ratio test against the second nearest, and mutually nearest; with a
// prior, only map landmarks that the prior projects within window_px of the live feature are
// candidates (so repeated texture elsewhere in the image cannot match). Then the seeded 3-point
// stereo RANSAC of estimator/vision (deterministic). Fails softly: fewer than the RANSAC minimum of
// inliers gives zero matches and ok == false.
//
// A window of vertices (map landmarks from m and its neighbours, all in m's frame, each tagged with
// its vertex in `map_group`) holds the same physical point once per vertex that saw it, with
// nearly the same descriptor. Such copies are not rivals: the ratio test compares the best
// candidate with the best one that is not a copy of it — a landmark of another group that the
// prior (or, without one, m's own camera) projects within duplicate_px of it on all of u_l, v and
// u_r. Each live feature still yields at most one pair (its nearest map landmark, mutually
// nearest), so copies cannot turn one live measurement into two inliers.
// Memory: sized at construction (max map landmarks, max live features); match() does not allocate.
#include <cstdint>
#include <span>
#include <vector>

#include "estimator/localization/repeat_localizer.hpp"
#include "estimator/vision/features.hpp"
#include "estimator/vision/stereo_matcher.hpp"
#include "estimator/vision/stereo_ransac.hpp"

namespace relazy::localization {

struct MapMatcherConfig {
  int max_hamming = 64;       // of 256 bits
  double ratio = 0.8;         // best < ratio * second best
  double window_px = 60;      // with a prior: search radius around the predicted pixel
  double duplicate_px = 3.0;  // landmarks of two groups this close in (u_l, v, u_r): one point
  vision::RansacConfig ransac;
  std::uint64_t seed = 0x6c6f63616c697a65ull;
};

struct MapMatchResult {
  int candidates = 0;  // descriptor matches before RANSAC
  int inliers = 0;     // written to `out`
  bool ok = false;
  lie::Mat4 T_cq_cm = lie::Mat4::Identity();  // RANSAC estimate (camera frames)
};

class MapMatcher {
 public:
  MapMatcher(const MapMatcherConfig& config, const vision::StereoCamera& camera, int max_map,
             int max_live);

  // `out` needs room for min(live.size, n_map) matches; returns what was written in result.
  // `map_group` (empty: all one group) tags each map landmark with the vertex it came from.
  MapMatchResult match(std::span<const lie::Vec3> map_points,
                       std::span<const vision::Descriptor> map_desc,
                       const vision::StereoFeatureSet& live, const lie::Mat4* T_cq_cm_prior,
                       std::span<VisionMatch> out, std::span<const std::uint8_t> map_group = {});

 private:
  MapMatcherConfig config_;
  vision::StereoCamera camera_;
  vision::StereoRansac ransac_;
  std::vector<lie::Vec3> predicted_;  // map landmarks projected by the prior (or m's camera)
  std::vector<std::uint8_t> predicted_ok_;
  std::vector<std::uint8_t> dup_ok_;    // predicted_ valid for the copy test
  static constexpr int kTop = 8;        // > 2 * max window_vertices + 1 copies of a point
  std::vector<int> best_live_for_map_;  // mutual check
  std::vector<int> best_map_for_live_;
  std::vector<int> best_dist_map_;
  std::vector<lie::Vec3> p_k_, p_c_, m_c_;  // RANSAC inputs
  std::vector<int> pair_map_;
  std::vector<std::uint8_t> inlier_;
};

}  // namespace relazy::localization
