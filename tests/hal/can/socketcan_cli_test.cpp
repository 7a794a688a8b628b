// `relazy can send/dump` against Debian's can-utils (cansend, candump) on vcan0, byte for byte:
// what one prints the other must have sent. Runs where the kernel has CAN and can-utils are
// installed (`make vcan-test` boots such a VM); skips elsewhere, saying why.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <string>
#include <vector>

#include "hal/can/can_text.hpp"
#include "hal/can/socketcan_bus.hpp"

namespace relazy::hal::can {
namespace {

constexpr std::int64_t kGenerousNs = 5'000'000'000;
// A process start: relazy links ~250 shared libraries, which takes 10-20 s under emulation.
constexpr std::int64_t kProcessNs = 90'000'000'000;

std::string relazy_bin() {
  return std::string(RELAZY_BINARY_DIR) + "/relazy";
}

std::string which(const char* tool) {
  const char* path = std::getenv("PATH");
  std::string p = path ? path : "/usr/bin:/bin";
  std::size_t at = 0;
  while (at <= p.size()) {
    const std::size_t end = std::min(p.find(':', at), p.size());
    const std::string cand = p.substr(at, end - at) + "/" + tool;
    if (::access(cand.c_str(), X_OK) == 0) return cand;
    at = end + 1;
  }
  return {};
}

// A child process whose stdout is read line by line, killed when the object goes.
class Child {
 public:
  explicit Child(const std::vector<std::string>& argv) {
    int p[2];
    if (::pipe2(p, O_CLOEXEC) != 0) return;
    pid_ = ::fork();
    if (pid_ == 0) {
      ::dup2(p[1], 1);
      ::dup2(p[1], 2);
      std::vector<char*> args;
      for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
      args.push_back(nullptr);
      ::execv(args[0], args.data());
      ::_exit(127);
    }
    ::close(p[1]);
    fd_ = p[0];
  }
  ~Child() {
    if (pid_ > 0) {
      ::kill(pid_, SIGTERM);
      ::waitpid(pid_, nullptr, 0);
    }
    if (fd_ >= 0) ::close(fd_);
  }
  // The next line (without '\n'), or false after timeout_ns or at end of output.
  bool line(std::string& out, std::int64_t timeout_ns) {
    const msg::MonoNs end = msg::mono_now_ns() + timeout_ns;
    for (;;) {
      const auto nl = buf_.find('\n');
      if (nl != std::string::npos) {
        out = buf_.substr(0, nl);
        buf_.erase(0, nl + 1);
        return true;
      }
      const std::int64_t left = end - msg::mono_now_ns();
      if (left <= 0 || fd_ < 0) return false;
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, static_cast<int>(left / 1'000'000) + 1) <= 0) continue;
      char tmp[512];
      const ssize_t n = ::read(fd_, tmp, sizeof tmp);
      if (n <= 0) return false;
      buf_.append(tmp, static_cast<std::size_t>(n));
    }
  }
  // Exit status after it ends by itself (-1: still running after timeout_ns).
  int wait_exit(std::int64_t timeout_ns) {
    const msg::MonoNs end = msg::mono_now_ns() + timeout_ns;
    while (msg::mono_now_ns() < end) {
      int st = 0;
      if (::waitpid(pid_, &st, WNOHANG) == pid_) {
        pid_ = -1;
        return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
      }
      ::usleep(10'000);
    }
    return -1;
  }

 private:
  pid_t pid_ = -1;
  int fd_ = -1;
  std::string buf_;
};

int run(const std::vector<std::string>& argv) {
  Child c(argv);
  std::string l;
  while (c.line(l, kProcessNs)) {
  }
  return c.wait_exit(kProcessNs);
}

// The frame text after "(timestamp) IFACE " in a candump -L / relazy can dump line.
std::string frame_text(const std::string& line) {
  const auto sp = line.rfind(' ');
  return sp == std::string::npos ? line : line.substr(sp + 1);
}

// Frames in can-utils notation as both tools print them (upper-case hex, no separators).
const std::vector<std::string> kFrames = {
    "201#0F00E8030000",
    "000#",
    "7FF#0102030405060708",
    "12345678#DEADBEEF",
    "00000001#00",
    "1FFFFFFF#FF",
    "123#R",
    "321#R3",
    "1ABCDEF0#R",
};

#define RELAZY_REQUIRE_CAN_TOOLS(tool)                                                         \
  std::unique_ptr<SocketCanBus> sync_bus;                                                      \
  do {                                                                                         \
    if (kernel_can_errno() != 0)                                                               \
      GTEST_SKIP() << "kernel has no AF_CAN (make vcan-test runs this in a VM)";               \
    std::string err_;                                                                          \
    sync_bus = SocketCanBus::open("vcan0", &err_);                                             \
    if (!sync_bus) GTEST_SKIP() << "no vcan0: " << err_;                                       \
    if (::access(relazy_bin().c_str(), X_OK) != 0)                                             \
      GTEST_SKIP() << "relazy binary not built: " << relazy_bin();                             \
    if (which(tool).empty()) GTEST_SKIP() << tool << " not found (apt-get install can-utils)"; \
  } while (0)

// Sends a marker frame until the dumping child prints it: then it is listening.
void wait_until_listening(Child& dump, SocketCanBus& bus) {
  CanFrame marker;
  marker.can_id = 0x7AB;
  marker.len = 1;
  marker.data[0] = 0x5A;
  std::string l;
  const msg::MonoNs give_up = msg::mono_now_ns() + kProcessNs;
  while (msg::mono_now_ns() < give_up) {
    ASSERT_EQ(bus.send(marker, msg::mono_now_ns() + kGenerousNs), CanStatus::ok);
    while (dump.line(l, 200'000'000)) {
      if (frame_text(l) == "7AB#5A") return;
    }
  }
  FAIL() << "the dump never printed the marker frame";
}

// Starting relazy (it links ~250 shared libraries) takes 10-20 s in the emulated VM, so relazy
// sends one frame of each kind; cansend, which starts at once, sends them all.
const std::vector<std::string> kRelazySends = {"201#0F00E8030000", "12345678#DEADBEEF", "321#R3"};

TEST(SocketCanCli, CandumpPrintsWhatRelazyCanSendSent) {
  RELAZY_REQUIRE_CAN_TOOLS("candump");
  Child dump({which("candump"), "-L", "vcan0"});
  wait_until_listening(dump, *sync_bus);
  for (const std::string& f : kRelazySends) {
    ASSERT_EQ(run({relazy_bin(), "can", "send", "socketcan:vcan0", f}), 0) << f;
    std::string l;
    ASSERT_TRUE(dump.line(l, kGenerousNs)) << "candump printed nothing for " << f;
    EXPECT_EQ(frame_text(l), f) << l;
    EXPECT_NE(l.find(" vcan0 "), std::string::npos) << l;
  }
}

TEST(SocketCanCli, RelazyCanDumpPrintsWhatCansendSent) {
  RELAZY_REQUIRE_CAN_TOOLS("cansend");
  Child dump({relazy_bin(), "can", "dump", "socketcan:vcan0", "-n",
              std::to_string(kFrames.size() + 1000), "-t", "120"});
  wait_until_listening(dump, *sync_bus);
  for (const std::string& f : kFrames) {
    ASSERT_EQ(run({which("cansend"), "vcan0", f}), 0) << f;
    std::string l;
    ASSERT_TRUE(dump.line(l, kGenerousNs)) << "relazy can dump printed nothing for " << f;
    EXPECT_EQ(frame_text(l), f) << l;
    EXPECT_NE(l.find(" socketcan:vcan0 "), std::string::npos) << l;
    // The same text parses back to the frame cansend put on the bus.
    EXPECT_TRUE(parse_can_text(frame_text(l))) << l;
  }
  // cansend's '.' separators and lower-case hex are the same frames.
  const std::pair<const char*, const char*> cases[] = {
      {"12345678#de.ad.be.ef", "12345678#DEADBEEF"},
      {"0ab#01.02.03", "0AB#010203"},
  };
  for (const auto& [in, printed] : cases) {
    ASSERT_EQ(run({which("cansend"), "vcan0", in}), 0) << in;
    std::string l;
    ASSERT_TRUE(dump.line(l, kGenerousNs)) << in;
    EXPECT_EQ(frame_text(l), printed) << l;
  }
}

}  // namespace
}  // namespace relazy::hal::can
