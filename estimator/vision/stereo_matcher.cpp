#include "estimator/vision/stereo_matcher.hpp"

#include <algorithm>
#include <climits>
#include <cmath>
#include <cstdlib>
#include <opencv2/core/hal/intrin.hpp>

#include "estimator/vision/triangulation.hpp"

namespace relazy::vision {
namespace {

int sad(const cv::Mat& a, int ax, int ay, const cv::Mat& b, int bx, int by, int half) {
  int s = 0;
#if CV_SIMD128
  // A row of the patch (at most 16 pixels) as one 16-byte load from each image, the lanes past
  // the patch zeroed in both, summed by the absolute-difference instruction (psadbw, NEON's
  // UABAL); the exact integer sum. Only where both loads stay inside the images' buffers.
  const int width = 2 * half + 1;
  if (width <= 16 && a.ptr<std::uint8_t>(ay + half) + ax - half + 16 <= a.dataend &&
      b.ptr<std::uint8_t>(by + half) + bx - half + 16 <= b.dataend) {
    alignas(16) std::uint8_t mask_bytes[16];
    for (int i = 0; i < 16; ++i) mask_bytes[i] = i < width ? 0xff : 0;
    const cv::v_uint8x16 mask = cv::v_load_aligned(mask_bytes);
    for (int dy = -half; dy <= half; ++dy) {
      const cv::v_uint8x16 ra = cv::v_load(a.ptr<std::uint8_t>(ay + dy) + ax - half) & mask;
      const cv::v_uint8x16 rb = cv::v_load(b.ptr<std::uint8_t>(by + dy) + bx - half) & mask;
      s += static_cast<int>(cv::v_reduce_sad(ra, rb));
    }
    return s;
  }
#endif
  for (int dy = -half; dy <= half; ++dy) {
    const std::uint8_t* ra = a.ptr<std::uint8_t>(ay + dy) + ax;
    const std::uint8_t* rb = b.ptr<std::uint8_t>(by + dy) + bx;
    for (int dx = -half; dx <= half; ++dx) s += std::abs(int(ra[dx]) - int(rb[dx]));
  }
  return s;
}

}  // namespace

StereoMatcher::StereoMatcher(const StereoMatchConfig& config, const StereoCamera& camera,
                             int max_features)
    : config_(config), camera_(camera) {
  row_start_.resize(static_cast<std::size_t>(camera.height + 1));
  const auto n = static_cast<std::size_t>(max_features);
  right_by_row_.resize(n);
  best_right_.resize(n);
  best_dist_.resize(n);
  right_owner_.resize(n);
  right_owner_dist_.resize(n);
}

int StereoMatcher::match(const FeatureSet& left, const FeatureSet& right, const cv::Mat& left_image,
                         const cv::Mat& right_image, StereoFeatureSet& out) {
  out.size = 0;
  const int h = camera_.height;
  const int nl = std::min(left.size, static_cast<int>(best_right_.size()));
  const int nr = std::min(right.size, static_cast<int>(right_by_row_.size()));

  // Right corners grouped by row (counting sort).
  std::fill(row_start_.begin(), row_start_.end(), 0);
  for (int j = 0; j < nr; ++j) {
    const int r = std::clamp(static_cast<int>(right.v[static_cast<std::size_t>(j)]), 0, h - 1);
    ++row_start_[static_cast<std::size_t>(r + 1)];
  }
  for (int r = 0; r < h; ++r)
    row_start_[static_cast<std::size_t>(r + 1)] += row_start_[static_cast<std::size_t>(r)];
  for (int j = 0; j < nr; ++j) {
    const int r = std::clamp(static_cast<int>(right.v[static_cast<std::size_t>(j)]), 0, h - 1);
    right_by_row_[static_cast<std::size_t>(row_start_[static_cast<std::size_t>(r)]++)] = j;
  }
  for (int r = h; r > 0; --r)
    row_start_[static_cast<std::size_t>(r)] = row_start_[static_cast<std::size_t>(r - 1)];
  row_start_[0] = 0;

  for (int j = 0; j < nr; ++j) {
    right_owner_[static_cast<std::size_t>(j)] = -1;
    right_owner_dist_[static_cast<std::size_t>(j)] = INT_MAX;
  }

  // Best right corner for every left corner.
  for (int i = 0; i < nl; ++i) {
    const auto si = static_cast<std::size_t>(i);
    best_right_[si] = -1;
    const float ul = left.u[si];
    const int vl = static_cast<int>(left.v[si]);
    const int r0 = std::max(0, vl - config_.row_tolerance_px);
    const int r1 = std::min(h - 1, vl + config_.row_tolerance_px);
    int best = INT_MAX, second = INT_MAX, best_j = -1;
    float best_u = 0.0f;
    for (int j_it = row_start_[static_cast<std::size_t>(r0)];
         j_it < row_start_[static_cast<std::size_t>(r1 + 1)]; ++j_it) {
      const int j = right_by_row_[static_cast<std::size_t>(j_it)];
      const auto sj = static_cast<std::size_t>(j);
      const double d = ul - right.u[sj];
      if (d < config_.min_disparity_px - config_.sad_search_px || d > config_.max_disparity_px)
        continue;
      const int dist = hamming(left.desc[si], right.desc[sj]);
      if (dist < best) {
        if (best_j >= 0 && std::abs(right.u[sj] - best_u) > 2.0f) second = best;
        best = dist;
        best_j = j;
        best_u = right.u[sj];
      } else if (dist < second && std::abs(right.u[sj] - best_u) > 2.0f) {
        second = dist;
      }
    }
    if (best_j < 0 || best > config_.max_hamming) continue;
    if (second != INT_MAX && static_cast<double>(best) >= config_.ratio * second) continue;
    best_right_[si] = best_j;
    best_dist_[si] = best;
    const auto sb = static_cast<std::size_t>(best_j);
    if (best < right_owner_dist_[sb]) {
      right_owner_dist_[sb] = best;
      right_owner_[sb] = i;
    }
  }

  // Unique matches, sub-pixel disparity, triangulation.
  const int half = config_.sad_half_window;
  const int search = config_.sad_search_px;
  constexpr int kMaxSearch = 16;
  int costs[2 * kMaxSearch + 1];
  for (int i = 0; i < nl && out.size < out.capacity(); ++i) {
    const auto si = static_cast<std::size_t>(i);
    const int j = best_right_[si];
    if (j < 0 || right_owner_[static_cast<std::size_t>(j)] != i) continue;
    const int ul = static_cast<int>(left.u[si]);
    const int vl = static_cast<int>(left.v[si]);
    const int ur0 = static_cast<int>(right.u[static_cast<std::size_t>(j)]);
    const int s = std::min(search, kMaxSearch);
    if (vl - half < 0 || vl + half >= h || ul - half < 0 || ul + half >= camera_.width) continue;
    if (ur0 - s - half < 0 || ur0 + s + half >= camera_.width) continue;
    int best_k = 0, best_cost = INT_MAX;
    for (int k = -s; k <= s; ++k) {
      const int c = sad(left_image, ul, vl, right_image, ur0 + k, vl, half);
      costs[k + s] = c;
      if (c < best_cost) {
        best_cost = c;
        best_k = k;
      }
    }
    if (best_k == -s || best_k == s) continue;  // minimum on the edge: not a reliable match
    const double cm = costs[best_k + s - 1], c0 = costs[best_k + s], cp = costs[best_k + s + 1];
    const double denom = cm - 2.0 * c0 + cp;
    const double offset = denom > 0.0 ? std::clamp(0.5 * (cm - cp) / denom, -0.5, 0.5) : 0.0;
    const double ur = ur0 + best_k + offset;
    const Vec3 m(ul, vl, ur);
    if (m.x() - m.z() < config_.min_disparity_px) continue;
    const auto tri = triangulate(camera_, m, config_.pixel_sigma, config_.min_disparity_px);
    if (!tri) continue;
    const auto so = static_cast<std::size_t>(out.size++);
    out.meas[so] = m;
    out.p_c[so] = tri->p_c;
    out.cov_c[so] = tri->cov_c;
    out.desc[so] = left.desc[si];
    out.left_index[so] = i;
  }
  return out.size;
}

}  // namespace relazy::vision
