// SocketCanBus against a real kernel CAN stack: vcan0 and vcan1. `make vcan-test` runs these in
// a qemu VM with Debian's kernel (tools/vm), as root, with both interfaces up. This build
// machine's kernel has no AF_CAN: here the tests detect it (socket(PF_CAN, SOCK_RAW, CAN_RAW)
// fails with EAFNOSUPPORT) and skip, saying so. Tests that take an interface down or give it a
// queue (ip, tc) use vcan1 and need root; they put the interface back as they found it.
#include "hal/can/socketcan_bus.hpp"

#include <gtest/gtest.h>
#include <linux/can.h>
#include <linux/can/error.h>
#include <net/if.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>

namespace relazy::hal::can {
namespace {

constexpr std::int64_t kGenerousNs = 2'000'000'000;

#define RELAZY_REQUIRE_VCAN(bus, iface)                                                          \
  do {                                                                                           \
    const int e = kernel_can_errno();                                                            \
    if (e == EAFNOSUPPORT)                                                                       \
      GTEST_SKIP() << "kernel has no AF_CAN (socket(PF_CAN) -> EAFNOSUPPORT); make vcan-test "   \
                      "runs this in a VM";                                                       \
    if (e != 0) GTEST_SKIP() << "socket(PF_CAN) fails: " << std::strerror(e);                    \
    std::string err_;                                                                            \
    bus = SocketCanBus::open(iface, &err_);                                                      \
    if (!bus)                                                                                    \
      GTEST_SKIP() << "no " iface " (modprobe vcan; ip link add " iface " type vcan): " << err_; \
  } while (0)

#define RELAZY_REQUIRE_ROOT()                                                               \
  do {                                                                                      \
    if (::geteuid() != 0) GTEST_SKIP() << "needs root for ip/tc on vcan1 (make vcan-test)"; \
  } while (0)

int sh(const std::string& cmd) {
  return std::system((cmd + " >/dev/null 2>&1").c_str());
}

CanFrame frame(std::uint32_t id, std::initializer_list<std::uint8_t> bytes) {
  CanFrame f;
  f.can_id = id;
  for (std::uint8_t b : bytes) f.data[f.len++] = b;
  return f;
}

// The next frame on `bus` that is not an error frame.
CanStatus receive_data(CanBus& bus, CanFrame& out, std::int64_t timeout_ns) {
  for (;;) {
    const CanStatus s = bus.receive(out, timeout_ns);
    if (s != CanStatus::ok || !(out.can_id & CanFrame::kErrFlag)) return s;
  }
}

// A raw socket that writes error frames, as a CAN controller's driver does.
class ErrorFrameInjector {
 public:
  explicit ErrorFrameInjector(const char* iface) {
    fd_ = ::socket(PF_CAN, SOCK_RAW | SOCK_CLOEXEC, CAN_RAW);
    ifreq ifr{};
    std::strncpy(ifr.ifr_name, iface, IFNAMSIZ - 1);
    sockaddr_can addr{};
    addr.can_family = AF_CAN;
    if (fd_ >= 0 && ::ioctl(fd_, SIOCGIFINDEX, &ifr) == 0) {
      addr.can_ifindex = ifr.ifr_ifindex;
      ok_ = ::bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0;
    }
  }
  ~ErrorFrameInjector() {
    if (fd_ >= 0) ::close(fd_);
  }
  bool ok() const { return ok_; }
  bool inject(canid_t error_class, std::uint8_t crtl = 0) {
    can_frame k{};
    k.can_id = CAN_ERR_FLAG | error_class;
    k.can_dlc = CAN_ERR_DLC;
    k.data[1] = crtl;
    return ::write(fd_, &k, sizeof k) == static_cast<ssize_t>(sizeof k);
  }

 private:
  int fd_ = -1;
  bool ok_ = false;
};

// vcan1 with a token-bucket queue that lets one 16-byte frame out every 256 ms and holds two
// more: the interface queue a busy bus fills. Removed again at the end of the test.
class SlowQueue {
 public:
  static constexpr std::int64_t kFrameNs = 256'000'000;
  SlowQueue() {
    sh("tc qdisc del dev vcan1 root");
    ok_ = sh("tc qdisc add dev vcan1 root tbf rate 500bit burst 20 limit 32") == 0;
  }
  ~SlowQueue() { sh("tc qdisc del dev vcan1 root"); }
  bool ok() const { return ok_; }

