#pragma once
// JoystickThread: reads one joystick (hal::Joystick: /dev/input/jsN, or any fd carrying js_event
// records) on its own non-real-time thread and publishes its state to a latest-value mailbox.
//
// In:  the device named in the configuration (joystick.device, or safety.deadman_device).
// Out: hal::JoystickState in a Mailbox, written every poll (at least every poll_ns, so its
//      t_polled is the reader's heartbeat); counters readable from any thread.
//
// The motor thread never touches the device: it reads the mailbox, and hal::joystick_live()
// turns a stale heartbeat, a disconnect or (optionally) a quiet device into a released stick.
// When the device is missing or goes away (unplugged: ENODEV, a FIFO's writer closing) the thread
// publishes a disconnected state and reopens it with back-off (reconnect_min_ns doubling up to
// reconnect_max_ns), and stops within poll_ns of stop().
#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <thread>

#include "hal/joystick/joystick.hpp"
#include "src/app/mailbox.hpp"

namespace relazy::app {

using JoystickMailbox = Mailbox<hal::JoystickState>;

struct JoystickThreadConfig {
  std::string device;
  std::int64_t poll_ns = 20'000'000;
  std::int64_t reconnect_min_ns = 100'000'000;
  std::int64_t reconnect_max_ns = 2'000'000'000;
};

struct JoystickThreadStats {
  std::atomic<std::uint64_t> events{0};
  std::atomic<std::uint64_t> opens{0};
  std::atomic<std::uint64_t> open_failures{0};
  std::atomic<std::uint64_t> disconnects{0};
  std::atomic<bool> connected{false};
};

class JoystickThread {
 public:
  JoystickThread(JoystickThreadConfig config, JoystickMailbox& out);
  ~JoystickThread();
  JoystickThread(const JoystickThread&) = delete;
  JoystickThread& operator=(const JoystickThread&) = delete;

  void start();
  void stop();  // joins

  const JoystickThreadStats& stats() const { return stats_; }
  const std::string& device() const { return cfg_.device; }

 private:
  void run();
  void publish_disconnected();
  void sleep_interruptible(std::int64_t ns);

  JoystickThreadConfig cfg_;
  JoystickMailbox& out_;
  std::unique_ptr<hal::Joystick> js_;
  JoystickThreadStats stats_;
  std::atomic<bool> running_{false};
  std::thread thread_;
};

}  // namespace relazy::app
