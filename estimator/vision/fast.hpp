#pragma once
// FAST-9 corners (Rosten and Drummond: 9 contiguous pixels of the 16 on a radius-3 Bresenham
// circle all brighter than the centre + t or all darker than the centre - t), scored and
// non-maximum suppressed over 3x3, into buffers sized at construction.
//
// In: an 8-bit grayscale image of the constructed size, the threshold t, and a margin: only
// pixels at least `margin` (>= 3) from every edge are reported. Out: the corners in row-major
// order, each with its score (the largest t at which it is still a corner). No allocation.
//
// The same corners, scores and order as OpenCV's cv::FAST(image, kp, t, true, TYPE_9_16) gives
// for the pixels inside the margin (its score, cornerScore<16>, computed lane-wise 16 pixels at
// a time, and its strict 3x3 maximum; tests/estimator/vision/fast_test.cpp compares the two),
// without cv::FAST's row buffers and keypoint vector allocated on every call. A corner beyond
// the capacity is counted, not stored.
#include <array>
#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

namespace relazy::vision {

struct FastCorner {
  int x, y;
  int score;
};

class FastDetector {
 public:
  FastDetector(int width, int height, int capacity);

  // Returns the number of corners stored (corners()[0 .. n)); dropped() those beyond capacity.
  int detect(const cv::Mat& image, int threshold, int margin);

  const FastCorner* corners() const { return corners_.data(); }
  int size() const { return size_; }
  int capacity() const { return static_cast<int>(corners_.size()); }
  long dropped() const { return dropped_; }

 private:
  void score_row(const cv::Mat& image, int y, int x0, int x1);

  int width_, height_;
  int threshold_ = 0;
  std::array<std::uint8_t, 511> tab_{};  // (pixel - centre + 255) -> 1 darker, 2 brighter
  std::array<int, 25> circle_{};         // offsets of the 16 circle pixels, then 9 again
  std::vector<std::uint8_t> scores_;     // 3 rows of scores (0: not a corner), rolling
  std::vector<FastCorner> corners_;
  int size_ = 0;
  long dropped_ = 0;
};

}  // namespace relazy::vision
