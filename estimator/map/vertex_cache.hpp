#pragma once
// VertexCache: the fixed-capacity window of map vertices around the robot (DESIGN.md section 3:
// memory does not grow with route length; the map lives on disk).
//
// Consumes: index ranges to hold (prefetch), from the localizer's position along the teach run.
// Produces: const pointers to cached vertices with their privileged edges.
// Capacity (slots, landmarks and GNSS fixes per slot) is fixed at construction; every slot's
// storage is reserved then, so loading a vertex into a slot allocates nothing on our side (SQLite's
// own page cache is separate and bounded by its cache_size). A vertex larger than a slot is an
// error, not a reallocation. Not thread-safe: one thread (map I/O) owns it; hand vertices to other
// threads by copying what they need.
//
// Read deadline (a loader with a thread, src/app/map_io_thread.hpp): a vertex the loader has not
// read in time is a miss (LoadStatus::late), not an error: the prefetch skips it and goes on, so
// find() says it is not in the window and the caller localizes against what is (DESIGN.md §3: the
// localization thread never waits on I/O). Misses depend on timing, so each frame's are kept
// (begin_frame(), frame_misses(): which load of the frame, which vertex) for the input log, and a
// replay hands them back (arm_replay()) to fail the same loads of the same frame, which makes the
// cache's contents, and so the estimates, the recorded ones. At most kMaxMissesPerFrame are kept;
// once a frame has had that many, every later load of that frame misses without asking the
// loader, live and in replay alike, so the rule stays reproducible.
#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <vector>

#include "estimator/map/map_store.hpp"

namespace relazy::map {

struct CachedVertex {
  Vertex vertex;
  std::optional<lie::TransformWithCovariance> T_k_km1;  // privileged edge to the previous vertex
};

// What a load gave: the vertex; not read before the loader's read deadline (try again later);
// absent, too large for the limits, or an error (error()).
enum class LoadStatus : std::uint8_t { ok, late, failed };

// The source of vertices a VertexCache does not hold. Called only from the cache's thread.
class VertexLoader {
 public:
  virtual ~VertexLoader() = default;
  virtual std::uint32_t vertex_count(std::uint32_t run) const = 0;
  // Loads vertex `id` and its privileged edge into `out`, reusing out's vectors (no allocation
  // when their capacity suffices). late only from a loader with a read deadline; out is then
  // untouched.
  virtual LoadStatus load(VertexId id, CachedVertex& out, std::size_t max_landmarks,
                          std::size_t max_gnss) = 0;
  // A new frame of the consumer's loop begins (a loader with a read deadline restarts it).
  virtual void begin_frame() {}
  // The cache now holds [first, held_last] of `run` and will want up to `last` next: a loader
  // with a thread starts reading those, and may drop what it read outside [first, last].
  virtual void expect(std::uint32_t run, std::uint32_t first, std::uint32_t held_last,
                      std::uint32_t last) {
    (void)run, (void)first, (void)held_last, (void)last;
  }
  virtual const std::string& error() const = 0;
};

// Reads the MapStore on the calling thread.
class StoreVertexLoader final : public VertexLoader {
 public:
  explicit StoreVertexLoader(MapStore& store) : store_(store) {}
  std::uint32_t vertex_count(std::uint32_t run) const override { return store_.vertex_count(run); }
  LoadStatus load(VertexId id, CachedVertex& out, std::size_t max_landmarks,
                  std::size_t max_gnss) override;
  const std::string& error() const override { return store_.last_error(); }

 private:
  MapStore& store_;
};

class VertexCache {
 public:
  static constexpr std::size_t kMaxMissesPerFrame = map::kMaxMissesPerFrame;

  // Loads from `store` on the calling thread.
  VertexCache(MapStore& store, std::size_t slots, std::size_t max_landmarks, std::size_t max_gnss);
  // Loads through `loader` (kept by reference), telling it `lookahead` vertices past each
  // prefetched range.
  VertexCache(VertexLoader& loader, std::size_t slots, std::size_t max_landmarks,
              std::size_t max_gnss, std::uint32_t lookahead);
  VertexCache(const VertexCache&) = delete;  // loader_ may point into this object
  VertexCache& operator=(const VertexCache&) = delete;

  // Makes vertices [first, last] of `run` (clamped to the run) present, evicting those farthest
  // from the range first, except those that miss the loader's read deadline (counted, left out).
  // The range must fit the capacity. False on a load failure (error()).
  bool prefetch(std::uint32_t run, std::uint32_t first, std::uint32_t last);
  // A new frame: its loads are counted from 0 and its misses kept from here. When arm_replay()
  // was called since the last begin_frame(), this frame replays those misses: the loads they
  // name miss (the loader is not asked), the others load as usual.
  void begin_frame();
  // The recorded misses of the next frame (at most kMaxMissesPerFrame, in load order; copied).
  void arm_replay(std::span<const VertexMiss> misses);
  void disarm_replay() { armed_ = false; }
  // This frame's misses so far (since begin_frame()).
  std::span<const VertexMiss> frame_misses() const { return {misses_.data(), n_misses_}; }
  // The cached vertex, or nullptr when it is not in the window.
  const CachedVertex* find(VertexId id) const;

  std::size_t size() const;
  std::size_t capacity() const { return slots_.size(); }
  std::uint64_t loads() const { return loads_; }
  std::uint64_t evictions() const { return evictions_; }
  std::uint64_t misses() const { return total_misses_; }  // loads that missed, all frames
  const std::string& error() const { return error_; }

 private:
  struct Slot {
    bool used = false;
    CachedVertex v;
  };
  void reserve_slots();
  LoadStatus load(VertexId id, CachedVertex& out);  // with the frame's miss rules
  std::optional<StoreVertexLoader> own_loader_;  // when constructed from a MapStore
  VertexLoader* loader_;
  std::uint32_t lookahead_ = 0;
  std::vector<Slot> slots_;
  std::size_t max_landmarks_, max_gnss_;
  std::uint64_t loads_ = 0, evictions_ = 0, total_misses_ = 0;
  std::string error_;
  // This frame: loads so far, its misses; replay: the recorded misses to apply.
  std::uint32_t frame_loads_ = 0;
  std::array<VertexMiss, kMaxMissesPerFrame> misses_{}, replay_{};
  std::size_t n_misses_ = 0, n_replay_ = 0, next_replay_ = 0;
  bool armed_ = false, replaying_ = false;
};

}  // namespace relazy::map
