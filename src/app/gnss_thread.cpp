#include "src/app/gnss_thread.hpp"

#include <pthread.h>

#include <utility>

namespace relazy::app {

GnssThreadConfig gnss_thread_config(const GnssConfig& c) {
  GnssThreadConfig t;
  t.serial.device = c.device;
  t.serial.baud = c.baud;
  return t;
}

GnssThread::GnssThread(GnssThreadConfig config, GnssQueue& out)
    : config_(std::move(config)), out_(out), port_(config_.serial) {}

GnssThread::~GnssThread() {
  stop();
}

void GnssThread::start() {
  if (run_.exchange(true)) return;
  thread_ = std::thread([this] {
    pthread_setname_np(pthread_self(), "relazy-gnss");
    while (run_.load(std::memory_order_relaxed)) poll_once();
  });
}

void GnssThread::stop() {
  run_.store(false);
  if (thread_.joinable()) thread_.join();
}

void GnssThread::push(const msg::GnssFix& received) {
  msg::GnssFix fix = received;
  fix.t_mono = clock_.measurement_time(received);
  if (!out_.push(fix)) stats_.fixes_dropped.fetch_add(1, std::memory_order_relaxed);
  stats_.fixes.fetch_add(1, std::memory_order_relaxed);
  latency_.record_ns(msg::mono_now_ns() - received.t_mono);
}

void GnssThread::poll_once() {
  const hal::ReadResult r = port_.read(buf_, sizeof buf_, config_.read_timeout_ms);
  const msg::MonoNs now = msg::mono_now_ns();
  auto sink = [this](const msg::GnssFix& f) { push(f); };
  switch (r.event) {
    case hal::SerialEvent::opened:
      stats_.opens.fetch_add(1, std::memory_order_relaxed);
      stats_.connected.store(true, std::memory_order_relaxed);
      decoder_.reset_stream();  // bytes from before the unplug do not continue a frame
      break;
    case hal::SerialEvent::disconnected:
      stats_.disconnects.fetch_add(1, std::memory_order_relaxed);
      stats_.connected.store(false, std::memory_order_relaxed);
      stats_.last_error.store(r.error, std::memory_order_relaxed);
      decoder_.flush_epoch(sink);  // what was received of the last epoch is still an epoch
      break;
    case hal::SerialEvent::open_failed:
      stats_.open_failures.fetch_add(1, std::memory_order_relaxed);
      stats_.last_error.store(r.error, std::memory_order_relaxed);
      break;
    case hal::SerialEvent::none:
      break;
  }
  if (r.bytes > 0) {
    stats_.bytes.fetch_add(r.bytes, std::memory_order_relaxed);
    last_bytes_ns_ = now;
    flushed_since_bytes_ = false;
    decoder_.feed(buf_, r.bytes, now, sink);
  } else if (!flushed_since_bytes_ &&
             now - last_bytes_ns_ > static_cast<msg::MonoNs>(config_.quiet_flush_ms) * 1'000'000) {
    flushed_since_bytes_ = true;
    decoder_.flush_epoch(sink);
  }
}

}  // namespace relazy::app
