#pragma once
// SerialPort: a raw 8N1 serial byte source that survives the device going away.
//
// In:  a device path (e.g. /dev/ttyUSB0, /dev/serial/by-id/..., a pty slave) and a baud rate.
// Out: bytes, via read(), with a poll() timeout, plus events (opened, disconnected) and counters.
//
// The port configures termios raw mode (no echo, no canonical line editing, no flow control, no
// CR/LF translation), 8 data bits, no parity, one stop bit, at the configured baud rate. When the
// device disappears or fails (USB receiver unplugged: read() returns 0 or fails with EIO/ENODEV,
// or poll() reports POLLHUP/POLLERR) the port closes the descriptor, reports `disconnected` once,
// and from then on every read() tries to reopen the device with exponential back-off
// (reopen_min_ms doubling up to reopen_max_ms) until it is back. Nothing throws and nothing
// allocates after construction: errors are values (ReadResult) and errno codes.
//
// A path that opens but is not a terminal (a FIFO, a character device such as /dev/null) is read
// as a plain byte stream without termios configuration; end of file then counts as a disconnect.
#include <cstddef>
#include <cstdint>
#include <string>

namespace relazy::hal {

struct SerialConfig {
  std::string device;
  int baud = 115200;
  int reopen_min_ms = 100;   // first reopen attempt after a disconnect
  int reopen_max_ms = 5000;  // back-off cap
};

enum class SerialEvent : std::uint8_t {
  none = 0,
  opened,        // the device was (re)opened by this call
  disconnected,  // the device went away in this call (error holds errno, 0 for EOF/hang-up)
  open_failed,   // a (re)open attempt failed (error holds errno); will retry after back-off
};

struct ReadResult {
  std::size_t bytes = 0;  // bytes placed in the buffer
  SerialEvent event = SerialEvent::none;
  int error = 0;  // errno of the event, 0 when none
};

struct SerialCounters {
  std::uint64_t bytes = 0;
  std::uint64_t opens = 0;
  std::uint64_t open_failures = 0;
  std::uint64_t disconnects = 0;
};

// Maps a baud rate in bit/s to its termios speed constant; 0 when unsupported.
unsigned baud_to_speed(int baud);

class SerialPort {
 public:
  explicit SerialPort(SerialConfig config);
  ~SerialPort();
  SerialPort(const SerialPort&) = delete;
  SerialPort& operator=(const SerialPort&) = delete;

  // Tries to open now (ignoring back-off). Returns false and sets last_error() on failure.
  bool open();
  void close();
  bool is_open() const { return fd_ >= 0; }

  // Waits up to timeout_ms for bytes and reads at most n of them. When the port is closed it first
  // reopens it if the back-off has expired, else sleeps for the rest of the timeout (at most).
  ReadResult read(std::uint8_t* buf, std::size_t n, int timeout_ms);

  const SerialConfig& config() const { return config_; }
  const SerialCounters& counters() const { return counters_; }
  int last_error() const { return last_error_; }
  int current_backoff_ms() const { return backoff_ms_; }

 private:
  void mark_disconnected(int err, ReadResult& r);

  SerialConfig config_;
  int fd_ = -1;
  int last_error_ = 0;
  int backoff_ms_ = 0;
  std::int64_t next_open_ns_ = 0;  // CLOCK_MONOTONIC time of the next reopen attempt
  SerialCounters counters_;
};

}  // namespace relazy::hal
