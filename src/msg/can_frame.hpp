#pragma once
// CanFrame: one classic CAN 2.0 frame as hal/can sends and receives it.
// can_id uses linux/can.h conventions: bits 0-28 identifier, CAN_EFF_FLAG 0x80000000 (29-bit),
// CAN_RTR_FLAG 0x40000000, CAN_ERR_FLAG 0x20000000 (error frame).
#include <array>
#include <cstdint>

#include "src/msg/time.hpp"

namespace relazy::msg {

struct CanFrame {
  static constexpr std::uint32_t kEffFlag = 0x80000000u;
  static constexpr std::uint32_t kRtrFlag = 0x40000000u;
  static constexpr std::uint32_t kErrFlag = 0x20000000u;
  static constexpr std::uint32_t kSffMask = 0x000007FFu;
  static constexpr std::uint32_t kEffMask = 0x1FFFFFFFu;

  std::uint32_t can_id = 0;
  std::uint8_t len = 0;  // 0..8
  std::array<std::uint8_t, 8> data{};
  MonoNs t_mono = 0;     // receive time (driver), or 0 for frames to send
};

}  // namespace relazy::msg
