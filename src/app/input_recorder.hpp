#pragma once
// InputRecorder: writes the localization thread's inputs to an input log (src/app/input_log.hpp)
// without file I/O, allocation or locks on that thread (DESIGN.md section 3).
//
// Producer (the localization thread): record_*() encodes the message — a frame's two images are
// copied — into a free slot of a fixed pool preallocated at construction, and pushes the slot's
// index through an SpscQueue to the writer thread. When the pool is full (the writer has fallen
// behind the disk) the record is dropped and counted, never waited for; the next record that
// gets through carries the count, and the writer puts a gap record before it, so replay knows
// exactly where inputs are missing.
// Writer (its own thread, start()): pops slots in order, writes each record with one writev,
// frees the slot; fdatasync at most once a second, so a power cut loses about a second.
// stop() (after the producer has stopped) drains the queue, writes the end record and closes.
//
// Two pools, because frames are ~1000x larger than everything else: frame slots (two width x
// height images each) and small slots (GNSS fixes, wheel odometry, estimates, teach vertices).
// The defaults hold 1.6 s of 10 Hz stereo (16 x 2 x 1226 x 370 = 14.5 MB) and ~25 s of the
// small records at their usual rates.
#include <atomic>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <thread>

#include <opencv2/core.hpp>

#include "src/app/input_log.hpp"
#include "src/app/spsc_queue.hpp"
#include "src/msg/latency_histogram.hpp"
#include "src/msg/stereo_frame.hpp"

namespace relazy::app {

struct InputRecorderConfig {
  std::string path;     // the log file to create (never overwritten)
  int frame_width = 0;  // largest frame recorded (the camera's rectified size)
  int frame_height = 0;
  int frame_slots = 16;
  int small_slots = 1024;
  // Size limit of the log (0: none). Once the file has reached it, every further input is
  // dropped and counted like a full pool (one gap record, then the end record): a long run on
  // the robot cannot fill its disk.
  std::uint64_t max_bytes = 0;
};

struct InputRecorderStats {
  std::atomic<std::uint64_t> records{0};  // written to the file
  std::atomic<std::uint64_t> frames{0};
  std::atomic<std::uint64_t> bytes{0};    // file size
  std::atomic<std::uint64_t> dropped{0};  // pool full, log at max_bytes, or a frame too large
  std::atomic<std::uint64_t> write_errors{0};
  msg::LatencyHistogram frame_write;  // one frame record's writev
};

class InputRecorder {
 public:
  static constexpr unsigned kMaxSlots = 4096;  // frame_slots + small_slots

  // Creates the log and writes the header record. Throws InputLogError (file exists, cannot be
  // written) or std::invalid_argument (sizes).
  InputRecorder(const InputRecorderConfig& config, const LogHeader& header);
  ~InputRecorder();  // stop()
  InputRecorder(const InputRecorder&) = delete;
  InputRecorder& operator=(const InputRecorder&) = delete;

  void start();  // the writer thread
  // Drains what is queued, writes the end record, closes the file, joins the writer. Call it
  // after the producer has made its last record_*() call. Idempotent.
  void stop();
  // The writer's work without a thread: writes everything queued now; returns records written.
  // (Tests use it to stall and resume the writer; not to be mixed with start().)
  std::size_t drain();

  // ---- producer side (one thread). False: dropped and counted.
  bool record_frame(const msg::StereoFrame& frame, const cv::Mat& left, const cv::Mat& right);
  bool record_gnss(const msg::GnssFix& fix);
  bool record_wheel(const msg::WheelOdometry& wheel);
  bool record_estimate(const msg::LocalizationEstimate& estimate);
  bool record_vertex(msg::MonoNs t_mono, const VertexRecord& vertex);
  // The solves the frame's deadline stopped (before that frame's record_frame).
  bool record_cuts(const msg::StereoFrame& frame, std::span<const solver::SolveCut> cuts);
  // The map reads of the frame that missed their read deadline (before that frame's
  // record_frame).
  bool record_misses(const msg::StereoFrame& frame, std::span<const map::VertexMiss> misses);

  const InputRecorderStats& stats() const { return stats_; }
  const std::string& path() const { return config_.path; }
  // "  record LOG: 51 records, 46.3 MB, 0 dropped, 0 write errors; frame write p50=..."
  void print_stats(std::FILE* out) const;

 private:
  struct Slot {
    RecordType type = RecordType::gap;
    msg::MonoNs t_mono = 0;
    std::uint32_t size = 0;           // payload bytes used
    std::uint64_t drops_before = 0;   // records dropped just before this one
    std::uint8_t* payload = nullptr;  // into the pool's storage
  };
  struct Pool {
    std::unique_ptr<Slot[]> slots;
    std::unique_ptr<std::atomic<std::uint8_t>[]> busy;  // 1 from filled until written
    std::unique_ptr<std::uint8_t[]> storage;
    std::uint32_t count = 0, stride = 0, next = 0;  // next: producer's round-robin cursor
  };
  static constexpr std::uint32_t kFrameBit = 0x8000'0000u;

  static void make_pool(Pool& p, std::uint32_t count, std::uint32_t stride);
  // A free slot for a record of at most `payload` bytes, or nullptr (counted as a drop) when the
  // pool is busy or the record would take the log past max_bytes.
  Slot* acquire(Pool& p, std::size_t payload);
  // Whether a record of `payload` bytes still fits under max_bytes, with the gap record it may
  // carry and room left for the closing gap and end records (stop()).
  bool fits(std::size_t payload) const;
  void commit(Pool& p, Slot* s, std::uint32_t ref);
  template <class Encode>
  bool record_small(RecordType type, msg::MonoNs t_mono, Encode&& encode);
  bool write_slot(const Slot& s);
  void writer_loop();

  InputRecorderConfig config_;
  InputLogWriter writer_;
  Pool frames_, small_;
  SpscQueue<std::uint32_t, kMaxSlots> queue_;  // slot refs in record order
  std::uint64_t pending_drops_ = 0;            // producer-only
  // Producer-only: the file's size once every committed record is written. The limit is checked
  // against it, not against what the writer has written so far: that lags by up to the whole
  // pool, and the log overshot max_bytes by the records queued when it was reached.
  std::uint64_t committed_bytes_ = 0;
  std::atomic<bool> stop_{false};
  std::thread thread_;
  bool closed_ = false;
  msg::MonoNs last_sync_ = 0;
  InputRecorderStats stats_;
};

}  // namespace relazy::app
