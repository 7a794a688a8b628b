#include "src/app/control_socket.hpp"

#include <fcntl.h>
#include <grp.h>
#include <poll.h>
#include <pthread.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <chrono>
#include <cstring>

namespace relazy::app {
namespace {

constexpr std::size_t kMaxRequest = 64;
constexpr int kRequestTimeoutMs = 1000;

sockaddr_un address(const std::string& path) {
  sockaddr_un a{};
  a.sun_family = AF_UNIX;
  if (path.size() >= sizeof a.sun_path)
    throw ControlSocketError("control socket '" + path + "': path longer than " +
                             std::to_string(sizeof a.sun_path - 1) + " bytes");
  std::memcpy(a.sun_path, path.c_str(), path.size() + 1);
  return a;
}

std::string errno_text(const std::string& what) {
  return what + ": " + std::strerror(errno);
}

// A socket file left behind by a process that is gone refuses connections: safe to replace.
void remove_stale_socket(const std::string& path) {
  struct stat st {};
  if (::lstat(path.c_str(), &st) != 0) return;  // nothing there
  if (!S_ISSOCK(st.st_mode))
    throw ControlSocketError("control socket '" + path + "': exists and is not a socket");
  const int probe = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  const sockaddr_un a = address(path);
  const bool live = ::connect(probe, reinterpret_cast<const sockaddr*>(&a), sizeof a) == 0;
  const int err = errno;
  ::close(probe);
  if (live)
    throw ControlSocketError("control socket '" + path + "': another process is listening on it");
  if (err == ECONNREFUSED) ::unlink(path.c_str());
}

bool command_from(const char* text, ControlCommand& c) {
  if (std::strcmp(text, "stop") == 0) {
    c = ControlCommand::stop;
  } else if (std::strcmp(text, "resume") == 0) {
    c = ControlCommand::resume;
  } else if (std::strcmp(text, "status") == 0) {
    c = ControlCommand::status;
  } else {
    return false;
  }
  return true;
}

void write_all(int fd, const std::string& s) {
  std::size_t off = 0;
  while (off < s.size()) {
    const ssize_t w = ::send(fd, s.data() + off, s.size() - off, MSG_NOSIGNAL);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) return;  // the client went away: nothing to tell it
    off += static_cast<std::size_t>(w);
  }
}

}  // namespace

const char* to_string(ControlCommand c) {
  switch (c) {
    case ControlCommand::stop:
      return "stop";
    case ControlCommand::resume:
      return "resume";
    case ControlCommand::status:
      return "status";
  }
  return "?";
}

ControlServer::ControlServer(ControlServerConfig config, Handler handler)
    : cfg_(std::move(config)), handler_(std::move(handler)) {
  if (!cfg_.group.empty()) {
    std::array<char, 4096> buf{};
    group g{};
    group* found = nullptr;
    if (::getgrnam_r(cfg_.group.c_str(), &g, buf.data(), buf.size(), &found) != 0 || !found)
      throw ControlSocketError("runtime.control_group '" + cfg_.group + "': no such group");
    group_gid_ = found->gr_gid;
  }
  const sockaddr_un a = address(cfg_.path);
  remove_stale_socket(cfg_.path);
  fd_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
  if (fd_ < 0) throw ControlSocketError(errno_text("control socket '" + cfg_.path + "'"));
  // Bind with nobody but the owner allowed in; widen to the group once the group is right.
  const mode_t old = ::umask(0177);
  const int b = ::bind(fd_, reinterpret_cast<const sockaddr*>(&a), sizeof a);
  const int bind_errno = errno;
  ::umask(old);
  if (b != 0) {
    ::close(fd_);
    fd_ = -1;
    errno = bind_errno;
    throw ControlSocketError(errno_text("control socket '" + cfg_.path + "': bind"));
  }
  struct stat st {};
  if (::lstat(cfg_.path.c_str(), &st) == 0) inode_ = st.st_ino;
  if (group_gid_ != static_cast<gid_t>(-1) &&
      ::chown(cfg_.path.c_str(), static_cast<uid_t>(-1), group_gid_) != 0) {
    const std::string why =
        errno_text("control socket '" + cfg_.path + "': chown to group " + cfg_.group);
    ::close(fd_);
    ::unlink(cfg_.path.c_str());
    throw ControlSocketError(why);
  }
  if (::chmod(cfg_.path.c_str(), 0660) != 0 || ::listen(fd_, 8) != 0) {
    const std::string why = errno_text("control socket '" + cfg_.path + "'");
    ::close(fd_);
    ::unlink(cfg_.path.c_str());
    throw ControlSocketError(why);
  }
}

