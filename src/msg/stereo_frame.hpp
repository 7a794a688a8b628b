#pragma once
// StereoFrame: one rectified stereo pair. The pixels live in a fixed pool owned by the camera
// driver (hal/camera); the queue between the camera and localization threads carries only the
// slot index and the metadata here.
#include <cstdint>

#include "src/msg/time.hpp"

namespace relazy::msg {

struct StereoFrame {
  MonoNs t_mono = 0;           // CLOCK_MONOTONIC at capture (driver)
  double t_sensor_s = 0.0;     // sensor / dataset time, seconds
  std::uint32_t sequence = 0;  // frame counter from the source
  std::uint16_t pool_slot = 0; // index into the camera's frame pool
  std::uint16_t width = 0;
  std::uint16_t height = 0;
};

}  // namespace relazy::msg
