#pragma once
// StereoRectifier: the rectified pinhole pair of a raw StereoRig (cv::stereoRectify, zero
// disparity at infinity, alpha 0 so every rectified pixel is valid), the remap tables computed once
// (cv::initUndistortRectifyMap), and remap() into preallocated images.
//
// remap is relazy's own bilinear lookup with 1/128-pixel fixed-point weights and a zero border
// (what cv::remap with INTER_LINEAR and BORDER_CONSTANT computes, within one grey level): cv::remap
// hands work to OpenCV's thread pool, which allocates per call; this loop allocates nothing and
// runs on the calling thread.
#include <opencv2/core.hpp>

#include <cstdint>
#include <vector>

#include "hal/camera/stereo_calibration.hpp"

namespace relazy::hal::camera {

// A precomputed bilinear lookup: dst(x, y) = src(map_x(x, y), map_y(x, y)).
class RemapTable {
 public:
  RemapTable() = default;
  RemapTable(const cv::Mat& map_x, const cv::Mat& map_y, int src_width, int src_height);
  void apply(const cv::Mat& src, cv::Mat& dst) const;

 private:
  struct Tap {
    std::int32_t offset;  // of the top-left neighbour in the source
    std::uint8_t ax, ay;  // fractional position, 1/128 px
    std::uint8_t inside;  // all four neighbours inside the source
    std::uint8_t pad;
  };
  int src_width_ = 0, src_height_ = 0;
  int width_ = 0, height_ = 0;
  std::vector<Tap> taps_;
  cv::Mat map_x_, map_y_;  // CV_32FC1, for the pixels at the border
};

class StereoRectifier {
 public:
  // Throws CameraError when the rig is degenerate (zero baseline, bad intrinsics); `what` names
  // the calibration's origin in the message.
  StereoRectifier(const StereoRig& rig, const std::string& what);

  const StereoCalibration& calibration() const { return calib_; }
  bool needs_remap() const { return !rig_rectified_; }
  // Rectifies raw images into dst (preallocated, same size; no allocation once dst is sized).
  void remap_left(const cv::Mat& raw, cv::Mat& dst) const;
  void remap_right(const cv::Mat& raw, cv::Mat& dst) const;
  // C_left_rect_left: rotation of the raw left camera into the rectified left camera (R1).
  const cv::Matx33d& R_left_rect_left() const { return R1_; }
  const cv::Matx33d& R_right_rect_right() const { return R2_; }

 private:
  StereoCalibration calib_;
  bool rig_rectified_ = false;
  cv::Matx33d R1_, R2_;
  RemapTable left_, right_;
};

}  // namespace relazy::hal::camera