 private:
  bool ok_ = false;
};

std::int64_t thread_cpu_ns() {
  timespec ts{};
  ::clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

TEST(SocketCanBus, ReportsMissingKernelSupportClearly) {
  std::string err;
  auto bus = SocketCanBus::open("vcan0", &err);
  if (kernel_can_errno() == EAFNOSUPPORT) {
    EXPECT_FALSE(bus);
    EXPECT_NE(err.find("no AF_CAN"), std::string::npos) << err;
  } else if (!bus) {
    EXPECT_FALSE(err.empty());
  }
  EXPECT_FALSE(SocketCanBus::open("no-such-can-iface", &err));
}

TEST(SocketCanBus, RoundTripsOnVcan0) {
  std::unique_ptr<SocketCanBus> a, b;
  RELAZY_REQUIRE_VCAN(a, "vcan0");
  RELAZY_REQUIRE_VCAN(b, "vcan0");
  const CanFrame f = frame(0x201, {0x0f, 0x00, 0xe8, 0x03, 0x00, 0x00});
  const msg::MonoNs before = msg::mono_now_ns();
  ASSERT_EQ(a->send(f, msg::mono_now_ns() + kGenerousNs), CanStatus::ok);
  CanFrame r;
  ASSERT_EQ(b->receive(r, kGenerousNs), CanStatus::ok);
  EXPECT_EQ(r.can_id, f.can_id);
  EXPECT_EQ(r.len, f.len);
  EXPECT_EQ(r.data, f.data);
  EXPECT_GE(r.t_mono, before);
  EXPECT_LE(r.t_mono, msg::mono_now_ns());
  EXPECT_EQ(a->stats().tx_frames, 1u);
  EXPECT_EQ(b->stats().rx_frames, 1u);
  EXPECT_EQ(b->state(), BusState::error_active);
}

TEST(SocketCanBus, RoundTripsExtendedAndRemoteFramesOnVcan0) {
  std::unique_ptr<SocketCanBus> a, b;
  RELAZY_REQUIRE_VCAN(a, "vcan0");
  RELAZY_REQUIRE_VCAN(b, "vcan0");
  CanFrame eff = frame(CanFrame::kEffFlag | 0x1ABCDEF0, {1, 2, 3, 4, 5, 6, 7, 8});
  CanFrame rtr = frame(CanFrame::kRtrFlag | 0x123, {});
  rtr.len = 4;  // a remote request carries the DLC it asks for
  CanFrame empty = frame(0x7FF, {});
  for (const CanFrame& f : {eff, rtr, empty}) {
    ASSERT_EQ(a->send(f, msg::mono_now_ns() + kGenerousNs), CanStatus::ok);
    CanFrame r;
    ASSERT_EQ(b->receive(r, kGenerousNs), CanStatus::ok);
    EXPECT_EQ(r.can_id, f.can_id);
    EXPECT_EQ(r.len, f.len);
    if (!(f.can_id & CanFrame::kRtrFlag)) {
      for (int i = 0; i < f.len; ++i) EXPECT_EQ(r.data[i], f.data[i]) << i;
    }
  }
  // Invalid frames are refused before they reach the kernel.
  EXPECT_EQ(a->send(frame(0x800, {}), msg::mono_now_ns()), CanStatus::invalid);
  EXPECT_EQ(a->send(frame(CanFrame::kErrFlag | CAN_ERR_BUSOFF, {}), msg::mono_now_ns()),
            CanStatus::invalid);
}

TEST(SocketCanBus, DoesNotReceiveItsOwnFrames) {
  std::unique_ptr<SocketCanBus> a, b;
  RELAZY_REQUIRE_VCAN(a, "vcan0");
  RELAZY_REQUIRE_VCAN(b, "vcan0");
  ASSERT_EQ(a->send(frame(0x181, {1}), msg::mono_now_ns() + kGenerousNs), CanStatus::ok);
  CanFrame r;
  ASSERT_EQ(b->receive(r, kGenerousNs), CanStatus::ok);       // the kernel loops it to b...
  EXPECT_EQ(a->receive(r, 100'000'000), CanStatus::timeout);  // ...but not back to a
}

TEST(SocketCanBus, ReceiveWaitsItsTimeoutOnAQuietBus) {
  std::unique_ptr<SocketCanBus> a;
  RELAZY_REQUIRE_VCAN(a, "vcan1");
  CanFrame r;
  const msg::MonoNs t0 = msg::mono_now_ns();
  EXPECT_EQ(a->receive(r, 80'000'000), CanStatus::timeout);
  const double waited_ms = static_cast<double>(msg::mono_now_ns() - t0) * 1e-6;
  EXPECT_GE(waited_ms, 80.0);
  EXPECT_LT(waited_ms, 80.0 + 150.0);  // emulated CPUs are slow, but not that slow
  EXPECT_EQ(a->receive(r, 0), CanStatus::timeout);
}

TEST(SocketCanBus, KernelFiltersOnVcan0) {
  std::unique_ptr<SocketCanBus> a, b;
  RELAZY_REQUIRE_VCAN(a, "vcan0");
  RELAZY_REQUIRE_VCAN(b, "vcan0");
  const std::array<CanFilter, 1> flt = {CanFilter{0x180, 0x780}};
  ASSERT_TRUE(b->set_filters(flt));
  for (std::uint32_t id : {0x201u, 0x181u}) {
    ASSERT_EQ(a->send(frame(id, {0}), msg::mono_now_ns() + kGenerousNs), CanStatus::ok);
  }
  CanFrame r;
  ASSERT_EQ(b->receive(r, kGenerousNs), CanStatus::ok);
  EXPECT_EQ(r.can_id, 0x181u);
  EXPECT_EQ(b->receive(r, 100'000'000), CanStatus::timeout);
  EXPECT_EQ(b->stats().rx_filtered, 0u);  // dropped in the kernel, never seen here
}

TEST(SocketCanBus, KernelFiltersTellExtendedFromStandardIds) {
  std::unique_ptr<SocketCanBus> a, b;
  RELAZY_REQUIRE_VCAN(a, "vcan0");
  RELAZY_REQUIRE_VCAN(b, "vcan0");
  // Extended id 0x123 only: the EFF flag takes part in the match.
  const std::array<CanFilter, 2> flt = {
      CanFilter{CanFrame::kEffFlag | 0x123, CanFrame::kEffFlag | CanFrame::kEffMask},
      CanFilter{0x700, 0x780}};  // and NMT heartbeats 0x700..0x77F
  ASSERT_TRUE(b->set_filters(flt));
  const std::uint32_t sent[] = {
      0x123, CanFrame::kEffFlag | 0x124, 0x701, CanFrame::kEffFlag | 0x123, 0x77F, 0x780};
  for (std::uint32_t id : sent) {
    ASSERT_EQ(a->send(frame(id, {0xAA}), msg::mono_now_ns() + kGenerousNs), CanStatus::ok);
  }
  const std::uint32_t expected[] = {0x701, CanFrame::kEffFlag | 0x123, 0x77F};
  for (std::uint32_t id : expected) {
    CanFrame r;
    ASSERT_EQ(b->receive(r, kGenerousNs), CanStatus::ok);
    EXPECT_EQ(r.can_id, id);
  }
  CanFrame r;
  EXPECT_EQ(b->receive(r, 100'000'000), CanStatus::timeout);

  // An empty list accepts everything again; more than kMaxFilters is refused.
  ASSERT_TRUE(b->set_filters({}));
  ASSERT_EQ(a->send(frame(0x123, {1}), msg::mono_now_ns() + kGenerousNs), CanStatus::ok);
  ASSERT_EQ(b->receive(r, kGenerousNs), CanStatus::ok);
  EXPECT_EQ(r.can_id, 0x123u);
  std::array<CanFilter, CanBus::kMaxFilters + 1> many{};
  EXPECT_FALSE(b->set_filters(many));
}

TEST(SocketCanBus, ErrorFramesPassFiltersAndDriveTheBusState) {
  std::unique_ptr<SocketCanBus> a, b;
  RELAZY_REQUIRE_VCAN(a, "vcan0");
  RELAZY_REQUIRE_VCAN(b, "vcan0");
  ErrorFrameInjector controller("vcan0");
  ASSERT_TRUE(controller.ok());
  const std::array<CanFilter, 1> only_0x181 = {CanFilter{0x181, CanFrame::kSffMask}};
  ASSERT_TRUE(a->set_filters(only_0x181));

  struct Step {
    canid_t error_class;
    std::uint8_t crtl;
    BusState expected;
  };
  const Step steps[] = {
      {CAN_ERR_CRTL, CAN_ERR_CRTL_TX_WARNING, BusState::error_warning},
      {CAN_ERR_CRTL, CAN_ERR_CRTL_RX_PASSIVE, BusState::error_passive},
      {CAN_ERR_BUSOFF, 0, BusState::bus_off},
  };
  std::uint64_t n = 0;
  for (const Step& s : steps) {
    ASSERT_TRUE(controller.inject(s.error_class, s.crtl));
    CanFrame r;
    ASSERT_EQ(a->receive(r, kGenerousNs), CanStatus::ok);
    EXPECT_EQ(r.can_id, CanFrame::kErrFlag | s.error_class);
    EXPECT_EQ(r.data[1], s.crtl);
    EXPECT_EQ(a->state(), s.expected);
    EXPECT_EQ(a->stats().error_frames, ++n);
  }
  // Bus-off: send is refused and nothing reaches the bus.
  EXPECT_EQ(a->send(frame(0x201, {1}), msg::mono_now_ns() + kGenerousNs), CanStatus::bus_off);
  CanFrame r;
  EXPECT_EQ(receive_data(*b, r, 100'000'000), CanStatus::timeout);
  // An error class outside CAN_RAW_ERR_FILTER (a missing ACK) is not delivered.
  ASSERT_TRUE(controller.inject(CAN_ERR_ACK));
  EXPECT_EQ(a->receive(r, 100'000'000), CanStatus::timeout);
  // The controller restarts: error active, sending again.
  ASSERT_TRUE(controller.inject(CAN_ERR_RESTARTED));
  ASSERT_EQ(a->receive(r, kGenerousNs), CanStatus::ok);
  EXPECT_EQ(a->state(), BusState::error_active);
  EXPECT_EQ(a->send(frame(0x201, {2}), msg::mono_now_ns() + kGenerousNs), CanStatus::ok);
  ASSERT_EQ(receive_data(*b, r, kGenerousNs), CanStatus::ok);
  EXPECT_EQ(r.can_id, 0x201u);
  EXPECT_EQ(r.data[0], 2);
}

TEST(SocketCanBus, BusOffWhileTheLinkIsDownAndBackWhenItComesUp) {
  RELAZY_REQUIRE_ROOT();
  std::unique_ptr<SocketCanBus> a, b;
  RELAZY_REQUIRE_VCAN(a, "vcan1");
  RELAZY_REQUIRE_VCAN(b, "vcan1");
  ASSERT_EQ(sh("ip link set vcan1 down"), 0);
  CanFrame r;
  // Both ends learn it from the kernel (ENETDOWN on the socket) without sending anything.
  EXPECT_EQ(a->receive(r, kGenerousNs), CanStatus::bus_off);
  EXPECT_EQ(a->state(), BusState::bus_off);
  EXPECT_EQ(a->last_errno(), ENETDOWN);
  EXPECT_EQ(b->receive(r, kGenerousNs), CanStatus::bus_off);
  EXPECT_EQ(a->send(frame(0x201, {1}), msg::mono_now_ns() + 50'000'000), CanStatus::bus_off);
  EXPECT_EQ(a->state(), BusState::bus_off);
  EXPECT_EQ(a->receive(r, 50'000'000), CanStatus::timeout);  // still down, nothing new

  ASSERT_EQ(sh("ip link set vcan1 up"), 0);
  EXPECT_EQ(a->send(frame(0x201, {2}), msg::mono_now_ns() + kGenerousNs), CanStatus::ok);
  EXPECT_EQ(a->state(), BusState::error_active);
  ASSERT_EQ(b->receive(r, kGenerousNs), CanStatus::ok);  // the frame itself ends b's bus-off
  EXPECT_EQ(r.data[0], 2);
  EXPECT_EQ(b->state(), BusState::error_active);
}

TEST(SocketCanBus, FullTxQueueTryOnceFailsAtOnceAndQueuedFramesStillGoOut) {
  RELAZY_REQUIRE_ROOT();
  std::unique_ptr<SocketCanBus> a, b;
  RELAZY_REQUIRE_VCAN(a, "vcan1");
  RELAZY_REQUIRE_VCAN(b, "vcan1");
  SlowQueue q;
  ASSERT_TRUE(q.ok()) << "tc qdisc add dev vcan1 root tbf failed (sch_tbf loaded?)";
  int accepted = 0;
  CanStatus s = CanStatus::ok;
  std::int64_t last_call_ns = 0;
  for (int i = 0; i < 16 && s == CanStatus::ok; ++i) {
    const msg::MonoNs t0 = msg::mono_now_ns();
    s = a->send(frame(0x300 + static_cast<std::uint32_t>(i), {static_cast<std::uint8_t>(i)}), 0);
    last_call_ns = msg::mono_now_ns() - t0;
    if (s == CanStatus::ok) ++accepted;
  }
  EXPECT_EQ(s, CanStatus::timeout);
  // Try once: no waiting for room (that takes up to 256 ms here, and would have succeeded).
  EXPECT_LT(static_cast<double>(last_call_ns) * 1e-6, 200.0);
  EXPECT_GE(accepted, 2);  // one through the bucket, the queue holds two
  EXPECT_LE(accepted, 4);
  EXPECT_EQ(a->stats().tx_errors, 1u);
  EXPECT_EQ(a->stats().tx_frames, static_cast<std::uint64_t>(accepted));
  for (int i = 0; i < accepted; ++i) {
    CanFrame r;
    ASSERT_EQ(b->receive(r, 3 * kGenerousNs), CanStatus::ok) << i;
    EXPECT_EQ(r.can_id, 0x300u + static_cast<std::uint32_t>(i));  // in order
  }
}

TEST(SocketCanBus, FullTxQueueSendWaitsForRoomUntilItsDeadline) {
  RELAZY_REQUIRE_ROOT();
  std::unique_ptr<SocketCanBus> a, b;
  RELAZY_REQUIRE_VCAN(a, "vcan1");
  RELAZY_REQUIRE_VCAN(b, "vcan1");
  SlowQueue q;
  ASSERT_TRUE(q.ok()) << "tc qdisc add dev vcan1 root tbf failed (sch_tbf loaded?)";
  int accepted = 0;
  while (accepted < 16 && a->send(frame(0x300, {1}), 0) == CanStatus::ok) ++accepted;
  ASSERT_LT(accepted, 16);
  const msg::MonoNs t0 = msg::mono_now_ns();
  EXPECT_EQ(a->send(frame(0x301, {2}), t0 + 3 * SlowQueue::kFrameNs), CanStatus::ok);
  const double waited_ms = static_cast<double>(msg::mono_now_ns() - t0) * 1e-6;
  EXPECT_GT(waited_ms, 5.0);  // it did wait for the queue to drain one frame...
  EXPECT_LT(waited_ms, 2.0 * static_cast<double>(SlowQueue::kFrameNs) * 1e-6);  // ...one
  for (int i = 0; i <= accepted; ++i) {
    CanFrame r;
    ASSERT_EQ(b->receive(r, 3 * kGenerousNs), CanStatus::ok) << i;
    EXPECT_EQ(r.can_id, i < accepted ? 0x300u : 0x301u);
  }
}

TEST(SocketCanBus, FullTxQueueSendGivesUpAtItsDeadlineWithoutSpinning) {
  RELAZY_REQUIRE_ROOT();
  std::unique_ptr<SocketCanBus> a;
  RELAZY_REQUIRE_VCAN(a, "vcan1");
  SlowQueue q;
  ASSERT_TRUE(q.ok()) << "tc qdisc add dev vcan1 root tbf failed (sch_tbf loaded?)";
  int accepted = 0;
  while (accepted < 16 && a->send(frame(0x300, {1}), 0) == CanStatus::ok) ++accepted;
  ASSERT_LT(accepted, 16);
  // Well before the bucket lets the next frame out (256 ms after the first).
  constexpr std::int64_t kDeadlineNs = 60'000'000;
  const msg::MonoNs t0 = msg::mono_now_ns();
  const std::int64_t cpu0 = thread_cpu_ns();
  EXPECT_EQ(a->send(frame(0x301, {2}), t0 + kDeadlineNs), CanStatus::timeout);
  const std::int64_t waited = msg::mono_now_ns() - t0;
  const std::int64_t cpu = thread_cpu_ns() - cpu0;
  EXPECT_GE(waited, kDeadlineNs);
  EXPECT_LT(static_cast<double>(waited - kDeadlineNs) * 1e-6, 50.0);
  // The wait sleeps: a busy retry loop burns all of the 60 ms (the emulated VM's syscalls are
  // slow enough that sleeping still costs a third of it there).
  EXPECT_LT(static_cast<double>(cpu), 0.75 * static_cast<double>(waited))
      << "cpu " << cpu * 1e-6 << " ms of " << waited * 1e-6 << " ms";
  EXPECT_EQ(a->stats().tx_errors, 2u);  // the try-once that found the queue full, and this
}

}  // namespace
}  // namespace relazy::hal::can
