#include "hal/joystick/joystick.hpp"

#include <fcntl.h>
#include <linux/joystick.h>
#include <poll.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>

namespace relazy::hal {

static_assert(sizeof(js_event) == 8, "js_event is the 8-byte kernel record");

std::unique_ptr<Joystick> Joystick::open(const std::string& path, std::string* error) {
  std::unique_ptr<Joystick> j(new Joystick());
  j->path_ = path;
  if (!j->reopen(error)) return nullptr;
  return j;
}

Joystick::~Joystick() {
  if (fd_ >= 0) ::close(fd_);
}

bool Joystick::reopen(std::string* error) {
  if (fd_ >= 0) ::close(fd_);
  fd_ = ::open(path_.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
  if (fd_ < 0) {
    if (error) *error = "joystick '" + path_ + "': " + std::strerror(errno);
    return false;
  }
  state_ = JoystickState{};
  state_.connected = true;
  n_partial_ = 0;
  return true;
}

void Joystick::disconnect() {
  state_.connected = false;
  state_.buttons.fill(false);
  state_.axes.fill(0);
}

void Joystick::apply(const std::uint8_t* b, msg::MonoNs now) {
  js_event e;
  std::memcpy(&e, b, sizeof e);
  const std::uint8_t type = e.type & static_cast<std::uint8_t>(~JS_EVENT_INIT);
  ++state_.events;
  state_.t_last_event = now;
  if (type == JS_EVENT_BUTTON && e.number < JoystickState::kMaxButtons) {
    state_.buttons[e.number] = e.value != 0;
  } else if (type == JS_EVENT_AXIS && e.number < JoystickState::kMaxAxes) {
    state_.axes[e.number] = e.value;
  } else {
    ++state_.ignored;
  }
}

int Joystick::poll(std::int64_t timeout_ns) {
  if (fd_ < 0 || !state_.connected) return 0;
  int applied = 0;
  bool waited = false;
  for (;;) {
    std::uint8_t buf[8 * 32];
    std::size_t have = n_partial_;
    std::memcpy(buf, partial_.data(), n_partial_);
    const ssize_t r = ::read(fd_, buf + have, sizeof buf - have);
    if (r > 0) {
      have += static_cast<std::size_t>(r);
      const msg::MonoNs now = msg::mono_now_ns();
      std::size_t off = 0;
      for (; off + 8 <= have; off += 8, ++applied) apply(buf + off, now);
      n_partial_ = have - off;
      std::memcpy(partial_.data(), buf + off, n_partial_);
      continue;
    }
    if (r == 0) {  // end of stream: the writer (FIFO) or device went away
      disconnect();
      return applied;
    }
    if (errno == EINTR) continue;
    if (errno == ENODEV) {
      disconnect();
      return applied;
    }
    if (errno != EAGAIN && errno != EWOULDBLOCK) return applied;
    if (applied > 0 || waited || timeout_ns <= 0) return applied;
    pollfd p{fd_, POLLIN, 0};
    timespec ts{static_cast<time_t>(timeout_ns / 1'000'000'000),
                static_cast<long>(timeout_ns % 1'000'000'000)};
    ::ppoll(&p, 1, &ts, nullptr);
    waited = true;
  }
}

namespace {
double scaled(std::int16_t raw, bool invert, double deadzone) {
  double a = std::max(-1.0, static_cast<double>(raw) / 32767.0);
  if (invert) a = -a;
  if (std::abs(a) < deadzone) return 0.0;
  // Rescale so output starts from 0 at the edge of the dead zone.
  return std::copysign((std::abs(a) - deadzone) / (1.0 - deadzone), a);
}
}  // namespace

bool joystick_live(const JoystickState& s, const JoystickMapping& m, msg::MonoNs now) {
  if (!s.connected || now - s.t_polled > m.stale_ns) return false;
  return m.event_timeout_ns <= 0 || now - s.t_last_event <= m.event_timeout_ns;
}

msg::DriveCommand joystick_command(const JoystickState& s, const JoystickMapping& m,
                                   msg::MonoNs now) {
  msg::DriveCommand c;
  c.t_mono = now;
  c.source = msg::CommandSource::joystick;
  if (!joystick_live(s, m, now)) return c;
  if (m.deadman_button >= 0 && !deadman_pressed(s, m, now)) return c;
  if (m.axis_forward >= 0 && m.axis_forward < JoystickState::kMaxAxes) {
    c.v_mps = m.max_speed_mps * scaled(s.axes[static_cast<std::size_t>(m.axis_forward)],
                                       m.invert_forward, m.deadzone);
  }
  if (m.axis_turn >= 0 && m.axis_turn < JoystickState::kMaxAxes) {
    c.omega_rps = m.max_omega_rps *
                  scaled(s.axes[static_cast<std::size_t>(m.axis_turn)], m.invert_turn, m.deadzone);
  }
  return c;
}

bool deadman_pressed(const JoystickState& s, const JoystickMapping& m, msg::MonoNs now) {
  if (m.deadman_button < 0 || m.deadman_button >= JoystickState::kMaxButtons ||
      !joystick_live(s, m, now))
    return false;
  return s.buttons[static_cast<std::size_t>(m.deadman_button)];
}

}  // namespace relazy::hal
