#include "hal/camera/shm_ring.hpp"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <mutex>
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
  int fd = ::shm_open(name_.c_str(), O_CREAT | O_EXCL | O_RDWR | O_CLOEXEC, 0640);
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
  // shm_open's mode passes through the umask; the reader refuses a ring writable by group or
  // others, so say exactly what we mean.
  ::fchmod(fd, 0640);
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
  slots_ = h->slot_count;
  width_ = h->width;
  height_ = h->height;
  slot_stride_ = h->slot_stride;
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
  // Geometry from the writer's own copy: another process with write access to the object
  // cannot make this copy run past the mapping.
  auto* h = static_cast<RingHeader*>(base_);
  const std::uint64_t k = next_++;
  auto* s = reinterpret_cast<RingSlotHeader*>(static_cast<std::uint8_t*>(base_) +
                                              sizeof(RingHeader) + (k % slots_) * slot_stride_);
  s->seq.store(2 * k + 1, std::memory_order_relaxed);
  std::atomic_thread_fence(std::memory_order_release);
  s->t_mono_ns = t_mono;
  s->t_sensor_s = t_sensor_s;
  s->sequence = static_cast<std::uint32_t>(k);
  auto* px = reinterpret_cast<std::uint8_t*>(s) + kSlotPixelsOffset;
  const std::size_t w = width_, n = std::size_t{width_} * height_;
  for (std::uint32_t y = 0; y < height_; ++y) {
    std::memcpy(px + y * w, left + y * stride, w);
    std::memcpy(px + n + y * w, right + y * stride, w);
  }
  s->seq.store(2 * k + 2, std::memory_order_release);
  h->published.store(k + 1, std::memory_order_release);
}

// ---------------------------------------------------------------- reader: the shm: source

namespace {

// What the reader trusts of a ring: a copy of its header taken once, at open. Writer memory is
// never read again for geometry, so a writer that rewrites its header cannot steer a copy.
struct RingGeometry {
  std::uint32_t slots = 0, width = 0, height = 0;
  std::size_t slot_stride = 0;
  std::size_t bytes = 0;  // ring_bytes(): every read lies below this offset
};

// One mapping of the ring object.
struct RingMapping {
  void* base = nullptr;
  std::size_t mapped = 0;  // bytes mapped (the object's size at open, >= geometry.bytes)
  int fd = -1;             // kept open: fstat() before each read notices a shrink
  ino_t inode = 0;
  RingGeometry geometry;
  StereoCalibration calib;

