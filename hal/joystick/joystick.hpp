#pragma once
// Joystick: a Linux joystick device (/dev/input/jsN, the js_event API of linux/joystick.h) for
// manual driving during teach and as the dead-man switch during repeat.
//
// Consumes: 8-byte js_event records {u32 time_ms, s16 value, u8 type, u8 number} from any file
// descriptor (a device, or a pipe/FIFO in tests); type 0x01 button, 0x02 axis, 0x80 flags the
// synthetic initial-state events the kernel sends on open.
// Produces: JoystickState (axes, buttons, last event time, connected) and, through
// JoystickMapping, a DriveCommand and the dead-man state. A stick that is not live reads as
// all-released, so the dead-man drops and the command is zero: disconnected (ENODEV, or end of
// stream), a reader that has not polled it for stale_ns (its thread stalled or died), or, when
// event_timeout_ns is set, no event for that long (for pads and radio bridges that repeat
// their state periodically; the kernel's own joystick API reports changes only).
//
// The device is read by one non-real-time thread (src/app/joystick_thread.hpp), which publishes
// JoystickState to a mailbox; the motor thread reads the mailbox and calls the pure functions at
// the end of this header, never the device.
#include <array>
#include <cstdint>
#include <memory>
#include <string>

#include "src/msg/drive_command.hpp"
#include "src/msg/time.hpp"

namespace relazy::hal {

struct JoystickState {
  static constexpr int kMaxAxes = 16;
  static constexpr int kMaxButtons = 32;
  std::array<std::int16_t, kMaxAxes> axes{};
  std::array<bool, kMaxButtons> buttons{};
  msg::MonoNs t_last_event = 0;
  msg::MonoNs t_polled = 0;  // when the reader last looked at the device (its heartbeat)
  std::uint32_t events = 0;
  std::uint32_t ignored = 0;  // numbers beyond our arrays, unknown types
  bool connected = false;
};

class Joystick {
 public:
  // Opens a device or FIFO read-only, non-blocking. nullptr and a message on failure.
  static std::unique_ptr<Joystick> open(const std::string& path, std::string* error);
  ~Joystick();

  // Reads every event available, waiting up to timeout_ns for the first. Returns the number
  // of events applied (0 on timeout); marks the stick disconnected on ENODEV or end of stream.
  int poll(std::int64_t timeout_ns);
  const JoystickState& state() const { return state_; }
  void mark_polled(msg::MonoNs now) { state_.t_polled = now; }
  const std::string& path() const { return path_; }
  int fd() const { return fd_; }
  // Reopen after a disconnect (call with back-off from a non-real-time context).
  bool reopen(std::string* error);

 private:
  Joystick() = default;
  void apply(const std::uint8_t* ev, msg::MonoNs now);
  void disconnect();

  int fd_ = -1;
  std::string path_;
  JoystickState state_{};
  std::array<std::uint8_t, 8> partial_{};  // a record split across reads
  std::size_t n_partial_ = 0;
};

// How sticks and buttons drive the robot. Axis values are -32767..32767; the Linux convention
// is that pushing a stick forward gives negative values, hence the default invert.
struct JoystickMapping {
  int axis_forward = 1;
  int axis_turn = 0;
  bool invert_forward = true;
  bool invert_turn = true;  // stick left (negative) = turn left (positive omega)
  int deadman_button = 0;   // held while driving; -1: none (the stick alone drives)
  double max_speed_mps = 0.5;
  double max_omega_rps = 0.8;
  double deadzone = 0.05;               // fraction of full scale
  std::int64_t stale_ns = 500'000'000;  // the reader has not polled for this long: released
  std::int64_t event_timeout_ns = 0;    // no event for this long: released (0: no such limit)
};

// Connected, polled within stale_ns of now, and (event_timeout_ns > 0) an event within that.
bool joystick_live(const JoystickState& s, const JoystickMapping& m, msg::MonoNs now);
// The sticks as (v, omega); zero unless the stick is live and its dead-man button (when it has
// one) is held.
msg::DriveCommand joystick_command(const JoystickState& s, const JoystickMapping& m,
                                   msg::MonoNs now);
// The dead-man button held on a live stick; false without a button (deadman_button < 0).
bool deadman_pressed(const JoystickState& s, const JoystickMapping& m, msg::MonoNs now);

}  // namespace relazy::hal
