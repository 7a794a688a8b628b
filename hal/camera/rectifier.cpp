#include "hal/camera/rectifier.hpp"

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>

#include "hal/camera/camera_error.hpp"

namespace relazy::hal::camera {

namespace {

cv::Matx33d K_of(const PinholeRadtan& c) {
  return cv::Matx33d(c.fx, 0, c.cx, 0, c.fy, c.cy, 0, 0, 1);
}

cv::Mat D_of(const PinholeRadtan& c) {
  cv::Mat d(1, 5, CV_64F);
  for (int i = 0; i < 5; ++i) d.at<double>(i) = c.distortion[static_cast<std::size_t>(i)];
  return d;
}

}  // namespace

RemapTable::RemapTable(const cv::Mat& map_x, const cv::Mat& map_y, int src_width, int src_height)
    : src_width_(src_width),
      src_height_(src_height),
      width_(map_x.cols),
      height_(map_x.rows),
      map_x_(map_x.clone()),
      map_y_(map_y.clone()) {
  taps_.resize(static_cast<std::size_t>(width_) * static_cast<std::size_t>(height_));
  for (int y = 0; y < height_; ++y) {
    for (int x = 0; x < width_; ++x) {
      const float u = map_x.at<float>(y, x), v = map_y.at<float>(y, x);
      Tap& t = taps_[static_cast<std::size_t>(y) * static_cast<std::size_t>(width_) +
                     static_cast<std::size_t>(x)];
      int iu = static_cast<int>(std::lround(u * 128.0f)),
          iv = static_cast<int>(std::lround(v * 128.0f));
      int x0 = iu >> 7, y0 = iv >> 7;  // arithmetic shift: floor for negatives too
      t.ax = static_cast<std::uint8_t>(iu & 127);
      t.ay = static_cast<std::uint8_t>(iv & 127);
      t.inside = (x0 >= 0 && y0 >= 0 && x0 + 1 < src_width && y0 + 1 < src_height) ? 1 : 0;
      t.offset = t.inside ? y0 * src_width + x0 : 0;
      t.pad = 0;
    }
  }
}

void RemapTable::apply(const cv::Mat& src, cv::Mat& dst) const {
  CV_Assert(src.type() == CV_8UC1 && src.isContinuous() && src.cols == src_width_ &&
            src.rows == src_height_);
  dst.create(height_, width_, CV_8UC1);  // no-op when preallocated
  const std::uint8_t* s = src.ptr<std::uint8_t>();
  const int stride = src_width_;
  for (int y = 0; y < height_; ++y) {
    const Tap* t = &taps_[static_cast<std::size_t>(y) * static_cast<std::size_t>(width_)];
    std::uint8_t* d = dst.ptr<std::uint8_t>(y);
    for (int x = 0; x < width_; ++x, ++t) {
      if (t->inside) {
        const std::uint8_t* p = s + t->offset;
        const int ax = t->ax, ay = t->ay;
        const int top = p[0] * (128 - ax) + p[1] * ax;
        const int bottom = p[stride] * (128 - ax) + p[stride + 1] * ax;
        d[x] = static_cast<std::uint8_t>((top * (128 - ay) + bottom * ay + 8192) >> 14);
        continue;
      }
      // Border: the neighbours outside the source count as 0 (BORDER_CONSTANT).
      const float u = map_x_.at<float>(y, x), v = map_y_.at<float>(y, x);
      const int x0 = static_cast<int>(std::floor(u)), y0 = static_cast<int>(std::floor(v));
      const float fx = u - static_cast<float>(x0), fy = v - static_cast<float>(y0);
      auto at = [&](int xx, int yy) -> float {
        return (xx >= 0 && yy >= 0 && xx < src_width_ && yy < src_height_)
                   ? static_cast<float>(s[yy * stride + xx])
                   : 0.0f;
      };
      const float val = (at(x0, y0) * (1 - fx) + at(x0 + 1, y0) * fx) * (1 - fy) +
                        (at(x0, y0 + 1) * (1 - fx) + at(x0 + 1, y0 + 1) * fx) * fy;
      d[x] = static_cast<std::uint8_t>(std::lround(std::clamp(val, 0.0f, 255.0f)));
    }
  }
}

StereoRectifier::StereoRectifier(const StereoRig& rig, const std::string& what)
    : rig_rectified_(rig.rectified), R1_(cv::Matx33d::eye()), R2_(cv::Matx33d::eye()) {
  if (rig.width <= 0 || rig.height <= 0) throw CameraError(what + ": image size not positive");
  calib_.width = rig.width;
  calib_.height = rig.height;
  if (rig.rectified) {
    calib_.fx = rig.left.fx, calib_.fy = rig.left.fy, calib_.cx = rig.left.cx,
    calib_.cy = rig.left.cy;
    calib_.baseline_m = -rig.T_right_left(0, 3);
    calib_.T_body_left_rect = rig.T_body_left;
  } else {
    // x_right = R x_left + T: exactly T_right_left.
    cv::Matx33d R;
    cv::Vec3d T;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) R(r, c) = rig.T_right_left(r, c);
      T[r] = rig.T_right_left(r, 3);
    }
    if (!rig.T_right_left.allFinite()) throw CameraError(what + ": non-finite T_right_left");
    if (cv::norm(T) < 1e-6) throw CameraError(what + ": zero stereo baseline");
    const cv::Size size(rig.width, rig.height);
    cv::Mat R1, R2, P1, P2, Q;
    try {  // OpenCV asserts on rigs it cannot rectify: a calibration error, reported as one
      cv::stereoRectify(K_of(rig.left), D_of(rig.left), K_of(rig.right), D_of(rig.right), size, R,
                        T, R1, R2, P1, P2, Q, cv::CALIB_ZERO_DISPARITY, 0.0, size);
    } catch (const cv::Exception& e) {
      throw CameraError(what + ": cannot rectify the rig: " + e.what());
    }
    R1_ = cv::Matx33d(R1);
    R2_ = cv::Matx33d(R2);
    calib_.fx = P1.at<double>(0, 0);
    calib_.fy = P1.at<double>(1, 1);
    calib_.cx = P1.at<double>(0, 2);
    calib_.cy = P1.at<double>(1, 2);
    calib_.baseline_m = -P2.at<double>(0, 3) / P2.at<double>(0, 0);
    if (std::abs(P2.at<double>(1, 3)) > 1e-6 * std::abs(P2.at<double>(0, 3)))
      throw CameraError(what +
                        ": the cameras are stacked vertically; relazy needs a horizontal pair");
    // x_left = R1^T x_left_rect.
    Eigen::Matrix4d T_left_left_rect = Eigen::Matrix4d::Identity();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) T_left_left_rect(r, c) = R1_(c, r);
    calib_.T_body_left_rect = rig.T_body_left * T_left_left_rect;
    cv::Mat mx, my;
    cv::initUndistortRectifyMap(K_of(rig.left), D_of(rig.left), R1, P1, size, CV_32FC1, mx, my);
    left_ = RemapTable(mx, my, rig.width, rig.height);
    cv::initUndistortRectifyMap(K_of(rig.right), D_of(rig.right), R2, P2, size, CV_32FC1, mx, my);
    right_ = RemapTable(mx, my, rig.width, rig.height);
  }
  if (std::string bad = validate(calib_); !bad.empty())
    throw CameraError(what + ": rectified calibration invalid: " + bad);
}

void StereoRectifier::remap_left(const cv::Mat& raw, cv::Mat& dst) const {
  if (!needs_remap()) {
    raw.copyTo(dst);
    return;
  }
  left_.apply(raw, dst);
}

void StereoRectifier::remap_right(const cv::Mat& raw, cv::Mat& dst) const {
  if (!needs_remap()) {
    raw.copyTo(dst);
    return;
  }
  right_.apply(raw, dst);
}

}  // namespace relazy::hal::camera
