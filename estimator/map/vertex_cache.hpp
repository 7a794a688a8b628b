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

class VertexCache {
 public:
  VertexCache(MapStore& store, std::size_t slots, std::size_t max_landmarks, std::size_t max_gnss);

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
  MapStore& store_;
  std::vector<Slot> slots_;
  std::size_t max_landmarks_, max_gnss_;
  std::uint64_t loads_ = 0, evictions_ = 0;
  std::string error_;
};

}  // namespace relazy::map
