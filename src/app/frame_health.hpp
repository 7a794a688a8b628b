#pragma once
// FrameHealth: per-frame checks of the camera, and of visual odometry against the wheels, on the
// localization thread (issue 16, item 7). Their verdict travels in the estimate
// (msg::LocalizationEstimate::health) to the motor thread's SafetySupervisor.
//
// In, per frame: its CLOCK_MONOTONIC time, a signature of its pixels (pixel_signature()), the
// distance VO says the robot has travelled so far and whether VO is tracking, and the wheel
// odometry current then (or none).
// Out: health flags.
//  - kHealthCameraFrozen: `freeze_frames` frames in a row whose time does not advance, or whose
//    pixels are identical to the previous frame's while the wheels say the robot moves (a driver
//    re-delivering one buffer). A camera that delivers nothing gives no estimates at all, which
//    the motor thread sees as estimate-stale.
//  - kHealthOdometryMismatch: over the last window_s of tracked frames, the distance VO travelled
//    and the distance the wheels travelled differ by more than max(slip_m, slip_fraction x the
//    wheel distance): wheels spinning in mud (wheels move, VO does not) or a kidnap (VO moves,
//    the wheels do not). Judged only over a window VO tracked throughout and the wheels reported.
// Pure computation: no I/O, no allocation, fixed capacity.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>

#include <opencv2/core.hpp>

#include "src/msg/localization_estimate.hpp"
#include "src/msg/wheel_odometry.hpp"

namespace relazy::app {

struct FrameHealthConfig {
  int freeze_frames = 10;      // consecutive repeated frames that mean "frozen"
  double moving_mps = 0.05;    // wheel speed above which identical pixels are suspicious
  double window_s = 2.0;       // VO vs wheels compared over this much time
  double slip_m = 0.5;         // disagreement always tolerated over the window
  double slip_fraction = 0.5;  // ... and this fraction of the wheel distance
};

// FNV-1a over an 8 x 8 grid of pixels (all channels): identical frames give identical
// signatures; sensor noise makes two real frames differ.
inline std::uint64_t pixel_signature(const cv::Mat& img) {
  std::uint64_t h = 1469598103934665603ull;
  if (img.empty()) return h;
  const std::size_t bytes = img.elemSize();
  for (int gy = 0; gy < 8; ++gy) {
    const int r = (2 * gy + 1) * img.rows / 16;
    const std::uint8_t* row = img.ptr<std::uint8_t>(r);
    for (int gx = 0; gx < 8; ++gx) {
      const std::uint8_t* p = row + static_cast<std::size_t>((2 * gx + 1) * img.cols / 16) * bytes;
      for (std::size_t b = 0; b < bytes; ++b) h = (h ^ p[b]) * 1099511628211ull;
    }
  }
  return h;
}

class FrameHealth {
 public:
  explicit FrameHealth(const FrameHealthConfig& cfg) : cfg_(cfg) {}

  // One frame; returns the health flags for its estimate.
  std::uint8_t update(msg::MonoNs t_mono, std::uint64_t signature, double vo_distance_m,
                      bool vo_tracking, const msg::WheelOdometry* wheel) {
    const bool moving = wheel && wheel->valid && std::abs(wheel->v_mps) > cfg_.moving_mps;
    const bool repeated = have_prev_ && (t_mono <= prev_t_ || (signature == prev_sig_ && moving));
    repeats_ = repeated ? repeats_ + 1 : 0;
    // Wheel distance: the speed current at this frame over the time since the previous one.
    if (have_prev_ && t_mono > prev_t_ && wheel && wheel->valid)
      wheel_m_ += std::abs(wheel->v_mps) * static_cast<double>(t_mono - prev_t_) * 1e-9;
    const bool wheels_ok = wheel && wheel->valid;
    if (!vo_tracking || !wheels_ok || repeated) {
      n_ = 0;  // the comparison restarts after any gap
    } else if (!have_prev_ || t_mono > prev_t_) {
      push({t_mono, vo_distance_m, wheel_m_});
    }
    have_prev_ = true;
    if (t_mono > prev_t_) prev_t_ = t_mono;
    prev_sig_ = signature;

    std::uint8_t flags = 0;
    if (repeats_ >= cfg_.freeze_frames) flags |= msg::kHealthCameraFrozen;
    if (mismatch()) flags |= msg::kHealthOdometryMismatch;
    return flags;
  }

 private:
  struct Sample {
    msg::MonoNs t;
    double vo_m, wheel_m;
  };
  static constexpr std::size_t kCapacity = 512;

  void push(const Sample& s) {
    buf_[(head_ + n_) % kCapacity] = s;
    if (n_ < kCapacity) {
      ++n_;
    } else {
      head_ = (head_ + 1) % kCapacity;
    }
  }

  bool mismatch() {
    if (n_ < 2) return false;
    const auto window = static_cast<msg::MonoNs>(cfg_.window_s * 1e9);
    const Sample& last = buf_[(head_ + n_ - 1) % kCapacity];
    // Drop samples older than the window, keeping the one just before it as the reference.
    while (n_ > 2 && last.t - buf_[(head_ + 1) % kCapacity].t >= window) {
      head_ = (head_ + 1) % kCapacity;
      --n_;
    }
    const Sample& first = buf_[head_];
    if (last.t - first.t < window) return false;  // not a whole window yet
    const double vo = last.vo_m - first.vo_m, wheels = last.wheel_m - first.wheel_m;
    return std::abs(vo - wheels) > std::max(cfg_.slip_m, cfg_.slip_fraction * wheels);
  }

  FrameHealthConfig cfg_;
  bool have_prev_ = false;
  msg::MonoNs prev_t_ = 0;
  std::uint64_t prev_sig_ = 0;
  int repeats_ = 0;
  double wheel_m_ = 0.0;
  std::array<Sample, kCapacity> buf_{};
  std::size_t head_ = 0, n_ = 0;
};

}  // namespace relazy::app
