#include "estimator/vision/features.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/core/hal/intrin.hpp>

namespace relazy::vision {
namespace {

// splitmix64: a tiny deterministic generator, identical on every platform.
std::uint64_t splitmix64(std::uint64_t& s) {
  std::uint64_t z = (s += 0x9e3779b97f4a7c15ULL);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

double gaussian(std::uint64_t& s) {  // Box-Muller
  const double u1 = (static_cast<double>(splitmix64(s) >> 11) + 0.5) * 0x1.0p-53;
  const double u2 = (static_cast<double>(splitmix64(s) >> 11) + 0.5) * 0x1.0p-53;
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
}

constexpr int kPatchRadius = 15;  // 31 x 31 patch as in ORB

}  // namespace

FeatureExtractor::FeatureExtractor(const FeatureConfig& config, int width, int height)
    : config_(config),
      width_(width),
      height_(height),
      // FAST with non-maximum suppression finds at most one corner per 3x3 block in practice:
      // the capacity is generous.
      fast_(width, height, width * height / 9 + 16) {
  config_.border_px = std::max(config_.border_px, kPatchRadius + 3);
  grid_cols_ = std::max(1, (width_ + config_.cell_px - 1) / config_.cell_px);
  grid_rows_ = std::max(1, (height_ + config_.cell_px - 1) / config_.cell_px);
  per_cell_ =
      std::max(1, (config_.max_features + grid_cols_ * grid_rows_ - 1) / (grid_cols_ * grid_rows_));
  cell_of_.resize(static_cast<std::size_t>(fast_.capacity()));
  order_.resize(static_cast<std::size_t>(fast_.capacity()));
  cell_start_.resize(static_cast<std::size_t>(grid_cols_ * grid_rows_ + 1));
  tmp16_.create(height_, width_, CV_16UC1);
  smoothed_.create(height_, width_, CV_8UC1);

  // BRIEF test pairs: isotropic Gaussian, sigma^2 = S^2 / 25 (Calonder et al., G II), clipped to
  // the patch.
  std::uint64_t s = config_.pattern_seed;
  const double sigma = (2.0 * kPatchRadius + 1.0) / 5.0;
  for (auto& p : pattern_) {
    for (int k = 0; k < 4; ++k) {
      const double g = std::round(gaussian(s) * sigma);
      p[static_cast<std::size_t>(k)] =
          static_cast<int>(std::clamp(g, -double(kPatchRadius), double(kPatchRadius)));
    }
  }
  const int stride = static_cast<int>(smoothed_.step[0]);
  for (std::size_t i = 0; i < pattern_.size(); ++i) {
    offsets_[i][0] = pattern_[i][1] * stride + pattern_[i][0];
    offsets_[i][1] = pattern_[i][3] * stride + pattern_[i][2];
  }
}

// Separable binomial [1 4 6 4 1] / 16 blur (about a sigma = 1 Gaussian), no allocation. Borders
// replicate. Integer throughout: a row sum is at most 16 * 255 and the column sum plus the
// rounding at most 16 * 4080 + 128 = 65408, so both passes fit 16-bit lanes exactly and the
// vector form (OpenCV's universal intrinsics: SSE2 here, NEON on the robot) gives the scalar
// form's bytes.
void FeatureExtractor::smooth(const cv::Mat& image) {
  const int w = width_, h = height_;
  for (int y = 0; y < h; ++y) {
    const std::uint8_t* r = image.ptr<std::uint8_t>(y);
    std::uint16_t* o = tmp16_.ptr<std::uint16_t>(y);
    for (int x = 0; x < std::min(2, w); ++x) {
      const int a = r[std::max(x - 2, 0)], b = r[std::max(x - 1, 0)], c = r[x],
                d = r[std::min(x + 1, w - 1)], e = r[std::min(x + 2, w - 1)];
      o[x] = static_cast<std::uint16_t>(a + 4 * b + 6 * c + 4 * d + e);
    }
    int x = 2;
#if CV_SIMD128
    for (; x + 16 + 2 <= w; x += 16) {
      cv::v_uint16x8 a0, a1, b0, b1, c0, c1, d0, d1, e0, e1;
      cv::v_expand(cv::v_load(r + x - 2), a0, a1);
      cv::v_expand(cv::v_load(r + x - 1), b0, b1);
      cv::v_expand(cv::v_load(r + x), c0, c1);
      cv::v_expand(cv::v_load(r + x + 1), d0, d1);
      cv::v_expand(cv::v_load(r + x + 2), e0, e1);
      cv::v_store(o + x, a0 + e0 + ((b0 + d0) << 2) + (c0 << 2) + (c0 << 1));
      cv::v_store(o + x + 8, a1 + e1 + ((b1 + d1) << 2) + (c1 << 2) + (c1 << 1));
    }
#endif
    for (; x < w - 2; ++x) {
      o[x] =
          static_cast<std::uint16_t>(r[x - 2] + 4 * r[x - 1] + 6 * r[x] + 4 * r[x + 1] + r[x + 2]);
    }
    for (x = std::max(2, w - 2); x < w; ++x) {
      const int a = r[x - 2], b = r[x - 1], c = r[x], d = r[std::min(x + 1, w - 1)],
                e = r[std::min(x + 2, w - 1)];
      o[x] = static_cast<std::uint16_t>(a + 4 * b + 6 * c + 4 * d + e);
    }
  }
  for (int y = 0; y < h; ++y) {
    const std::uint16_t* a = tmp16_.ptr<std::uint16_t>(std::max(y - 2, 0));
    const std::uint16_t* b = tmp16_.ptr<std::uint16_t>(std::max(y - 1, 0));
    const std::uint16_t* c = tmp16_.ptr<std::uint16_t>(y);
    const std::uint16_t* d = tmp16_.ptr<std::uint16_t>(std::min(y + 1, h - 1));
    const std::uint16_t* e = tmp16_.ptr<std::uint16_t>(std::min(y + 2, h - 1));
    std::uint8_t* o = smoothed_.ptr<std::uint8_t>(y);
    int x = 0;
#if CV_SIMD128
    const cv::v_uint16x8 half = cv::v_setall_u16(128);
    for (; x + 16 <= w; x += 16) {
      const cv::v_uint16x8 s0 = cv::v_load(a + x) + cv::v_load(e + x) +
                                ((cv::v_load(b + x) + cv::v_load(d + x)) << 2) +
                                (cv::v_load(c + x) << 2) + (cv::v_load(c + x) << 1) + half;
      const cv::v_uint16x8 s1 = cv::v_load(a + x + 8) + cv::v_load(e + x + 8) +
                                ((cv::v_load(b + x + 8) + cv::v_load(d + x + 8)) << 2) +
                                (cv::v_load(c + x + 8) << 2) + (cv::v_load(c + x + 8) << 1) + half;
      cv::v_store(o + x, cv::v_pack(s0 >> 8, s1 >> 8));
    }
#endif
    for (; x < w; ++x) {
      o[x] = static_cast<std::uint8_t>(
          (static_cast<unsigned>(a[x]) + 4u * b[x] + 6u * c[x] + 4u * d[x] + e[x] + 128u) >> 8);
    }
  }
}

int FeatureExtractor::extract(const cv::Mat& image, FeatureSet& out) {
  out.size = 0;
  if (image.type() != CV_8UC1 || image.cols != width_ || image.rows != height_) return 0;

  // Only corners inside the border are used: the detector scans no further.
  fast_.detect(image, config_.fast_threshold, config_.border_px);
  const FastCorner* corners = fast_.corners();

  // Bucket the corners by grid cell (counting sort), keep the per_cell_ strongest of each cell.
  const int n_cells = grid_cols_ * grid_rows_;
  std::fill(cell_start_.begin(), cell_start_.end(), 0);
  const int n = fast_.size();
  const int lo = config_.border_px;
  const int hi_x = width_ - config_.border_px;
  const int hi_y = height_ - config_.border_px;
  for (int i = 0; i < n; ++i) {
    const FastCorner& p = corners[i];
    if (p.x < lo || p.y < lo || p.x >= hi_x || p.y >= hi_y) {
      cell_of_[static_cast<std::size_t>(i)] = -1;
      continue;
    }
    const int c = p.y / config_.cell_px * grid_cols_ + p.x / config_.cell_px;
    cell_of_[static_cast<std::size_t>(i)] = c;
    ++cell_start_[static_cast<std::size_t>(c + 1)];
  }
  for (int c = 0; c < n_cells; ++c) {
    cell_start_[static_cast<std::size_t>(c + 1)] += cell_start_[static_cast<std::size_t>(c)];
  }
  // order_ holds corner indices grouped by cell; cell_start_ is advanced while filling, then
  // restored.
  for (int i = 0; i < n; ++i) {
    const int c = cell_of_[static_cast<std::size_t>(i)];
    if (c < 0) continue;
    order_[static_cast<std::size_t>(cell_start_[static_cast<std::size_t>(c)]++)] = i;
  }
  for (int c = n_cells; c > 0; --c) {
    cell_start_[static_cast<std::size_t>(c)] = cell_start_[static_cast<std::size_t>(c - 1)];
  }
  cell_start_[0] = 0;

  smooth(image);
  const int cap = std::min(out.capacity(), config_.max_features);
  for (int c = 0; c < n_cells && out.size < cap; ++c) {
    int* first = order_.data() + cell_start_[static_cast<std::size_t>(c)];
    int* last = order_.data() + cell_start_[static_cast<std::size_t>(c + 1)];
    const auto stronger = [corners](int a, int b) {
      return corners[a].score > corners[b].score || (corners[a].score == corners[b].score && a < b);
    };
    // The per_cell_ strongest, strongest first, by insertion into the front of the cell's own
    // range (stronger() is a total order, so this is the set and order a sort would give); a
    // corner weaker than the weakest kept costs one comparison.
    int kept = 0;
    for (int* it = first; it != last; ++it) {
      const int idx = *it;
      if (kept == per_cell_ && !stronger(idx, first[kept - 1])) continue;
      int pos = kept < per_cell_ ? kept++ : kept - 1;
      for (; pos > 0 && stronger(idx, first[pos - 1]); --pos) first[pos] = first[pos - 1];
      first[pos] = idx;
    }
    last = first + kept;
    for (int* it = first; it != last && out.size < cap; ++it) {
      const FastCorner& k = corners[*it];
      const int x = k.x, y = k.y;
      const std::uint8_t* center = smoothed_.ptr<std::uint8_t>(y) + x;
      // Bit b of the descriptor is test b; each word is shifted in from its top bit down, which
      // compiles to a compare and an add-with-carry per test.
      Descriptor d{};
      for (std::size_t word = 0; word < 4; ++word) {
        const std::array<int, 2>* o = offsets_.data() + 64 * word;
        std::uint64_t bits = 0;
#pragma GCC unroll 16
        for (int j = 63; j >= 0; --j) {
          bits = bits + bits + (center[o[j][0]] < center[o[j][1]] ? 1u : 0u);
        }
        d[word] = bits;
      }
      const auto s = static_cast<std::size_t>(out.size++);
      out.u[s] = static_cast<float>(x);
      out.v[s] = static_cast<float>(y);
      out.score[s] = static_cast<float>(k.score);
      out.desc[s] = d;
    }
  }
  return out.size;
}

}  // namespace relazy::vision
