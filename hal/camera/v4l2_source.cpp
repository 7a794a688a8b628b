// v4l2:DEV[,DEV2]: live stereo through OpenCV's V4L2 backend. One device delivering side-by-side
// frames (left half = left camera, each half the calibration's image size), or two devices grabbed
// back to back (grab() both, then retrieve(), so the exposures are as close as the driver allows).
// Frames are converted to gray and rectified into the pool with the maps of the calibration file.
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include <cstdio>
#include <filesystem>

#include "hal/camera/live_sources.hpp"
#include "hal/camera/rectifier.hpp"

namespace relazy::hal::camera {

namespace {

class V4l2StereoSource final : public StereoSource {
 public:
  V4l2StereoSource(std::string uri, std::vector<std::string> devices, const StereoRig& rig,
                   const std::string& calib_path, const SourceOptions& options)
      : uri_(std::move(uri)),
        devices_(std::move(devices)),
        options_(options),
        rectifier_(rig, calib_path) {
    const int w = rig.width, h = rig.height;
    const bool side_by_side = devices_.size() == 1;
    for (std::size_t i = 0; i < devices_.size(); ++i) {
      const std::string& dev = devices_[i];
      if (!std::filesystem::exists(dev)) throw CameraError(uri_ + ": " + dev + ": no such device");
      if (!cap_[i].open(dev, cv::CAP_V4L2))
        throw CameraError(uri_ + ": " + dev + ": cannot open as a V4L2 capture device");
      cap_[i].set(cv::CAP_PROP_FRAME_WIDTH, side_by_side ? 2 * w : w);
      cap_[i].set(cv::CAP_PROP_FRAME_HEIGHT, h);
      cap_[i].set(cv::CAP_PROP_BUFFERSIZE, 1);  // the newest frame, not a backlog
      const int gw = static_cast<int>(cap_[i].get(cv::CAP_PROP_FRAME_WIDTH));
      const int gh = static_cast<int>(cap_[i].get(cv::CAP_PROP_FRAME_HEIGHT));
      const int want_w = side_by_side ? 2 * w : w;
      if (gw != want_w || gh != h)
        throw CameraError(uri_ + ": " + dev + " delivers " + std::to_string(gw) + "x" +
                          std::to_string(gh) + " but the calibration " + calib_path + " needs " +
                          std::to_string(want_w) + "x" + std::to_string(h));
    }
    raw_left_.create(h, w, CV_8UC1);
    raw_right_.create(h, w, CV_8UC1);
    pool_ = std::make_unique<FramePool>(options_.pool_slots, w, h);
  }

  const StereoCalibration& calibration() const override { return rectifier_.calibration(); }
  FramePool& pool() override { return *pool_; }
  const char* last_error() const override { return error_; }
  const std::string& uri() const override { return uri_; }

  ReadStatus read(msg::StereoFrame& frame) override {
    auto slot = pool_->acquire();
    if (!slot) return ReadStatus::no_free_slot;
    const std::size_t n = devices_.size();
    for (std::size_t i = 0; i < n; ++i) {
      if (!cap_[i].grab()) {
        std::snprintf(error_, sizeof error_, "%s: grab failed", devices_[i].c_str());
        pool_->abandon(*slot);
        return ReadStatus::error;
      }
    }
    const msg::MonoNs t = msg::mono_now_ns();
    for (std::size_t i = 0; i < n; ++i) {
      if (!cap_[i].retrieve(bgr_[i])) {
        std::snprintf(error_, sizeof error_, "%s: retrieve failed", devices_[i].c_str());
        pool_->abandon(*slot);
        return ReadStatus::error;
      }
      to_gray(bgr_[i], gray_[i]);
    }
    if (n == 1) {
      const int w = raw_left_.cols;
      gray_[0](cv::Rect(0, 0, w, raw_left_.rows)).copyTo(raw_left_);
      gray_[0](cv::Rect(w, 0, w, raw_left_.rows)).copyTo(raw_right_);
    } else {
      gray_[0].copyTo(raw_left_);
      gray_[1].copyTo(raw_right_);
    }
    rectifier_.remap_left(raw_left_, pool_->left_for_write(*slot));
    rectifier_.remap_right(raw_right_, pool_->right_for_write(*slot));
    frame.t_mono = t;
    frame.t_sensor_s = msg::ns_to_s(t);
    frame.sequence = sequence_++;
    frame.pool_slot = *slot;
    frame.width = static_cast<std::uint16_t>(pool_->width());
    frame.height = static_cast<std::uint16_t>(pool_->height());
    pool_->publish(*slot);
    return ReadStatus::ok;
  }

 private:
  static void to_gray(const cv::Mat& in, cv::Mat& out) {
    if (in.channels() == 1)
      in.copyTo(out);
    else if (in.channels() == 4)
      cv::cvtColor(in, out, cv::COLOR_BGRA2GRAY);
    else
      cv::cvtColor(in, out, cv::COLOR_BGR2GRAY);
  }

  std::string uri_;
  std::vector<std::string> devices_;
  SourceOptions options_;
  StereoRectifier rectifier_;
  cv::VideoCapture cap_[2];
  cv::Mat bgr_[2], gray_[2];  // sized by the first frame, reused after
  cv::Mat raw_left_, raw_right_;
  std::unique_ptr<FramePool> pool_;
  std::uint32_t sequence_ = 0;
  char error_[256] = {};
};

}  // namespace

std::unique_ptr<StereoSource> open_v4l2_source(const std::string& uri, const std::string& devices,
                                               const std::string& calibration_path,
                                               const SourceOptions& options) {
  std::vector<std::string> devs;
  std::size_t start = 0;
  while (start <= devices.size()) {
    std::size_t comma = devices.find(',', start);
    if (comma == std::string::npos) comma = devices.size();
    if (comma > start) devs.push_back(devices.substr(start, comma - start));
    start = comma + 1;
  }
  if (devs.empty() || devs.size() > 2)
    throw CameraError(uri + ": expected v4l2:/dev/videoN or v4l2:/dev/videoN,/dev/videoM");
  if (calibration_path.empty())
    throw CameraError(uri + ": a v4l2 source needs a calibration file (?calib=FILE)");
  const StereoRig rig = load_stereo_rig_yaml(calibration_path);
  return std::make_unique<V4l2StereoSource>(uri, std::move(devs), rig, calibration_path, options);
}

}  // namespace relazy::hal::camera
