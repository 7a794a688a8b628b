// UdpCanBus and the cannelloni wire format: the byte-exact worked example, round trips over
// loopback, filters, malformed datagrams, foreign senders and error-frame state tracking.
#include "hal/can/udp_can_bus.hpp"

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <sys/socket.h>
#include <unistd.h>

#include <array>
#include <vector>

#include "hal/can/can_bus.hpp"
#include "tests/support/alloc_counter.hpp"

namespace relazy::hal::can {
namespace {

constexpr std::int64_t kGenerousNs = 2'000'000'000;  // loaded machine: real sockets get 2 s

CanFrame frame(std::uint32_t id, std::initializer_list<std::uint8_t> bytes) {
  CanFrame f;
  f.can_id = id;
  for (auto b : bytes) f.data[f.len++] = b;
  return f;
}

struct Pair {
  std::unique_ptr<UdpCanBus> a, b;
};

Pair open_pair() {
  std::string err;
  Pair p;
  p.a = UdpCanBus::open(0, "127.0.0.1", 9, &err);
  EXPECT_TRUE(p.a) << err;
  p.b = UdpCanBus::open(0, "127.0.0.1", p.a->local_port(), &err);
  EXPECT_TRUE(p.b) << err;
  EXPECT_TRUE(p.a->set_peer("127.0.0.1", p.b->local_port(), &err)) << err;
  return p;
}

TEST(Cannelloni, EncodesTheWorkedExampleByteExact) {
  // Issue 6: RPDO1 to node 1 (0x201), controlword 0x000F, velocity 1000, seq 7.
  const CanFrame f = frame(0x201, {0x0f, 0x00, 0xe8, 0x03, 0x00, 0x00});
  std::array<std::uint8_t, 64> buf{};
  const std::size_t n = cannelloni::encode(std::span<const CanFrame>(&f, 1), 7, buf);
  const std::vector<std::uint8_t> expected = {0x02, 0x00, 0x07, 0x00, 0x01, 0x00, 0x00, 0x02,
                                              0x01, 0x06, 0x0f, 0x00, 0xe8, 0x03, 0x00, 0x00};
  ASSERT_EQ(n, expected.size());
  EXPECT_EQ(std::vector<std::uint8_t>(buf.begin(), buf.begin() + static_cast<long>(n)), expected);

  std::array<CanFrame, 4> out{};
  const auto r = cannelloni::decode(std::span<const std::uint8_t>(expected), out, 42);
  ASSERT_TRUE(r.header_ok);
  ASSERT_EQ(r.frames, 1u);
  EXPECT_EQ(r.malformed, 0u);
  EXPECT_EQ(out[0].can_id, 0x201u);
  EXPECT_EQ(out[0].len, 6);
  EXPECT_EQ(out[0].data[2], 0xe8);
  EXPECT_EQ(out[0].t_mono, 42);
}

TEST(Cannelloni, DecodesMultiFrameDatagramsWithExtendedAndRemoteFrames) {
  // Hand-assembled: count 3; EFF id 0x18FF0102 with 2 bytes; RTR 0x123 DLC 4 (no data bytes);
  // SFF 0x7FF with 0 bytes.
  const std::vector<std::uint8_t> d = {0x02, 0x00, 0xFE, 0x00, 0x03, 0x98, 0xFF, 0x01,
                                       0x02, 0x02, 0xAA, 0xBB, 0x40, 0x00, 0x01, 0x23,
                                       0x04, 0x00, 0x00, 0x07, 0xFF, 0x00};
  std::array<CanFrame, 8> out{};
  const auto r = cannelloni::decode(std::span<const std::uint8_t>(d), out, 0);
  ASSERT_EQ(r.frames, 3u);
  EXPECT_EQ(r.malformed, 0u);
  EXPECT_EQ(out[0].can_id, 0x98FF0102u);
  EXPECT_EQ(out[0].data[1], 0xBB);
  EXPECT_EQ(out[1].can_id, 0x40000123u);
  EXPECT_EQ(out[1].len, 4);
  EXPECT_EQ(out[2].can_id, 0x7FFu);
  // And the encoder produces exactly these bytes back.
  std::array<std::uint8_t, 64> buf{};
  const std::size_t n = cannelloni::encode(std::span<const CanFrame>(out.data(), 3), 0xFE, buf);
  EXPECT_EQ(std::vector<std::uint8_t>(buf.begin(), buf.begin() + static_cast<long>(n)), d);
}

TEST(Cannelloni, CountsMalformedInput) {
  std::array<CanFrame, 8> out{};
  const std::vector<std::uint8_t> wrong_version = {0x01, 0x00, 0x00, 0x00, 0x00};
  EXPECT_FALSE(cannelloni::decode(std::span<const std::uint8_t>(wrong_version), out, 0).header_ok);
  // Announces 2 frames, carries one whole and one truncated.
  const std::vector<std::uint8_t> truncated = {0x02, 0x00, 0x00, 0x00, 0x02, 0x00, 0x00,
                                               0x01, 0x00, 0x01, 0x55, 0x00, 0x00, 0x01};
  const auto r = cannelloni::decode(std::span<const std::uint8_t>(truncated), out, 0);
  EXPECT_EQ(r.frames, 1u);
  EXPECT_EQ(r.malformed, 1u);
  EXPECT_EQ(out[0].data[0], 0x55);
  // len 9 is not classic CAN.
  const std::vector<std::uint8_t> badlen = {
      0x02, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x01, 0x00, 0x09, 1, 2, 3, 4, 5, 6, 7, 8, 9};
  const auto r2 = cannelloni::decode(std::span<const std::uint8_t>(badlen), out, 0);
  EXPECT_EQ(r2.frames, 0u);
  EXPECT_EQ(r2.malformed, 1u);
}

TEST(UdpCanBus, SendsTheWorkedExampleOnTheWire) {
  // A raw UDP socket plays the peer and checks the datagram byte for byte (seq starts at 0 and
  // counts datagrams, so the 8th frame carries seq 7).
  const int raw = ::socket(AF_INET, SOCK_DGRAM, 0);
  ASSERT_GE(raw, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::bind(raw, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
  socklen_t al = sizeof a;
  ::getsockname(raw, reinterpret_cast<sockaddr*>(&a), &al);
  std::string err;
  auto bus = UdpCanBus::open(0, "127.0.0.1", ntohs(a.sin_port), &err);
  ASSERT_TRUE(bus) << err;
  timeval tv{2, 0};
  ::setsockopt(raw, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  const CanFrame f = frame(0x201, {0x0f, 0x00, 0xe8, 0x03, 0x00, 0x00});
  std::array<std::uint8_t, 64> got{};
  ssize_t n = 0;
  for (int i = 0; i < 8; ++i) {
    ASSERT_EQ(bus->send(f, msg::mono_now_ns() + kGenerousNs), CanStatus::ok);
    n = ::recv(raw, got.data(), got.size(), 0);
    ASSERT_EQ(n, 16);
  }
  const std::array<std::uint8_t, 16> expected = {0x02, 0x00, 0x07, 0x00, 0x01, 0x00, 0x00, 0x02,
                                                 0x01, 0x06, 0x0f, 0x00, 0xe8, 0x03, 0x00, 0x00};
  EXPECT_TRUE(std::equal(expected.begin(), expected.end(), got.begin()));
  ::close(raw);
}

TEST(UdpCanBus, RoundTripsFramesOverLoopback) {
  auto p = open_pair();
  ASSERT_TRUE(p.a && p.b);
  const std::array<CanFrame, 4> sent = {
      frame(0x000, {0x01, 0x00}), frame(0x581, {0x60, 0x17, 0x10, 0, 0, 0, 0, 0}),
      frame(0x1FFFFFFF | CanFrame::kEffFlag, {1, 2, 3}), frame(0x123 | CanFrame::kRtrFlag, {})};
  for (const auto& f : sent)
    ASSERT_EQ(p.a->send(f, msg::mono_now_ns() + kGenerousNs), CanStatus::ok);
  for (const auto& f : sent) {
    CanFrame r;
    ASSERT_EQ(p.b->receive(r, kGenerousNs), CanStatus::ok);
    EXPECT_EQ(r.can_id, f.can_id);
    EXPECT_EQ(r.len, f.len);
    EXPECT_EQ(r.data, f.data);
    EXPECT_GT(r.t_mono, 0);
  }
  CanFrame r;
  EXPECT_EQ(p.b->receive(r, 1'000'000), CanStatus::timeout);
  EXPECT_EQ(p.a->stats().tx_frames, 4u);
  EXPECT_EQ(p.b->stats().rx_frames, 4u);
}

TEST(UdpCanBus, AppliesFilters) {
  auto p = open_pair();
  ASSERT_TRUE(p.a && p.b);
  // Accept only TPDO1 of nodes 0x180-0x1FF and heartbeats of node 3.
  const std::array<CanFilter, 2> flt = {CanFilter{0x180, 0x780}, CanFilter{0x703, 0x7FF}};
  ASSERT_TRUE(p.b->set_filters(flt));
  for (std::uint32_t id : {0x181u, 0x201u, 0x703u, 0x704u, 0x1FFu}) {
    ASSERT_EQ(p.a->send(frame(id, {0}), msg::mono_now_ns() + kGenerousNs), CanStatus::ok);
  }
  std::vector<std::uint32_t> got;
  CanFrame r;
  while (got.size() < 3 && p.b->receive(r, kGenerousNs) == CanStatus::ok) got.push_back(r.can_id);
  EXPECT_EQ(got, (std::vector<std::uint32_t>{0x181, 0x703, 0x1FF}));
  EXPECT_EQ(p.b->receive(r, 50'000'000), CanStatus::timeout);
  EXPECT_EQ(p.b->stats().rx_filtered, 2u);
  std::array<CanFilter, CanBus::kMaxFilters + 1> too_many{};
  EXPECT_FALSE(p.b->set_filters(too_many));
}

TEST(UdpCanBus, CountsGarbageAndIgnoresForeignSenders) {
  auto p = open_pair();
  ASSERT_TRUE(p.a && p.b);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  to.sin_port = htons(p.b->local_port());
  // Garbage from the peer's own socket (counted malformed) ...
  const std::array<std::uint8_t, 7> garbage = {0xde, 0xad, 0xbe, 0xef, 0x00, 0x11, 0x22};
  ASSERT_EQ(::sendto(p.a->fd(), garbage.data(), garbage.size(), 0, reinterpret_cast<sockaddr*>(&to),
                     sizeof to),
            7);
  // ... a valid datagram from a stranger (dropped as foreign) ...
  const int stranger = ::socket(AF_INET, SOCK_DGRAM, 0);
  const std::array<std::uint8_t, 10> valid = {0x02, 0, 0, 0, 1, 0, 0, 0x01, 0x23, 0};
  ASSERT_EQ(::sendto(stranger, valid.data(), valid.size(), 0, reinterpret_cast<sockaddr*>(&to),
                     sizeof to),
            10);
  ::close(stranger);
  // ... and then a real frame, which still arrives.
  ASSERT_EQ(p.a->send(frame(0x77, {9}), msg::mono_now_ns() + kGenerousNs), CanStatus::ok);
  CanFrame r;
  ASSERT_EQ(p.b->receive(r, kGenerousNs), CanStatus::ok);
  EXPECT_EQ(r.can_id, 0x77u);
  EXPECT_EQ(p.b->stats().rx_malformed, 1u);
  EXPECT_EQ(p.b->stats().rx_foreign, 1u);
}

TEST(UdpCanBus, TracksBusOffFromErrorFrames) {
  auto p = open_pair();
  ASSERT_TRUE(p.a && p.b);
  // linux/can/error.h: CAN_ERR_CRTL (0x4) with data[1] = CAN_ERR_CRTL_TX_PASSIVE (0x20), then
  // CAN_ERR_BUSOFF (0x40), then CAN_ERR_RESTARTED (0x100), as a cannelloni bridge forwards them.
  const CanFrame passive = frame(CanFrame::kErrFlag | 0x4, {0, 0x20, 0, 0, 0, 0, 0, 0});
  const CanFrame busoff = frame(CanFrame::kErrFlag | 0x40, {0, 0, 0, 0, 0, 0, 0, 0});
  const CanFrame restarted = frame(CanFrame::kErrFlag | 0x100, {0, 0, 0, 0, 0, 0, 0, 0});
  CanFrame r;
  EXPECT_EQ(p.b->state(), BusState::error_active);
  ASSERT_EQ(p.a->send(passive, msg::mono_now_ns() + kGenerousNs), CanStatus::ok);
  ASSERT_EQ(p.b->receive(r, kGenerousNs), CanStatus::ok);
  EXPECT_EQ(p.b->state(), BusState::error_passive);
  ASSERT_EQ(p.a->send(busoff, msg::mono_now_ns() + kGenerousNs), CanStatus::ok);
  ASSERT_EQ(p.b->receive(r, kGenerousNs), CanStatus::ok);
  EXPECT_TRUE(r.can_id & CanFrame::kErrFlag);
  EXPECT_EQ(p.b->state(), BusState::bus_off);
  ASSERT_EQ(p.a->send(restarted, msg::mono_now_ns() + kGenerousNs), CanStatus::ok);
  ASSERT_EQ(p.b->receive(r, kGenerousNs), CanStatus::ok);
  EXPECT_EQ(p.b->state(), BusState::error_active);
  EXPECT_EQ(p.b->stats().error_frames, 3u);
}

TEST(UdpCanBus, SendAndReceiveDoNotAllocate) {
  auto p = open_pair();
  ASSERT_TRUE(p.a && p.b);
  const CanFrame f = frame(0x181, {1, 2, 3, 4, 5, 6, 7, 8});
  CanFrame r;
  relazy::test::AllocCounter c;
  for (int i = 0; i < 200; ++i) {
    ASSERT_EQ(p.a->send(f, msg::mono_now_ns() + kGenerousNs), CanStatus::ok);
    ASSERT_EQ(p.b->receive(r, kGenerousNs), CanStatus::ok);
  }
  EXPECT_EQ(c.count(), 0u);
}

TEST(CanBusFactory, ParsesUris) {
  std::string err;
  auto b = open_can_bus("udp:0:127.0.0.1:11898", &err);
  ASSERT_TRUE(b) << err;
  EXPECT_TRUE(b->uri().starts_with("udp:"));
  EXPECT_FALSE(open_can_bus("udp:0:127.0.0.1", &err));
  EXPECT_NE(err.find("udp:0:127.0.0.1"), std::string::npos) << err;
  EXPECT_FALSE(open_can_bus("udp:x:127.0.0.1:5", &err));
  EXPECT_FALSE(open_can_bus("udp:70000:127.0.0.1:5", &err));
  EXPECT_FALSE(open_can_bus("serial:/dev/ttyUSB0", &err));
  EXPECT_NE(err.find("unknown scheme"), std::string::npos);
  EXPECT_FALSE(open_can_bus("socketcan:", &err));
}

// The address a bus listens on.
sockaddr_in bound(const CanBus& b) {
  sockaddr_in a{};
  socklen_t len = sizeof a;
  ::getsockname(b.fd(), reinterpret_cast<sockaddr*>(&a), &len);
  return a;
}

TEST(CanBusFactory, ParsesTheLocalHostForm) {
  CanUri u;
  EXPECT_EQ(parse_can_uri("udp:20000:127.0.0.1:20001", u), "");  // today's form still works
  EXPECT_EQ(u.kind, CanUri::Kind::udp);
  EXPECT_EQ(u.local_host, "");
  EXPECT_EQ(u.local_port, 20000);
  EXPECT_EQ(u.peer_host, "127.0.0.1");
  EXPECT_EQ(u.peer_port, 20001);
  EXPECT_EQ(parse_can_uri("udp:10.0.0.2:20000:10.0.0.7:20001", u), "");
  EXPECT_EQ(u.local_host, "10.0.0.2");
  EXPECT_EQ(u.local_port, 20000);
  EXPECT_EQ(u.peer_host, "10.0.0.7");
  EXPECT_EQ(parse_can_uri("udp:[::1]:0:[::1]:7", u), "");
  EXPECT_EQ(u.local_host, "::1");
  EXPECT_EQ(u.peer_host, "::1");
  EXPECT_EQ(parse_can_uri("socketcan:can0", u), "");
  EXPECT_EQ(u.iface, "can0");
  for (const char* bad :
       {"udp:abc", "udp:1:2:3:4:5", "udp::1:h:2", "udp:1:h:0", "udp:h:x:h:2", "udp:[::1:0:h:2",
        "socketcan:a/b", "socketcan:0123456789abcdef", "foo:bar"})
    EXPECT_NE(parse_can_uri(bad, u), "") << bad;
  EXPECT_NE(parse_can_uri("udp:abc", u).find("CAN bus 'udp:abc': expected udp:[LOCAL_HOST:]"),
            std::string::npos)
      << parse_can_uri("udp:abc", u);
}

TEST(UdpCanBus, ListensOnLoopbackForALoopbackPeerAndWhereToldOtherwise) {
  std::string err;
  auto lo = open_can_bus("udp:0:127.0.0.1:9", &err);
  ASSERT_TRUE(lo) << err;
  EXPECT_EQ(ntohl(bound(*lo).sin_addr.s_addr), INADDR_LOOPBACK);
  auto named = open_can_bus("udp:127.0.0.1:0:127.0.0.1:9", &err);
  ASSERT_TRUE(named) << err;
  EXPECT_EQ(ntohl(bound(*named).sin_addr.s_addr), INADDR_LOOPBACK);
  auto any = open_can_bus("udp:0.0.0.0:0:127.0.0.1:9", &err);  // only because it is written
  ASSERT_TRUE(any) << err;
  EXPECT_EQ(ntohl(bound(*any).sin_addr.s_addr), INADDR_ANY);
  // An address this machine does not have cannot be listened on.
  EXPECT_FALSE(open_can_bus("udp:198.51.100.77:0:127.0.0.1:9", &err));
  EXPECT_NE(err.find("bind UDP 198.51.100.77:0"), std::string::npos) << err;
}

TEST(UdpCanBus, NonLoopbackPeerNeverListensOnEveryInterface) {
  // Before: a non-loopback peer bound INADDR_ANY, so anybody on any network reached the
  // drives' master. Now the bus listens on the one address that routes to the peer.
  std::string err;
  auto bus = open_can_bus("udp:0:192.0.2.1:9", &err);  // TEST-NET-1 (RFC 5737)
  if (!bus) {
    // A machine with no route to it: refused, saying how to name the address instead.
    EXPECT_NE(err.find("no local address routes to the peer 192.0.2.1"), std::string::npos) << err;
    GTEST_SKIP() << "no route to 192.0.2.1 here, so no address to bind: " << err;
  }
  const sockaddr_in a = bound(*bus);
  EXPECT_NE(a.sin_addr.s_addr, htonl(INADDR_ANY));
  EXPECT_NE(ntohl(a.sin_addr.s_addr) >> 24, 127u);
  // The same address an independent probe gets from the kernel for that peer.
  const int probe = ::socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in peer{};
  peer.sin_family = AF_INET;
  peer.sin_port = htons(9);
  ::inet_pton(AF_INET, "192.0.2.1", &peer.sin_addr);
  ASSERT_EQ(::connect(probe, reinterpret_cast<sockaddr*>(&peer), sizeof peer), 0);
  sockaddr_in src{};
  socklen_t len = sizeof src;
  ::getsockname(probe, reinterpret_cast<sockaddr*>(&src), &len);
  ::close(probe);
  EXPECT_EQ(a.sin_addr.s_addr, src.sin_addr.s_addr);
  // A datagram to the loopback address does not reach it.
  const int stranger = ::socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  to.sin_port = a.sin_port;
  const std::array<std::uint8_t, 10> valid = {0x02, 0, 0, 0, 1, 0, 0, 0x01, 0x23, 0};
  ::sendto(stranger, valid.data(), valid.size(), 0, reinterpret_cast<sockaddr*>(&to), sizeof to);
  ::close(stranger);
  CanFrame r;
  EXPECT_EQ(bus->receive(r, 100'000'000), CanStatus::timeout);
  EXPECT_EQ(bus->stats().rx_foreign, 0u);  // never delivered to the socket at all
}

TEST(UdpCanBus, DatagramsFromThePeerHostButAnotherPortAreForeign) {
  auto p = open_pair();
  ASSERT_TRUE(p.a && p.b);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  to.sin_port = htons(p.b->local_port());
  const int impostor = ::socket(AF_INET, SOCK_DGRAM, 0);  // same host as the peer, other port
  const std::array<std::uint8_t, 10> valid = {0x02, 0, 0, 0, 1, 0, 0, 0x01, 0x23, 0};
  for (int i = 0; i < 3; ++i)
    ASSERT_EQ(::sendto(impostor, valid.data(), valid.size(), 0, reinterpret_cast<sockaddr*>(&to),
                       sizeof to),
              10);
  ::close(impostor);
  ASSERT_EQ(p.a->send(frame(0x78, {1}), msg::mono_now_ns() + kGenerousNs), CanStatus::ok);
  CanFrame r;
  ASSERT_EQ(p.b->receive(r, kGenerousNs), CanStatus::ok);
  EXPECT_EQ(r.can_id, 0x78u);
  EXPECT_EQ(p.b->stats().rx_foreign, 3u);
  EXPECT_EQ(p.b->stats().rx_frames, 1u);
}

}  // namespace
}  // namespace relazy::hal::can
