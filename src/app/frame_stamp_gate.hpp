#pragma once
// FrameStampGate: a camera frame's time is checked where it enters relazy (the camera thread),
// before anything is computed from it (issue 16: writer timestamps are not trusted).
//
// In:  each frame's CLOCK_MONOTONIC stamp (taken by the driver or the shared-memory writer) and,
//      for a live camera, the reader's own CLOCK_MONOTONIC now.
// Out: accept or refuse, and counts of each refusal.
//  - future: a stamp later than now (+ a small tolerance for the two clock reads) cannot be a
//    capture time on the same clock; it is a writer's clock gone wrong. Recorded sources
//    (datasets) are not live and skip this check.
//  - not_increasing: a stamp at or before the last accepted one (a repeated or reordered frame).
// A refused frame is never processed: one bad stamp would otherwise stretch the motion prior
// over the gap it claims (30 s ahead: the estimate unsafe, every later frame "in the past").
// No allocation; one producer thread.
#include <cstdint>

#include "src/msg/time.hpp"

namespace relazy::app {

class FrameStampGate {
 public:
  enum class Verdict : std::uint8_t { ok, future, not_increasing };

  explicit FrameStampGate(std::int64_t future_tolerance_ns = 5'000'000)
      : tolerance_ns_(future_tolerance_ns) {}

  // now <= 0: a recorded source, no clock to compare with.
  Verdict check(msg::MonoNs stamp, msg::MonoNs now) {
    if (now > 0 && stamp > now + tolerance_ns_) {
      ++future_;
      return Verdict::future;
    }
    if (last_ != 0 && stamp <= last_) {
      ++not_increasing_;
      return Verdict::not_increasing;
    }
    last_ = stamp;
    return Verdict::ok;
  }

  std::uint64_t future() const { return future_; }
  std::uint64_t not_increasing() const { return not_increasing_; }

 private:
  std::int64_t tolerance_ns_;
  msg::MonoNs last_ = 0;
  std::uint64_t future_ = 0, not_increasing_ = 0;
};

}  // namespace relazy::app