  void release() {
    if (base) ::munmap(base, mapped);
    if (fd >= 0) ::close(fd);
    base = nullptr;
    fd = -1;
  }
};

// Bounds of a ring header a reader accepts: frame sizes fit msg::StereoFrame's 16-bit fields and
// every product below fits 64 bits.
constexpr std::uint32_t kMaxRingSlots = 1024;
constexpr std::uint32_t kMaxRingSide = 0xFFFF;

template <class T>
T field(const unsigned char* h, std::size_t at) {
  T v;
  std::memcpy(&v, h + at, sizeof v);
  return v;
}

// Maps "/NAME" read-only and checks its owner, mode and header. Returns an empty string, or what
// is wrong.
std::string map_ring(const std::string& name, uid_t owner, RingMapping& m) {
  m.fd = ::shm_open(name.c_str(), O_RDONLY | O_CLOEXEC | O_NOFOLLOW, 0);
  if (m.fd < 0)
    return "cannot open /dev/shm" + name + " (" + std::strerror(errno) +
           "); is the writer running?";
  auto fail = [&](std::string why) {
    m.release();
    return why;
  };
  struct stat st {};
  if (::fstat(m.fd, &st) != 0) return fail("fstat /dev/shm" + name + ": " + std::strerror(errno));
  // A ring anybody else could write (or that another user made) could feed frames that steer
  // the robot: only the expected writer's, and only if nobody else may write it.
  if (!S_ISREG(st.st_mode))
    return fail("/dev/shm" + name + " is not a regular shared-memory object");
  if (st.st_uid != owner)
    return fail("/dev/shm" + name + " belongs to uid " + std::to_string(st.st_uid) +
                ", not the expected writer uid " + std::to_string(owner) +
                " (shm:NAME?owner=UID names another)");
  if (st.st_mode & (S_IWGRP | S_IWOTH)) {
    char mode[8];
    std::snprintf(mode, sizeof mode, "%04o", static_cast<unsigned>(st.st_mode & 07777));
    return fail("/dev/shm" + name + " has mode " + mode +
                ": writable by group or others, so not trusted");
  }
  m.mapped = static_cast<std::size_t>(st.st_size);
  m.inode = st.st_ino;
  if (m.mapped < sizeof(RingHeader))
    return fail("/dev/shm" + name + " is " + std::to_string(m.mapped) +
                " bytes, too small for a relazy frame ring");
  m.base = ::mmap(nullptr, m.mapped, PROT_READ, MAP_SHARED, m.fd, 0);
  if (m.base == MAP_FAILED) {
    m.base = nullptr;
    return fail(std::string("mmap failed (") + std::strerror(errno) + ")");
  }
  // One snapshot of the header: what is checked below is what is used.
  unsigned char h[sizeof(RingHeader)];
  std::atomic_thread_fence(std::memory_order_acquire);
  std::memcpy(h, m.base, sizeof h);
  if (std::memcmp(h, kRingMagic, sizeof kRingMagic) != 0)
    return fail("/dev/shm" + name +
                " is not a relazy frame ring (bad magic, or the writer is still starting)");
  RingGeometry& g = m.geometry;
  const auto version = field<std::uint32_t>(h, offsetof(RingHeader, version));
  const auto header_bytes = field<std::uint32_t>(h, offsetof(RingHeader, header_bytes));
  g.slots = field<std::uint32_t>(h, offsetof(RingHeader, slot_count));
  g.width = field<std::uint32_t>(h, offsetof(RingHeader, width));
  g.height = field<std::uint32_t>(h, offsetof(RingHeader, height));
  g.slot_stride = field<std::uint32_t>(h, offsetof(RingHeader, slot_stride));
  const std::string where = "/dev/shm" + name + ": ring header inconsistent: ";
  if (version != kRingVersion || header_bytes != sizeof(RingHeader))
    return fail(where + "version " + std::to_string(version) + ", this build reads " +
                std::to_string(kRingVersion));
  if (g.slots < 2 || g.slots > kMaxRingSlots)
    return fail(where + std::to_string(g.slots) + " slots (2.." + std::to_string(kMaxRingSlots) +
                ")");
  if (g.width == 0 || g.height == 0 || g.width > kMaxRingSide || g.height > kMaxRingSide)
    return fail(where + "image " + std::to_string(g.width) + "x" + std::to_string(g.height));
  if (g.slot_stride != ring_slot_stride(g.width, g.height))
    return fail(where + "slot stride " + std::to_string(g.slot_stride) + ", the image needs " +
                std::to_string(ring_slot_stride(g.width, g.height)));
  g.bytes = ring_bytes(g.slots, g.width, g.height);
  if (g.bytes > m.mapped)
    return fail(where + "needs " + std::to_string(g.bytes) + " bytes, the object has " +
                std::to_string(m.mapped));
  StereoCalibration& c = m.calib;
  c.fx = field<double>(h, offsetof(RingHeader, fx));
  c.fy = field<double>(h, offsetof(RingHeader, fy));
  c.cx = field<double>(h, offsetof(RingHeader, cx));
  c.cy = field<double>(h, offsetof(RingHeader, cy));
  c.baseline_m = field<double>(h, offsetof(RingHeader, baseline_m));
  c.width = static_cast<int>(g.width), c.height = static_cast<int>(g.height);
  for (int r = 0; r < 4; ++r)
    for (int col = 0; col < 4; ++col)
      c.T_body_left_rect(r, col) = field<double>(
          h, offsetof(RingHeader, T_body_left_rect) + sizeof(double) * std::size_t(4 * r + col));
  if (std::string v = validate(c); !v.empty())
    return fail("calibration in the ring header invalid: " + v);
  return {};
}

bool same_calibration(const StereoCalibration& a, const StereoCalibration& b) {
  return a.fx == b.fx && a.fy == b.fy && a.cx == b.cx && a.cy == b.cy &&
         a.baseline_m == b.baseline_m && a.width == b.width && a.height == b.height &&
         a.T_body_left_rect == b.T_body_left_rect;
}

// ---- surviving a shrink between the size check and the copy
//
// A read first fstat()s the object; a writer that truncates it after that check would make the
// copy touch pages past the end of the file, and the kernel answers with SIGBUS. While a reader
// thread copies from a ring it registers the mapping here; a SIGBUS inside it replaces the
// mapping by zero pages (mmap MAP_FIXED, as Wayland compositors do for client pools), sets
// `faulted` and returns, so the copy finishes on zeros and the reader discards the frame. A
// SIGBUS anywhere else goes to the handler that was installed before (or the default action).
struct BusGuard {
  std::uintptr_t lo = 0, hi = 0;
  volatile std::sig_atomic_t faulted = 0;
};
constinit thread_local BusGuard t_bus_guard;
struct sigaction g_previous_sigbus {};

void on_sigbus(int sig, siginfo_t* info, void* context) {
  BusGuard& g = t_bus_guard;
  const auto at = reinterpret_cast<std::uintptr_t>(info->si_addr);
  if (g.hi != 0 && at >= g.lo && at < g.hi &&
      ::mmap(reinterpret_cast<void*>(g.lo), g.hi - g.lo, PROT_READ,
             MAP_PRIVATE | MAP_ANONYMOUS | MAP_FIXED, -1, 0) != MAP_FAILED) {
    g.faulted = 1;
    return;
  }
  const struct sigaction& prev = g_previous_sigbus;
  if ((prev.sa_flags & SA_SIGINFO) && prev.sa_sigaction) {
    prev.sa_sigaction(sig, info, context);
  } else if (!(prev.sa_flags & SA_SIGINFO) && prev.sa_handler != SIG_DFL &&
             prev.sa_handler != SIG_IGN) {
    prev.sa_handler(sig);
  } else {
    ::signal(SIGBUS, SIG_DFL);  // delivered again on return (raised, or the access re-faults)
    ::raise(SIGBUS);
  }
}

void install_sigbus_guard() {
  static std::once_flag once;
  std::call_once(once, [] {
    struct sigaction sa {};
    sa.sa_sigaction = on_sigbus;
    sa.sa_flags = SA_SIGINFO | SA_RESTART;
    sigemptyset(&sa.sa_mask);
    ::sigaction(SIGBUS, &sa, &g_previous_sigbus);
  });
}

// Registers [base, base + bytes) for the guard while in scope.
class GuardedRead {
 public:
  GuardedRead(const void* base, std::size_t bytes) {
    t_bus_guard.faulted = 0;
    t_bus_guard.lo = reinterpret_cast<std::uintptr_t>(base);
    std::atomic_signal_fence(std::memory_order_seq_cst);
    t_bus_guard.hi = t_bus_guard.lo + bytes;
    std::atomic_signal_fence(std::memory_order_seq_cst);
  }
  ~GuardedRead() {
    std::atomic_signal_fence(std::memory_order_seq_cst);
    t_bus_guard.hi = 0;
  }
  bool faulted() const {
    std::atomic_signal_fence(std::memory_order_seq_cst);
    return t_bus_guard.faulted != 0;
  }
  GuardedRead(const GuardedRead&) = delete;
  GuardedRead& operator=(const GuardedRead&) = delete;
};

class ShmStereoSource final : public StereoSource {
 public:
  ShmStereoSource(std::string uri, const std::string& name, uid_t owner,
                  const SourceOptions& options)
      : uri_(std::move(uri)), name_(shm_path(name)), owner_(owner), options_(options) {
    install_sigbus_guard();
    if (std::string bad = map_ring(name_, owner_, ring_); !bad.empty())
      throw CameraError(uri_ + ": " + bad);
    calib_ = ring_.calib;
    pool_ = std::make_unique<FramePool>(options_.pool_slots, calib_.width, calib_.height);
    start_at_newest();
  }
  ~ShmStereoSource() override { ring_.release(); }

