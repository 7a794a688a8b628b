#pragma once
// One fuzz input through the shared-memory frame ring reader (hal/camera/shm_ring.hpp, the shm:
// source), as relazy opens a ring another process wrote and reads frames from it.
//
// The harness writes a POSIX shared-memory object "/relazy-fuzz-PID" and opens it through
// open_shm_source, then reads up to three frames (no waiting). Byte 0:
//   bit 0 set  the header is built from fields of the input: slot count, width, height (16-bit,
//              or 32-bit with bit 2), calibration (plausible, or any doubles with bit 3), the
//              published counter, the slot stride (consistent unless bit 4) and the object size
//              (the ring's size plus a signed delta); slot headers and pixels follow from the
//              input, with the newest frame's seqlock made consistent when bit 5 is set
//   bit 0 clear the input is the object, byte for byte (bit 1 forces the magic)
// Bit 6 (either way): before each read the object shrinks (or grows back) to a fraction of its
// size taken from the input's last three bytes — the writer truncating its ring while relazy
// has it mapped, which must not crash the reader (its size check before each read, and the
// SIGBUS guard for a shrink in the middle of a copy).
// Opening must end in a source or a CameraError; a source's calibration is valid, and every frame
// it delivers has the calibration's size, and lies in the pool (ASan).
#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "hal/camera/camera_error.hpp"
#include "hal/camera/live_sources.hpp"
#include "hal/camera/shm_ring.hpp"
#include "tests/fuzz/fuzz_util.hpp"

namespace relazy::fuzz {

namespace shm_detail {

namespace cam = hal::camera;

class ShmObject {
 public:
  static const std::string& name() {
    static ShmObject o;
    return o.name_;
  }

 private:
  ShmObject() : name_("/relazy-fuzz-ring-" + std::to_string(::getpid())) {}
  ~ShmObject() { ::shm_unlink(name_.c_str()); }
  std::string name_;
};

inline void write_object(const std::vector<std::uint8_t>& bytes) {
  const int fd =
      ::shm_open(ShmObject::name().c_str(), O_CREAT | O_RDWR | O_TRUNC | O_CLOEXEC, 0600);
  if (fd < 0) std::abort();
  if (::ftruncate(fd, static_cast<off_t>(bytes.size())) != 0) std::abort();
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t w =
        ::pwrite(fd, bytes.data() + done, bytes.size() - done, static_cast<off_t>(done));
    if (w <= 0) std::abort();
    done += static_cast<std::size_t>(w);
  }
  ::close(fd);
}

inline void resize_object(std::size_t bytes) {
  const int fd = ::shm_open(ShmObject::name().c_str(), O_RDWR | O_CLOEXEC, 0600);
  if (fd < 0) std::abort();
  if (::ftruncate(fd, static_cast<off_t>(bytes)) != 0) std::abort();
  ::close(fd);
}

inline void put(std::vector<std::uint8_t>& b, std::size_t at, const void* p, std::size_t n) {
  if (at + n <= b.size()) std::memcpy(b.data() + at, p, n);
}

inline std::vector<std::uint8_t> build_ring(std::uint8_t mode, Bytes& in) {
  constexpr std::size_t kMaxObject = 1 << 20;
  const std::uint32_t slots = in.u8() % 10;
  const std::uint32_t width = (mode & 4) ? in.u32() : in.u16() % 600;
  const std::uint32_t height = (mode & 4) ? in.u32() : in.u16() % 400;
  double calib[5] = {100.0, 100.0, width / 2.0, height / 2.0, 0.2};
  if (mode & 8)
    for (double& c : calib) c = in.f64();
  const std::uint64_t published = (in.u8() & 0x80) ? in.u64() : in.u8() % 24;
  std::uint32_t stride = static_cast<std::uint32_t>(cam::ring_slot_stride(width, height));
  if (mode & 16) stride = in.u32();
  const auto delta = static_cast<std::int16_t>(in.u16());
  const std::size_t want = cam::ring_bytes(slots, width, height);
  const std::int64_t size = static_cast<std::int64_t>(std::min(want, kMaxObject)) + delta % 512;
  std::vector<std::uint8_t> b(static_cast<std::size_t>(std::max<std::int64_t>(size, 0)), 0);
  const std::uint32_t version = cam::kRingVersion, header_bytes = sizeof(cam::RingHeader);
  put(b, 0, cam::kRingMagic, 8);
  put(b, 8, &version, 4);
  put(b, 12, &header_bytes, 4);
  put(b, 16, &slots, 4);
  put(b, 20, &width, 4);
  put(b, 24, &height, 4);
  put(b, 28, &stride, 4);
  put(b, 32, calib, sizeof calib);
  for (int k = 0; k < 16; ++k) {
    const double t = k % 5 == 0 ? 1.0 : 0.0;
    put(b, 72 + 8 * static_cast<std::size_t>(k), &t, 8);
  }
  put(b, 208, &published, 8);
  // Slot headers and pixels from the input, then the newest frame's seqlock made consistent.
  const auto rest = in.rest();
  if (b.size() > 256)
    std::memcpy(b.data() + 256, rest.data(), std::min(rest.size(), b.size() - 256));
  if ((mode & 32) && slots > 0 && published > 0) {
    const std::uint64_t seq = 2 * (published - 1) + 2;
    put(b, 256 + ((published - 1) % slots) * stride, &seq, 8);
  }
  return b;
}

}  // namespace shm_detail

