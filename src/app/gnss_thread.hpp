#pragma once
// GnssThread: the "gnss" thread of DESIGN.md section 3.
//
// In:  the receiver's serial port (hal/serial), bytes as they arrive.
// Out: one msg::GnssFix per receiver epoch, pushed into a fixed-capacity SPSC queue to the
//      localization thread (a full queue refuses the new fix and counts it); counters and a
//      latency histogram (last byte of an epoch received -> fix pushed), readable from any thread.
//      The fix's t_mono is its measurement time: the receiver's epoch time mapped to
//      CLOCK_MONOTONIC by hal::gnss::ReceiverClock (robust offset, tracks drift); the arrival of
//      the epoch's last byte only when the receiver gives no time.
//
// The loop: poll-read the port (timeout read_timeout_ms), feed the bytes with their
// CLOCK_MONOTONIC receive time to hal::gnss::GnssDecoder, push every fix it completes. When the
// receiver has been quiet for quiet_flush_ms the pending epoch is completed (its ender may never
// come). A disconnect (USB receiver unplugged) is counted and the port reopens itself with
// back-off; the half-received frame is discarded. After start-up nothing allocates: the read
// buffer, decoder and queue are members (tests/src/app/gnss_thread_test.cpp counts).
#include <atomic>
#include <cstdint>
#include <thread>

#include "hal/gnss/gnss_decoder.hpp"
#include "hal/gnss/receiver_clock.hpp"
#include "hal/serial/serial_port.hpp"
#include "src/app/config.hpp"
#include "src/app/spsc_queue.hpp"
#include "src/msg/gnss_fix.hpp"
#include "src/msg/latency_histogram.hpp"

namespace relazy::app {

inline constexpr unsigned kGnssQueueCapacity = 64;
using GnssQueue = SpscQueue<msg::GnssFix, kGnssQueueCapacity>;

struct GnssThreadConfig {
  hal::SerialConfig serial;
  int read_timeout_ms = 100;
  int quiet_flush_ms = 300;
};

// The thread's settings from the `gnss:` section of the configuration (device, baud).
GnssThreadConfig gnss_thread_config(const GnssConfig& c);

struct GnssThreadStats {
  std::atomic<std::uint64_t> bytes{0};
  std::atomic<std::uint64_t> fixes{0};
  std::atomic<std::uint64_t> fixes_dropped{0};  // fixes refused by a full queue
  std::atomic<std::uint64_t> disconnects{0};
  std::atomic<std::uint64_t> opens{0};
  std::atomic<std::uint64_t> open_failures{0};
  std::atomic<int> last_error{0};  // errno of the last serial event
  std::atomic<bool> connected{false};
};

class GnssThread {
 public:
  GnssThread(GnssThreadConfig config, GnssQueue& out);
  ~GnssThread();
  GnssThread(const GnssThread&) = delete;
  GnssThread& operator=(const GnssThread&) = delete;

  void start();
  void stop();  // joins

  // One iteration of the loop (what the thread runs); public for deterministic tests.
  void poll_once();

  const GnssThreadStats& stats() const { return stats_; }
  const msg::LatencyHistogram& latency() const { return latency_; }
  // Decoder counters: read them only while the thread is stopped (they are not atomic).
  const hal::gnss::GnssDecoder& decoder() const { return decoder_; }
  // Receiver time mapping: read only while the thread is stopped.
  const hal::gnss::ReceiverClock& receiver_clock() const { return clock_; }

 private:
  void push(const msg::GnssFix& fix);

  GnssThreadConfig config_;
  GnssQueue& out_;
  hal::SerialPort port_;
  hal::gnss::GnssDecoder decoder_;
  hal::gnss::ReceiverClock clock_;
  std::uint8_t buf_[4096];
  msg::MonoNs last_bytes_ns_ = 0;
  bool flushed_since_bytes_ = true;
  GnssThreadStats stats_;
  msg::LatencyHistogram latency_;
  std::atomic<bool> run_{false};
  std::thread thread_;
};

}  // namespace relazy::app
