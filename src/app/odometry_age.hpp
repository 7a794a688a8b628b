#pragma once
// Wheel odometry for a camera frame (issue 15: odometry that had stopped arriving was used
// indefinitely — its last twist dead-reckoned every later frame, on a robot whose drives had
// gone quiet).
//
// The localization thread keeps the last kCapacity msg::WheelOdometry samples the motor thread
// produced (1.3 s at 50 Hz) and gives a frame the sample nearest the frame's time, when one is
// within max_age of it: a frame handled late (a loaded machine, a recorded source) still gets
// the motion of its own time, and a frame after the drives went quiet gets none. The motor
// thread stamps odometry with when the drives' velocity actuals arrived, not with its cycle.
// Fixed memory; no allocation.
#include <array>
#include <cstdint>

#include "src/msg/time.hpp"
#include "src/msg/wheel_odometry.hpp"

namespace relazy::app {

// The bound for a motor loop of period `period_ns`: five periods, at least 100 ms (a missed
// TPDO or two is not a stop of the wheels).
inline std::int64_t odometry_max_age_ns(std::int64_t period_ns) {
  const std::int64_t five = 5 * period_ns;
  return five > 100'000'000 ? five : 100'000'000;
}

class OdometryHistory {
 public:
  static constexpr int kCapacity = 64;

  explicit OdometryHistory(std::int64_t max_age_ns) : max_age_(max_age_ns) {}

  // Valid samples only (an invalid one says the drives are not all reporting: no motion prior).
  void push(const msg::WheelOdometry& o) {
    if (!o.valid || o.t_mono == 0) return;
    head_ = (head_ + 1) % kCapacity;
    ring_[static_cast<std::size_t>(head_)] = o;
    if (count_ < kCapacity) ++count_;
  }

  // The sample nearest t_frame if it lies within max_age of it, else null.
  const msg::WheelOdometry* at(msg::MonoNs t_frame) const {
    const msg::WheelOdometry* best = nullptr;
    std::int64_t best_d = max_age_;
    for (int i = 0; i < count_; ++i) {
      const msg::WheelOdometry& o =
          ring_[static_cast<std::size_t>((head_ - i + kCapacity) % kCapacity)];
      const std::int64_t d = o.t_mono > t_frame ? o.t_mono - t_frame : t_frame - o.t_mono;
      if (d <= best_d) {
        best = &o;
        best_d = d;
      }
    }
    return best;
  }

  bool empty() const { return count_ == 0; }

 private:
  std::int64_t max_age_;
  std::array<msg::WheelOdometry, kCapacity> ring_{};
  int head_ = -1;
  int count_ = 0;
};

}  // namespace relazy::app
