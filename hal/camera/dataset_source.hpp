#pragma once
// Recorded stereo datasets (kitti:, euroc:) behind StereoSource. The layout readers list every
// image pair and build the rig; DatasetStereoSource checks every file up front (exists, PNG size
// matches the calibration), then per read() loads both files into a buffer sized at open, decodes
// them (PngDecoder) straight into the pool, or into raw buffers and cv::remap into the pool when
// the rig needs rectification.
#include <memory>
#include <string>
#include <vector>

#include "hal/camera/png_decoder.hpp"
#include "hal/camera/rectifier.hpp"
#include "hal/camera/stereo_source.hpp"

namespace relazy::hal::camera {

struct DatasetFrame {
  std::string left_path, right_path;
  double t_s = 0.0;  // dataset time, seconds
};

struct DatasetLayout {
  std::vector<DatasetFrame> frames;
  StereoRig rig;
  std::string calibration_origin;  // file(s) the rig came from, for messages
  std::uint64_t unpaired = 0;      // images without a partner (skipped)
};

// Throw CameraError naming the file at fault.
DatasetLayout read_kitti_layout(const std::string& dir);
DatasetLayout read_euroc_layout(const std::string& dir);

class DatasetStereoSource final : public StereoSource {
 public:
  DatasetStereoSource(std::string uri, DatasetLayout layout, const SourceOptions& options);

  const StereoCalibration& calibration() const override { return rectifier_->calibration(); }
  FramePool& pool() override { return *pool_; }
  ReadStatus read(msg::StereoFrame& frame) override;
  const char* last_error() const override { return error_; }
  std::int64_t frame_count() const override {
    return static_cast<std::int64_t>(layout_.frames.size());
  }
  std::uint64_t frames_dropped() const override { return layout_.unpaired; }
  const std::string& uri() const override { return uri_; }

 private:
  bool load(const std::string& path, cv::Mat& dst);

  std::string uri_;
  DatasetLayout layout_;
  SourceOptions options_;
  std::unique_ptr<StereoRectifier> rectifier_;
  std::unique_ptr<FramePool> pool_;
  PngDecoder decoder_;
  std::vector<std::uint8_t> file_buffer_;
  cv::Mat raw_left_, raw_right_;  // before rectification (euroc)
  std::size_t next_ = 0;
  msg::MonoNs start_mono_ = 0;
  char error_[512] = {};
};

}  // namespace relazy::hal::camera
