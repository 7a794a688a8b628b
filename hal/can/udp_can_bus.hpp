#pragma once
// UdpCanBus: CAN frames carried in cannelloni-compatible UDP datagrams, so relazy talks to a
// cannelloni bridge on a real bus, to relazy-sim, or to a test on loopback.
//
// Wire format (cannelloni protocol version 2, all multi-byte fields big-endian):
//
//   offset size  field
//   0      1     version   = 2
//   1      1     op_code   = 0 (DATA)
//   2      1     seq_no    incremented per datagram by the sender, wraps at 255
//   3      2     count     number of frames that follow
//   then `count` times:
//   +0     4     can_id    with linux/can.h flag bits (0x80000000 EFF, 0x40000000 RTR,
//                          0x20000000 ERR)
//   +4     1     len       0..8 (bit 0x80 marks a CAN FD frame, followed by a flags byte;
//                          relazy skips FD frames and counts them as malformed)
//   +5     len   data      absent for RTR frames (their len is the requested DLC)
//
// Worked example (tests/hal/can/udp_can_bus_test.cpp): RPDO1 to node 1, can_id 0x201,
// controlword 0x000F and target velocity 1000 (little-endian CANopen payload
// 0f 00 e8 03 00 00), sent as datagram seq 7:
//
//   02 00 07 00 01 | 00 00 02 01 06 0f 00 e8 03 00 00
//   ver op seq count | can_id=0x00000201 len=6 data
//
// relazy sends one frame per datagram (cannelloni accepts any count); it decodes datagrams of
// any count. The socket listens on one address (open()); datagrams from any address or port
// other than the peer's are dropped and counted (stats().rx_foreign) as cannelloni does; malformed
// datagrams are counted (rx_malformed) and their intact leading frames kept.
#include <netinet/in.h>

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>

#include "hal/can/can_bus.hpp"

namespace relazy::hal::can {

namespace cannelloni {
constexpr std::uint8_t kVersion = 2;
constexpr std::uint8_t kOpData = 0;
constexpr std::size_t kHeaderSize = 5;
constexpr std::size_t kMaxDatagram = 2048;

// Encodes one datagram holding `frames` into out; returns its size, 0 when out is too small or
// a frame is invalid.
std::size_t encode(std::span<const CanFrame> frames, std::uint8_t seq, std::span<std::uint8_t> out);

struct DecodeResult {
  std::size_t frames = 0;     // frames written to out
  std::size_t malformed = 0;  // frames or header fields that could not be decoded
  bool header_ok = false;
};
// Decodes a datagram into out (at most out.size() frames; the rest count as malformed).
DecodeResult decode(std::span<const std::uint8_t> datagram, std::span<CanFrame> out, MonoNs t_rx);
}  // namespace cannelloni

class UdpCanBus final : public CanBus {
 public:
  // Listens on local_host:local_port (port 0: an ephemeral one, see local_port()); an empty
  // local_host means the loopback address for a loopback peer, else the local address the
  // kernel routes to the peer from (error when there is none). "0.0.0.0" listens on every
  // interface, only when asked for. Hosts are resolved once here (IPv4).
  static std::unique_ptr<UdpCanBus> open(const std::string& local_host, std::uint16_t local_port,
                                         const std::string& peer_host, std::uint16_t peer_port,
                                         std::string* error);
  static std::unique_ptr<UdpCanBus> open(std::uint16_t local_port, const std::string& peer_host,
                                         std::uint16_t peer_port, std::string* error);
  ~UdpCanBus() override;

  CanStatus send(const CanFrame& frame, MonoNs deadline) override;
  CanStatus receive(CanFrame& out, std::int64_t timeout_ns) override;
  bool set_filters(std::span<const CanFilter> filters) override { return store_filters(filters); }
  int fd() const override { return fd_; }
  // When frames are buffered from a multi-frame datagram, fd() may not be readable: check this.
  bool has_buffered() const { return head_ != tail_; }

  std::uint16_t local_port() const { return local_port_; }
  // Re-point the peer (tests that bind two ephemeral ports use this).
  bool set_peer(const std::string& host, std::uint16_t port, std::string* error);

 private:
  UdpCanBus() = default;
  bool read_datagram();  // one datagram into the ring; false when none was ready

  int fd_ = -1;
  std::uint16_t local_port_ = 0;
  std::string local_addr_;  // dotted quad listened on
  sockaddr_storage peer_{};
  socklen_t peer_len_ = 0;
  std::uint8_t tx_seq_ = 0;
  std::array<std::uint8_t, cannelloni::kMaxDatagram> rx_buf_{};
  std::array<std::uint8_t, 64> tx_buf_{};
  static constexpr std::size_t kRing = 256;  // > frames in one maximal datagram
  std::array<CanFrame, kRing> ring_{};
  std::size_t head_ = 0, tail_ = 0;
  std::array<CanFrame, 160> scratch_{};
};

}  // namespace relazy::hal::can
