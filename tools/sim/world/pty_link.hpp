#pragma once
// PtyLink: the simulated receiver's serial cable. A pseudo-terminal pair (openpty) whose slave
// side is reachable through a symlink (e.g. /tmp/relazy-sim-gnss), so relazy opens it like
// /dev/ttyUSB0 and sets its own termios.
//
// The simulator keeps the slave open itself, so relazy may close and reopen the device (its
// reconnect logic) without the link going away. Writes never block: when relazy is not reading,
// the oldest unread bytes are discarded (tcflush of the slave's input) once more than
// `max_stale_bytes` are pending, so a reader that (re)opens late gets current epochs, not a
// backlog stamped with the wrong receive time — what a real UART does when nobody listens.
#include <cstddef>
#include <cstdint>
#include <string>

namespace relazy::sim {

class PtyLink {
 public:
  // Throws std::runtime_error naming the path when the pty or the symlink cannot be made. An
  // existing symlink at `link_path` is replaced; any other existing file is refused.
  explicit PtyLink(const std::string& link_path, std::size_t max_stale_bytes = 1024);
  ~PtyLink();
  PtyLink(const PtyLink&) = delete;
  PtyLink& operator=(const PtyLink&) = delete;

  // Writes what fits now; returns bytes written.
  std::size_t write(const char* data, std::size_t n);

  const std::string& link_path() const { return link_; }
  const std::string& slave_path() const { return slave_name_; }
  std::uint64_t bytes_written() const { return written_; }
  std::uint64_t bytes_dropped() const { return dropped_; }
  std::uint64_t stale_flushes() const { return flushes_; }

 private:
  int master_ = -1;
  int slave_ = -1;
  std::string link_, slave_name_;
  std::size_t max_stale_;
  std::uint64_t written_ = 0, dropped_ = 0, flushes_ = 0;
};

}  // namespace relazy::sim
