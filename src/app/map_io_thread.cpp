#include "src/app/map_io_thread.hpp"

#include <pthread.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <stdexcept>

#include "src/msg/time.hpp"

namespace relazy::app {

MapIoThread::MapIoThread(const MapIoConfig& config) : config_(config) {
  store_ = std::make_unique<map::MapStore>(config_.path, map::MapStore::Mode::read_only);
  store_loader_.emplace(*store_);
  source_ = &*store_loader_;
  init();
}

MapIoThread::MapIoThread(const MapIoConfig& config, map::VertexLoader& source)
    : config_(config), source_(&source) {
  init();
}

void MapIoThread::init() {
  if (config_.slots < 2 || config_.slots > kMaxSlots)
    throw std::invalid_argument("map I/O: slots must be 2.." + std::to_string(kMaxSlots));
  if (!(config_.read_deadline_ms >= 0.0 && config_.read_deadline_ms <= 1000.0))
    throw std::invalid_argument("map I/O: read_deadline_ms must be 0..1000");
  error_.reserve(256);  // the reasons are formatted into it without allocating
  pool_.resize(config_.slots);
  for (Slot& s : pool_) {
    s.v.vertex.landmarks.reserve(config_.max_landmarks);
    s.v.vertex.gnss.reserve(config_.max_gnss);
  }
  entries_.resize(config_.slots);
  for (int i = 0; i < static_cast<int>(config_.slots); ++i) free_.push(i);
}

MapIoThread::~MapIoThread() {
  stop();
}

void MapIoThread::start() {
  if (running_.exchange(true)) return;
  thread_ = std::thread([this] {
    pthread_setname_np(pthread_self(), "relazy-mapio");
    run_io();
  });
}

void MapIoThread::stop() {
  running_ = false;
  if (thread_.joinable()) thread_.join();
}

void MapIoThread::run_io() {
  while (running_.load(std::memory_order_relaxed)) {
    Request r;
    if (!requests_.pop(r)) {
      std::this_thread::sleep_for(std::chrono::microseconds(500));
      continue;
    }
    int slot = -1;
    while (!free_.pop(slot)) {  // the consumer gives slots back as it takes or drops them
      if (!running_.load(std::memory_order_relaxed)) return;
      std::this_thread::sleep_for(std::chrono::microseconds(200));
    }
    Slot& s = pool_[static_cast<std::size_t>(slot)];
    const map::VertexId id{r.run, r.index};
    const bool ok = source_->load(id, s.v, config_.max_landmarks, config_.max_gnss) ==
                    map::LoadStatus::ok;
    if (ok)
      s.error[0] = '\0';
    else
      std::snprintf(s.error.data(), s.error.size(), "%s", source_->error().c_str());
    stats_.reads.fetch_add(1, std::memory_order_relaxed);
    done_.push(Done{slot, r.run, r.index, ok});
  }
}

std::uint32_t MapIoThread::vertex_count(std::uint32_t run) const {
  // The store is read-only: its per-run counts are fixed at open, safe to read from here.
  return source_->vertex_count(run);
}

bool MapIoThread::wanted(map::VertexId id) const {
  return have_range_ && id.run == range_run_ && id.index >= range_first_ && id.index <= range_last_;
}

int MapIoThread::find_entry(map::VertexId id) const {
  for (int i = 0; i < n_entries_; ++i)
    if (entries_[static_cast<std::size_t>(i)].id == id) return i;
  return -1;
}

void MapIoThread::give_back(int e) {
  Entry& en = entries_[static_cast<std::size_t>(e)];
  if (en.slot >= 0) free_.push(en.slot);
  entries_[static_cast<std::size_t>(e)] = entries_[static_cast<std::size_t>(n_entries_ - 1)];
  --n_entries_;
}

void MapIoThread::collect() {
  Done d;
  while (done_.pop(d)) {
    const int e = find_entry({d.run, d.index});
    if (e < 0) {  // cannot happen: requests stay entries until read; kept as a guard
      free_.push(d.slot);
      continue;
    }
    entries_[static_cast<std::size_t>(e)].slot = d.slot;
    entries_[static_cast<std::size_t>(e)].ok = d.ok;
  }
}

void MapIoThread::drain() {
  collect();
  // What was read ahead and is no longer wanted goes back to the pool.
  for (int i = n_entries_ - 1; i >= 0; --i) {
    const Entry& en = entries_[static_cast<std::size_t>(i)];
    if (en.slot >= 0 && !wanted(en.id)) {
      stats_.discarded.fetch_add(1, std::memory_order_relaxed);
      give_back(i);
    }
  }
}

bool MapIoThread::request(map::VertexId id) {
  if (n_entries_ >= static_cast<int>(entries_.size())) return false;
  entries_[static_cast<std::size_t>(n_entries_++)] = Entry{id, -1, false};
  requests_.push(Request{id.run, id.index});  // never full: at most `slots` entries
  return true;
}

void MapIoThread::expect(std::uint32_t run, std::uint32_t first, std::uint32_t held_last,
                         std::uint32_t last) {
  range_run_ = run;
  range_first_ = first;
  range_last_ = last;
  have_range_ = true;
  drain();
  for (std::uint32_t i = held_last + 1; i <= last; ++i) {
    if (find_entry({run, i}) >= 0) continue;
    if (!request({run, i})) break;  // all slots busy: read the rest later
  }
}

void MapIoThread::begin_frame() {
  in_frame_ = true;
  wait_left_ns_ = static_cast<std::int64_t>(config_.read_deadline_ms * 1e6);
}

namespace {
// error_ = the formatted text, within its reserved capacity (no allocation).
template <class... A>
void set_error(std::string& error, const char* fmt, A... a) {
  char buf[256];
  std::snprintf(buf, sizeof buf, fmt, a...);
  error.assign(buf);
}
}  // namespace

map::LoadStatus MapIoThread::load(map::VertexId id, map::CachedVertex& out,
                                  std::size_t max_landmarks, std::size_t max_gnss) {
  if (!running_.load(std::memory_order_relaxed)) {
    error_ = "map I/O thread not running";
    return map::LoadStatus::failed;
  }
  drain();
  int e = find_entry(id);
  if (e < 0) {
    // Make room: drop read-ahead vertices (they are read again if wanted).
    for (int i = n_entries_ - 1; i >= 0 && n_entries_ >= static_cast<int>(entries_.size()); --i)
      if (entries_[static_cast<std::size_t>(i)].slot >= 0) {
        stats_.discarded.fetch_add(1, std::memory_order_relaxed);
        give_back(i);
      }
    if (!request(id)) {
      // Every slot waits for a read: in a frame that is a miss like any other (the reads go on).
      if (in_frame_) {
        stats_.misses.fetch_add(1, std::memory_order_relaxed);
        return map::LoadStatus::late;
      }
      error_ = "map I/O: every slot is waiting for a read";
      return map::LoadStatus::failed;
    }
    e = n_entries_ - 1;
  }
  if (entries_[static_cast<std::size_t>(e)].slot < 0) {
    stats_.waits.fetch_add(1, std::memory_order_relaxed);
    const msg::MonoNs t0 = msg::mono_now_ns();
    // In a frame: what is left of its read deadline; at start-up: wait_timeout_s.
    const std::int64_t limit_ns =
        in_frame_ ? wait_left_ns_ : static_cast<std::int64_t>(config_.wait_timeout_s * 1e9);
    bool arrived = false;
    while (true) {
      collect();  // not drain(): nothing is dropped while we wait
      e = find_entry(id);
      if (entries_[static_cast<std::size_t>(e)].slot >= 0) {
        arrived = true;
        break;
      }
      const std::int64_t waited = msg::mono_now_ns() - t0;
      if (waited >= limit_ns) break;
      // Poll in steps of at most 50 us, never past the limit.
      std::this_thread::sleep_for(
          std::chrono::nanoseconds(std::min<std::int64_t>(50'000, limit_ns - waited)));
    }
    const std::int64_t waited = msg::mono_now_ns() - t0;
    if (in_frame_) wait_left_ns_ = std::max<std::int64_t>(0, wait_left_ns_ - waited);
    std::int64_t prev = stats_.max_wait_ns.load(std::memory_order_relaxed);
    while (waited > prev && !stats_.max_wait_ns.compare_exchange_weak(prev, waited)) {
    }
    if (!arrived) {
      if (in_frame_) {  // a miss: the request stays in flight for a later frame
        stats_.misses.fetch_add(1, std::memory_order_relaxed);
        return map::LoadStatus::late;
      }
      set_error(error_, "map I/O: vertex %u/%u not read within %.3f s", id.run, id.index,
                config_.wait_timeout_s);
      return map::LoadStatus::failed;
    }
  }
  const Entry en = entries_[static_cast<std::size_t>(e)];
  const Slot& s = pool_[static_cast<std::size_t>(en.slot)];
  bool ok = en.ok;
  if (!ok) {
    error_.assign(s.error.data());
  } else if (s.v.vertex.landmarks.size() > max_landmarks || s.v.vertex.gnss.size() > max_gnss) {
    ok = false;
    set_error(error_, "vertex %u has %zu landmarks; the cache slots hold %zu", id.index,
              s.v.vertex.landmarks.size(), max_landmarks);
  } else {
    // Element-wise copies into out's reserved vectors: no allocation.
    out.vertex.id = s.v.vertex.id;
    out.vertex.t_s = s.v.vertex.t_s;
    out.vertex.t_mono = s.v.vertex.t_mono;
    out.vertex.landmarks.assign(s.v.vertex.landmarks.begin(), s.v.vertex.landmarks.end());
    out.vertex.gnss.assign(s.v.vertex.gnss.begin(), s.v.vertex.gnss.end());
    out.T_k_km1 = s.v.T_k_km1;
    stats_.taken.fetch_add(1, std::memory_order_relaxed);
  }
  give_back(e);
  return ok ? map::LoadStatus::ok : map::LoadStatus::failed;
}

}  // namespace relazy::app