  const StereoCalibration& calibration() const override { return calib_; }
  FramePool& pool() override { return *pool_; }
  const char* last_error() const override { return error_; }
  std::uint64_t frames_dropped() const override { return dropped_; }
  const std::string& uri() const override { return uri_; }
  std::uint64_t reconnects() const { return reconnects_; }

  ReadStatus read(msg::StereoFrame& frame) override {
    error_[0] = '\0';
    if (broken_ || !large_enough()) {
      // A shrunken ring is never read again; a restarted writer's new ring is taken up.
      broken_ = true;
      if (check_replaced() <= 0) {
        if (error_[0] == '\0')
          std::snprintf(error_, sizeof error_,
                        "%s: the writer shrank the ring below its %zu bytes; waiting for a new one",
                        uri_.c_str(), ring_.geometry.bytes);
        return ReadStatus::error;
      }
    }
    const msg::MonoNs deadline =
        msg::mono_now_ns() + static_cast<msg::MonoNs>(options_.timeout_s * 1e9);
    auto slot = pool_->acquire();
    if (!slot) return ReadStatus::no_free_slot;
    for (;;) {
      const ReadStatus st = try_copy(*slot, frame);
      if (st == ReadStatus::ok) return st;
      if (st == ReadStatus::error) {
        pool_->abandon(*slot);
        return st;
      }
      // Nothing new (timeout means "not yet" here).
      const msg::MonoNs now = msg::mono_now_ns();
      if (now - last_check_ns_ > 100'000'000) {  // quiet writer: was it restarted?
        last_check_ns_ = now;
        const int r = check_replaced();
        if (r < 0) {
          pool_->abandon(*slot);
          return ReadStatus::error;
        }
        if (r > 0) continue;
      }
      if (now >= deadline) {
        pool_->abandon(*slot);
        return ReadStatus::timeout;
      }
      std::this_thread::sleep_for(std::chrono::microseconds(200));
    }
  }

