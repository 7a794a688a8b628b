#include "hal/camera/shm_ring.hpp"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <thread>

#include "hal/camera/camera_error.hpp"
#include "hal/camera/live_sources.hpp"

namespace relazy::hal::camera {

std::size_t ring_slot_stride(std::uint32_t width, std::uint32_t height) {
  std::size_t raw = kSlotPixelsOffset + 2 * std::size_t{width} * height;
  return (raw + 63) & ~std::size_t{63};
}

std::size_t ring_bytes(std::uint32_t slots, std::uint32_t width, std::uint32_t height) {
  return sizeof(RingHeader) + std::size_t{slots} * ring_slot_stride(width, height);
}

namespace {

std::string shm_path(const std::string& name) {
  return name.front() == '/' ? name : "/" + name;
}

RingSlotHeader* slot_at(void* base, const RingHeader& h, std::uint64_t slot) {
  return reinterpret_cast<RingSlotHeader*>(static_cast<std::uint8_t*>(base) + sizeof(RingHeader) +
                                           slot * h.slot_stride);
}

}  // namespace

ShmFrameRingWriter::ShmFrameRingWriter(const std::string& name, const StereoCalibration& calib,
                                       std::uint32_t slots)
    : name_(shm_path(name)) {
  if (std::string bad = validate(calib); !bad.empty())
    throw CameraError("shm:" + name + ": invalid calibration: " + bad);
  if (slots < 2) throw CameraError("shm:" + name + ": a ring needs at least 2 slots");
  bytes_ = ring_bytes(slots, static_cast<std::uint32_t>(calib.width),
                      static_cast<std::uint32_t>(calib.height));
  ::shm_unlink(name_.c_str());  // a stale ring of a crashed writer
  int fd = ::shm_open(name_.c_str(), O_CREAT | O_EXCL | O_RDWR | O_CLOEXEC, 0644);
  if (fd < 0)
    throw CameraError("shm:" + name + ": cannot create /dev/shm" + name_ + " (" +
                      std::strerror(errno) + ")");
  if (::ftruncate(fd, static_cast<off_t>(bytes_)) != 0) {
    int e = errno;
    ::close(fd);
    ::shm_unlink(name_.c_str());
    throw CameraError("shm:" + name + ": cannot size the ring (" + std::strerror(e) + ")");
  }
  base_ = ::mmap(nullptr, bytes_, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
  ::close(fd);
  if (base_ == MAP_FAILED) {
    base_ = nullptr;
    ::shm_unlink(name_.c_str());
    throw CameraError("shm:" + name + ": mmap failed (" + std::strerror(errno) + ")");
  }
  // ftruncate zero-fills: every seq is 0 (nothing published) and the magic is absent.
  auto* h = new (base_) RingHeader;
  h->version = kRingVersion;
  h->header_bytes = sizeof(RingHeader);
  h->slot_count = slots;
  h->width = static_cast<std::uint32_t>(calib.width);
  h->height = static_cast<std::uint32_t>(calib.height);
  h->slot_stride = static_cast<std::uint32_t>(ring_slot_stride(h->width, h->height));
  h->fx = calib.fx, h->fy = calib.fy, h->cx = calib.cx, h->cy = calib.cy;
  h->baseline_m = calib.baseline_m;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) h->T_body_left_rect[4 * r + c] = calib.T_body_left_rect(r, c);
  h->writer_pid = static_cast<std::uint64_t>(::getpid());
  h->published.store(0, std::memory_order_relaxed);
  for (std::uint32_t i = 0; i < slots; ++i) new (slot_at(base_, *h, i)) RingSlotHeader{};
  std::atomic_thread_fence(std::memory_order_release);
  std::memcpy(h->magic, kRingMagic, sizeof kRingMagic);
  std::atomic_thread_fence(std::memory_order_release);
}

ShmFrameRingWriter::~ShmFrameRingWriter() {
  if (base_) ::munmap(base_, bytes_);
  ::shm_unlink(name_.c_str());
}

std::uint64_t ShmFrameRingWriter::published() const {
  return static_cast<const RingHeader*>(base_)->published.load(std::memory_order_acquire);
}

void ShmFrameRingWriter::publish(const std::uint8_t* left, const std::uint8_t* right,
                                 std::size_t stride, msg::MonoNs t_mono, double t_sensor_s) {
  auto* h = static_cast<RingHeader*>(base_);
  const std::uint64_t k = next_++;
  RingSlotHeader* s = slot_at(base_, *h, k % h->slot_count);
  s->seq.store(2 * k + 1, std::memory_order_relaxed);
  std::atomic_thread_fence(std::memory_order_release);
  s->t_mono_ns = t_mono;
  s->t_sensor_s = t_sensor_s;
  s->sequence = static_cast<std::uint32_t>(k);
  auto* px = reinterpret_cast<std::uint8_t*>(s) + kSlotPixelsOffset;
  const std::size_t w = h->width, n = std::size_t{h->width} * h->height;
  for (std::uint32_t y = 0; y < h->height; ++y) {
    std::memcpy(px + y * w, left + y * stride, w);
    std::memcpy(px + n + y * w, right + y * stride, w);
  }
  s->seq.store(2 * k + 2, std::memory_order_release);
  h->published.store(k + 1, std::memory_order_release);
}

// ---------------------------------------------------------------- reader: the shm: source

namespace {

// One mapping of the ring object.
struct RingMapping {
  void* base = nullptr;
  std::size_t bytes = 0;
  ino_t inode = 0;
  StereoCalibration calib;
};

// Maps "/NAME" read-only and checks its header. Returns an empty string, or what is wrong.
std::string map_ring(const std::string& name, RingMapping& m) {
  int fd = ::shm_open(name.c_str(), O_RDONLY | O_CLOEXEC, 0);
  if (fd < 0)
    return "cannot open /dev/shm" + name + " (" + std::strerror(errno) +
           "); is the writer running?";
  struct stat st {};
  ::fstat(fd, &st);
  m.bytes = static_cast<std::size_t>(st.st_size);
  m.inode = st.st_ino;
  if (m.bytes < sizeof(RingHeader)) {
    ::close(fd);
    return "/dev/shm" + name + " is " + std::to_string(m.bytes) +
           " bytes, too small for a relazy frame ring";
  }
  m.base = ::mmap(nullptr, m.bytes, PROT_READ, MAP_SHARED, fd, 0);
  ::close(fd);
  if (m.base == MAP_FAILED) {
    m.base = nullptr;
    return std::string("mmap failed (") + std::strerror(errno) + ")";
  }
  const auto* h = static_cast<const RingHeader*>(m.base);
  std::atomic_thread_fence(std::memory_order_acquire);
  std::string bad;
  if (std::memcmp(h->magic, kRingMagic, sizeof kRingMagic) != 0) {
    bad = "/dev/shm" + name +
          " is not a relazy frame ring (bad magic, or the writer is still starting)";
  } else if (h->version != kRingVersion || h->header_bytes != sizeof(RingHeader) ||
             h->slot_count < 2 || h->width == 0 || h->height == 0 || h->width > 65535 ||
             h->height > 65535 ||  // msg::StereoFrame's 16-bit size
             h->slot_stride != ring_slot_stride(h->width, h->height) ||
             ring_bytes(h->slot_count, h->width, h->height) > m.bytes) {
    bad = "/dev/shm" + name + ": ring header inconsistent (version " + std::to_string(h->version) +
          ", this build reads " + std::to_string(kRingVersion) + ")";
  } else {
    StereoCalibration& c = m.calib;
    c.fx = h->fx, c.fy = h->fy, c.cx = h->cx, c.cy = h->cy;
    c.baseline_m = h->baseline_m;
    c.width = static_cast<int>(h->width), c.height = static_cast<int>(h->height);
    for (int r = 0; r < 4; ++r)
      for (int col = 0; col < 4; ++col)
        c.T_body_left_rect(r, col) = h->T_body_left_rect[4 * r + col];
    if (std::string v = validate(c); !v.empty())
      bad = "calibration in the ring header invalid: " + v;
  }
  if (!bad.empty()) {
    ::munmap(m.base, m.bytes);
    m.base = nullptr;
  }
  return bad;
}

bool same_calibration(const StereoCalibration& a, const StereoCalibration& b) {
  return a.fx == b.fx && a.fy == b.fy && a.cx == b.cx && a.cy == b.cy &&
         a.baseline_m == b.baseline_m && a.width == b.width && a.height == b.height &&
         a.T_body_left_rect == b.T_body_left_rect;
}

class ShmStereoSource final : public StereoSource {
 public:
  ShmStereoSource(std::string uri, const std::string& name, const SourceOptions& options)
      : uri_(std::move(uri)), name_(shm_path(name)), options_(options) {
    if (std::string bad = map_ring(name_, ring_); !bad.empty())
      throw CameraError(uri_ + ": " + bad);
    base_ = ring_.base;
    bytes_ = ring_.bytes;
    calib_ = ring_.calib;
    pool_ = std::make_unique<FramePool>(options_.pool_slots, calib_.width, calib_.height);
    start_at_newest();
  }
  ~ShmStereoSource() override {
    if (base_) ::munmap(base_, bytes_);
  }

