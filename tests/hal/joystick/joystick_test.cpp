// Joystick over a FIFO carrying js_event records, as the kernel's /dev/input/jsN delivers them.
#include "hal/joystick/joystick.hpp"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <linux/joystick.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <string>

namespace relazy::hal {
namespace {

class Fifo {
 public:
  Fifo() {
    char tmpl[] = "/tmp/relazy-js-XXXXXX";
    dir_ = ::mkdtemp(tmpl);
    path_ = dir_ + "/js0";
    EXPECT_EQ(::mkfifo(path_.c_str(), 0600), 0);
  }
  ~Fifo() {
    if (w_ >= 0) ::close(w_);
    ::unlink(path_.c_str());
    ::rmdir(dir_.c_str());
  }
  void open_writer() { w_ = ::open(path_.c_str(), O_WRONLY | O_NONBLOCK); }
  void write_event(std::uint8_t type, std::uint8_t number, std::int16_t value,
                   std::size_t first_bytes = 8) {
    js_event e{};
    e.time = 1234;
    e.value = value;
    e.type = type;
    e.number = number;
    ASSERT_EQ(::write(w_, &e, first_bytes), static_cast<ssize_t>(first_bytes));
    pending_ = e;
    pending_from_ = first_bytes;
  }
  void write_rest() {
    const auto* b = reinterpret_cast<const std::uint8_t*>(&pending_);
    ASSERT_EQ(::write(w_, b + pending_from_, 8 - pending_from_),
              static_cast<ssize_t>(8 - pending_from_));
  }
  void close_writer() {
    ::close(w_);
    w_ = -1;
  }
  const std::string& path() const { return path_; }

