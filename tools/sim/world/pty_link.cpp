#include "tools/sim/world/pty_link.hpp"

#include <fcntl.h>
#include <pty.h>
#include <sys/ioctl.h>
#include <sys/stat.h>
#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>

namespace relazy::sim {

PtyLink::PtyLink(const std::string& link_path, std::size_t max_stale_bytes)
    : link_(link_path), max_stale_(max_stale_bytes) {
  struct stat st {};
  if (lstat(link_.c_str(), &st) == 0) {
    if (!S_ISLNK(st.st_mode)) {
      throw std::runtime_error(link_ + ": exists and is not a symlink; refusing to replace it");
    }
    if (unlink(link_.c_str()) != 0) {
      throw std::runtime_error(link_ + ": cannot remove the old symlink: " + std::strerror(errno));
    }
  }
  char name[256] = {};
  if (openpty(&master_, &slave_, name, nullptr, nullptr) != 0) {
    throw std::runtime_error(std::string("openpty: ") + std::strerror(errno));
  }
  slave_name_ = name;
  termios tio{};
  if (tcgetattr(slave_, &tio) == 0) {
    cfmakeraw(&tio);
    cfsetispeed(&tio, B115200);
    cfsetospeed(&tio, B115200);
    tcsetattr(slave_, TCSANOW, &tio);
  }
  fcntl(master_, F_SETFL, fcntl(master_, F_GETFL) | O_NONBLOCK);
  fcntl(master_, F_SETFD, FD_CLOEXEC);
  fcntl(slave_, F_SETFD, FD_CLOEXEC);
  if (symlink(slave_name_.c_str(), link_.c_str()) != 0) {
    const std::string err = std::strerror(errno);
    close(master_);
    close(slave_);
    throw std::runtime_error(link_ + ": cannot create the symlink to " + slave_name_ + ": " + err);
  }
}

PtyLink::~PtyLink() {
  // Remove the link only if it still points at our pty (another simulator may have replaced it).
  char target[256] = {};
  const ssize_t n = readlink(link_.c_str(), target, sizeof target - 1);
  if (n > 0 && slave_name_ == std::string(target, static_cast<std::size_t>(n))) {
    unlink(link_.c_str());
  }
  if (master_ >= 0) close(master_);
  if (slave_ >= 0) close(slave_);
}

std::size_t PtyLink::write(const char* data, std::size_t n) {
  int pending = 0;
  if (ioctl(slave_, FIONREAD, &pending) == 0 && static_cast<std::size_t>(pending) > max_stale_) {
    tcflush(slave_, TCIFLUSH);
    ++flushes_;
    dropped_ += static_cast<std::uint64_t>(pending);
  }
  std::size_t done = 0;
  while (done < n) {
    const ssize_t w = ::write(master_, data + done, n - done);
    if (w > 0) {
      done += static_cast<std::size_t>(w);
      continue;
    }
    if (w < 0 && errno == EINTR) continue;
    break;  // EAGAIN: the pty buffer is full
  }
  written_ += done;
  dropped_ += n - done;
  return done;
}

}  // namespace relazy::sim
