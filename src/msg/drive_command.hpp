#pragma once
// DriveCommand: what the path tracker (or a joystick during teach) asks of the drives.
#include <cstdint>

#include "src/msg/time.hpp"

namespace relazy::msg {

enum class CommandSource : std::uint8_t { none = 0, tracker, joystick, safety_stop };

struct DriveCommand {
  MonoNs t_mono = 0;
  double v_mps = 0.0;      // vehicle forward speed
  double omega_rps = 0.0;  // vehicle yaw rate
  CommandSource source = CommandSource::none;
};

}  // namespace relazy::msg