 private:
  std::string dir_, path_;
  int w_ = -1;
  js_event pending_{};
  std::size_t pending_from_ = 8;
};

constexpr std::int64_t kWait = 2'000'000'000;

TEST(Joystick, ReadsInitialStateAxesAndButtons) {
  Fifo fifo;
  std::string err;
  auto js = Joystick::open(fifo.path(), &err);  // non-blocking open needs no writer yet
  ASSERT_TRUE(js) << err;
  fifo.open_writer();
  fifo.write_event(JS_EVENT_BUTTON | JS_EVENT_INIT, 0, 0);
  fifo.write_event(JS_EVENT_AXIS | JS_EVENT_INIT, 1, 0);
  fifo.write_event(JS_EVENT_AXIS, 1, -32767);  // stick fully forward
  fifo.write_event(JS_EVENT_AXIS, 0, -16384);  // half left
  fifo.write_event(JS_EVENT_BUTTON, 0, 1);     // dead-man pressed
  int n = 0;
  while (n < 5 && js->poll(kWait) > 0) n = static_cast<int>(js->state().events);
  ASSERT_EQ(js->state().events, 5u);
  EXPECT_EQ(js->state().axes[1], -32767);
  EXPECT_TRUE(js->state().buttons[0]);
  JoystickMapping m;
  m.deadzone = 0.0;
  const msg::MonoNs now = js->state().t_last_event;  // as the reader would stamp it
  js->mark_polled(now);
  EXPECT_TRUE(deadman_pressed(js->state(), m, now));
  const auto c = joystick_command(js->state(), m, now);
  EXPECT_NEAR(c.v_mps, 0.5, 1e-9);
  EXPECT_NEAR(c.omega_rps, 0.8 * 16384.0 / 32767.0, 1e-9);
  EXPECT_EQ(c.source, msg::CommandSource::joystick);
}

TEST(Joystick, ReassemblesRecordsSplitAcrossReads) {
  Fifo fifo;
  std::string err;
  auto js = Joystick::open(fifo.path(), &err);
  ASSERT_TRUE(js) << err;
  fifo.open_writer();
  fifo.write_event(JS_EVENT_BUTTON, 3, 1, 5);
  EXPECT_EQ(js->poll(50'000'000), 0);
  fifo.write_rest();
  ASSERT_EQ(js->poll(kWait), 1);
  EXPECT_TRUE(js->state().buttons[3]);
  fifo.write_event(JS_EVENT_BUTTON, 200, 1);  // beyond our 32 buttons: counted, ignored
  ASSERT_EQ(js->poll(kWait), 1);
  EXPECT_EQ(js->state().ignored, 1u);
}

TEST(Joystick, DeadzoneAndRelease) {
  JoystickState s;
  s.connected = true;
  s.axes[1] = -1000;  // 3 % forward: inside the 5 % dead zone
  s.buttons[0] = true;
  JoystickMapping m;
  EXPECT_EQ(joystick_command(s, m, 0).v_mps, 0.0);
  s.axes[1] = 32767;  // full back
  EXPECT_NEAR(joystick_command(s, m, 0).v_mps, -0.5, 1e-9);
  s.buttons[0] = false;
  EXPECT_FALSE(deadman_pressed(s, m, 0));
  // The sticks alone do not drive: without the dead-man button held the command is zero.
  EXPECT_EQ(joystick_command(s, m, 0).v_mps, 0.0);
  m.deadman_button = -1;  // a stick without an enable button
  EXPECT_NEAR(joystick_command(s, m, 0).v_mps, -0.5, 1e-9);
  EXPECT_FALSE(deadman_pressed(s, m, 0));  // and no dead-man either
}

// A stick whose reader stopped looking (its thread stalled or died), or, with event_timeout_ns,
// a device that went quiet, reads as released: no dead-man, no motion.
TEST(Joystick, StaleOrSilentStickReadsAsReleased) {
  constexpr msg::MonoNs kT = 100'000'000'000;
  JoystickState s;
  s.connected = true;
  s.buttons[0] = true;
  s.axes[1] = -32767;
  s.t_polled = kT;
  s.t_last_event = kT;
  JoystickMapping m;
  m.deadzone = 0.0;
  EXPECT_TRUE(joystick_live(s, m, kT + m.stale_ns));
  EXPECT_TRUE(deadman_pressed(s, m, kT + m.stale_ns));
  EXPECT_NEAR(joystick_command(s, m, kT + m.stale_ns).v_mps, 0.5, 1e-9);
  const msg::MonoNs late = kT + m.stale_ns + 1;
  EXPECT_FALSE(joystick_live(s, m, late));
  EXPECT_FALSE(deadman_pressed(s, m, late));
  EXPECT_EQ(joystick_command(s, m, late).v_mps, 0.0);

  // Polled, but the device has sent nothing for longer than event_timeout_ns.
  m.event_timeout_ns = 200'000'000;
  s.t_polled = kT + 1'000'000'000;
  EXPECT_FALSE(deadman_pressed(s, m, kT + 1'000'000'000));
  s.t_last_event = kT + 900'000'000;
  EXPECT_TRUE(deadman_pressed(s, m, kT + 1'000'000'000));
  m.event_timeout_ns = 0;  // off (the kernel API reports changes only)
  s.t_last_event = 0;
  EXPECT_TRUE(deadman_pressed(s, m, kT + 1'000'000'000));
  s.connected = false;
  EXPECT_FALSE(deadman_pressed(s, m, kT + 1'000'000'000));
}

TEST(Joystick, DisconnectReleasesEverything) {
  Fifo fifo;
  std::string err;
  auto js = Joystick::open(fifo.path(), &err);
  ASSERT_TRUE(js) << err;
  fifo.open_writer();
  fifo.write_event(JS_EVENT_BUTTON, 0, 1);
  fifo.write_event(JS_EVENT_AXIS, 1, -30000);
  ASSERT_GT(js->poll(kWait), 0);
  JoystickMapping m;
  js->mark_polled(1);
  EXPECT_TRUE(deadman_pressed(js->state(), m, 1));
  fifo.close_writer();  // the stick is unplugged
  js->poll(kWait);
  EXPECT_FALSE(js->state().connected);
  EXPECT_FALSE(deadman_pressed(js->state(), m, 1));
  EXPECT_EQ(joystick_command(js->state(), m, 1).v_mps, 0.0);
  EXPECT_TRUE(js->reopen(&err)) << err;
}

TEST(Joystick, MissingDeviceIsNamed) {
  std::string err;
  EXPECT_FALSE(Joystick::open("/dev/input/js-relazy-none", &err));
  EXPECT_NE(err.find("/dev/input/js-relazy-none"), std::string::npos);
}

}  // namespace
}  // namespace relazy::hal
