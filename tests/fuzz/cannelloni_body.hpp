#pragma once
// One fuzz input through the cannelloni datagram decoder (hal/can/udp_can_bus.hpp,
// cannelloni::decode), as UdpCanBus::read_datagram calls it on every received datagram.
//
// Byte 0 picks the capacity of the output span (odd: the bus's 160 frames; even: 0..160, so the
// "more frames than room" path is reached); the rest is the datagram, at most kMaxDatagram bytes as
// recvfrom delivers it. Checked: no frame beyond the capacity, every decoded frame valid and
// stamped, a refused header yields nothing, and the decoded frames re-encode and decode to the
// same frames with nothing malformed. Nothing here allocates.
#include <array>
#include <cstdint>
#include <cstdlib>
#include <cstring>

#include "hal/can/udp_can_bus.hpp"
#include "tests/fuzz/fuzz_util.hpp"

namespace relazy::fuzz {

inline bool same_frame(const msg::CanFrame& a, const msg::CanFrame& b) {
  const bool rtr = (a.can_id & msg::CanFrame::kRtrFlag) != 0;
  return a.can_id == b.can_id && a.len == b.len && a.t_mono == b.t_mono &&
         (rtr || std::memcmp(a.data.data(), b.data.data(), a.len) == 0);
}

inline int cannelloni_fuzz_one(const std::uint8_t* data, std::size_t size) {
  namespace cn = hal::can::cannelloni;
  static std::array<msg::CanFrame, 160> out, again;
  static std::array<std::uint8_t, 160 * 13 + cn::kHeaderSize> buf;
  if (size < 1) return 0;
  const std::size_t cap = (data[0] & 1) ? out.size() : (data[0] >> 1) % (out.size() + 1);
  const std::span<const std::uint8_t> d(data + 1, std::min(size - 1, cn::kMaxDatagram));
  constexpr msg::MonoNs kT = 123456789;
  for (auto& f : out) f = msg::CanFrame{};
  const cn::DecodeResult r = cn::decode(d, std::span(out.data(), cap), kT);
  if (r.frames > cap) std::abort();
  if (!r.header_ok && (r.frames != 0 || r.malformed == 0)) std::abort();
  for (std::size_t i = 0; i < r.frames; ++i) {
    const msg::CanFrame& f = out[i];
    if (!hal::can::is_valid_frame(f) || f.t_mono != kT || f.len > 8) std::abort();
  }
  // Every frame of a well-formed datagram is either decoded or counted as malformed.
  if (r.header_ok && r.malformed == 0 && d.size() >= cn::kHeaderSize) {
    const std::size_t count = (std::size_t{d[3]} << 8) | d[4];
    if (r.frames != count) std::abort();
  }
  if (r.frames == 0) return 0;
  const std::size_t n = cn::encode(std::span<const msg::CanFrame>(out.data(), r.frames), d[2], buf);
  if (n == 0) std::abort();  // valid frames always encode (the buffer holds 160 full frames)
  const cn::DecodeResult r2 = cn::decode(std::span(buf.data(), n), again, kT);
  if (!r2.header_ok || r2.malformed != 0 || r2.frames != r.frames) std::abort();
  for (std::size_t i = 0; i < r.frames; ++i)
    if (!same_frame(out[i], again[i])) std::abort();
  ++accepted_count();
  return 0;
}

// Datagrams as cannelloni and relazy send them: the header's worked example, a multi-frame
// datagram (RPDO, SYNC, RTR, extended and error frames), and one with a CAN FD frame.
inline Seeds cannelloni_seeds(const SeedContext&) {
  namespace cn = hal::can::cannelloni;
  Seeds out;
  auto add = [&](std::span<const msg::CanFrame> frames, std::uint8_t seq) {
    std::vector<std::uint8_t> b(1 + 160 * 13 + cn::kHeaderSize, 0);
    b[0] = 1;
    const std::size_t n = cn::encode(frames, seq, std::span(b).subspan(1));
    b.resize(1 + n);
    out.push_back(std::move(b));
  };
  msg::CanFrame rpdo;
  rpdo.can_id = 0x201, rpdo.len = 6;
  rpdo.data = {0x0f, 0x00, 0xe8, 0x03, 0x00, 0x00, 0, 0};
  add(std::span(&rpdo, 1), 7);
  std::array<msg::CanFrame, 6> many{};
  many[0] = rpdo;
  many[1].can_id = 0x080;  // SYNC
  many[2].can_id = 0x701 | msg::CanFrame::kRtrFlag, many[2].len = 1;
  many[3].can_id = 0x18FF0001 | msg::CanFrame::kEffFlag, many[3].len = 8;
  many[3].data = {1, 2, 3, 4, 5, 6, 7, 8};
  many[4].can_id = msg::CanFrame::kErrFlag | 0x4, many[4].len = 8;
  many[5].can_id = 0x581, many[5].len = 8;
  many[5].data = {0x43, 0x00, 0x10, 0x00, 0x92, 0x01, 0x02, 0x00};
  add(many, 255);
  // A CAN FD frame (len | 0x80, flags byte, 12 data bytes) between two classic ones.
  std::vector<std::uint8_t> fd = {1, 2, 0, 9, 0, 3, 0, 0, 1, 0x81, 1, 0xAA};
  const std::uint8_t fd_frame[] = {0, 0, 1, 0x23, 0x8C, 0x00, 1,  2,  3,
                                   4, 5, 6, 7,    8,    9,    10, 11, 12};
  fd.insert(fd.end(), std::begin(fd_frame), std::end(fd_frame));
  fd.insert(fd.end(), {0, 0, 0, 0x80, 0});
  out.push_back(fd);
  return out;
}

}  // namespace relazy::fuzz