  const StereoCalibration& calibration() const override { return calib_; }
  FramePool& pool() override { return *pool_; }
  const char* last_error() const override { return error_; }
  std::uint64_t frames_dropped() const override { return dropped_; }
  const std::string& uri() const override { return uri_; }
  std::uint64_t reconnects() const { return reconnects_; }

  ReadStatus read(msg::StereoFrame& frame) override {
    const RingHeader* h = header();
    error_[0] = '\0';
    const msg::MonoNs deadline =
        msg::mono_now_ns() + static_cast<msg::MonoNs>(options_.timeout_s * 1e9);
    auto slot = pool_->acquire();
    if (!slot) return ReadStatus::no_free_slot;
    for (;;) {
      const std::uint64_t pub = h->published.load(std::memory_order_acquire);
      if (pub <= next_) {
        const msg::MonoNs now = msg::mono_now_ns();
        if (now - last_check_ns_ > 100'000'000) {  // quiet writer: was it restarted?
          last_check_ns_ = now;
          const int r = check_replaced();
          if (r < 0) {
            pool_->abandon(*slot);
            return ReadStatus::error;
          }
          if (r > 0) {
            h = header();
            continue;
          }
        }
        if (now >= deadline) {
          pool_->abandon(*slot);
          return ReadStatus::timeout;
        }
        std::this_thread::sleep_for(std::chrono::microseconds(200));
        continue;
      }
      if (pub - next_ > h->slot_count - 1) {  // lapped: the oldest frames are gone
        dropped_ += pub - 1 - next_;
        next_ = pub - 1;
      }
      const auto* s = reinterpret_cast<const RingSlotHeader*>(
          static_cast<const std::uint8_t*>(base_) + sizeof(RingHeader) +
          (next_ % h->slot_count) * h->slot_stride);
      const std::uint64_t s1 = s->seq.load(std::memory_order_acquire);
      if (s1 != 2 * next_ + 2) {  // overwritten since `published` was read: skip ahead
        ++dropped_;
        ++next_;
        continue;
      }
      const msg::MonoNs t_mono = s->t_mono_ns;
      const double t_sensor = s->t_sensor_s;
      const std::uint32_t seq = s->sequence;
      const auto* px = reinterpret_cast<const std::uint8_t*>(s) + kSlotPixelsOffset;
      const std::size_t n = std::size_t{h->width} * h->height;
      std::memcpy(pool_->left_for_write(*slot).data, px, n);
      std::memcpy(pool_->right_for_write(*slot).data, px + n, n);
      std::atomic_thread_fence(std::memory_order_acquire);
      if (s->seq.load(std::memory_order_relaxed) != s1) {  // torn: the writer lapped the copy
        ++dropped_;
        ++next_;
        continue;
      }
      frame.t_mono = t_mono;
      frame.t_sensor_s = t_sensor;
      frame.sequence = seq;
      frame.pool_slot = *slot;
      frame.width = static_cast<std::uint16_t>(h->width);
      frame.height = static_cast<std::uint16_t>(h->height);
      pool_->publish(*slot);
      ++next_;
      return ReadStatus::ok;
    }
  }

