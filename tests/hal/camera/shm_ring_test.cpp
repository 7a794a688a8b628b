// The shared-memory frame ring: layout (the worked example of shm_ring.hpp), a writer in another
// process (fork), a reader lapped by a fast writer, and refusal of foreign objects.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstring>
#include <thread>

#include "hal/camera/shm_ring.hpp"
#include "hal/camera/stereo_source.hpp"
#include "tests/support/alloc_counter.hpp"

using namespace relazy::hal::camera;

namespace {

StereoCalibration small_calib(int w, int h) {
  StereoCalibration c;
  c.fx = c.fy = 100.0;
  c.cx = w / 2.0, c.cy = h / 2.0;
  c.baseline_m = 0.12;
  c.width = w, c.height = h;
  c.T_body_left_rect(0, 3) = 0.5;
  return c;
}

std::string unique_name(const char* tag) {
  return std::string("relazy_test_") + tag + "_" + std::to_string(::getpid());
}

// Frame k: left pixel i = (k + i) mod 251, right = (3k + i) mod 251: every pixel checks the frame.
void fill_frame(std::vector<std::uint8_t>& l, std::vector<std::uint8_t>& r, std::uint64_t k) {
  for (std::size_t i = 0; i < l.size(); ++i) {
    l[i] = static_cast<std::uint8_t>((k + i) % 251);
    r[i] = static_cast<std::uint8_t>((3 * k + i) % 251);
  }
}

bool frame_is(const cv::Mat& l, const cv::Mat& r, std::uint64_t k) {
  for (std::size_t i = 0; i < l.total(); ++i)
    if (l.data[i] != (k + i) % 251 || r.data[i] != (3 * k + i) % 251) return false;
  return true;
}

}  // namespace

TEST(ShmRing, LayoutMatchesWorkedExample) {
  EXPECT_EQ(ring_slot_stride(4, 2), 128u);
  EXPECT_EQ(ring_bytes(3, 4, 2), 640u);
  const std::string name = unique_name("layout");
  ShmFrameRingWriter w(name, small_calib(4, 2), 3);
  std::uint8_t l[8] = {1, 2, 3, 4, 5, 6, 7, 8}, r[8] = {9, 9, 9, 9, 9, 9, 9, 9};
  for (int k = 0; k < 5; ++k) w.publish(l, r, 4, 1000 + k, 0.5 * k);
  int fd = ::shm_open(("/" + name).c_str(), O_RDONLY, 0);
  ASSERT_GE(fd, 0);
  std::uint8_t bytes[640];
  ASSERT_EQ(::pread(fd, bytes, sizeof bytes, 0), 640);
  ::close(fd);
  EXPECT_EQ(std::memcmp(bytes, "RLZRING", 8), 0);
  std::uint32_t u32;
  std::memcpy(&u32, bytes + 16, 4);
  EXPECT_EQ(u32, 3u);
  std::memcpy(&u32, bytes + 28, 4);
  EXPECT_EQ(u32, 128u);
  std::uint64_t u64;
  std::memcpy(&u64, bytes + 208, 8);
  EXPECT_EQ(u64, 5u);
  std::memcpy(&u64, bytes + 384, 8);  // frame 4 in slot 1
  EXPECT_EQ(u64, 10u);
  std::int64_t t;
  std::memcpy(&t, bytes + 384 + 8, 8);
  EXPECT_EQ(t, 1004);
  EXPECT_EQ(bytes[384 + 64], 1);
  EXPECT_EQ(bytes[384 + 64 + 8], 9);
}

TEST(ShmRing, ReaderInAnotherProcessSeesEveryFrameInOrder) {
  const std::string name = unique_name("fork");
  const int W = 64, H = 48;
  constexpr int kFrames = 200;
  // Parent writes; the reader runs in a child (a different address space, as with the simulator).
  ShmFrameRingWriter writer(name, small_calib(W, H), 8);
  int go[2];
  ASSERT_EQ(::pipe(go), 0);
  pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    int rc = 0;
    try {
      SourceOptions opt;
      opt.timeout_s = 5.0;
      auto src = open_stereo_source("shm:" + name, opt);
      char c = 1;
      if (::write(go[1], &c, 1) != 1) _exit(10);
      relazy::msg::StereoFrame f;
      std::uint64_t expect = 0;
      while (expect < kFrames) {
        if (src->read(f) != ReadStatus::ok) _exit(11);
        if (f.sequence < expect) _exit(12);  // never backwards
        if (!frame_is(src->pool().left(f.pool_slot), src->pool().right(f.pool_slot), f.sequence))
          _exit(13);  // torn or wrong pixels
        if (f.t_sensor_s != 0.01 * f.sequence) _exit(14);
        expect = f.sequence + 1;
        src->pool().release(f.pool_slot);
      }
      rc = src->calibration().baseline_m == 0.12 ? 0 : 15;
    } catch (...) {
      rc = 20;
    }
    _exit(rc);
  }
  char c;
  ASSERT_EQ(::read(go[0], &c, 1), 1);  // the reader is attached
  std::vector<std::uint8_t> l(W * H), r(W * H);
  for (std::uint64_t k = 0; k < kFrames; ++k) {
    fill_frame(l, r, k);
    writer.publish(l.data(), r.data(), W, relazy::msg::mono_now_ns(),
                   0.01 * static_cast<double>(k));
    std::this_thread::sleep_for(std::chrono::microseconds(500));
  }
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
}

