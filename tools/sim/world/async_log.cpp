#include "tools/sim/world/async_log.hpp"

#include <chrono>
#include <cstdarg>
#include <cstring>
#include <mutex>
#include <stdexcept>

namespace relazy::sim {

PiMutex::PiMutex() {
  pthread_mutexattr_t a;
  pthread_mutexattr_init(&a);
  pthread_mutexattr_setprotocol(&a, PTHREAD_PRIO_INHERIT);
  pthread_mutex_init(&m_, &a);
  pthread_mutexattr_destroy(&a);
}

PiMutex::~PiMutex() {
  pthread_mutex_destroy(&m_);
}

void PiMutex::lock() {
  const int err = pthread_mutex_lock(&m_);
  if (err != 0) throw std::runtime_error(std::string("PiMutex: ") + std::strerror(err));
}

void PiMutex::unlock() {
  pthread_mutex_unlock(&m_);
}

AsyncFile::AsyncFile(const std::string& path, const char* mode, int period_ms)
    : period_ms_(period_ms) {
  file_ = std::fopen(path.c_str(), mode);
  if (!file_) throw std::runtime_error(path + ": cannot open for writing");
  pending_.reserve(1 << 20);
  writer_ = std::thread([this] { writer_loop(); });
}

AsyncFile::~AsyncFile() {
  {
    std::lock_guard<PiMutex> lock(mutex_);
    stop_ = true;
  }
  cv_.notify_all();
  writer_.join();
  std::fclose(file_);
}

void AsyncFile::append(const char* bytes, std::size_t n) {
  std::lock_guard<PiMutex> lock(mutex_);
  pending_.append(bytes, n);
  appended_ += n;
}

void AsyncFile::printf(const char* fmt, ...) {
  char line[512];
  va_list ap;
  va_start(ap, fmt);
  const int n = std::vsnprintf(line, sizeof line, fmt, ap);
  va_end(ap);
  if (n > 0) append(line, std::min(static_cast<std::size_t>(n), sizeof line - 1));
}

void AsyncFile::flush() {
  std::unique_lock<PiMutex> lock(mutex_);
  const std::uint64_t target = appended_;
  flush_wanted_ = true;
  cv_.notify_all();
  cv_.wait(lock, [&] { return written_ >= target; });
}

void AsyncFile::writer_loop() {
  std::string out;
  out.reserve(1 << 20);
  std::unique_lock<PiMutex> lock(mutex_);
  for (;;) {
    cv_.wait_for(lock, std::chrono::milliseconds(period_ms_),
                 [&] { return stop_ || flush_wanted_; });
    const bool stopping = stop_;
    flush_wanted_ = false;
    out.swap(pending_);  // take everything so far; append() goes on into the other buffer
    const std::uint64_t upto = appended_;
    lock.unlock();
    if (!out.empty()) std::fwrite(out.data(), 1, out.size(), file_);
    std::fflush(file_);
    out.clear();
    lock.lock();
    written_ = upto;
    cv_.notify_all();
    if (stopping && written_ >= appended_) return;
  }
}

}  // namespace relazy::sim
