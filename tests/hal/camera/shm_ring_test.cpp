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

// ---- a hostile or broken writer (issue 16): nothing it writes can crash or steer the reader

namespace {

// A read-write view of a ring, as a second writer process would have.
struct RawRing {
  int fd = -1;
  std::uint8_t* p = nullptr;
  std::size_t bytes = 0;
  RawRing(const std::string& name, std::size_t n) : bytes(n) {
    fd = ::shm_open(("/" + name).c_str(), O_RDWR, 0);
    if (fd >= 0)
      p = static_cast<std::uint8_t*>(::mmap(nullptr, n, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0));
  }
  ~RawRing() {
    if (p && p != MAP_FAILED) ::munmap(p, bytes);
    if (fd >= 0) ::close(fd);
  }
  template <class T>
  void put(std::size_t at, T v) {
    std::memcpy(p + at, &v, sizeof v);
  }
};

std::string open_error(const std::string& uri) {
  try {
    open_stereo_source(uri);
  } catch (const CameraError& e) {
    return e.what();
  }
  return "(no error)";
}

// Runs `body` in a child process; returns its exit code, or 100 + the signal that killed it.
template <class F>
int in_child(F body) {
  pid_t child = ::fork();
  if (child == 0) {
    int rc = 99;
    try {
      rc = body();
    } catch (...) {
      rc = 98;
    }
    _exit(rc);
  }
  int status = 0;
  ::waitpid(child, &status, 0);
  return WIFSIGNALED(status) ? 100 + WTERMSIG(status) : WEXITSTATUS(status);
}

}  // namespace

TEST(ShmRing, GeometryRewrittenAfterOpenIsNeverUsed) {
  // The reader copies the header at open: a writer that then claims a billion slots, a zero
  // stride and a 64k x 64k image (heap overflow, SIGFPE or out-of-mapping reads if trusted)
  // changes nothing; frames are still read with the geometry of the open.
  const std::string name = unique_name("regeom");
  const int W = 32, H = 16;
  ShmFrameRingWriter writer(name, small_calib(W, H), 4);
  const int rc = in_child([&] {
    SourceOptions opt;
    opt.timeout_s = 1.0;
    auto src = open_stereo_source("shm:" + name, opt);
    RawRing raw(name, ring_bytes(4, W, H));
    if (!raw.p || raw.p == MAP_FAILED) return 2;
    raw.put<std::uint32_t>(16, 0);      // slot_count
    raw.put<std::uint32_t>(20, 65535);  // width
    raw.put<std::uint32_t>(24, 65535);  // height
    raw.put<std::uint32_t>(28, 0);      // slot_stride
    std::vector<std::uint8_t> l(W * H), r(W * H);
    fill_frame(l, r, 0);
    writer.publish(l.data(), r.data(), W, 0, 1.0);
    relazy::msg::StereoFrame f;
    if (src->read(f) != ReadStatus::ok) return 3;
    if (f.width != W || f.height != H || f.sequence != 0) return 4;
    if (!frame_is(src->pool().left(f.pool_slot), src->pool().right(f.pool_slot), 0)) return 5;
    src->pool().release(f.pool_slot);
    raw.put<std::uint32_t>(16, 1000000000);  // slot_count: frame k would be far past the end
    for (std::uint64_t k = 1; k < 6; ++k) {
      fill_frame(l, r, k);
      writer.publish(l.data(), r.data(), W, 0, 1.0 + k);
      if (src->read(f) != ReadStatus::ok) return 6;
      if (f.sequence != k) return 7;
      if (!frame_is(src->pool().left(f.pool_slot), src->pool().right(f.pool_slot), k)) return 8;
      src->pool().release(f.pool_slot);
    }
    return 0;
  });
  EXPECT_EQ(rc, 0) << "reader exit code (100 + N: killed by signal N)";
}

TEST(ShmRing, HeaderGeometryOutsideItsBoundsIsRefusedAtOpen) {
  const std::string name = unique_name("badgeom");
  const int W = 16, H = 8;
  struct Case {
    const char* what;
    std::size_t at;
    std::uint32_t value;
    const char* expect;
  } cases[] = {
      {"one slot", 16, 1, "1 slots"},          {"5000 slots", 16, 5000, "5000 slots"},
      {"zero width", 20, 0, "image 0x8"},      {"width 70000", 20, 70000, "image 70000x8"},
      {"stride 64", 28, 64, "slot stride 64"}, {"more slots than the object holds", 16, 5, "needs"},
      {"version 2", 8, 2, "version 2"},
  };
  for (const Case& c : cases) {
    ShmFrameRingWriter writer(name, small_calib(W, H), 4);
    RawRing raw(name, ring_bytes(4, W, H));
    ASSERT_TRUE(raw.p && raw.p != MAP_FAILED);
    raw.put<std::uint32_t>(c.at, c.value);
    const std::string e = open_error("shm:" + name);
    EXPECT_NE(e.find(c.expect), std::string::npos) << c.what << ": " << e;
  }
}

