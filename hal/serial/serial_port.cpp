#include "hal/serial/serial_port.hpp"

#include <fcntl.h>
#include <poll.h>
#include <termios.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <ctime>
#include <utility>

#include "src/msg/time.hpp"

namespace relazy::hal {
namespace {

constexpr std::int64_t kNsPerMs = 1'000'000;

void sleep_ms(int ms) {
  if (ms <= 0) return;
  timespec ts{ms / 1000, static_cast<long>(ms % 1000) * kNsPerMs};
  while (nanosleep(&ts, &ts) != 0 && errno == EINTR) {
  }
}

// Raw 8N1: the receiver's bytes arrive untouched (no CR/LF mapping, no XON/XOFF, no echo).
bool configure_raw(int fd, speed_t speed) {
  termios tio{};
  if (tcgetattr(fd, &tio) != 0) return false;
  cfmakeraw(&tio);
  tio.c_cflag &= ~static_cast<tcflag_t>(CSIZE | PARENB | CSTOPB | CRTSCTS);
  tio.c_cflag |= CS8 | CLOCAL | CREAD;
  tio.c_iflag &= ~static_cast<tcflag_t>(IXON | IXOFF | IXANY);
  tio.c_cc[VMIN] = 0;  // poll() does the waiting
  tio.c_cc[VTIME] = 0;
  if (cfsetispeed(&tio, speed) != 0 || cfsetospeed(&tio, speed) != 0) return false;
  if (tcsetattr(fd, TCSANOW, &tio) != 0) return false;
  // Bytes that arrived before raw mode went through the cooked line discipline: drop them.
  tcflush(fd, TCIFLUSH);
  return true;
}

}  // namespace

unsigned baud_to_speed(int baud) {
  switch (baud) {
    case 1200:
      return B1200;
    case 2400:
      return B2400;
    case 4800:
      return B4800;
    case 9600:
      return B9600;
    case 19200:
      return B19200;
    case 38400:
      return B38400;
    case 57600:
      return B57600;
    case 115200:
      return B115200;
    case 230400:
      return B230400;
    case 460800:
      return B460800;
    case 500000:
      return B500000;
    case 921600:
      return B921600;
    case 1000000:
      return B1000000;
    case 1500000:
      return B1500000;
    case 2000000:
      return B2000000;
    case 3000000:
      return B3000000;
    case 4000000:
      return B4000000;
    default:
      return 0;
  }
}

SerialPort::SerialPort(SerialConfig config) : config_(std::move(config)) {
  backoff_ms_ = std::max(1, config_.reopen_min_ms);
}

SerialPort::~SerialPort() {
  close();
}

bool SerialPort::open() {
  close();
  const speed_t speed = baud_to_speed(config_.baud);
  if (speed == 0) {
    last_error_ = EINVAL;
    ++counters_.open_failures;
    return false;
  }
  const int fd = ::open(config_.device.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) {
    last_error_ = errno;
    ++counters_.open_failures;
    return false;
  }
  if (isatty(fd) && !configure_raw(fd, speed)) {
    last_error_ = errno;
    ::close(fd);
    ++counters_.open_failures;
    return false;
  }
  fd_ = fd;
  last_error_ = 0;
  backoff_ms_ = std::max(1, config_.reopen_min_ms);
  ++counters_.opens;
  return true;
}

void SerialPort::close() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

void SerialPort::mark_disconnected(int err, ReadResult& r) {
  close();
  last_error_ = err;
  ++counters_.disconnects;
  r.event = SerialEvent::disconnected;
  r.error = err;
  backoff_ms_ = std::max(1, config_.reopen_min_ms);
  next_open_ns_ = msg::mono_now_ns() + backoff_ms_ * kNsPerMs;
}

ReadResult SerialPort::read(std::uint8_t* buf, std::size_t n, int timeout_ms) {
  ReadResult r;
  if (fd_ < 0) {
    const std::int64_t now = msg::mono_now_ns();
    if (now < next_open_ns_) {
      const auto wait_ms = static_cast<int>((next_open_ns_ - now + kNsPerMs - 1) / kNsPerMs);
      sleep_ms(std::min(wait_ms, timeout_ms));
      return r;
    }
    if (!open()) {
      r.event = SerialEvent::open_failed;
      r.error = last_error_;
      next_open_ns_ = msg::mono_now_ns() + backoff_ms_ * kNsPerMs;
      backoff_ms_ = std::min(backoff_ms_ * 2, std::max(1, config_.reopen_max_ms));
      return r;
    }
    r.event = SerialEvent::opened;
  }

  pollfd pfd{fd_, POLLIN, 0};
  const int pr = poll(&pfd, 1, timeout_ms);
  if (pr < 0) {
    if (errno != EINTR) mark_disconnected(errno, r);
    return r;
  }
  if (pr == 0) return r;  // timeout
  if (pfd.revents & POLLNVAL) {
    mark_disconnected(EBADF, r);
    return r;
  }
  // Read even on POLLHUP: bytes written just before the hang-up are still delivered first.
  const ssize_t got = ::read(fd_, buf, n);
  if (got > 0) {
    r.bytes = static_cast<std::size_t>(got);
    counters_.bytes += r.bytes;
    return r;
  }
  if (got == 0) {
    mark_disconnected(0, r);  // EOF: the device or the writer went away
    return r;
  }
  if (errno == EAGAIN || errno == EINTR) {
    if (pfd.revents & (POLLHUP | POLLERR)) mark_disconnected(0, r);
    return r;
  }
  mark_disconnected(errno, r);  // EIO (pty master closed, USB gone), ENODEV, ...
  return r;
}

}  // namespace relazy::hal
