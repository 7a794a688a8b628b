#pragma once
// MapIoThread: the map I/O thread of DESIGN.md section 3. It owns its own read-only connection to
// the map and reads teach vertices from SQLite ahead of the robot, so that the localization
// thread's VertexCache (estimator/map/vertex_cache.hpp) gets them by a copy from memory instead of
// a disk read inside the per-frame loop.
//
// Consumes (from the one consumer thread, through the map::VertexLoader interface):
//   expect(run, first, held_last, last): the cache holds [first, held_last] and will want up to
//     `last`; vertices (held_last, last] not yet read or in flight are requested, and read ones
//     outside [first, last] are given back to the pool;
//   begin_frame(): a new frame of the localization loop; its read deadline starts again;
//   load(id): the vertex, copied out of the pool slot it was read into. When it has not arrived
//     yet it is requested (if it was not) and load() polls for it, but never longer than what is
//     left of the frame's read deadline (read_deadline_ms, shared by the frame's loads): then it
//     returns LoadStatus::late — a miss, counted — and the read goes on, so a later frame finds
//     the vertex. Before the first begin_frame() (the session's start-up window, before the
//     robot moves) a load waits up to wait_timeout_s, and not arriving then is an error.
// Produces: the same CachedVertex a synchronous StoreVertexLoader would (the same rows of the
//   same file), so the estimates do not depend on the thread's timing — except through misses,
//   which the consumer records (VertexCache::frame_misses) so that a replay repeats them.
//
// Threads: one consumer (localization) and the I/O thread, joined only by three fixed SPSC
// queues (requests, read slots, free slots) of at most `slots` entries each, so none is ever
// full. Memory: `slots` vertices of max_landmarks / max_gnss, reserved at construction; nothing
// allocates afterwards on either side (SQLite's page cache aside, on the I/O thread).
// A vertex that cannot be read is reported by load() (failed) with the store's reason.
#include <array>
#include <atomic>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "estimator/map/map_store.hpp"
#include "estimator/map/vertex_cache.hpp"
#include "src/app/spsc_queue.hpp"

namespace relazy::app {

struct MapIoConfig {
  std::string path;          // the map file, opened read-only (fully verified) here
  std::uint32_t slots = 24;  // vertices read ahead and not yet taken (<= kMaxSlots)
  std::size_t max_landmarks = 2000;
  std::size_t max_gnss = 64;
  double wait_timeout_s = 2.0;  // start-up (before the first frame): load() gives up after this
  // Per frame (after begin_frame()): the longest the frame's loads together wait for reads that
  // have not arrived; 0: never wait. Config map.read_deadline_ms.
  double read_deadline_ms = 5.0;
};

struct MapIoStats {
  std::atomic<std::uint64_t> reads{0};       // vertices read by the I/O thread
  std::atomic<std::uint64_t> taken{0};       // copied into the consumer's cache
  std::atomic<std::uint64_t> discarded{0};   // read ahead but not wanted after all
  std::atomic<std::uint64_t> waits{0};       // load() calls that found the vertex not yet read
  std::atomic<std::uint64_t> misses{0};      // of those, given up at the frame's read deadline
  std::atomic<std::int64_t> max_wait_ns{0};  // longest such wait
};

class MapIoThread final : public map::VertexLoader {
 public:
  static constexpr std::uint32_t kMaxSlots = 60;

  // Opens the map (throws map::MapError). The thread starts with start().
  explicit MapIoThread(const MapIoConfig& config);
  // Reads through `source` on the I/O thread instead of its own connection to config.path
  // (tests: a source whose reads are slow); `source` outlives this, and its vertex_count() is
  // called from the consumer thread.
  MapIoThread(const MapIoConfig& config, map::VertexLoader& source);
  ~MapIoThread() override;
  MapIoThread(const MapIoThread&) = delete;
  MapIoThread& operator=(const MapIoThread&) = delete;

  void start();
  void stop();

  // map::VertexLoader, for the consumer thread.
  std::uint32_t vertex_count(std::uint32_t run) const override;
  map::LoadStatus load(map::VertexId id, map::CachedVertex& out, std::size_t max_landmarks,
                       std::size_t max_gnss) override;
  void begin_frame() override;
  void expect(std::uint32_t run, std::uint32_t first, std::uint32_t held_last,
              std::uint32_t last) override;
  const std::string& error() const override { return error_; }

  const MapIoStats& stats() const { return stats_; }

 private:
  struct Request {
    std::uint32_t run = 0, index = 0;
  };
  struct Done {
    int slot = -1;
    std::uint32_t run = 0, index = 0;
    bool ok = false;
  };
  struct Slot {
    map::CachedVertex v;
    std::array<char, 256> error{};  // the store's reason when the read failed
  };
  // Consumer-side bookkeeping of one vertex requested or read and not yet taken.
  struct Entry {
    map::VertexId id;
    int slot = -1;  // -1: requested, not yet read
    bool ok = false;
  };

  void init();
  void run_io();
  // Consumer side: collect() takes the finished reads, drain() also drops unwanted ones.
  void collect();
  void drain();
  int find_entry(map::VertexId id) const;
  bool request(map::VertexId id);
  void give_back(int entry);
  bool wanted(map::VertexId id) const;

  MapIoConfig config_;
  std::unique_ptr<map::MapStore> store_;  // used by the I/O thread only (after construction)
  std::optional<map::StoreVertexLoader> store_loader_;
  map::VertexLoader* source_ = nullptr;  // store_loader_ or the caller's
  std::vector<Slot> pool_;
  SpscQueue<Request, 64> requests_;  // consumer -> I/O
  SpscQueue<Done, 64> done_;         // I/O -> consumer
  SpscQueue<int, 64> free_;          // consumer -> I/O: slots given back
  std::vector<Entry> entries_;       // consumer side, at most `slots`
  int n_entries_ = 0;
  std::uint32_t range_run_ = 0, range_first_ = 0, range_last_ = 0;  // the last expect()
  bool have_range_ = false;
  bool in_frame_ = false;          // begin_frame() was called: loads have a deadline
  std::int64_t wait_left_ns_ = 0;  // of this frame's read deadline
  std::string error_;
  MapIoStats stats_;
  std::atomic<bool> running_{false};
  std::thread thread_;
};

}  // namespace relazy::app
