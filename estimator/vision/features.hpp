#pragma once
// Grid-spread ORB-class features: FAST-9 corners (fast.hpp) bucketed over a regular grid so every
// part of the image contributes, each described by a 256-bit binary BRIEF descriptor (32 bytes)
// computed on a binomially smoothed copy of the image.
//
// Inputs: one 8-bit grayscale image. Outputs: a FeatureSet of at most `max_features` keypoints
// (pixel coordinates, FAST score, descriptor). Descriptors are upright (not steered): a ground
// robot's camera does not roll, and the un-rotated test pairs are more distinctive. Single scale:
// stereo VO and teach-and-repeat compare views taken from nearly the same place.
//
// Memory: every buffer is sized at construction from the configuration and the image size;
// extract() makes no heap allocation.
#include <array>
#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

#include "estimator/vision/fast.hpp"

namespace relazy::vision {

using Descriptor = std::array<std::uint64_t, 4>;  // 256 bits

// Bits that differ. Where the target has a population-count instruction (AArch64's CNT, x86
// with -mpopcnt) the builtin is that instruction; the portable x86-64 baseline has none and GCC
// would call libgcc's __popcountdi2 four times, so there the four words are counted in parallel
// bit slices (per-byte counts of at most 8, summed over the words to at most 32 per byte, paired
// into 16-bit counts of at most 64, then those by one multiply: up to 256 fits 16 bits, which a
// sum of bytes would not). Both give the exact count.
inline int hamming(const Descriptor& a, const Descriptor& b) {
#if defined(__POPCNT__) || defined(__aarch64__)
  return __builtin_popcountll(a[0] ^ b[0]) + __builtin_popcountll(a[1] ^ b[1]) +
         __builtin_popcountll(a[2] ^ b[2]) + __builtin_popcountll(a[3] ^ b[3]);
#else
  constexpr std::uint64_t k1 = 0x5555555555555555ULL, k2 = 0x3333333333333333ULL,
                          k4 = 0x0f0f0f0f0f0f0f0fULL, k8 = 0x00ff00ff00ff00ffULL,
                          kShorts = 0x0001000100010001ULL;
  std::uint64_t bytes = 0;
  for (int w = 0; w < 4; ++w) {
    std::uint64_t x = a[static_cast<std::size_t>(w)] ^ b[static_cast<std::size_t>(w)];
    x -= (x >> 1) & k1;
    x = (x & k2) + ((x >> 2) & k2);
    bytes += (x + (x >> 4)) & k4;
  }
  const std::uint64_t shorts = (bytes & k8) + ((bytes >> 8) & k8);
  return static_cast<int>((shorts * kShorts) >> 48);
#endif
}

// Fixed-capacity structure of arrays. size <= capacity() always.
struct FeatureSet {
  explicit FeatureSet(int capacity = 0) { reserve(capacity); }
  void reserve(int capacity) {
    u.resize(static_cast<std::size_t>(capacity));
    v.resize(static_cast<std::size_t>(capacity));
    score.resize(static_cast<std::size_t>(capacity));
    desc.resize(static_cast<std::size_t>(capacity));
    size = 0;
  }
  int capacity() const { return static_cast<int>(u.size()); }

  int size = 0;
  std::vector<float> u, v;   // pixel coordinates (column, row)
  std::vector<float> score;  // FAST response
  std::vector<Descriptor> desc;
};

struct FeatureConfig {
  int max_features = 1500;  // capacity of the FeatureSet
  int cell_px = 48;         // grid cell size; each cell keeps its best corners
  int fast_threshold = 12;  // FAST intensity threshold
  int border_px = 18;       // no corner closer than this to the edge (descriptor patch + blur)
  std::uint64_t pattern_seed =
      0x5eed0f0b41efULL;  // BRIEF test pairs (fixed: descriptors stay comparable)
};

class FeatureExtractor {
 public:
  // Sizes every buffer for images of width x height.
  FeatureExtractor(const FeatureConfig& config, int width, int height);

  // Detects and describes the corners of `image` (CV_8UC1, width x height) into `out`
  // (its capacity must be >= max_features). Returns the number of features.
  int extract(const cv::Mat& image, FeatureSet& out);

  const FeatureConfig& config() const { return config_; }

 private:
  void smooth(const cv::Mat& image);

  FeatureConfig config_;
  int width_, height_;
  int grid_cols_, grid_rows_, per_cell_;
  FastDetector fast_;
  std::vector<int> cell_of_, cell_start_, order_;
  cv::Mat tmp16_, smoothed_;                       // preallocated smoothing buffers
  std::array<std::array<int, 4>, 256> pattern_{};  // (dx1, dy1, dx2, dy2)
  std::array<std::array<int, 2>, 256> offsets_{};  // the same as offsets into smoothed_
};

}  // namespace relazy::vision
