#pragma once
// FramePool: the fixed set of preallocated left/right 8-bit grayscale images a StereoSource writes
// into. The queue between the camera and localization threads carries only a slot index
// (msg::StereoFrame::pool_slot); the pixels stay here.
//
// Slot life cycle (lock-free, one producer thread and one consumer thread):
//   free --acquire()--> writing --publish()--> held by the consumer --release()--> free
//   writing --abandon()--> free                       (the producer failed to fill the slot)
// The consumer must release() every slot it received, including frames it drops; a source whose
// consumer holds every slot reports ReadStatus::no_free_slot instead of overwriting.
#include <opencv2/core.hpp>

#include <atomic>
#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

namespace relazy::hal::camera {

class FramePool {
 public:
  FramePool(std::uint16_t slots, int width, int height);
  FramePool(const FramePool&) = delete;
  FramePool& operator=(const FramePool&) = delete;

  std::uint16_t size() const { return static_cast<std::uint16_t>(left_.size()); }
  int width() const { return width_; }
  int height() const { return height_; }

  // Pixel access; the Mats are CV_8UC1, width x height, continuous, and never reallocated.
  const cv::Mat& left(std::uint16_t slot) const { return left_[slot]; }
  const cv::Mat& right(std::uint16_t slot) const { return right_[slot]; }
  cv::Mat& left_for_write(std::uint16_t slot) { return left_[slot]; }
  cv::Mat& right_for_write(std::uint16_t slot) { return right_[slot]; }

  // Producer: a free slot, now owned by the producer; nullopt when the consumer holds them all.
  std::optional<std::uint16_t> acquire();
  void publish(std::uint16_t slot);
  void abandon(std::uint16_t slot);
  // Consumer: done with the slot's pixels.
  void release(std::uint16_t slot);

  std::uint16_t slots_free() const;

 private:
  enum State : std::uint8_t { kFree = 0, kWriting = 1, kHeld = 2 };
  int width_, height_;
  std::vector<cv::Mat> left_, right_;
  std::unique_ptr<std::atomic<std::uint8_t>[]> state_;
  std::uint16_t next_ = 0;  // producer-side round-robin cursor: reuse the least recently used slot
};

}  // namespace relazy::hal::camera
