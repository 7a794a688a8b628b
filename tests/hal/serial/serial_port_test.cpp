#include "hal/serial/serial_port.hpp"

#include <gtest/gtest.h>
#include <pty.h>
#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

namespace relazy::hal {
namespace {

namespace fs = std::filesystem;

// A pseudo-terminal standing in for the receiver: we write to the master, the port reads the
// slave. `link` is a stable path (like udev's /dev/gps0) that follows the current pty.
struct FakeReceiver {
  int master = -1;
  int slave = -1;
  std::string slave_name;

  bool start() {
    char name[256] = {};
    if (openpty(&master, &slave, name, nullptr, nullptr) != 0) return false;
    slave_name = name;
    return true;
  }
  void write_all(const void* data, std::size_t n) {
    const auto* p = static_cast<const std::uint8_t*>(data);
    while (n > 0) {
      const ssize_t w = ::write(master, p, n);
      ASSERT_GT(w, 0) << std::strerror(errno);
      p += w;
      n -= static_cast<std::size_t>(w);
    }
  }
  void hang_up() {
    if (slave >= 0) ::close(slave);
    if (master >= 0) ::close(master);
    master = slave = -1;
  }
  ~FakeReceiver() { hang_up(); }
};

fs::path temp_dir() {
  fs::path d = fs::temp_directory_path() / ("relazy_serial_" + std::to_string(::getpid()));
  fs::create_directories(d);
  return d;
}

// Reads until `want` bytes arrived or `deadline_ms` passed; records every event.
std::vector<std::uint8_t> read_bytes(SerialPort& port, std::size_t want, int deadline_ms,
                                     std::vector<SerialEvent>* events = nullptr) {
  std::vector<std::uint8_t> out;
  std::uint8_t buf[64];
  const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(deadline_ms);
  while (out.size() < want && std::chrono::steady_clock::now() < end) {
    const ReadResult r = port.read(buf, sizeof buf, 20);
    if (events && r.event != SerialEvent::none) events->push_back(r.event);
    out.insert(out.end(), buf, buf + r.bytes);
  }
  return out;
}

TEST(SerialPort, MapsStandardBaudRates) {
  EXPECT_EQ(baud_to_speed(9600), static_cast<unsigned>(B9600));
  EXPECT_EQ(baud_to_speed(115200), static_cast<unsigned>(B115200));
  EXPECT_EQ(baud_to_speed(921600), static_cast<unsigned>(B921600));
  EXPECT_EQ(baud_to_speed(12345), 0u);
}

TEST(SerialPort, ConfiguresRaw8N1AndPassesEveryByteThrough) {
  FakeReceiver rx;
  ASSERT_TRUE(rx.start());
  SerialPort port({rx.slave_name, 38400});
  ASSERT_TRUE(port.open()) << std::strerror(port.last_error());

  // The port's own termios settings, read back through our slave descriptor (same terminal).
  termios tio{};
  ASSERT_EQ(tcgetattr(rx.slave, &tio), 0);
  EXPECT_EQ(cfgetispeed(&tio), static_cast<speed_t>(B38400));
  EXPECT_EQ(tio.c_cflag & CSIZE, static_cast<tcflag_t>(CS8));
  EXPECT_EQ(tio.c_cflag & (PARENB | CSTOPB | CRTSCTS), 0u);
  EXPECT_EQ(tio.c_lflag & (ICANON | ECHO | ISIG), 0u);
  EXPECT_EQ(tio.c_iflag & (ICRNL | IXON | ISTRIP), 0u);
  EXPECT_EQ(tio.c_oflag & OPOST, 0u);

  // CR, LF, NUL, XON/XOFF, 0xFF and a UBX sync pair must arrive untouched.
  const std::uint8_t sent[] = {'$',  'G',  '\r', '\n', 0x00, 0x11,
                               0x13, 0xFF, 0xB5, 0x62, 0x03, 0x7F};
  rx.write_all(sent, sizeof sent);
  const auto got = read_bytes(port, sizeof sent, 2000);
  ASSERT_EQ(got.size(), sizeof sent);
  EXPECT_EQ(std::memcmp(got.data(), sent, sizeof sent), 0);
  EXPECT_EQ(port.counters().bytes, sizeof sent);
}

TEST(SerialPort, TimesOutWithoutDataAndStaysOpen) {
  FakeReceiver rx;
  ASSERT_TRUE(rx.start());
  SerialPort port({rx.slave_name, 115200});
  ASSERT_TRUE(port.open());
  std::uint8_t buf[16];
  const auto t0 = std::chrono::steady_clock::now();
  const ReadResult r = port.read(buf, sizeof buf, 50);
  const auto ms =
      std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::steady_clock::now() - t0)
          .count();
  EXPECT_EQ(r.bytes, 0u);
  EXPECT_EQ(r.event, SerialEvent::none);
  EXPECT_GE(ms, 40);
  EXPECT_TRUE(port.is_open());
}

TEST(SerialPort, MissingDeviceBacksOffExponentiallyUpToTheCap) {
  SerialPort port({"/nonexistent/relazy-gps", 115200, 10, 40});
  std::uint8_t buf[8];
  std::vector<int> backoffs;
  std::vector<SerialEvent> events;
  const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(400);
  while (std::chrono::steady_clock::now() < end) {
    const ReadResult r = port.read(buf, sizeof buf, 5);
    if (r.event == SerialEvent::open_failed) {
      EXPECT_EQ(r.error, ENOENT);
      backoffs.push_back(port.current_backoff_ms());
    }
  }
  ASSERT_GE(backoffs.size(), 4u);
  EXPECT_EQ(backoffs[0], 20);
  EXPECT_EQ(backoffs[1], 40);
  EXPECT_EQ(backoffs[2], 40);
  EXPECT_FALSE(port.is_open());
  // 400 ms with attempts at ~0, 10, 30, 70, 110, ... ms: far fewer than one per 5 ms poll.
  EXPECT_LE(port.counters().open_failures, 15u);
}

TEST(SerialPort, ReportsHangUpAndReconnectsWhenTheDeviceReturns) {
  const fs::path dir = temp_dir();
  const fs::path link = dir / "gps0";
  fs::remove(link);

  auto rx = std::make_unique<FakeReceiver>();
  ASSERT_TRUE(rx->start());
  fs::create_symlink(rx->slave_name, link);

  SerialPort port({link.string(), 115200, 10, 80});
  std::vector<SerialEvent> events;
  ASSERT_TRUE(port.open());
  events.push_back(SerialEvent::opened);
  rx->write_all("$GPZDA*00\r\n", 11);
  auto got = read_bytes(port, 11, 2000, &events);
  ASSERT_EQ(std::string(got.begin(), got.end()), "$GPZDA*00\r\n");
  ASSERT_FALSE(events.empty());
  EXPECT_EQ(events.front(), SerialEvent::opened);

  // Unplug: the master side goes away and the device node with it.
  rx.reset();
  fs::remove(link);
  events.clear();
  read_bytes(port, 1, 300, &events);
  ASSERT_FALSE(events.empty());
  EXPECT_EQ(events.front(), SerialEvent::disconnected);
  EXPECT_FALSE(port.is_open());
  EXPECT_EQ(port.counters().disconnects, 1u);
  EXPECT_GE(std::count(events.begin(), events.end(), SerialEvent::open_failed), 1);

  // Plug back in (a new pty behind the same stable path) and keep streaming.
  rx = std::make_unique<FakeReceiver>();
  ASSERT_TRUE(rx->start());
  fs::create_symlink(rx->slave_name, link);
  events.clear();
  std::uint8_t buf[16];
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(3);
  while (!port.is_open() && std::chrono::steady_clock::now() < end) {
    const ReadResult r = port.read(buf, sizeof buf, 10);
    if (r.event != SerialEvent::none) events.push_back(r.event);
  }
  ASSERT_TRUE(port.is_open());
  rx->write_all("$GPGGA*00\r\n", 11);
  got = read_bytes(port, 11, 3000, &events);
  EXPECT_EQ(std::string(got.begin(), got.end()), "$GPGGA*00\r\n");
  EXPECT_NE(std::find(events.begin(), events.end(), SerialEvent::opened), events.end());
  EXPECT_TRUE(port.is_open());
  EXPECT_EQ(port.counters().opens, 2u);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace relazy::hal
