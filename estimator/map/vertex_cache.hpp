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
#include <cstddef>
#include <cstdint>
#include <optional>
#include <vector>

#include "estimator/map/map_store.hpp"

namespace relazy::map {

struct CachedVertex {
  Vertex vertex;
  std::optional<lie::TransformWithCovariance> T_k_km1;  // privileged edge to the previous vertex
};

// The source of vertices a VertexCache does not hold. Called only from the cache's thread.
class VertexLoader {
 public:
  virtual ~VertexLoader() = default;
  virtual std::uint32_t vertex_count(std::uint32_t run) const = 0;
  // Loads vertex `id` and its privileged edge into `out`, reusing out's vectors (no allocation
  // when their capacity suffices). False when absent, too large for the limits, or on error.
  virtual bool load(VertexId id, CachedVertex& out, std::size_t max_landmarks,
                    std::size_t max_gnss) = 0;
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
  bool load(VertexId id, CachedVertex& out, std::size_t max_landmarks,
            std::size_t max_gnss) override;
  const std::string& error() const override { return store_.last_error(); }

 private:
  MapStore& store_;
};

class VertexCache {
 public:
  // Loads from `store` on the calling thread.
  VertexCache(MapStore& store, std::size_t slots, std::size_t max_landmarks, std::size_t max_gnss);
  // Loads through `loader` (kept by reference), telling it `lookahead` vertices past each
  // prefetched range.
  VertexCache(VertexLoader& loader, std::size_t slots, std::size_t max_landmarks,
              std::size_t max_gnss, std::uint32_t lookahead);
  VertexCache(const VertexCache&) = delete;  // loader_ may point into this object
  VertexCache& operator=(const VertexCache&) = delete;

  // Makes vertices [first, last] of `run` (clamped to the run) present, evicting those farthest
  // from the range first. The range must fit the capacity. False on a load failure (error()).
  bool prefetch(std::uint32_t run, std::uint32_t first, std::uint32_t last);
  // The cached vertex, or nullptr when it is not in the window.
  const CachedVertex* find(VertexId id) const;

  std::size_t size() const;
  std::size_t capacity() const { return slots_.size(); }
  std::uint64_t loads() const { return loads_; }
  std::uint64_t evictions() const { return evictions_; }
  const std::string& error() const { return error_; }

 private:
  struct Slot {
    bool used = false;
    CachedVertex v;
  };
  void reserve_slots();
  std::optional<StoreVertexLoader> own_loader_;  // when constructed from a MapStore
  VertexLoader* loader_;
  std::uint32_t lookahead_ = 0;
  std::vector<Slot> slots_;
  std::size_t max_landmarks_, max_gnss_;
  std::uint64_t loads_ = 0, evictions_ = 0;
  std::string error_;
};

}  // namespace relazy::map
