// JoystickThread on a FIFO carrying js_event records (what /dev/input/jsN delivers): it publishes
// the stick's state with a fresh heartbeat, reads an unplugged stick as released, and reconnects
// by itself when the device comes back.
#include "src/app/joystick_thread.hpp"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <linux/joystick.h>
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <string>
#include <thread>

namespace relazy::app {
namespace {

class FakeStick {
 public:
  FakeStick() {
    char tmpl[] = "/tmp/relazy-jst-XXXXXX";
    dir_ = ::mkdtemp(tmpl);
    path_ = dir_ + "/js0";
  }
  ~FakeStick() {
    unplug();
    std::filesystem::remove_all(dir_);
  }
  // O_RDWR on a FIFO never blocks and keeps a writer present while the reader comes and goes.
  void plug() {
    if (!std::filesystem::exists(path_)) {
      ASSERT_EQ(::mkfifo(path_.c_str(), 0600), 0);
    }
    fd_ = ::open(path_.c_str(), O_RDWR | O_NONBLOCK);
    ASSERT_GE(fd_, 0);
  }
  void unplug() {
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
  }
  void event(std::uint8_t type, std::uint8_t number, std::int16_t value) {
    js_event e{};
    e.type = type;
    e.number = number;
    e.value = value;
    ASSERT_EQ(::write(fd_, &e, sizeof e), static_cast<ssize_t>(sizeof e));
  }
  const std::string& path() const { return path_; }

 private:
  std::string dir_, path_;
  int fd_ = -1;
};

// Waits (real time) up to `s` seconds for `pred` on the mailbox's latest state.
template <class P>
bool eventually(const JoystickMailbox& box, double s, P pred, hal::JoystickState* out = nullptr) {
  const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(s);
  hal::JoystickState st;
  while (std::chrono::steady_clock::now() < until) {
    if (box.read(st) && pred(st)) {
      if (out) *out = st;
      return true;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return false;
}

JoystickThreadConfig config(const std::string& device) {
  JoystickThreadConfig c;
  c.device = device;
  c.poll_ns = 20'000'000;
  c.reconnect_min_ns = 50'000'000;
  c.reconnect_max_ns = 400'000'000;
  return c;
}

TEST(JoystickThread, PublishesTheStickWithAFreshHeartbeat) {
  FakeStick stick;
  stick.plug();
  JoystickMailbox box;
  JoystickThread th(config(stick.path()), box);
  th.start();
  stick.event(JS_EVENT_BUTTON, 0, 1);
  stick.event(JS_EVENT_AXIS, 1, -32767);
  const hal::JoystickMapping m;
  hal::JoystickState s;
  ASSERT_TRUE(eventually(
      box, 2.0, [](const hal::JoystickState& st) { return st.events >= 2; }, &s));
  EXPECT_TRUE(s.connected);
  EXPECT_TRUE(s.buttons[0]);
  EXPECT_EQ(s.axes[1], -32767);
  // Nothing changes on the stick, yet the reader keeps stamping it: held still is still live.
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  ASSERT_TRUE(box.read(s));
  const msg::MonoNs now = msg::mono_now_ns();
  EXPECT_LT(now - s.t_polled, 100'000'000) << "heartbeat older than 5 poll periods";
  EXPECT_TRUE(hal::deadman_pressed(s, m, now));
  EXPECT_EQ(th.stats().events.load(), 2u);
  th.stop();
  // A stopped reader leaves a released stick behind, never the last pressed state.
  ASSERT_TRUE(box.read(s));
  EXPECT_FALSE(hal::deadman_pressed(s, m, msg::mono_now_ns()));
}

TEST(JoystickThread, UnpluggedStickIsReleasedAndReconnects) {
  FakeStick stick;
  stick.plug();
  JoystickMailbox box;
  JoystickThread th(config(stick.path()), box);
  th.start();
  stick.event(JS_EVENT_BUTTON, 0, 1);
  const hal::JoystickMapping m;
  auto pressed = [&](const hal::JoystickState& st) {
    return hal::deadman_pressed(st, m, msg::mono_now_ns());
  };
  ASSERT_TRUE(eventually(box, 2.0, pressed));
  stick.unplug();  // end of stream, as a FIFO's writer closing (ENODEV on a real device)
  hal::JoystickState s;
  ASSERT_TRUE(eventually(
      box, 1.0, [](const hal::JoystickState& st) { return !st.connected; }, &s));
  EXPECT_FALSE(s.buttons[0]);
  EXPECT_EQ(th.stats().disconnects.load(), 1u);
  EXPECT_FALSE(th.stats().connected.load());
  // Plugged back in with the button held: the kernel replays the state on open, as here.
  stick.plug();
  stick.event(JS_EVENT_BUTTON | JS_EVENT_INIT, 0, 1);
  ASSERT_TRUE(eventually(box, 2.0, pressed)) << "did not reconnect within the back-off";
  EXPECT_GE(th.stats().opens.load(), 2u);
}

TEST(JoystickThread, MissingDeviceIsRetriedWithBackOff) {
  FakeStick stick;  // no FIFO yet: the device is not plugged in at start-up
  JoystickMailbox box;
  JoystickThread th(config(stick.path()), box);
  th.start();
  hal::JoystickState s;
  ASSERT_TRUE(eventually(
      box, 1.0, [](const hal::JoystickState& st) { return st.t_polled > 0; }, &s));
  EXPECT_FALSE(s.connected);
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));
  // 50, 100, 200, 400, 400 ms...: a handful of attempts in a second, not one per poll period.
  const auto failures = th.stats().open_failures.load();
  EXPECT_GE(failures, 3u);
  EXPECT_LE(failures, 7u);
  stick.plug();
  stick.event(JS_EVENT_BUTTON, 0, 1);
  const hal::JoystickMapping m;
  EXPECT_TRUE(eventually(box, 2.0, [&](const hal::JoystickState& st) {
    return hal::deadman_pressed(st, m, msg::mono_now_ns());
  }));
}

}  // namespace
}  // namespace relazy::app
