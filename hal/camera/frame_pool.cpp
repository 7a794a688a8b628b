#include "hal/camera/frame_pool.hpp"

namespace relazy::hal::camera {

FramePool::FramePool(std::uint16_t slots, int width, int height)
    : width_(width), height_(height), state_(new std::atomic<std::uint8_t>[slots]) {
  left_.reserve(slots);
  right_.reserve(slots);
  for (std::uint16_t i = 0; i < slots; ++i) {
    left_.emplace_back(height, width, CV_8UC1, cv::Scalar(0));
    right_.emplace_back(height, width, CV_8UC1, cv::Scalar(0));
    state_[i].store(kFree, std::memory_order_relaxed);
  }
}

std::optional<std::uint16_t> FramePool::acquire() {
  const std::uint16_t n = size();
  for (std::uint16_t k = 0; k < n; ++k) {
    std::uint16_t slot = static_cast<std::uint16_t>((next_ + k) % n);
    std::uint8_t expected = kFree;
    if (state_[slot].compare_exchange_strong(expected, kWriting, std::memory_order_acquire)) {
      next_ = static_cast<std::uint16_t>((slot + 1) % n);
      return slot;
    }
  }
  return std::nullopt;
}

void FramePool::publish(std::uint16_t slot) {
  state_[slot].store(kHeld, std::memory_order_release);
}
void FramePool::abandon(std::uint16_t slot) {
  state_[slot].store(kFree, std::memory_order_release);
}
void FramePool::release(std::uint16_t slot) {
  state_[slot].store(kFree, std::memory_order_release);
}

std::uint16_t FramePool::slots_free() const {
  std::uint16_t free = 0;
  for (std::uint16_t i = 0; i < size(); ++i)
    if (state_[i].load(std::memory_order_relaxed) == kFree) ++free;
  return free;
}

}  // namespace relazy::hal::camera