inline int shm_ring_fuzz_one(const std::uint8_t* data, std::size_t size) {
  using namespace shm_detail;
  if (size < 1) return 0;
  const std::uint8_t mode = data[0];
  Bytes in(data + 1, size - 1);
  std::vector<std::uint8_t> object;
  if (mode & 1) {
    object = build_ring(mode, in);
  } else {
    const auto r = in.take(1 << 20);
    object.assign(r.begin(), r.end());
    if ((mode & 2) && object.size() >= 8) std::memcpy(object.data(), cam::kRingMagic, 8);
  }
  write_object(object);
  cam::SourceOptions options;
  options.pool_slots = 2;
  options.timeout_s = 0.0;
  try {
    auto src = cam::open_shm_source("shm:fuzz", ShmObject::name().substr(1), options);
    const cam::StereoCalibration& c = src->calibration();
    if (!cam::validate(c).empty()) std::abort();
    for (int i = 0; i < 3; ++i) {
      if ((mode & 64) && size >= 4)
        resize_object(object.size() * data[size - 1 - static_cast<std::size_t>(i)] / 255);
      msg::StereoFrame f;
      if (src->read(f) != cam::ReadStatus::ok) break;
      if (f.width != c.width || f.height != c.height) std::abort();
      const cv::Mat& l = src->pool().left(f.pool_slot);
      if (l.cols != c.width || l.rows != c.height) std::abort();
      src->pool().release(f.pool_slot);
    }
    ++accepted_count();
  } catch (const cam::CameraError&) {
    // refused with a message
  }
  return 0;
}

// A ring as ShmFrameRingWriter (the simulator's writer) leaves it after 5 frames of 8x4 (the
// object byte for byte), and header descriptions for mode 1: a consistent 3-slot ring with a
// published frame, one with the stride off, and one with wide 32-bit geometry.
inline Seeds shm_ring_seeds(const SeedContext&) {
  namespace cam = hal::camera;
  Seeds out;
  {
    cam::StereoCalibration c;
    c.fx = c.fy = 100, c.cx = 4, c.cy = 2, c.baseline_m = 0.2, c.width = 8, c.height = 4;
    const std::string name = "relazy-fuzz-seed-" + std::to_string(::getpid());
    cam::ShmFrameRingWriter w(name, c, 3);
    std::uint8_t px[32];
    for (int k = 0; k < 5; ++k) {
      std::memset(px, 10 * k, sizeof px);
      w.publish(px, px, 8, 1000 + k, 0.1 * k);
    }
    add_file_seed(out, 0, "/dev/shm/" + name);
  }
  auto header = [](std::uint8_t mode, std::initializer_list<std::uint8_t> fields) {
    std::vector<std::uint8_t> s{mode};
    s.insert(s.end(), fields);
    for (int i = 0; i < 400; ++i) s.push_back(static_cast<std::uint8_t>(i * 37));
    return s;
  };
  // slots 3, width 8, height 4, published 5 (selector 0, value 5), size delta 0
  out.push_back(header(0x21, {3, 8, 0, 4, 0, 0, 5, 0, 0}));
  // ... with a slot stride of 256 instead of 128
  out.push_back(header(0x31, {3, 8, 0, 4, 0, 0, 5, 0, 1, 0, 0, 0, 0}));
  // 2 slots of 70000 x 1 (32-bit fields), frame 0 published
  out.push_back(header(0x25, {2, 0x70, 0x11, 0x01, 0, 1, 0, 0, 0, 0, 1, 0, 0}));
  // the consistent 3-slot ring shrinking to 0, to half, then back to its size between reads
  auto shrinking = header(0x61, {3, 8, 0, 4, 0, 0, 5, 0, 0});
  shrinking.insert(shrinking.end(), {255, 128, 0});
  out.push_back(shrinking);
  return out;
}

}  // namespace relazy::fuzz
