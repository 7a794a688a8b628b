#include "src/app/joystick_thread.hpp"

#include <pthread.h>

#include <algorithm>
#include <chrono>
#include <cstdio>

#include "src/msg/time.hpp"

namespace relazy::app {

JoystickThread::JoystickThread(JoystickThreadConfig config, JoystickMailbox& out)
    : cfg_(std::move(config)), out_(out) {}

JoystickThread::~JoystickThread() {
  stop();
}

void JoystickThread::start() {
  if (thread_.joinable()) return;
  running_.store(true, std::memory_order_release);
  thread_ = std::thread([this] {
    pthread_setname_np(pthread_self(), "relazy-joystick");
    run();
  });
}

void JoystickThread::stop() {
  running_.store(false, std::memory_order_release);
  if (thread_.joinable()) thread_.join();
}

void JoystickThread::publish_disconnected() {
  hal::JoystickState s;
  s.t_polled = msg::mono_now_ns();
  out_.write(s);
}

void JoystickThread::sleep_interruptible(std::int64_t ns) {
  const msg::MonoNs until = msg::mono_now_ns() + ns;
  while (running_.load(std::memory_order_acquire) && msg::mono_now_ns() < until)
    std::this_thread::sleep_for(std::chrono::nanoseconds(std::min(ns, cfg_.poll_ns)));
}

void JoystickThread::run() {
  std::int64_t backoff = cfg_.reconnect_min_ns;
  bool reported = false;  // the first failure to open is printed, the retries only counted
  while (running_.load(std::memory_order_acquire)) {
    if (!js_ || !js_->state().connected) {
      std::string err;
      bool ok = false;
      if (js_) {
        ok = js_->reopen(&err);
      } else {
        js_ = hal::Joystick::open(cfg_.device, &err);
        ok = js_ != nullptr;
      }
      if (!ok) {
        stats_.open_failures.fetch_add(1, std::memory_order_relaxed);
        if (!reported) std::fprintf(stderr, "relazy: %s (retrying)\n", err.c_str());
        reported = true;
        publish_disconnected();
        sleep_interruptible(backoff);
        backoff = std::min(2 * backoff, cfg_.reconnect_max_ns);
        continue;
      }
      stats_.opens.fetch_add(1, std::memory_order_relaxed);
    }
    const int n = js_->poll(cfg_.poll_ns);
    stats_.events.fetch_add(static_cast<std::uint64_t>(std::max(n, 0)), std::memory_order_relaxed);
    js_->mark_polled(msg::mono_now_ns());
    out_.write(js_->state());
    const bool connected = js_->state().connected;
    if (!connected && stats_.connected.load(std::memory_order_relaxed)) {
      stats_.disconnects.fetch_add(1, std::memory_order_relaxed);
    }
    if (connected && n > 0) {
      backoff = cfg_.reconnect_min_ns;  // a device that delivers data has reconnected for real
      reported = false;
    }
    stats_.connected.store(connected, std::memory_order_relaxed);
    if (!connected) {
      sleep_interruptible(backoff);
      backoff = std::min(2 * backoff, cfg_.reconnect_max_ns);
    }
  }
  publish_disconnected();
}

}  // namespace relazy::app
