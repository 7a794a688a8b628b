#pragma once
// ControlServer: the operator's stop / resume / status for the running service, over a UNIX
// stream socket (runtime.control_socket; `relazy ctl` is the client). Needs no signal, so it
// works for an operator who is not the service's user and without `kill` rights.
//
// Wire format, one request per connection, ASCII lines:
//   client: "stop\n" | "resume\n" | "status\n"          (at most 64 bytes, 1 s to send it)
//   server: "ok\n" followed by the reply text, or "error: <why>\n"; then it closes.
// e.g. `printf 'status\n' | socat - UNIX-CONNECT:/run/relazy/control.sock` prints
//   ok
//   mode repeat, vertex 41, 1203 frames
//   stop reasons (latched): none
//   ...
//
// Who may talk to it: the peer's credentials come from the kernel (SO_PEERCRED, SO_PEERGROUPS),
// never from the request: relazy's own uid, root, or a member of `group` (primary or
// supplementary). Anyone else gets "error: permission denied" and nothing is done. The socket
// file is 0660 (owner and `group`, which it is chowned to), its directory should be 0750 or
// tighter (systemd's RuntimeDirectory= does this). A stale socket file left by a crash is
// replaced; one another process listens on is an error; a path that is not a socket is never
// removed.
//
// Threading: start() serves on its own non-real-time thread; the handler runs there and must only
// touch thread-safe state (the motor thread's atomics, mailboxes). stop() joins within 100 ms.
#include <sys/types.h>

#include <atomic>
#include <cstdint>
#include <functional>
#include <stdexcept>
#include <string>
#include <thread>

namespace relazy::app {

enum class ControlCommand : std::uint8_t { stop, resume, status };

struct ControlPeer {
  pid_t pid = 0;
  uid_t uid = 0;
  gid_t gid = 0;
};

struct ControlServerConfig {
  std::string path;
  std::string group;  // name of the group allowed besides relazy's user and root; empty: none
};

struct ControlServerStats {
  std::atomic<std::uint64_t> requests{0};
  std::atomic<std::uint64_t> refused{0};    // peer credentials not allowed
  std::atomic<std::uint64_t> malformed{0};  // unknown command, too long, too slow
};

struct ControlSocketError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

class ControlServer {
 public:
  // Returns the reply text after "ok\n" (the server adds that line).
  using Handler = std::function<std::string(ControlCommand, const ControlPeer&)>;

  // Binds and listens; throws ControlSocketError naming the path on failure (start-up error).
  ControlServer(ControlServerConfig config, Handler handler);
  ~ControlServer();  // stops, closes and removes the socket file
  ControlServer(const ControlServer&) = delete;
  ControlServer& operator=(const ControlServer&) = delete;

  void start();
  void stop();
  // Accepts and answers at most one connection, waiting up to timeout_ms (what the thread runs).
  void serve_once(int timeout_ms);

  const ControlServerStats& stats() const { return stats_; }
  const std::string& path() const { return cfg_.path; }

 private:
  bool allowed(int fd, ControlPeer& peer) const;

  ControlServerConfig cfg_;
  Handler handler_;
  int fd_ = -1;
  gid_t group_gid_ = static_cast<gid_t>(-1);
  ino_t inode_ = 0;  // of the socket file we bound: only that one is removed at the end
  ControlServerStats stats_;
  std::atomic<bool> running_{false};
  std::thread thread_;
};

// The client side (`relazy ctl`): sends one command, returns the server's whole reply in
// `reply`. False with a message in `reply` when the socket cannot be reached.
bool control_request(const std::string& path, ControlCommand command, std::string& reply);

const char* to_string(ControlCommand c);

}  // namespace relazy::app
