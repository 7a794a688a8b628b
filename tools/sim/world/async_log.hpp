#pragma once
// The simulator's real-time stepping thread emulates hardware (the drives' heartbeat watch, the
// receiver's serial line): it must never wait for anything the machine's load decides. Two things
// made it wait, and a drive then saw relazy's heartbeat arrive late and quick-stopped (EMCY
// 0x8130) although relazy had sent it on time:
//   - file writes. The ground truth at 200 Hz through a 4 KB stdio buffer is a write(2) every
//     ~0.6 s, and while relazy's recorder writes its ~6 MB/s input log (or a build writes objects)
//     the kernel throttles every process that dirties pages (balance_dirty_pages), for tens of
//     milliseconds and more;
//   - a plain mutex shared with the renderer thread, which runs at normal priority: preempted by
//     other work while holding it, it held the SCHED_FIFO stepping thread too (priority
//     inversion).
// AsyncFile takes the bytes into memory and a writer thread of normal priority writes them out;
// PiMutex is a mutex with priority inheritance (PTHREAD_PRIO_INHERIT), so a lower-priority holder
// runs at the waiter's priority until it unlocks.
#include <pthread.h>

#include <condition_variable>
#include <cstdint>
#include <cstdio>
#include <string>
#include <thread>

namespace relazy::sim {

// A std::mutex replacement (BasicLockable) with priority inheritance; use with
// std::condition_variable_any.
class PiMutex {
 public:
  PiMutex();
  ~PiMutex();
  PiMutex(const PiMutex&) = delete;
  PiMutex& operator=(const PiMutex&) = delete;
  void lock();
  void unlock();

 private:
  pthread_mutex_t m_;
};

// An output file written on its own thread. append() copies into memory (the buffer grows when
// the writer falls behind; nothing is dropped) and never touches the file; the writer writes what
// has accumulated every `period_ms`, and flush() waits until everything appended so far is in the
// file (fflush'd). Bytes keep their order. Throws std::runtime_error when the file cannot be
// opened.
class AsyncFile {
 public:
  AsyncFile(const std::string& path, const char* mode, int period_ms = 200);
  ~AsyncFile();  // flushes and closes
  AsyncFile(const AsyncFile&) = delete;
  AsyncFile& operator=(const AsyncFile&) = delete;

  void append(const char* bytes, std::size_t n);
  // printf-style into the buffer (lines of the CSV logs; at most 512 bytes per call).
  void printf(const char* fmt, ...) __attribute__((format(printf, 2, 3)));
  void flush();

 private:
  void writer_loop();

  std::FILE* file_ = nullptr;
  int period_ms_;
  PiMutex mutex_;
  std::condition_variable_any cv_;
  std::string pending_;                       // appended, not yet taken by the writer
  std::uint64_t appended_ = 0, written_ = 0;  // bytes
  bool stop_ = false, flush_wanted_ = false;
  std::thread writer_;
};

}  // namespace relazy::sim
