// The GNSS thread over a pseudo-terminal standing in for the receiver: a real capture is written
// into the pty master, the thread reads the slave. Fixes must equal a direct decode of the same
// bytes, survive an unplug/replug, and cost no heap allocation per byte or per fix.
#include "src/app/gnss_thread.hpp"

#include <gtest/gtest.h>
#include <pty.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "tests/support/alloc_counter.hpp"
#include "tests/support/shared_data.hpp"

namespace relazy::app {
namespace {

namespace fs = std::filesystem;
using Bytes = std::vector<std::uint8_t>;

struct Pty {
  int master = -1, slave = -1;
  std::string name;
  bool open() {
    char n[256] = {};
    if (openpty(&master, &slave, n, nullptr, nullptr) != 0) return false;
    name = n;
    return true;
  }
  void write_all(const std::uint8_t* p, std::size_t n) {
    while (n > 0) {
      const ssize_t w = ::write(master, p, n);
      if (w < 0 && errno == EINTR) continue;
      ASSERT_GT(w, 0);
      p += w;
      n -= static_cast<std::size_t>(w);
    }
  }
  void close_all() {
    if (slave >= 0) ::close(slave);
    if (master >= 0) ::close(master);
    master = slave = -1;
  }
  ~Pty() { close_all(); }
};

// The receiver bytes of a gpsd capture (its leading '#' comment lines removed).
Bytes receiver_bytes(const std::string& rel) {
  std::ifstream f(relazy::test::shared_data_path(rel), std::ios::binary);
  Bytes all{std::istreambuf_iterator<char>(f), {}};
  std::size_t i = 0;
  while (i < all.size() && all[i] == '#') {
    while (i < all.size() && all[i] != '\n') ++i;
    ++i;
  }
  return Bytes(all.begin() + static_cast<std::ptrdiff_t>(i), all.end());
}

std::vector<msg::GnssFix> reference_decode(const Bytes& b) {
  hal::gnss::GnssDecoder dec;
  std::vector<msg::GnssFix> out;
  dec.feed(b.data(), b.size(), 0, [&](const msg::GnssFix& f) { out.push_back(f); });
  dec.finish(0, [&](const msg::GnssFix& f) { out.push_back(f); });
  return out;
}

void expect_same_fixes(const std::vector<msg::GnssFix>& got, const std::vector<msg::GnssFix>& ref) {
  ASSERT_EQ(got.size(), ref.size());
  for (std::size_t i = 0; i < got.size(); ++i) {
    EXPECT_DOUBLE_EQ(got[i].t_utc, ref[i].t_utc) << i;
    EXPECT_DOUBLE_EQ(got[i].lat_deg, ref[i].lat_deg) << i;
    EXPECT_DOUBLE_EQ(got[i].lon_deg, ref[i].lon_deg) << i;
    EXPECT_EQ(got[i].fix, ref[i].fix) << i;
  }
}

TEST(GnssThread, DecodesAPtyStreamWithZeroAllocationsPerByteAndPerFix) {
  RELAZY_REQUIRE_DATA("gnss/gpsd/nmea-rtk.log");
  const Bytes bytes = receiver_bytes("gnss/gpsd/nmea-rtk.log");
  const auto ref = reference_decode(bytes);
  ASSERT_EQ(ref.size(), 122u);

  Pty pty;
  ASSERT_TRUE(pty.open());
  static GnssQueue queue;
  GnssThread gnss({{pty.name, 115200, 10, 100}, 20, 50}, queue);
  gnss.poll_once();  // start-up: opens the port
  ASSERT_TRUE(gnss.stats().connected.load());

  std::vector<msg::GnssFix> got;
  got.reserve(ref.size() + 8);
  msg::GnssFix f;
  relazy::test::AllocCounter allocs;  // from here on: bytes and fixes only
  for (std::size_t i = 0; i < bytes.size(); i += 300) {
    pty.write_all(bytes.data() + i, std::min<std::size_t>(300, bytes.size() - i));
    gnss.poll_once();
    while (queue.pop(f)) got.push_back(f);
  }
  for (int k = 0; k < 10 && got.size() < ref.size(); ++k) {  // drain, then let the quiet flush run
    gnss.poll_once();
    while (queue.pop(f)) got.push_back(f);
  }
  const auto n_allocs = allocs.count();
  EXPECT_EQ(n_allocs, 0u);
  EXPECT_EQ(gnss.stats().bytes.load(), bytes.size());
  expect_same_fixes(got, ref);
  EXPECT_EQ(gnss.latency().count(), ref.size());
}

TEST(GnssThread, SurvivesAnUnplugAndReplugWithoutLosingEpochs) {
  RELAZY_REQUIRE_DATA("gnss/gpsd/nmea-rtk.log");
  const Bytes bytes = receiver_bytes("gnss/gpsd/nmea-rtk.log");
  const auto ref = reference_decode(bytes);
  // Unplug between two epochs: after the 60th RMC line.
  std::size_t split = 0;
  for (int rmc = 0, line_start = 0; split < bytes.size(); ++split) {
    if (bytes[split] != '\n') continue;
    const std::string line(bytes.begin() + line_start,
                           bytes.begin() + static_cast<std::ptrdiff_t>(split));
    line_start = static_cast<int>(split) + 1;
    if (line.rfind("RMC", 6) == 3 && ++rmc == 60) {
      ++split;
      break;
    }
  }
  ASSERT_LT(split, bytes.size());

  const fs::path dir =
      fs::temp_directory_path() / ("relazy_gnss_thread_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const fs::path link = dir / "gps0";
  auto pty = std::make_unique<Pty>();
  ASSERT_TRUE(pty->open());
  fs::create_symlink(pty->name, link);

  static GnssQueue queue;
  GnssThread gnss({{link.string(), 115200, 10, 50}, 10, 100}, queue);
  gnss.start();
  std::vector<msg::GnssFix> got;
  msg::GnssFix f;
  auto wait_for = [&](auto pred) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(5);
    while (!pred() && std::chrono::steady_clock::now() < end) {
      while (queue.pop(f)) got.push_back(f);
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    while (queue.pop(f)) got.push_back(f);
    return pred();
  };
  ASSERT_TRUE(wait_for([&] { return gnss.stats().connected.load(); }));
  for (std::size_t i = 0; i < split; i += 256) {
    pty->write_all(bytes.data() + i, std::min<std::size_t>(256, split - i));
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  ASSERT_TRUE(wait_for([&] { return gnss.stats().bytes.load() == split; }));

  pty.reset();  // unplugged: the device node goes away
  fs::remove(link);
  ASSERT_TRUE(wait_for([&] { return gnss.stats().disconnects.load() == 1; }));
  EXPECT_FALSE(gnss.stats().connected.load());

  pty = std::make_unique<Pty>();  // plugged back in under the same name
  ASSERT_TRUE(pty->open());
  fs::create_symlink(pty->name, link);
  ASSERT_TRUE(wait_for([&] { return gnss.stats().opens.load() == 2; }));
  for (std::size_t i = split; i < bytes.size(); i += 256) {
    pty->write_all(bytes.data() + i, std::min<std::size_t>(256, bytes.size() - i));
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  EXPECT_TRUE(wait_for([&] { return got.size() >= ref.size(); }));
  gnss.stop();
  while (queue.pop(f)) got.push_back(f);
  expect_same_fixes(got, ref);
  EXPECT_EQ(gnss.stats().fixes_dropped.load(), 0u);
  fs::remove_all(dir);
}

TEST(GnssThread, FullQueueRefusesTheNewFixesAndCountsThem) {
  RELAZY_REQUIRE_DATA("gnss/gpsd/nmea-rtk.log");
  const Bytes bytes = receiver_bytes("gnss/gpsd/nmea-rtk.log");
  const auto ref = reference_decode(bytes);
  Pty pty;
  ASSERT_TRUE(pty.open());
  static GnssQueue queue;
  GnssThread gnss({{pty.name, 115200, 10, 100}, 20, 50}, queue);
  gnss.poll_once();
  for (std::size_t i = 0; i < bytes.size(); i += 300) {  // nobody pops
    pty.write_all(bytes.data() + i, std::min<std::size_t>(300, bytes.size() - i));
    gnss.poll_once();
  }
  for (int k = 0; k < 10; ++k) gnss.poll_once();
  EXPECT_EQ(gnss.stats().fixes.load(), ref.size());
  EXPECT_EQ(gnss.stats().fixes_dropped.load(), ref.size() - kGnssQueueCapacity);
  std::vector<msg::GnssFix> kept;
  msg::GnssFix f;
  while (queue.pop(f)) kept.push_back(f);
  ASSERT_EQ(kept.size(), kGnssQueueCapacity);
  // The queue never makes its producer evict (that would be a second consumer): the fixes that
  // found it full are the ones dropped, and the kept ones are the first, in order.
  EXPECT_DOUBLE_EQ(kept.front().t_utc, ref.front().t_utc);
  EXPECT_DOUBLE_EQ(kept.back().t_utc, ref[kGnssQueueCapacity - 1].t_utc);
}

TEST(GnssThread, TakesDeviceAndBaudFromTheConfiguration) {
  GnssConfig c;
  c.device = "/dev/ttyUSB3";
  c.baud = 460800;
  const GnssThreadConfig t = gnss_thread_config(c);
  EXPECT_EQ(t.serial.device, "/dev/ttyUSB3");
  EXPECT_EQ(t.serial.baud, 460800);
  EXPECT_NE(hal::baud_to_speed(t.serial.baud), 0u);
}

}  // namespace
}  // namespace relazy::app
