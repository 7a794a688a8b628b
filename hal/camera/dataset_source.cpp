#include "hal/camera/dataset_source.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <opencv2/imgcodecs.hpp>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <thread>

namespace relazy::hal::camera {

namespace {

bool ends_with_png(const std::string& p) {
  return p.size() >= 4 &&
         (p.compare(p.size() - 4, 4, ".png") == 0 || p.compare(p.size() - 4, 4, ".PNG") == 0);
}

// Reads the first bytes of a file; returns false when it cannot be opened.
bool read_head(const std::string& path, std::uint8_t* buf, std::size_t n, std::size_t& got,
               std::size_t& file_size) {
  int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return false;
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    ::close(fd);
    return false;
  }
  file_size = static_cast<std::size_t>(st.st_size);
  ssize_t r = ::pread(fd, buf, n, 0);
  ::close(fd);
  got = r > 0 ? static_cast<std::size_t>(r) : 0;
  return true;
}

}  // namespace

DatasetStereoSource::DatasetStereoSource(std::string uri, DatasetLayout layout,
                                         const SourceOptions& options)
    : uri_(std::move(uri)), layout_(std::move(layout)), options_(options) {
  if (layout_.frames.empty()) throw CameraError(uri_ + ": no stereo pairs found");
  rectifier_ = std::make_unique<StereoRectifier>(layout_.rig, layout_.calibration_origin);
  const int w = layout_.rig.width, h = layout_.rig.height;
  // Check every file before the first frame: a missing image or a size mismatch is an error at
  // open, naming the file, not a surprise mid-run.
  std::size_t max_size = 0;
  for (const auto& f : layout_.frames) {
    for (const std::string* p : {&f.left_path, &f.right_path}) {
      std::uint8_t head[32];
      std::size_t got = 0, size = 0;
      if (!read_head(*p, head, sizeof head, got, size))
        throw CameraError(*p + ": cannot open image (" + std::strerror(errno) + ")");
      max_size = std::max(max_size, size);
      if (ends_with_png(*p)) {
        int pw = 0, ph = 0;
        if (!png_dimensions(head, got, pw, ph)) throw CameraError(*p + ": not a PNG file");
        if (pw != w || ph != h)
          throw CameraError(*p + ": image is " + std::to_string(pw) + "x" + std::to_string(ph) +
                            " but the calibration (" + layout_.calibration_origin + ") says " +
                            std::to_string(w) + "x" + std::to_string(h));
      }
    }
  }
  file_buffer_.resize(max_size);
  if (rectifier_->needs_remap()) {
    raw_left_.create(h, w, CV_8UC1);
    raw_right_.create(h, w, CV_8UC1);
  }
  pool_ = std::make_unique<FramePool>(options_.pool_slots, w, h);
}

bool DatasetStereoSource::load(const std::string& path, cv::Mat& dst) {
  if (!ends_with_png(path)) {
    // Other formats: OpenCV's decoder (allocates per image).
    cv::Mat img = cv::imread(path, cv::IMREAD_GRAYSCALE);
    if (img.empty()) {
      std::snprintf(error_, sizeof error_, "%s: cannot read image", path.c_str());
      return false;
    }
    if (img.size() != dst.size()) {
      std::snprintf(error_, sizeof error_, "%s: image is %dx%d, expected %dx%d", path.c_str(),
                    img.cols, img.rows, dst.cols, dst.rows);
      return false;
    }
    img.copyTo(dst);
    return true;
  }
  int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    std::snprintf(error_, sizeof error_, "%s: cannot open image (%s)", path.c_str(),
                  std::strerror(errno));
    return false;
  }
  struct stat st {};
  ::fstat(fd, &st);
  const auto size = static_cast<std::size_t>(st.st_size);
  if (size > file_buffer_.size()) file_buffer_.resize(size);  // the file grew since open
  std::size_t done = 0;
  while (done < size) {
    ssize_t r = ::read(fd, file_buffer_.data() + done, size - done);
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) break;
    done += static_cast<std::size_t>(r);
  }
  ::close(fd);
  if (done != size) {
    std::snprintf(error_, sizeof error_, "%s: short read (%zu of %zu bytes)", path.c_str(), done,
                  size);
    return false;
  }
  if (!decoder_.decode_gray(file_buffer_.data(), size, dst)) {
    std::snprintf(error_, sizeof error_, "%s: %s", path.c_str(), decoder_.error());
    return false;
  }
  return true;
}

ReadStatus DatasetStereoSource::read(msg::StereoFrame& frame) {
  if (next_ >= layout_.frames.size()) return ReadStatus::end_of_stream;
  auto slot = pool_->acquire();
  if (!slot) return ReadStatus::no_free_slot;
  const DatasetFrame& f = layout_.frames[next_];
  const bool remap = rectifier_->needs_remap();
  cv::Mat& left = remap ? raw_left_ : pool_->left_for_write(*slot);
  cv::Mat& right = remap ? raw_right_ : pool_->right_for_write(*slot);
  if (!load(f.left_path, left) || !load(f.right_path, right)) {
    pool_->abandon(*slot);
    ++next_;  // a bad file is skipped; the caller decides whether to go on
    return ReadStatus::error;
  }
  if (remap) {
    rectifier_->remap_left(raw_left_, pool_->left_for_write(*slot));
    rectifier_->remap_right(raw_right_, pool_->right_for_write(*slot));
  }
  if (options_.realtime_playback) {
    const double dt = f.t_s - layout_.frames.front().t_s;
    if (next_ == 0) start_mono_ = msg::mono_now_ns();
    const msg::MonoNs due = start_mono_ + static_cast<msg::MonoNs>(dt * 1e9);
    const msg::MonoNs now = msg::mono_now_ns();
    if (due > now) std::this_thread::sleep_for(std::chrono::nanoseconds(due - now));
  }
  frame.t_mono = msg::mono_now_ns();
  frame.t_sensor_s = f.t_s;
  frame.sequence = static_cast<std::uint32_t>(next_);
  frame.pool_slot = *slot;
  frame.width = static_cast<std::uint16_t>(pool_->width());
  frame.height = static_cast<std::uint16_t>(pool_->height());
  pool_->publish(*slot);
  ++next_;
  return ReadStatus::ok;
}

}  // namespace relazy::hal::camera
