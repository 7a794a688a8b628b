#include "estimator/localization/map_matcher.hpp"

#include <algorithm>
#include <array>
#include <limits>

namespace relazy::localization {

MapMatcher::MapMatcher(const MapMatcherConfig& config, const vision::StereoCamera& camera,
                       int max_map, int max_live)
    : config_(config),
      camera_(camera),
      ransac_(config.ransac, camera, std::min(max_map, max_live)),
      predicted_(static_cast<std::size_t>(max_map)),
      predicted_ok_(static_cast<std::size_t>(max_map)),
      dup_ok_(static_cast<std::size_t>(max_map)),
      best_live_for_map_(static_cast<std::size_t>(max_map)),
      best_map_for_live_(static_cast<std::size_t>(max_live)),
      best_dist_map_(static_cast<std::size_t>(max_map)),
      p_k_(static_cast<std::size_t>(std::min(max_map, max_live))),
      p_c_(p_k_.size()),
      m_c_(p_k_.size()),
      pair_map_(p_k_.size()),
      inlier_(p_k_.size()) {}

MapMatchResult MapMatcher::match(std::span<const lie::Vec3> map_points,
                                 std::span<const vision::Descriptor> map_desc,
                                 const vision::StereoFeatureSet& live, const lie::Mat4* prior,
                                 std::span<VisionMatch> out,
                                 std::span<const std::uint8_t> map_group) {
  MapMatchResult res;
  const int n_map =
      std::min<int>({static_cast<int>(map_points.size()), static_cast<int>(map_desc.size()),
                     static_cast<int>(predicted_.size())});
  const bool groups = map_group.size() >= static_cast<std::size_t>(n_map) && n_map > 0;
  const int n_live = std::min(live.size, static_cast<int>(best_map_for_live_.size()));
  const double window2 = config_.window_px * config_.window_px;

  for (int j = 0; j < n_map; ++j) {
    const auto uj = static_cast<std::size_t>(j);
    best_live_for_map_[uj] = -1;
    best_dist_map_[uj] = std::numeric_limits<int>::max();
    predicted_ok_[uj] = 1;
    if (prior) {
      const lie::Vec3 p =
          prior->topLeftCorner<3, 3>() * map_points[uj] + prior->topRightCorner<3, 1>();
      predicted_ok_[uj] = p.z() > 0.1;
      if (predicted_ok_[uj]) predicted_[uj] = vision::stereo_project(camera_, p);
      dup_ok_[uj] = predicted_ok_[uj];
    } else if (groups) {  // copies are told apart in m's own image
      dup_ok_[uj] = map_points[uj].z() > 0.1;
      if (dup_ok_[uj]) predicted_[uj] = vision::stereo_project(camera_, map_points[uj]);
    }
  }
  // Landmarks a and b are one physical point seen from two vertices.
  const double dup = config_.duplicate_px;
  auto copies = [&](int a, int b) {
    const auto ua = static_cast<std::size_t>(a), ub = static_cast<std::size_t>(b);
    return map_group[ua] != map_group[ub] && dup_ok_[ua] && dup_ok_[ub] &&
           (predicted_[ua] - predicted_[ub]).cwiseAbs().maxCoeff() <= dup;
  };

  // Nearest map descriptor per live feature (ratio test), and nearest live per map (mutual).
  for (int i = 0; i < n_live; ++i) {
    const auto ui = static_cast<std::size_t>(i);
    constexpr int kNone = std::numeric_limits<int>::max();
    int best = kNone, second = kNone, best_j = -1;
    // With groups: the kTop nearest candidates, nearest first (ties: first seen first), so the
    // ratio test can skip the best one's copies. kTop exceeds the copies a window can hold.
    std::array<int, kTop> top_d, top_j;
    int n_top = 0;
    const vision::Vec3& m = live.meas[ui];
    for (int j = 0; j < n_map; ++j) {
      const auto uj = static_cast<std::size_t>(j);
      if (!predicted_ok_[uj]) continue;
      if (prior) {
        const double du = predicted_[uj].x() - m.x(), dv = predicted_[uj].y() - m.y();
        if (du * du + dv * dv > window2) continue;
      }
      const int d = vision::hamming(live.desc[ui], map_desc[uj]);
      if (d < best) {
        second = best;
        best = d;
        best_j = j;
      } else if (d < second) {
        second = d;
      }
      if (groups && (n_top < kTop || d < top_d[kTop - 1])) {
        int k = std::min(n_top, kTop - 1);
        for (; k > 0 && top_d[static_cast<std::size_t>(k - 1)] > d; --k) {
          top_d[static_cast<std::size_t>(k)] = top_d[static_cast<std::size_t>(k - 1)];
          top_j[static_cast<std::size_t>(k)] = top_j[static_cast<std::size_t>(k - 1)];
        }
        top_d[static_cast<std::size_t>(k)] = d;
        top_j[static_cast<std::size_t>(k)] = j;
        n_top = std::min(n_top + 1, kTop);
      }
      if (d < best_dist_map_[uj]) {
        best_dist_map_[uj] = d;
        best_live_for_map_[uj] = i;
      }
    }
    if (groups && best_j >= 0) {  // the runner-up that is not a copy of the best
      second = kNone;
      for (int k = 1; k < n_top; ++k)
        if (!copies(best_j, top_j[static_cast<std::size_t>(k)])) {
          second = top_d[static_cast<std::size_t>(k)];
          break;
        }
    }
    best_map_for_live_[ui] = -1;
    if (best_j < 0 || best > config_.max_hamming) continue;
    if (second != kNone && best >= config_.ratio * second) continue;
    best_map_for_live_[ui] = best_j;
  }

  int n = 0;
  for (int i = 0; i < n_live && n < static_cast<int>(p_k_.size()); ++i) {
    const int j = best_map_for_live_[static_cast<std::size_t>(i)];
    if (j < 0 || best_live_for_map_[static_cast<std::size_t>(j)] != i) continue;
    const auto un = static_cast<std::size_t>(n);
    p_k_[un] = map_points[static_cast<std::size_t>(j)];
    p_c_[un] = live.p_c[static_cast<std::size_t>(i)];
    m_c_[un] = live.meas[static_cast<std::size_t>(i)];
    pair_map_[un] = j;
    ++n;
  }
  res.candidates = n;
  if (n < config_.ransac.min_inliers) return res;

  const vision::RansacResult r =
      ransac_.run(p_k_.data(), p_c_.data(), m_c_.data(), n, config_.seed, inlier_.data());
  if (!r.ok) return res;
  res.T_cq_cm = r.T_ck;
  int w = 0;
  for (int k = 0; k < n && w < static_cast<int>(out.size()); ++k) {
    if (!inlier_[static_cast<std::size_t>(k)]) continue;
    VisionMatch& o = out[static_cast<std::size_t>(w++)];
    o.p_in_map_camera = p_k_[static_cast<std::size_t>(k)];
    o.uvu = m_c_[static_cast<std::size_t>(k)];
    o.frame = 0;
    o.map_index = pair_map_[static_cast<std::size_t>(k)];
  }
  res.inliers = w;
  res.ok = w >= config_.ransac.min_inliers;
  return res;
}

}  // namespace relazy::localization