ControlServer::~ControlServer() {
  stop();
  if (fd_ >= 0) ::close(fd_);
  struct stat st {};
  // Only our own socket: a newer instance may have replaced it meanwhile.
  if (::lstat(cfg_.path.c_str(), &st) == 0 && S_ISSOCK(st.st_mode) && st.st_ino == inode_)
    ::unlink(cfg_.path.c_str());
}

void ControlServer::start() {
  if (thread_.joinable()) return;
  running_.store(true, std::memory_order_release);
  thread_ = std::thread([this] {
    pthread_setname_np(pthread_self(), "relazy-control");
    while (running_.load(std::memory_order_acquire)) serve_once(100);
  });
}

void ControlServer::stop() {
  running_.store(false, std::memory_order_release);
  if (thread_.joinable()) thread_.join();
}

bool ControlServer::allowed(int fd, ControlPeer& peer) const {
  ucred cred{};
  socklen_t len = sizeof cred;
  if (::getsockopt(fd, SOL_SOCKET, SO_PEERCRED, &cred, &len) != 0) return false;
  peer.pid = cred.pid;
  peer.uid = cred.uid;
  peer.gid = cred.gid;
  if (cred.uid == 0 || cred.uid == ::geteuid()) return true;
  if (group_gid_ == static_cast<gid_t>(-1)) return false;
  if (cred.gid == group_gid_) return true;
  std::array<gid_t, 256> groups{};
  socklen_t glen = sizeof groups;
  if (::getsockopt(fd, SOL_SOCKET, SO_PEERGROUPS, groups.data(), &glen) != 0) return false;
  for (std::size_t i = 0; i < glen / sizeof(gid_t); ++i) {
    if (groups[i] == group_gid_) return true;
  }
  return false;
}

void ControlServer::serve_once(int timeout_ms) {
  pollfd p{fd_, POLLIN, 0};
  if (::poll(&p, 1, timeout_ms) <= 0) return;
  const int c = ::accept4(fd_, nullptr, nullptr, SOCK_CLOEXEC);
  if (c < 0) return;
  stats_.requests.fetch_add(1, std::memory_order_relaxed);
  ControlPeer peer;
  if (!allowed(c, peer)) {
    stats_.refused.fetch_add(1, std::memory_order_relaxed);
    write_all(c, "error: permission denied\n");
    ::close(c);
    return;
  }
  // One line, bounded in size and time: a silent client cannot hold the server.
  char req[kMaxRequest + 1] = {};
  std::size_t n = 0;
  bool line = false;
  const auto give_up =
      std::chrono::steady_clock::now() + std::chrono::milliseconds(kRequestTimeoutMs);
  while (!line && n < kMaxRequest) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
                          give_up - std::chrono::steady_clock::now())
                          .count();
    if (left <= 0) break;
    pollfd q{c, POLLIN, 0};
    if (::poll(&q, 1, static_cast<int>(left)) <= 0) break;
    const ssize_t r = ::recv(c, req + n, kMaxRequest - n, 0);
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) break;
    for (ssize_t i = 0; i < r; ++i) {
      if (req[n + static_cast<std::size_t>(i)] == '\n') {
        req[n + static_cast<std::size_t>(i)] = '\0';
        line = true;
        break;
      }
    }
    n += static_cast<std::size_t>(r);
  }
  ControlCommand cmd{};
  if (!line || !command_from(req, cmd)) {
    stats_.malformed.fetch_add(1, std::memory_order_relaxed);
    write_all(c, "error: expected one line: stop, resume or status\n");
    ::close(c);
    return;
  }
  std::string reply;
  try {
    reply = "ok\n" + handler_(cmd, peer);
  } catch (const std::exception& e) {
    reply = std::string("error: ") + e.what() + "\n";
  }
  write_all(c, reply);
  ::close(c);
}

bool control_request(const std::string& path, ControlCommand command, std::string& reply) {
  reply.clear();
  sockaddr_un a{};
  try {
    a = address(path);
  } catch (const ControlSocketError& e) {
    reply = e.what();
    return false;
  }
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0 || ::connect(fd, reinterpret_cast<const sockaddr*>(&a), sizeof a) != 0) {
    reply = errno_text(path);
    if (fd >= 0) ::close(fd);
    return false;
  }
  timeval tv{5, 0};  // a server that does not answer is reported, not waited on forever
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  write_all(fd, std::string(to_string(command)) + "\n");
  char buf[4096];
  for (;;) {
    const ssize_t r = ::recv(fd, buf, sizeof buf, 0);
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) break;
    reply.append(buf, static_cast<std::size_t>(r));
  }
  ::close(fd);
  if (reply.empty()) {
    reply = path + ": no reply";
    return false;
  }
  return true;
}

}  // namespace relazy::app
