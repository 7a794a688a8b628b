#include "hal/can/udp_can_bus.hpp"

#include <arpa/inet.h>
#include <netdb.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>
#include <cerrno>
#include <cstring>

namespace relazy::hal::can {

namespace cannelloni {

std::size_t encode(std::span<const CanFrame> frames, std::uint8_t seq,
                   std::span<std::uint8_t> out) {
  if (out.size() < kHeaderSize || frames.size() > 0xFFFF) return 0;
  out[0] = kVersion;
  out[1] = kOpData;
  out[2] = seq;
  out[3] = static_cast<std::uint8_t>(frames.size() >> 8);
  out[4] = static_cast<std::uint8_t>(frames.size() & 0xFF);
  std::size_t n = kHeaderSize;
  for (const CanFrame& f : frames) {
    if (!is_valid_frame(f)) return 0;
    const bool rtr = (f.can_id & CanFrame::kRtrFlag) != 0;
    const std::size_t need = 5 + (rtr ? 0 : f.len);
    if (n + need > out.size()) return 0;
    out[n + 0] = static_cast<std::uint8_t>(f.can_id >> 24);
    out[n + 1] = static_cast<std::uint8_t>(f.can_id >> 16);
    out[n + 2] = static_cast<std::uint8_t>(f.can_id >> 8);
    out[n + 3] = static_cast<std::uint8_t>(f.can_id);
    out[n + 4] = f.len;
    if (!rtr) std::memcpy(&out[n + 5], f.data.data(), f.len);
    n += need;
  }
  return n;
}

DecodeResult decode(std::span<const std::uint8_t> d, std::span<CanFrame> out, MonoNs t_rx) {
  DecodeResult r;
  if (d.size() < kHeaderSize || d[0] != kVersion || d[1] != kOpData) {
    r.malformed = 1;
    return r;
  }
  r.header_ok = true;
  const std::size_t count = (std::size_t{d[3]} << 8) | d[4];
  std::size_t p = kHeaderSize;
  for (std::size_t i = 0; i < count; ++i) {
    if (p + 5 > d.size()) {  // truncated: the remaining announced frames are lost
      r.malformed += count - i;
      return r;
    }
    const std::uint32_t id = (std::uint32_t{d[p]} << 24) | (std::uint32_t{d[p + 1]} << 16) |
                             (std::uint32_t{d[p + 2]} << 8) | std::uint32_t{d[p + 3]};
    std::uint8_t len = d[p + 4];
    p += 5;
    if (len & 0x80) {  // CAN FD: flags byte, then up to 64 data bytes; not ours to handle
      len &= 0x7F;
      p += 1 + len;
      ++r.malformed;
      if (p > d.size()) {
        r.malformed += count - i - 1;
        return r;
      }
      continue;
    }
    const bool rtr = (id & CanFrame::kRtrFlag) != 0;
    const std::size_t payload = rtr ? 0 : len;
    if (len > 8 || p + payload > d.size()) {
      r.malformed += count - i;
      return r;
    }
    CanFrame f;
    f.can_id = id;
    f.len = len;
    if (payload) std::memcpy(f.data.data(), &d[p], payload);
    f.t_mono = t_rx;
    p += payload;
    if (!is_valid_frame(f) || r.frames >= out.size()) {
      ++r.malformed;
      continue;
    }
    out[r.frames++] = f;
  }
  if (p != d.size()) ++r.malformed;  // trailing bytes after the announced frames
  return r;
}

}  // namespace cannelloni

namespace {

bool resolve(const std::string& host, std::uint16_t port, sockaddr_storage& out, socklen_t& len,
             std::string* error) {
  addrinfo hints{};
  hints.ai_family = AF_INET;  // the socket is IPv4; cannelloni peers are IPv4 in practice
  hints.ai_socktype = SOCK_DGRAM;
  addrinfo* res = nullptr;
  const int rc = getaddrinfo(host.c_str(), nullptr, &hints, &res);
  if (rc != 0 || !res) {
    if (error) *error = "cannot resolve peer host '" + host + "': " + gai_strerror(rc);
    return false;
  }
  std::memcpy(&out, res->ai_addr, res->ai_addrlen);
  len = res->ai_addrlen;
  reinterpret_cast<sockaddr_in*>(&out)->sin_port = htons(port);
  freeaddrinfo(res);
  return true;
}

// Where a bus listens when its URI names no LOCAL_HOST: on loopback for a loopback peer, else
// on the one local address the kernel routes to the peer from (a connected probe socket tells
// which), never on every interface: a datagram from another network could otherwise reach the
// drives' master.
bool default_local_address(const sockaddr_in& peer, sockaddr_in& local, std::string* error) {
  local.sin_family = AF_INET;
  if ((ntohl(peer.sin_addr.s_addr) >> 24) == 127) {
    local.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    return true;
  }
  const int probe = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  socklen_t len = sizeof local;
  const bool ok = probe >= 0 &&
                  ::connect(probe, reinterpret_cast<const sockaddr*>(&peer), sizeof peer) == 0 &&
                  ::getsockname(probe, reinterpret_cast<sockaddr*>(&local), &len) == 0 &&
                  local.sin_addr.s_addr != htonl(INADDR_ANY);
  const int e = errno;
  if (probe >= 0) ::close(probe);
  if (!ok && error) {
    char addr[INET_ADDRSTRLEN] = "?";
    ::inet_ntop(AF_INET, &peer.sin_addr, addr, sizeof addr);
    *error = std::string("no local address routes to the peer ") + addr + " (" + std::strerror(e) +
             "); name the one to listen on: udp:LOCAL_HOST:LOCAL_PORT:PEER_HOST:PEER_PORT";
  }
  return ok;
}

bool same_peer(const sockaddr_storage& a, const sockaddr_storage& b) {
  const auto& x = reinterpret_cast<const sockaddr_in&>(a);
  const auto& y = reinterpret_cast<const sockaddr_in&>(b);
  return x.sin_family == y.sin_family && x.sin_port == y.sin_port &&
         x.sin_addr.s_addr == y.sin_addr.s_addr;
}

}  // namespace

std::unique_ptr<UdpCanBus> UdpCanBus::open(std::uint16_t local_port, const std::string& peer_host,
                                           std::uint16_t peer_port, std::string* error) {
  return open("", local_port, peer_host, peer_port, error);
}

std::unique_ptr<UdpCanBus> UdpCanBus::open(const std::string& local_host, std::uint16_t local_port,
                                           const std::string& peer_host, std::uint16_t peer_port,
                                           std::string* error) {
  std::unique_ptr<UdpCanBus> bus(new UdpCanBus());
  if (!resolve(peer_host, peer_port, bus->peer_, bus->peer_len_, error)) return nullptr;
  sockaddr_in local{};
  local.sin_family = AF_INET;
  if (!local_host.empty()) {
    sockaddr_storage a{};
    socklen_t len = 0;
    if (!resolve(local_host, local_port, a, len, error)) {
      if (error) *error = "LOCAL_HOST: " + *error;
      return nullptr;
    }
    local = reinterpret_cast<const sockaddr_in&>(a);
  } else if (!default_local_address(reinterpret_cast<const sockaddr_in&>(bus->peer_), local,
                                    error)) {
    return nullptr;
  }
  local.sin_port = htons(local_port);
  bus->fd_ = ::socket(AF_INET, SOCK_DGRAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (bus->fd_ < 0) {
    if (error) *error = std::string("socket(AF_INET, SOCK_DGRAM): ") + std::strerror(errno);
    return nullptr;
  }
  char addr[INET_ADDRSTRLEN] = "?";
  ::inet_ntop(AF_INET, &local.sin_addr, addr, sizeof addr);
  if (::bind(bus->fd_, reinterpret_cast<sockaddr*>(&local), sizeof local) != 0) {
    if (error)
      *error = std::string("bind UDP ") + addr + ":" + std::to_string(local_port) + ": " +
               std::strerror(errno);
    return nullptr;
  }
  socklen_t sl = sizeof local;
  ::getsockname(bus->fd_, reinterpret_cast<sockaddr*>(&local), &sl);
  bus->local_port_ = ntohs(local.sin_port);
  bus->local_addr_ = addr;
  bus->uri_ = "udp:" + bus->local_addr_ + ":" + std::to_string(bus->local_port_) + ":" + peer_host +
              ":" + std::to_string(peer_port);
  return bus;
}

UdpCanBus::~UdpCanBus() {
  if (fd_ >= 0) ::close(fd_);
}

bool UdpCanBus::set_peer(const std::string& host, std::uint16_t port, std::string* error) {
  if (!resolve(host, port, peer_, peer_len_, error)) return false;
  uri_ = "udp:" + local_addr_ + ":" + std::to_string(local_port_) + ":" + host + ":" +
         std::to_string(port);
  return true;
}

CanStatus UdpCanBus::send(const CanFrame& frame, MonoNs deadline) {
  if (!is_valid_frame(frame)) return CanStatus::invalid;
  const std::size_t n = cannelloni::encode(std::span<const CanFrame>(&frame, 1), tx_seq_, tx_buf_);
  if (n == 0) return CanStatus::invalid;
  for (;;) {
    const ssize_t w = ::sendto(fd_, tx_buf_.data(), n, MSG_DONTWAIT,
                               reinterpret_cast<const sockaddr*>(&peer_), peer_len_);
    if (w == static_cast<ssize_t>(n)) {
      ++tx_seq_;
      ++stats_.tx_frames;
      return CanStatus::ok;
    }
    if (w < 0 && errno == EINTR) continue;
    if (w < 0 && (errno == EAGAIN || errno == ENOBUFS)) {
      const MonoNs now = msg::mono_now_ns();
      if (now >= deadline) {
        ++stats_.tx_errors;
        return CanStatus::timeout;
      }
      pollfd p{fd_, POLLOUT, 0};
      const int ms = static_cast<int>((deadline - now + 999'999) / 1'000'000);
      ::poll(&p, 1, ms);
      continue;
    }
    // ECONNREFUSED and friends: the peer is not listening (yet). A CAN frame nobody hears is
    // not an error of ours, but it is counted.
    last_errno_ = w < 0 ? errno : EMSGSIZE;
    ++stats_.tx_errors;
    return CanStatus::error;
  }
}

bool UdpCanBus::read_datagram() {
  sockaddr_storage from{};
  socklen_t from_len = sizeof from;
  const ssize_t r = ::recvfrom(fd_, rx_buf_.data(), rx_buf_.size(), MSG_DONTWAIT | MSG_TRUNC,
                               reinterpret_cast<sockaddr*>(&from), &from_len);
  if (r < 0) {
    if (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR) last_errno_ = errno;
    return false;
  }
  if (!same_peer(from, peer_)) {
    ++stats_.rx_foreign;
    return true;
  }
  if (static_cast<std::size_t>(r) > rx_buf_.size()) {
    ++stats_.rx_malformed;
    return true;
  }
  const MonoNs t = msg::mono_now_ns();
  const auto res = cannelloni::decode(
      std::span<const std::uint8_t>(rx_buf_.data(), static_cast<std::size_t>(r)), scratch_, t);
  stats_.rx_malformed += res.malformed;
  for (std::size_t i = 0; i < res.frames; ++i) {
    const CanFrame& f = scratch_[i];
    if (f.can_id & CanFrame::kErrFlag) note_error_frame(f);
    if (!passes_filters(f)) {
      ++stats_.rx_filtered;
      continue;
    }
    ring_[head_ % kRing] = f;
    ++head_;
    if (head_ - tail_ > kRing) ++tail_;  // cannot happen with one datagram per call, but bound it
  }
  return true;
}

CanStatus UdpCanBus::receive(CanFrame& out, std::int64_t timeout_ns) {
  const MonoNs deadline = msg::mono_now_ns() + (timeout_ns > 0 ? timeout_ns : 0);
  for (;;) {
    while (head_ == tail_ && read_datagram()) {
    }
    if (head_ != tail_) {
      out = ring_[tail_ % kRing];
      ++tail_;
      ++stats_.rx_frames;
      return CanStatus::ok;
    }
    const MonoNs now = msg::mono_now_ns();
    if (now >= deadline) return CanStatus::timeout;
    pollfd p{fd_, POLLIN, 0};
    const std::int64_t left = deadline - now;
    timespec ts{static_cast<time_t>(left / 1'000'000'000), static_cast<long>(left % 1'000'000'000)};
    const int rc = ::ppoll(&p, 1, &ts, nullptr);
    if (rc < 0 && errno != EINTR) {
      last_errno_ = errno;
      return CanStatus::error;
    }
  }
}

}  // namespace relazy::hal::can
