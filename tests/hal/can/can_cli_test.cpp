// `relazy can send` and `relazy can dump` end to end: the built binary against a UdpCanBus
// in the test on loopback.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <string>
#include <thread>

#include "hal/can/udp_can_bus.hpp"

namespace relazy::hal::can {
namespace {

std::uint16_t free_udp_port() {
  const int s = ::socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ::bind(s, reinterpret_cast<sockaddr*>(&a), sizeof a);
  socklen_t l = sizeof a;
  ::getsockname(s, reinterpret_cast<sockaddr*>(&a), &l);
  ::close(s);
  return ntohs(a.sin_port);
}

std::string relazy_bin() {
  return std::string(RELAZY_BINARY_DIR) + "/relazy";
}

std::string run(const std::string& cmd, int* status) {
  FILE* p = ::popen((cmd + " 2>&1").c_str(), "r");
  std::string out;
  char buf[256];
  while (p && std::fgets(buf, sizeof buf, p)) out += buf;
  *status = p ? ::pclose(p) : -1;
  return out;
}

TEST(CanCli, SendPutsTheFrameOnTheBus) {
  if (::access(relazy_bin().c_str(), X_OK) != 0)
    GTEST_SKIP() << "relazy binary not built: " << relazy_bin();
  const std::uint16_t tool_port = free_udp_port();
  std::string err;
  auto bus = UdpCanBus::open(0, "127.0.0.1", tool_port, &err);
  ASSERT_TRUE(bus) << err;
  int st = 0;
  const std::string uri =
      "udp:" + std::to_string(tool_port) + ":127.0.0.1:" + std::to_string(bus->local_port());
  const std::string out = run(relazy_bin() + " can send " + uri + " 201#0F00E8030000", &st);
  ASSERT_EQ(st, 0) << out;
  CanFrame f;
  ASSERT_EQ(bus->receive(f, 3'000'000'000), CanStatus::ok);
  EXPECT_EQ(f.can_id, 0x201u);
  EXPECT_EQ(f.len, 6);
  EXPECT_EQ(f.data[2], 0xE8);
  const std::string bad = run(relazy_bin() + " can send " + uri + " 201#0G", &st);
  EXPECT_NE(st, 0);
  EXPECT_NE(bad.find("at character 6"), std::string::npos) << bad;
}

TEST(CanCli, DumpPrintsFramesWithMonotonicTimestamps) {
  if (::access(relazy_bin().c_str(), X_OK) != 0)
    GTEST_SKIP() << "relazy binary not built: " << relazy_bin();
  const std::uint16_t tool_port = free_udp_port();
  std::string err;
  auto bus = UdpCanBus::open(0, "127.0.0.1", tool_port, &err);
  ASSERT_TRUE(bus) << err;
  std::atomic<bool> done{false};
  // Keep sending until the dump has its frames (it needs a moment to start and bind).
  std::thread sender([&] {
    CanFrame a;
    a.can_id = 0x701;
    a.len = 1;
    a.data[0] = 0x05;
    while (!done) {
      bus->send(a, msg::mono_now_ns() + 1'000'000'000);
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  });
  int st = 0;
  const msg::MonoNs before = msg::mono_now_ns();
  const std::string out = run(relazy_bin() + " can dump udp:" + std::to_string(tool_port) +
                                  ":127.0.0.1:" + std::to_string(bus->local_port()) + " -n 2 -t 10",
                              &st);
  done = true;
  sender.join();
  ASSERT_EQ(st, 0) << out;
  double ts = 0;
  char text[64] = {};
  ASSERT_EQ(std::sscanf(out.c_str(), "(%lf) %*s %63s", &ts, text), 2) << out;
  EXPECT_STREQ(text, "701#05");
  EXPECT_GT(ts, static_cast<double>(before) * 1e-9 - 1.0);  // CLOCK_MONOTONIC, this boot
  EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 2) << out;
}

}  // namespace
}  // namespace relazy::hal::can