 private:
  const RingHeader* header() const { return static_cast<const RingHeader*>(base_); }

  void start_at_newest() {
    const std::uint64_t pub = header()->published.load(std::memory_order_acquire);
    next_ = pub > 0 ? pub - 1 : 0;
  }

  // A restarted writer unlinks the old object and creates a new one under the same name. Returns
  // 1 when we switched to the new ring, 0 when nothing changed (or the new one is not ready yet),
  // -1 when the new ring has a different calibration (error_ says so).
  int check_replaced() {
    int fd = ::shm_open(name_.c_str(), O_RDONLY | O_CLOEXEC, 0);
    if (fd < 0) return 0;  // the writer is between unlink and create
    struct stat st {};
    const bool same = ::fstat(fd, &st) == 0 && st.st_ino == ring_.inode;
    ::close(fd);
    if (same) return 0;
    RingMapping fresh;
    if (!map_ring(name_, fresh).empty()) return 0;  // still starting: try again later
    if (!same_calibration(fresh.calib, calib_)) {
      ::munmap(fresh.base, fresh.bytes);
      std::snprintf(error_, sizeof error_,
                    "%s: the writer restarted with a different calibration or image size",
                    uri_.c_str());
      return -1;
    }
    ::munmap(base_, bytes_);
    ring_ = fresh;
    base_ = ring_.base;
    bytes_ = ring_.bytes;
    start_at_newest();
    ++reconnects_;
    return 1;
  }

  std::string uri_, name_;
  SourceOptions options_;
  void* base_ = nullptr;
  std::size_t bytes_ = 0;
  StereoCalibration calib_;
  std::unique_ptr<FramePool> pool_;
  RingMapping ring_;
  std::uint64_t next_ = 0, dropped_ = 0, reconnects_ = 0;
  msg::MonoNs last_check_ns_ = 0;
  char error_[256] = {};
};

}  // namespace

std::unique_ptr<StereoSource> open_shm_source(const std::string& uri, const std::string& name,
                                              const SourceOptions& options) {
  if (name.empty() || name.find('/', 1) != std::string::npos)
    throw CameraError(uri + ": shm:NAME needs a name without '/'");
  return std::make_unique<ShmStereoSource>(uri, name, options);
}

}  // namespace relazy::hal::camera