 private:
  bool large_enough() const {
    struct stat st {};
    return ::fstat(ring_.fd, &st) == 0 &&
           static_cast<std::size_t>(st.st_size) >= ring_.geometry.bytes;
  }

  const std::atomic<std::uint64_t>& published() const {
    return static_cast<const RingHeader*>(ring_.base)->published;
  }

  // One attempt to take the next frame into `slot`: ok, timeout (none published yet) or error
  // (the ring shrank during the copy). Every offset comes from the geometry copied at open.
  ReadStatus try_copy(std::uint16_t slot, msg::StereoFrame& frame) {
    const RingGeometry& g = ring_.geometry;
    const auto* base = static_cast<const std::uint8_t*>(ring_.base);
    GuardedRead guard(ring_.base, ring_.mapped);
    for (;;) {
      const std::uint64_t pub = published().load(std::memory_order_acquire);
      if (guard.faulted()) return shrank();
      if (pub <= next_) return ReadStatus::timeout;
      if (pub - next_ > g.slots - 1) {  // lapped: the oldest frames are gone
        dropped_ += pub - 1 - next_;
        next_ = pub - 1;
      }
      const auto* s = reinterpret_cast<const RingSlotHeader*>(base + sizeof(RingHeader) +
                                                              (next_ % g.slots) * g.slot_stride);
      const std::uint64_t s1 = s->seq.load(std::memory_order_acquire);
      if (guard.faulted()) return shrank();
      if (s1 != 2 * next_ + 2) {  // overwritten since `published` was read: skip ahead
        ++dropped_;
        ++next_;
        continue;
      }
      const msg::MonoNs t_mono = s->t_mono_ns;
      const double t_sensor = s->t_sensor_s;
      const std::uint32_t seq = s->sequence;
      const auto* px = reinterpret_cast<const std::uint8_t*>(s) + kSlotPixelsOffset;
      const std::size_t n = std::size_t{g.width} * g.height;
      std::memcpy(pool_->left_for_write(slot).data, px, n);
      std::memcpy(pool_->right_for_write(slot).data, px + n, n);
      std::atomic_thread_fence(std::memory_order_acquire);
      const bool torn = s->seq.load(std::memory_order_relaxed) != s1;
      if (guard.faulted()) return shrank();
      if (torn) {  // the writer lapped the copy
        ++dropped_;
        ++next_;
        continue;
      }
      frame.t_mono = t_mono;
      frame.t_sensor_s = t_sensor;
      frame.sequence = seq;
      frame.pool_slot = slot;
      frame.width = static_cast<std::uint16_t>(g.width);
      frame.height = static_cast<std::uint16_t>(g.height);
      pool_->publish(slot);
      ++next_;
      return ReadStatus::ok;
    }
  }