TEST(ShmRing, RingOfAnotherUserOrWritableByOthersIsRefused) {
  const std::string name = unique_name("trust");
  ShmFrameRingWriter writer(name, small_calib(16, 8), 4);
  struct stat st {};
  ASSERT_EQ(::stat(("/dev/shm/" + name).c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0640u);  // what the writer creates
  ASSERT_NE(open_error("shm:" + name).find("(no error)"), std::string::npos);
  // Expected owner another uid than the object's (shm:NAME?owner=UID).
  const unsigned other = ::geteuid() + 1;
  std::string e = open_error("shm:" + name + "?owner=" + std::to_string(other));
  EXPECT_NE(e.find("belongs to uid " + std::to_string(::geteuid()) +
                   ", not the expected writer uid " + std::to_string(other)),
            std::string::npos)
      << e;
  EXPECT_EQ(open_error("shm:" + name + "?owner=" + std::to_string(::geteuid())), "(no error)");
  e = open_error("shm:" + name + "?owner=root");
  EXPECT_NE(e.find("expected a numeric uid"), std::string::npos) << e;
  for (mode_t mode : {0660, 0622, 0602}) {
    ASSERT_EQ(::chmod(("/dev/shm/" + name).c_str(), mode), 0);
    e = open_error("shm:" + name);
    EXPECT_NE(e.find("writable by group or others"), std::string::npos) << mode << ": " << e;
  }
  ASSERT_EQ(::chmod(("/dev/shm/" + name).c_str(), 0600), 0);
  EXPECT_EQ(open_error("shm:" + name), "(no error)");
  if (::geteuid() == 0) {  // root can hand the object to another user: refused by default
    ASSERT_EQ(::chown(("/dev/shm/" + name).c_str(), 65534, 65534), 0);
    e = open_error("shm:" + name);
    EXPECT_NE(e.find("belongs to uid 65534"), std::string::npos) << e;
    EXPECT_EQ(open_error("shm:" + name + "?owner=65534"), "(no error)");
  }
}

TEST(ShmRing, WriterTruncatingTheRingIsAnErrorNotSigbus) {
  // Before: the reader touched the vanished pages and died of SIGBUS.
  const std::string name = unique_name("shrink");
  const int W = 32, H = 16;
  const int rc = in_child([&] {
    ShmFrameRingWriter writer(name, small_calib(W, H), 4);
    SourceOptions opt;
    opt.timeout_s = 0.2;
    auto src = open_stereo_source("shm:" + name, opt);
    std::vector<std::uint8_t> l(W * H), r(W * H);
    fill_frame(l, r, 0);
    writer.publish(l.data(), r.data(), W, 0, 1.0);
    int fd = ::shm_open(("/" + name).c_str(), O_RDWR, 0);
    if (fd < 0 || ::ftruncate(fd, 0) != 0) return 2;
    relazy::msg::StereoFrame f;
    if (src->read(f) != ReadStatus::error) return 3;
    if (std::string(src->last_error()).find("shrank") == std::string::npos) return 4;
    // Grown back, the same object stays refused (its frames were lost); a new ring is taken.
    if (::ftruncate(fd, static_cast<off_t>(ring_bytes(4, W, H))) != 0) return 5;
    ::close(fd);
    if (src->read(f) != ReadStatus::error) return 6;
    return 0;
  });
  EXPECT_EQ(rc, 0) << "reader exit code (100 + N: killed by signal N)";
}

TEST(ShmRing, TruncationRacingTheCopyIsSurvived) {
  // A second process truncates the ring at a moment spread over the reader's copy of a 2 MB
  // frame: the truncation lands before the size check (refused), during the copy (SIGBUS,
  // recovered by the reader's handler: refused) or after it (read whole). The reader never dies.
  const int W = 1024, H = 1024;
  std::vector<std::uint8_t> l(W * H), r(W * H);
  fill_frame(l, r, 3);
  int whole = 0, before = 0, during = 0;
  for (int i = 0; i < 20; ++i) {
    const std::string name = unique_name("race") + "_" + std::to_string(i);
    ShmFrameRingWriter writer(name, small_calib(W, H), 2);
    writer.publish(l.data(), r.data(), W, 0, 1.0);
    SourceOptions opt;
    opt.timeout_s = 0.05;
    auto src = open_stereo_source("shm:" + name, opt);
    int go[2];
    ASSERT_EQ(::pipe(go), 0);
    pid_t child = ::fork();
    ASSERT_GE(child, 0);
    if (child == 0) {
      int fd = ::shm_open(("/" + name).c_str(), O_RDWR, 0);
      char c;
      if (::read(go[0], &c, 1) != 1) _exit(2);
      std::this_thread::sleep_for(std::chrono::microseconds(25 * (i % 20)));
      _exit(fd >= 0 && ::ftruncate(fd, 4096) == 0 ? 0 : 1);
    }
    const char c = 1;
    ASSERT_EQ(::write(go[1], &c, 1), 1);
    relazy::msg::StereoFrame f;
    const ReadStatus st = src->read(f);
    int status = 0;
    ASSERT_EQ(::waitpid(child, &status, 0), child);
    ::close(go[0]);
    ::close(go[1]);
    if (st == ReadStatus::ok) {
      EXPECT_TRUE(frame_is(src->pool().left(f.pool_slot), src->pool().right(f.pool_slot), 3));
      ++whole;
      src->pool().release(f.pool_slot);
    } else {
      ASSERT_EQ(st, ReadStatus::error);
      const std::string e = src->last_error();
      ++(e.find("under the reader") != std::string::npos ? during : before);
    }
  }
  EXPECT_EQ(whole + before + during, 20);
  std::printf(
      "truncation race: %d frames read whole, %d refused by the size check, %d by the "
      "SIGBUS handler during the copy\n",
      whole, before, during);
}
