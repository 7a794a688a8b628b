#pragma once
// The shared-memory stereo frame ring: one writer process (the simulator, or a camera daemon)
// publishes rectified pairs; relazy's shm:NAME source reads them. The writer never waits for the
// reader: a slow reader loses the oldest frames and counts them.
//
// Layout of the POSIX shared-memory object "/NAME" (all integers little-endian host order, the
// two processes share one machine):
//
//   offset 0    RingHeader (256 bytes)
//     0   char     magic[8]       "RLZRING\0"  (written last by the writer: a reader that sees it
//                                               sees a complete header)
//     8   u32      version        1
//     12  u32      header_bytes   256
//     16  u32      slot_count     N
//     20  u32      width, 24 u32 height        (one image, 8-bit gray, rows packed: stride = width)
//     28  u32      slot_stride    bytes from one slot to the next (64-aligned)
//     32  f64      fx, fy, cx, cy, baseline_m  (the rectified calibration)
//     72  f64      T_body_left_rect[16]        (row-major)
//     200 u64      writer_pid
//     208 atomic u64 published    frames published so far (frame k lives in slot k % N)
//   offset 256 + i * slot_stride: slot i
//     0   atomic u64 seq          seqlock: 2k+1 while frame k is written, 2k+2 once published
//     8   i64      t_mono_ns      writer's CLOCK_MONOTONIC at capture
//     16  f64      t_sensor_s
//     24  u32      sequence       the writer's frame number k (low 32 bits)
//     64  u8       left[width*height], then right[width*height]
//
// Publish frame k (writer): seq <- 2k+1; release fence; pixels + metadata; seq <- 2k+2 (release);
// published <- k+1 (release).
// Read frame k (reader): s1 <- seq (acquire); s1 must be 2k+2; copy; acquire fence; s2 <- seq;
// s1 == s2 or the copy is torn (the writer lapped the reader) and is retried with a newer frame.
//
// Trust (the reader, shm:NAME[?owner=UID]): the object must be a regular file owned by the
// expected writer (the reader's effective uid, or UID) and not writable by group or others
// (fstat at open); the writer creates it 0640. The reader copies the geometry (slot count,
// image size, slot stride) and calibration out of the header once, at open, checks them
// (2..1024 slots, sides 1..65535, stride = ring_slot_stride(), ring_bytes() <= object size) and
// never reads them from writer memory again, so every later read is bounded by the mapping.
// A writer that shrinks the object: each read() fstat()s it first and refuses a ring smaller
// than ring_bytes() (ReadStatus::error, then waits for a replacement ring); a shrink between that
// check and the copy raises SIGBUS, which the reader's handler turns into zero pages and a
// dropped frame (see shm_ring.cpp), never a crash.
//
// Worked example: a 4x2 ring of 3 slots has slot_stride = 64 + 2*8 = 80 rounded up to 128 bytes,
// total size 256 + 3*128 = 640 bytes; frame 4 lives in slot 1 at offset 384 and, once published,
// its seq is 10.
#include <sys/types.h>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "hal/camera/stereo_calibration.hpp"
#include "src/msg/time.hpp"

namespace relazy::hal::camera {

inline constexpr char kRingMagic[8] = {'R', 'L', 'Z', 'R', 'I', 'N', 'G', '\0'};
inline constexpr std::uint32_t kRingVersion = 1;

struct alignas(64) RingHeader {
  char magic[8];
  std::uint32_t version;
  std::uint32_t header_bytes;
  std::uint32_t slot_count;
  std::uint32_t width;
  std::uint32_t height;
  std::uint32_t slot_stride;
  double fx, fy, cx, cy, baseline_m;
  double T_body_left_rect[16];
  std::uint64_t writer_pid;
  std::atomic<std::uint64_t> published;
  char reserved[256 - 216];
};
static_assert(sizeof(RingHeader) == 256);
static_assert(offsetof(RingHeader, fx) == 32 && offsetof(RingHeader, T_body_left_rect) == 72 &&
              offsetof(RingHeader, writer_pid) == 200 && offsetof(RingHeader, published) == 208);

struct RingSlotHeader {
  std::atomic<std::uint64_t> seq;
  std::int64_t t_mono_ns;
  double t_sensor_s;
  std::uint32_t sequence;
};
inline constexpr std::size_t kSlotPixelsOffset = 64;
static_assert(sizeof(RingSlotHeader) <= kSlotPixelsOffset);
static_assert(std::atomic<std::uint64_t>::is_always_lock_free);

std::size_t ring_slot_stride(std::uint32_t width, std::uint32_t height);
std::size_t ring_bytes(std::uint32_t slots, std::uint32_t width, std::uint32_t height);

// The writer side. Creates (or replaces) "/NAME"; unlinks it on destruction.
class ShmFrameRingWriter {
 public:
  // Throws CameraError when the object cannot be created or the calibration is invalid.
  ShmFrameRingWriter(const std::string& name, const StereoCalibration& calib,
                     std::uint32_t slots = 8);
  ~ShmFrameRingWriter();
  ShmFrameRingWriter(const ShmFrameRingWriter&) = delete;
  ShmFrameRingWriter& operator=(const ShmFrameRingWriter&) = delete;

  // Copies one rectified pair (rows of `stride` bytes, width x height 8-bit gray) into the next
  // slot and publishes it. Never blocks, never allocates.
  void publish(const std::uint8_t* left, const std::uint8_t* right, std::size_t stride,
               msg::MonoNs t_mono, double t_sensor_s);
  std::uint64_t published() const;
  const std::string& name() const { return name_; }

 private:
  std::string name_;
  void* base_ = nullptr;
  std::size_t bytes_ = 0;
  std::uint64_t next_ = 0;
  std::uint32_t slots_ = 0, width_ = 0, height_ = 0;  // the geometry written, kept here
  std::size_t slot_stride_ = 0;
};

// The part of a shm: URI after "shm:", i.e. NAME[?owner=UID]. `error` is empty when it parses;
// owner defaults to the process's effective uid. No system call but geteuid().
struct ShmSpec {
  std::string name;
  uid_t owner = 0;
  std::string error;
};
ShmSpec parse_shm_spec(std::string_view spec);

}  // namespace relazy::hal::camera