  ReadStatus shrank() {
    broken_ = true;
    ++shrinks_;
    std::snprintf(error_, sizeof error_,
                  "%s: the ring shrank under the reader (truncated by its writer); frame dropped",
                  uri_.c_str());
    return ReadStatus::error;
  }

  void start_at_newest() {
    GuardedRead guard(ring_.base, ring_.mapped);
    const std::uint64_t pub = published().load(std::memory_order_acquire);
    next_ = !guard.faulted() && pub > 0 ? pub - 1 : 0;
  }

  // A restarted writer unlinks the old object and creates a new one under the same name. Returns
  // 1 when we switched to the new ring, 0 when nothing changed (or the new one is not ready yet),
  // -1 when the new ring has a different calibration or is refused (error_ says so).
  int check_replaced() {
    int fd = ::shm_open(name_.c_str(), O_RDONLY | O_CLOEXEC | O_NOFOLLOW, 0);
    if (fd < 0) return 0;  // the writer is between unlink and create
    struct stat st {};
    const bool same = ::fstat(fd, &st) == 0 && st.st_ino == ring_.inode;
    ::close(fd);
    if (same) return 0;
    RingMapping fresh;
    const std::string bad = map_ring(name_, owner_, fresh);
    if (!bad.empty()) {
      if (bad.find("still starting") != std::string::npos || bad.find("cannot open") == 0)
        return 0;  // try again later
      std::snprintf(error_, sizeof error_, "%s: %s", uri_.c_str(), bad.c_str());
      return -1;
    }
    if (!same_calibration(fresh.calib, calib_)) {
      fresh.release();
      std::snprintf(error_, sizeof error_,
                    "%s: the writer restarted with a different calibration or image size",
                    uri_.c_str());
      return -1;
    }
    ring_.release();
    ring_ = fresh;
    broken_ = false;
    start_at_newest();
    ++reconnects_;
    return 1;
  }

  std::string uri_, name_;
  uid_t owner_;
  SourceOptions options_;
  StereoCalibration calib_;
  std::unique_ptr<FramePool> pool_;
  RingMapping ring_;
  bool broken_ = false;
  std::uint64_t next_ = 0, dropped_ = 0, reconnects_ = 0, shrinks_ = 0;
  msg::MonoNs last_check_ns_ = 0;
  char error_[256] = {};
};

}  // namespace

std::unique_ptr<StereoSource> open_shm_source(const std::string& uri, const std::string& spec,
                                              const SourceOptions& options) {
  const ShmSpec s = parse_shm_spec(spec);
  if (!s.error.empty()) throw CameraError(uri + ": " + s.error);
  return std::make_unique<ShmStereoSource>(uri, s.name, s.owner, options);
}

ShmSpec parse_shm_spec(std::string_view spec) {
  ShmSpec s;
  s.owner = ::geteuid();
  std::string_view name = spec;
  if (const auto q = spec.find('?'); q != std::string_view::npos) {
    name = spec.substr(0, q);
    const std::string_view query = spec.substr(q + 1);
    if (!query.starts_with("owner=")) {
      s.error = "unknown parameter '" + std::string(query) + "' (shm:NAME[?owner=UID])";
      return s;
    }
    const std::string_view v = query.substr(6);
    unsigned long long uid = 0;
    const auto r = std::from_chars(v.data(), v.data() + v.size(), uid);
    if (v.empty() || r.ec != std::errc{} || r.ptr != v.data() + v.size() || uid >= 0xFFFFFFFFull) {
      s.error = "owner=" + std::string(v) + ": expected a numeric uid";
      return s;
    }
    s.owner = static_cast<uid_t>(uid);
  }
  if (name.empty() || name.find('/') != std::string_view::npos || name == "." || name == ".." ||
      name.size() > 200) {
    s.error = "shm:NAME needs a name without '/' (at most 200 characters)";
    return s;
  }
  s.name = std::string(name);
  return s;
}

}  // namespace relazy::hal::camera