TEST(ShmRing, LappedReaderSkipsToFreshFramesAndCountsDrops) {
  const std::string name = unique_name("lap");
  const int W = 32, H = 16;
  ShmFrameRingWriter writer(name, small_calib(W, H), 4);
  SourceOptions opt;
  opt.timeout_s = 0.05;
  auto src = open_stereo_source("shm:" + name, opt);
  std::vector<std::uint8_t> l(W * H), r(W * H);
  for (std::uint64_t k = 0; k < 10; ++k) {
    fill_frame(l, r, k);
    writer.publish(l.data(), r.data(), W, 0, static_cast<double>(k));
  }
  relazy::msg::StereoFrame f;
  ASSERT_EQ(src->read(f), ReadStatus::ok);
  EXPECT_EQ(f.sequence, 9u);  // only frames 7..9 are safe in a 4-slot ring; the newest wins
  EXPECT_TRUE(frame_is(src->pool().left(f.pool_slot), src->pool().right(f.pool_slot), 9));
  EXPECT_EQ(src->frames_dropped(), 9u);
  src->pool().release(f.pool_slot);
  EXPECT_EQ(src->read(f), ReadStatus::timeout);  // nothing new
  // Steady state: no allocation.
  relazy::test::AllocCounter allocs;
  for (std::uint64_t k = 10; k < 20; ++k) {
    fill_frame(l, r, k);
    writer.publish(l.data(), r.data(), W, 0, static_cast<double>(k));
    ASSERT_EQ(src->read(f), ReadStatus::ok);
    EXPECT_EQ(f.sequence, k);
    src->pool().release(f.pool_slot);
  }
  EXPECT_EQ(allocs.count(), 0u);
  EXPECT_EQ(src->frames_dropped(), 9u);
}

TEST(ShmRing, ReaderFollowsARestartedWriter) {
  const std::string name = unique_name("restart");
  const int W = 16, H = 8;
  std::vector<std::uint8_t> l(W * H), r(W * H);
  SourceOptions opt;
  opt.timeout_s = 2.0;
  std::unique_ptr<StereoSource> src;
  relazy::msg::StereoFrame f;
  {
    ShmFrameRingWriter first(name, small_calib(W, H), 4);
    src = open_stereo_source("shm:" + name, opt);
    fill_frame(l, r, 5);
    first.publish(l.data(), r.data(), W, 0, 5.0);
    ASSERT_EQ(src->read(f), ReadStatus::ok);
    src->pool().release(f.pool_slot);
  }  // the writer exits and unlinks its ring
  ShmFrameRingWriter second(name, small_calib(W, H), 4);
  fill_frame(l, r, 0);
  second.publish(l.data(), r.data(), W, 0, 7.0);
  ASSERT_EQ(src->read(f), ReadStatus::ok) << src->last_error();
  EXPECT_EQ(f.t_sensor_s, 7.0);
  EXPECT_TRUE(frame_is(src->pool().left(f.pool_slot), src->pool().right(f.pool_slot), 0));
  src->pool().release(f.pool_slot);
}

TEST(ShmRing, RestartWithAnotherCalibrationIsAnError) {
  const std::string name = unique_name("recal");
  SourceOptions opt;
  opt.timeout_s = 2.0;
  std::unique_ptr<StereoSource> src;
  {
    ShmFrameRingWriter first(name, small_calib(16, 8), 4);
    src = open_stereo_source("shm:" + name, opt);
  }
  ShmFrameRingWriter second(name, small_calib(32, 8), 4);
  relazy::msg::StereoFrame f;
  EXPECT_EQ(src->read(f), ReadStatus::error);
  EXPECT_NE(std::string(src->last_error()).find("different calibration"), std::string::npos)
      << src->last_error();
}

TEST(ShmRing, ForeignOrMissingObjectIsRefused) {
  const std::string name = unique_name("foreign");
  auto error_of = [](const std::string& uri) -> std::string {
    try {
      open_stereo_source(uri);
    } catch (const CameraError& e) {
      return e.what();
    }
    return "(no error)";
  };
  std::string e = error_of("shm:" + name);
  EXPECT_NE(e.find("cannot open /dev/shm/" + name), std::string::npos) << e;
  int fd = ::shm_open(("/" + name).c_str(), O_CREAT | O_RDWR, 0600);
  ASSERT_GE(fd, 0);
  ASSERT_EQ(::ftruncate(fd, 4096), 0);
  ASSERT_EQ(::pwrite(fd, "NOTARING", 8, 0), 8);
  ::close(fd);
  e = error_of("shm:" + name);
  EXPECT_NE(e.find("not a relazy frame ring"), std::string::npos) << e;
  ::shm_unlink(("/" + name).c_str());
}
