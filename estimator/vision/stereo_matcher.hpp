#pragma once
// Stereo matching of grid features along rectified rows.
//
// Inputs: the left and right FeatureSets of one rectified pair, both images, the StereoCamera.
// For every left corner, candidates are the right corners within +-row_tolerance_px rows and a
// disparity in [min_disparity_px, max_disparity_px]; the best descriptor match must pass a
// Hamming threshold, a ratio test against the second best, and be mutually unique. Its disparity
// is then refined to sub-pixel precision by a parabola through the SAD of a patch slid along the
// LEFT corner's row (the epipolar line) in the right image, and triangulated with a covariance
// from pixel noise (triangulation.hpp).
//
// Output: a StereoFeatureSet (fixed capacity) of matched, triangulated features. No heap
// allocation after construction.
#include <vector>

#include "estimator/vision/features.hpp"
#include "estimator/vision/stereo_camera.hpp"

namespace relazy::vision {

struct StereoMatchConfig {
  double min_disparity_px = 1.0;
  double max_disparity_px = 160.0;
  int row_tolerance_px = 2;
  int max_hamming = 60;      // of 256 bits
  double ratio = 0.85;       // best < ratio * second best
  int sad_half_window = 5;   // 11 x 11 patch
  int sad_search_px = 3;     // refine within +-3 px of the matched right corner
  double pixel_sigma = 0.5;  // measurement noise of u_l, v, u_r (px) for the covariance
};

// Matched stereo features of one frame: measurement m = (u_l, v, u_r), point p_c and covariance
// in the left camera frame, the left descriptor, and the index of the left corner.
struct StereoFeatureSet {
  explicit StereoFeatureSet(int capacity = 0) { reserve(capacity); }
  void reserve(int capacity) {
    const auto n = static_cast<std::size_t>(capacity);
    meas.resize(n);
    p_c.resize(n);
    cov_c.resize(n);
    desc.resize(n);
    left_index.resize(n);
    size = 0;
  }
  int capacity() const { return static_cast<int>(meas.size()); }

  int size = 0;
  std::vector<Vec3> meas;
  std::vector<Vec3> p_c;
  std::vector<Mat3> cov_c;
  std::vector<Descriptor> desc;
  std::vector<int> left_index;
};

class StereoMatcher {
 public:
  StereoMatcher(const StereoMatchConfig& config, const StereoCamera& camera, int max_features);

  // Returns the number of stereo features written to `out` (capacity >= left.size).
  int match(const FeatureSet& left, const FeatureSet& right, const cv::Mat& left_image,
            const cv::Mat& right_image, StereoFeatureSet& out);

  const StereoMatchConfig& config() const { return config_; }

 private:
  StereoMatchConfig config_;
  StereoCamera camera_;
  std::vector<int> row_start_, right_by_row_;
  std::vector<int> best_right_, best_dist_, right_owner_, right_owner_dist_;
};

}  // namespace relazy::vision
