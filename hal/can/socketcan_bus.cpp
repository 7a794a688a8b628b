#include "hal/can/socketcan_bus.hpp"

#include <linux/can.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <ctime>

namespace relazy::hal::can {

static_assert(CanFrame::kEffFlag == CAN_EFF_FLAG && CanFrame::kRtrFlag == CAN_RTR_FLAG &&
              CanFrame::kErrFlag == CAN_ERR_FLAG);

int kernel_can_errno() {
  const int fd = ::socket(PF_CAN, SOCK_RAW | SOCK_CLOEXEC, CAN_RAW);
  if (fd < 0) return errno;
  ::close(fd);
  return 0;
}

std::unique_ptr<SocketCanBus> SocketCanBus::open(const std::string& iface, std::string* error) {
  auto fail = [&](const std::string& what) -> std::unique_ptr<SocketCanBus> {
    if (error) *error = what + ": " + std::strerror(errno);
    return nullptr;
  };
  std::unique_ptr<SocketCanBus> bus(new SocketCanBus());
  bus->fd_ = ::socket(PF_CAN, SOCK_RAW | SOCK_NONBLOCK | SOCK_CLOEXEC, CAN_RAW);
  if (bus->fd_ < 0) {
    if (errno == EAFNOSUPPORT) {
      if (error)
        *error =
            "socket(PF_CAN, SOCK_RAW, CAN_RAW): this kernel has no AF_CAN support (EAFNOSUPPORT)";
      return nullptr;
    }
    return fail("socket(PF_CAN, SOCK_RAW, CAN_RAW)");
  }
  if (iface.size() >= IFNAMSIZ) {
    errno = ENAMETOOLONG;
    return fail("interface name '" + iface + "'");
  }
  ifreq ifr{};
  std::memcpy(ifr.ifr_name, iface.c_str(), iface.size());
  if (::ioctl(bus->fd_, SIOCGIFINDEX, &ifr) < 0) return fail("interface '" + iface + "'");
  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = ifr.ifr_ifindex;
  if (::bind(bus->fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) < 0) {
    return fail("bind to '" + iface + "'");
  }
  const can_err_mask_t err_mask =
      CAN_ERR_TX_TIMEOUT | CAN_ERR_CRTL | CAN_ERR_BUSOFF | CAN_ERR_RESTARTED | CAN_ERR_BUSERROR;
  if (::setsockopt(bus->fd_, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &err_mask, sizeof err_mask) < 0) {
    return fail("CAN_RAW_ERR_FILTER on '" + iface + "'");
  }
  bus->uri_ = "socketcan:" + iface;
  return bus;
}

SocketCanBus::~SocketCanBus() {
  if (fd_ >= 0) ::close(fd_);
}

bool SocketCanBus::set_filters(std::span<const CanFilter> filters) {
  if (!store_filters(filters)) return false;
  can_filter k[kMaxFilters];
  for (std::size_t i = 0; i < filters.size(); ++i) {
    k[i].can_id = filters[i].id;
    k[i].can_mask = filters[i].mask;
  }
  // An empty list means "everything": one filter with mask 0.
  if (filters.empty()) {
    k[0].can_id = 0;
    k[0].can_mask = 0;
  }
  const socklen_t n =
      static_cast<socklen_t>((filters.empty() ? 1 : filters.size()) * sizeof(can_filter));
  if (::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_FILTER, k, n) < 0) {
    last_errno_ = errno;
    return false;
  }
  return true;
}

CanStatus SocketCanBus::send(const CanFrame& frame, MonoNs deadline) {
  if (!is_valid_frame(frame) || (frame.can_id & CanFrame::kErrFlag)) return CanStatus::invalid;
  // Bus-off reported by the controller lasts until its CAN_ERR_RESTARTED; a link that went
  // down has no such message, so the send itself finds out whether it is up again.
  if (state_ == BusState::bus_off && !link_down_) return CanStatus::bus_off;
  can_frame k{};
  k.can_id = frame.can_id;
  k.can_dlc = frame.len;
  std::memcpy(k.data, frame.data.data(), frame.len);
  for (;;) {
    const ssize_t w = ::send(fd_, &k, sizeof k, MSG_DONTWAIT);
    if (w == static_cast<ssize_t>(sizeof k)) {
      if (link_down_) link_up_again();
      ++stats_.tx_frames;
      return CanStatus::ok;
    }
    const int e = w < 0 ? errno : EIO;
    if (e == EINTR) continue;
    if (e == EAGAIN || e == ENOBUFS) {
      const MonoNs now = msg::mono_now_ns();
      if (now >= deadline) {
        ++stats_.tx_errors;
        return CanStatus::timeout;
      }
      const std::int64_t left = deadline - now;
      if (e == EAGAIN) {
        // The socket's send buffer is full: POLLOUT says when it drains.
        timespec ts{0, static_cast<long>(std::min<std::int64_t>(200'000, left))};
        pollfd p{fd_, POLLOUT, 0};
        ::ppoll(&p, 1, &ts, nullptr);
      } else {
        // The interface queue (qdisc) is full: nothing wakes poll() for that (the socket
        // stays writable), so sleep and retry rather than spin; 0.5 ms is four frames at
        // 500 kbit/s.
        timespec ts{0, static_cast<long>(std::min<std::int64_t>(500'000, left))};
        ::clock_nanosleep(CLOCK_MONOTONIC, 0, &ts, nullptr);
      }
      continue;
    }
    last_errno_ = e;
    ++stats_.tx_errors;
    if (e == ENETDOWN) {
      link_went_down();
      return CanStatus::bus_off;
    }
    return CanStatus::error;
  }
}

void SocketCanBus::link_went_down() {
  last_errno_ = ENETDOWN;
  link_down_ = true;
  state_ = BusState::bus_off;
}

void SocketCanBus::link_up_again() {
  link_down_ = false;
  state_ = BusState::error_active;
}

CanStatus SocketCanBus::receive(CanFrame& out, std::int64_t timeout_ns) {
  const MonoNs deadline = msg::mono_now_ns() + (timeout_ns > 0 ? timeout_ns : 0);
  for (;;) {
    can_frame k{};
    const ssize_t r = ::recv(fd_, &k, sizeof k, MSG_DONTWAIT);
    if (r == static_cast<ssize_t>(sizeof k)) {
      out.can_id = k.can_id;
      out.len = k.can_dlc > 8 ? 8 : k.can_dlc;
      std::memcpy(out.data.data(), k.data, 8);
      out.t_mono = msg::mono_now_ns();
      if (out.can_id & CanFrame::kErrFlag) {
        note_error_frame(out);
      } else if (link_down_) {
        link_up_again();  // frames flow: the interface is up again
      }
      ++stats_.rx_frames;
      return CanStatus::ok;
    }
    if (r >= 0) {  // a CAN FD or short frame: not ours
      ++stats_.rx_malformed;
      continue;
    }
    if (errno == EINTR) continue;
    if (errno == ENETDOWN) {  // `ip link set IFACE down`: the kernel reports it once
      link_went_down();
      return CanStatus::bus_off;
    }
    if (errno != EAGAIN && errno != EWOULDBLOCK) {
      last_errno_ = errno;
      return CanStatus::error;
    }
    const MonoNs now = msg::mono_now_ns();
    if (now >= deadline) return CanStatus::timeout;
    pollfd p{fd_, POLLIN, 0};
    const std::int64_t left = deadline - now;
    timespec ts{static_cast<time_t>(left / 1'000'000'000), static_cast<long>(left % 1'000'000'000)};
    ::ppoll(&p, 1, &ts, nullptr);
  }
}

}  // namespace relazy::hal::can
