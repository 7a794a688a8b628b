#include "src/app/input_recorder.hpp"

#include <pthread.h>

#include <chrono>
#include <cstring>
#include <stdexcept>

namespace relazy::app {

void InputRecorder::make_pool(Pool& p, std::uint32_t count, std::uint32_t stride) {
  p.count = count;
  p.stride = stride;
  p.slots = std::make_unique<Slot[]>(count);
  p.busy = std::make_unique<std::atomic<std::uint8_t>[]>(count);
  // Value-initialised: zeroed, so every page is touched now rather than on the first record.
  p.storage = std::make_unique<std::uint8_t[]>(static_cast<std::size_t>(count) * stride);
  for (std::uint32_t i = 0; i < count; ++i) {
    p.slots[i].payload = p.storage.get() + static_cast<std::size_t>(i) * stride;
    p.busy[i].store(0, std::memory_order_relaxed);
  }
}

InputRecorder::InputRecorder(const InputRecorderConfig& config, const LogHeader& header)
    : config_(config), writer_(config.path) {
  if (config.frame_width <= 0 || config.frame_height <= 0 || config.frame_width > 65535 ||
      config.frame_height > 65535)
    throw std::invalid_argument("input recorder: frame size must be 1..65535 pixels");
  if (config.frame_slots <= 0 || config.small_slots <= 0 ||
      static_cast<unsigned>(config.frame_slots + config.small_slots) > kMaxSlots)
    throw std::invalid_argument("input recorder: 1.." + std::to_string(kMaxSlots) +
                                " slots in all");
  const std::size_t frame_bytes =
      kFramePrefixBytes + 2 * static_cast<std::size_t>(config.frame_width) *
                              static_cast<std::size_t>(config.frame_height);
  make_pool(frames_, static_cast<std::uint32_t>(config.frame_slots),
            static_cast<std::uint32_t>(frame_bytes));
  make_pool(small_, static_cast<std::uint32_t>(config.small_slots),
            static_cast<std::uint32_t>(kLargestSmallPayload));
  const std::vector<std::uint8_t> h = encode_header(header);
  if (!writer_.append(RecordType::header, msg::mono_now_ns(), h))
    throw InputLogError(writer_.error());
  stats_.records = 1;
  stats_.bytes = writer_.bytes();
  committed_bytes_ = writer_.bytes();
}

InputRecorder::~InputRecorder() {
  stop();
}

void InputRecorder::start() {
  if (thread_.joinable() || closed_) return;
  last_sync_ = msg::mono_now_ns();
  thread_ = std::thread([this] {
    pthread_setname_np(pthread_self(), "relazy-record");
    writer_loop();
  });
}

void InputRecorder::stop() {
  if (closed_) return;
  stop_.store(true, std::memory_order_relaxed);
  if (thread_.joinable()) thread_.join();
  drain();
  std::uint8_t buf[16];
  if (pending_drops_ > 0) {
    if (writer_.append(RecordType::gap, msg::mono_now_ns(), {buf, encode_gap(pending_drops_, buf)}))
      stats_.records.fetch_add(1, std::memory_order_relaxed);
    pending_drops_ = 0;
  }
  const std::uint64_t written = stats_.records.load() + 1;  // counting the end record itself
  if (!writer_.append(RecordType::end, msg::mono_now_ns(),
                      {buf, encode_end(written, stats_.dropped.load(), buf)}) ||
      !writer_.sync()) {
    stats_.write_errors.fetch_add(1, std::memory_order_relaxed);
    std::fprintf(stderr, "relazy: input log %s\n", writer_.error().c_str());
  } else {
    stats_.records.fetch_add(1, std::memory_order_relaxed);
  }
  stats_.bytes = writer_.bytes();
  closed_ = true;
}

// ---- producer side

namespace {
constexpr std::uint64_t kGapRecordBytes = kRecordOverheadBytes + 8;
constexpr std::uint64_t kEndRecordBytes = kRecordOverheadBytes + 16;
}  // namespace

bool InputRecorder::fits(std::size_t payload) const {
  if (config_.max_bytes == 0) return true;
  const std::uint64_t gap = pending_drops_ > 0 ? kGapRecordBytes : 0;
  return committed_bytes_ + gap + kRecordOverheadBytes + payload + kGapRecordBytes +
             kEndRecordBytes <=
         config_.max_bytes;
}

InputRecorder::Slot* InputRecorder::acquire(Pool& p, std::size_t payload) {
  // Slots are taken round-robin and the writer frees them in queue order, so the slot at the
  // cursor is the oldest one: busy means every slot is.
  if (closed_ || !fits(payload) || p.busy[p.next].load(std::memory_order_acquire) != 0) {
    ++pending_drops_;
    stats_.dropped.fetch_add(1, std::memory_order_relaxed);
    return nullptr;
  }
  return &p.slots[p.next];
}

void InputRecorder::commit(Pool& p, Slot* s, std::uint32_t ref) {
  s->drops_before = pending_drops_;
  committed_bytes_ += (pending_drops_ > 0 ? kGapRecordBytes : 0) + kRecordOverheadBytes + s->size;
  pending_drops_ = 0;
  p.busy[p.next].store(1, std::memory_order_release);
  queue_.push(ref | p.next);  // never full: it holds at most every slot once
  p.next = (p.next + 1) % p.count;
}

template <class Encode>
bool InputRecorder::record_small(RecordType type, msg::MonoNs t_mono, Encode&& encode) {
  Slot* s = acquire(small_, small_.stride);  // its exact size is known once encoded: at most this
  if (!s) return false;
  s->type = type;
  s->t_mono = t_mono;
  s->size = static_cast<std::uint32_t>(encode(std::span<std::uint8_t>(s->payload, small_.stride)));
  commit(small_, s, 0);
  return true;
}

bool InputRecorder::record_frame(const msg::StereoFrame& frame, const cv::Mat& left,
                                 const cv::Mat& right) {
  const int w = left.cols, h = left.rows;
  if (left.type() != CV_8UC1 || right.type() != CV_8UC1 || right.cols != w || right.rows != h ||
      w > config_.frame_width || h > config_.frame_height || w <= 0 || h <= 0) {
    ++pending_drops_;
    stats_.dropped.fetch_add(1, std::memory_order_relaxed);
    return false;
  }
  Slot* s = acquire(frames_, kFramePrefixBytes + 2 * static_cast<std::size_t>(w) * h);
  if (!s) return false;
  s->type = RecordType::frame;
  s->t_mono = frame.t_mono;
  FrameHeader fh;
  fh.sequence = frame.sequence;
  fh.width = static_cast<std::uint16_t>(w);
  fh.height = static_cast<std::uint16_t>(h);
  fh.t_sensor_s = frame.t_sensor_s;
  std::size_t n = encode_frame_prefix(fh, {s->payload, kFramePrefixBytes});
  for (const cv::Mat* img : {&left, &right}) {
    if (img->isContinuous()) {
      std::memcpy(s->payload + n, img->data, static_cast<std::size_t>(w) * h);
      n += static_cast<std::size_t>(w) * h;
    } else {
      for (int r = 0; r < h; ++r, n += static_cast<std::size_t>(w))
        std::memcpy(s->payload + n, img->ptr(r), static_cast<std::size_t>(w));
    }
  }
  s->size = static_cast<std::uint32_t>(n);
  commit(frames_, s, kFrameBit);
  return true;
}

bool InputRecorder::record_gnss(const msg::GnssFix& fix) {
  return record_small(RecordType::gnss, fix.t_mono,
                      [&](std::span<std::uint8_t> out) { return encode_gnss(fix, out); });
}

bool InputRecorder::record_wheel(const msg::WheelOdometry& wheel) {
  return record_small(RecordType::wheel, wheel.t_mono,
                      [&](std::span<std::uint8_t> out) { return encode_wheel(wheel, out); });
}

bool InputRecorder::record_estimate(const msg::LocalizationEstimate& e) {
  return record_small(RecordType::estimate, e.t_mono,
                      [&](std::span<std::uint8_t> out) { return encode_estimate(e, out); });
}

bool InputRecorder::record_vertex(msg::MonoNs t_mono, const VertexRecord& v) {
  return record_small(RecordType::vertex, t_mono,
                      [&](std::span<std::uint8_t> out) { return encode_vertex(v, out); });
}

bool InputRecorder::record_misses(const msg::StereoFrame& frame,
                                  std::span<const map::VertexMiss> misses) {
  return record_small(RecordType::misses, frame.t_mono, [&](std::span<std::uint8_t> out) {
    return encode_misses(frame.sequence, misses, out);
  });
}

bool InputRecorder::record_cuts(const msg::StereoFrame& frame,
                                std::span<const solver::SolveCut> cuts) {
  return record_small(RecordType::cuts, frame.t_mono, [&](std::span<std::uint8_t> out) {
    return encode_cuts(frame.sequence, cuts, out);
  });
}

// ---- writer side

bool InputRecorder::write_slot(const Slot& s) {
  bool ok = true;
  if (s.drops_before > 0) {
    std::uint8_t buf[8];
    ok = writer_.append(RecordType::gap, s.t_mono, {buf, encode_gap(s.drops_before, buf)});
    if (ok) stats_.records.fetch_add(1, std::memory_order_relaxed);
  }
  const msg::MonoNs t0 = msg::mono_now_ns();
  ok = ok && writer_.append(s.type, s.t_mono, {s.payload, s.size});
  if (ok) {
    stats_.records.fetch_add(1, std::memory_order_relaxed);
    if (s.type == RecordType::frame) {
      stats_.frame_write.record_ns(msg::mono_now_ns() - t0);
      stats_.frames.fetch_add(1, std::memory_order_relaxed);
    }
  } else if (stats_.write_errors.fetch_add(1, std::memory_order_relaxed) == 0) {
    std::fprintf(stderr, "relazy: input log %s (further errors only counted)\n",
                 writer_.error().c_str());
  }
  stats_.bytes.store(writer_.bytes(), std::memory_order_relaxed);
  return ok;
}

std::size_t InputRecorder::drain() {
  std::size_t n = 0;
  std::uint32_t ref;
  while (queue_.pop(ref)) {
    Pool& p = (ref & kFrameBit) ? frames_ : small_;
    const std::uint32_t i = ref & ~kFrameBit;
    write_slot(p.slots[i]);
    p.busy[i].store(0, std::memory_order_release);
    ++n;
  }
  return n;
}

void InputRecorder::writer_loop() {
  while (true) {
    const std::size_t n = drain();
    const msg::MonoNs now = msg::mono_now_ns();
    if (now - last_sync_ > 1'000'000'000) {
      if (!writer_.sync()) stats_.write_errors.fetch_add(1, std::memory_order_relaxed);
      last_sync_ = now;
    }
    if (n == 0) {
      if (stop_.load(std::memory_order_relaxed)) return;
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
  }
}

void InputRecorder::print_stats(std::FILE* out) const {
  char lat[160];
  stats_.frame_write.format("frame write", lat, sizeof lat);
  std::fprintf(out,
               "  record %s: %llu records (%llu frames), %.1f MB, %llu dropped (pool full or size "
               "limit), %llu "
               "write errors; %s\n",
               config_.path.c_str(), static_cast<unsigned long long>(stats_.records.load()),
               static_cast<unsigned long long>(stats_.frames.load()),
               static_cast<double>(stats_.bytes.load()) * 1e-6,
               static_cast<unsigned long long>(stats_.dropped.load()),
               static_cast<unsigned long long>(stats_.write_errors.load()), lat);
}

}  // namespace relazy::app
