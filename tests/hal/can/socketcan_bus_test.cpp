// SocketCanBus against vcan0. This build machine's kernel has no AF_CAN: the tests detect it
// (socket(PF_CAN, SOCK_RAW, CAN_RAW) fails with EAFNOSUPPORT) and skip, saying so.
#include "hal/can/socketcan_bus.hpp"

#include <gtest/gtest.h>

#include <cerrno>
#include <cstring>

namespace relazy::hal::can {
namespace {

constexpr std::int64_t kGenerousNs = 2'000'000'000;

#define RELAZY_REQUIRE_VCAN0(bus)                                                                \
  do {                                                                                           \
    const int e = kernel_can_errno();                                                            \
    if (e == EAFNOSUPPORT)                                                                       \
      GTEST_SKIP() << "kernel has no AF_CAN (socket(PF_CAN) -> EAFNOSUPPORT)";                   \
    if (e != 0) GTEST_SKIP() << "socket(PF_CAN) fails: " << std::strerror(e);                    \
    std::string err_;                                                                            \
    bus = SocketCanBus::open("vcan0", &err_);                                                    \
    if (!bus) GTEST_SKIP() << "no vcan0 (modprobe vcan; ip link add vcan0 type vcan): " << err_; \
  } while (0)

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
  RELAZY_REQUIRE_VCAN0(a);
  RELAZY_REQUIRE_VCAN0(b);
  CanFrame f;
  f.can_id = 0x201;
  f.len = 6;
  f.data = {0x0f, 0x00, 0xe8, 0x03, 0x00, 0x00, 0, 0};
  ASSERT_EQ(a->send(f, msg::mono_now_ns() + kGenerousNs), CanStatus::ok);
  CanFrame r;
  ASSERT_EQ(b->receive(r, kGenerousNs), CanStatus::ok);
  EXPECT_EQ(r.can_id, f.can_id);
  EXPECT_EQ(r.len, f.len);
  EXPECT_EQ(r.data, f.data);
}

TEST(SocketCanBus, KernelFiltersOnVcan0) {
  std::unique_ptr<SocketCanBus> a, b;
  RELAZY_REQUIRE_VCAN0(a);
  RELAZY_REQUIRE_VCAN0(b);
  const std::array<CanFilter, 1> flt = {CanFilter{0x180, 0x780}};
  ASSERT_TRUE(b->set_filters(flt));
  CanFrame f;
  f.len = 1;
  for (std::uint32_t id : {0x201u, 0x181u}) {
    f.can_id = id;
    ASSERT_EQ(a->send(f, msg::mono_now_ns() + kGenerousNs), CanStatus::ok);
  }
  CanFrame r;
  ASSERT_EQ(b->receive(r, kGenerousNs), CanStatus::ok);
  EXPECT_EQ(r.can_id, 0x181u);
}

}  // namespace
}  // namespace relazy::hal::can
