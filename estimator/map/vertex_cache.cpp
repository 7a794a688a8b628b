#include "estimator/map/vertex_cache.hpp"

#include <algorithm>

namespace relazy::map {

LoadStatus StoreVertexLoader::load(VertexId id, CachedVertex& out, std::size_t max_landmarks,
                                   std::size_t max_gnss) {
  if (!store_.load_vertex(id, out.vertex, max_landmarks, max_gnss)) return LoadStatus::failed;
  out.T_k_km1 = id.index > 0 ? store_.temporal_edge(id) : std::nullopt;
  return LoadStatus::ok;
}

VertexCache::VertexCache(MapStore& store, std::size_t slots, std::size_t max_landmarks,
                         std::size_t max_gnss)
    : own_loader_(std::in_place, store),
      loader_(&*own_loader_),
      slots_(slots),
      max_landmarks_(max_landmarks),
      max_gnss_(max_gnss) {
  reserve_slots();
}

VertexCache::VertexCache(VertexLoader& loader, std::size_t slots, std::size_t max_landmarks,
                         std::size_t max_gnss, std::uint32_t lookahead)
    : loader_(&loader),
      lookahead_(lookahead),
      slots_(slots),
      max_landmarks_(max_landmarks),
      max_gnss_(max_gnss) {
  reserve_slots();
}

void VertexCache::reserve_slots() {
  for (Slot& s : slots_) {
    s.v.vertex.landmarks.reserve(max_landmarks_);
    s.v.vertex.gnss.reserve(max_gnss_);
  }
}

void VertexCache::begin_frame() {
  frame_loads_ = 0;
  n_misses_ = 0;
  replaying_ = armed_;
  armed_ = false;
  next_replay_ = 0;
  loader_->begin_frame();
}

void VertexCache::arm_replay(std::span<const VertexMiss> misses) {
  n_replay_ = std::min(misses.size(), replay_.size());
  std::copy_n(misses.begin(), n_replay_, replay_.begin());
  armed_ = true;
}

LoadStatus VertexCache::load(VertexId id, CachedVertex& out) {
  const std::uint32_t ordinal = frame_loads_;
  if (frame_loads_ < UINT16_MAX) ++frame_loads_;
  // A frame that has had kMaxMissesPerFrame misses misses the rest of its loads (see the header).
  bool miss = n_misses_ == misses_.size();
  if (!miss && replaying_ && next_replay_ < n_replay_ && replay_[next_replay_].load == ordinal) {
    miss = true;
    ++next_replay_;
  }
  const LoadStatus st = miss ? LoadStatus::late : loader_->load(id, out, max_landmarks_, max_gnss_);
  if (st == LoadStatus::late) {
    ++total_misses_;
    if (n_misses_ < misses_.size())
      misses_[n_misses_++] = VertexMiss{static_cast<std::uint16_t>(ordinal), id.run, id.index};
  }
  return st;
}

std::size_t VertexCache::size() const {
  return static_cast<std::size_t>(
      std::count_if(slots_.begin(), slots_.end(), [](const Slot& s) { return s.used; }));
}

const CachedVertex* VertexCache::find(VertexId id) const {
  for (const Slot& s : slots_)
    if (s.used && s.v.vertex.id == id) return &s.v;
  return nullptr;
}

bool VertexCache::prefetch(std::uint32_t run, std::uint32_t first, std::uint32_t last) {
  const std::uint32_t n = loader_->vertex_count(run);
  if (n == 0 || first >= n) return true;  // nothing of that range exists
  last = std::min(last, n - 1);
  if (last < first) return true;
  if (lookahead_ > 0) loader_->expect(run, first, last, std::min(n - 1, last + lookahead_));
  if (last - first + 1 > slots_.size()) {
    error_ = "prefetch of " + std::to_string(last - first + 1) + " vertices exceeds the cache's " +
             std::to_string(slots_.size()) + " slots";
    return false;
  }
  auto distance = [&](const Slot& s) -> std::uint64_t {
    if (!s.used) return 0;
    const VertexId id = s.v.vertex.id;
    if (id.run != run) return UINT64_MAX;
    if (id.index < first) return first - id.index;
    if (id.index > last) return id.index - last;
    return 0;
  };
  for (std::uint32_t i = first; i <= last; ++i) {
    const VertexId id{run, i};
    if (find(id)) continue;
    // Victim: a free slot, else the slot farthest outside [first, last].
    Slot* victim = nullptr;
    std::uint64_t worst = 0;
    for (Slot& s : slots_) {
      if (!s.used) {
        victim = &s;
        break;
      }
      const std::uint64_t d = distance(s);
      if (d > worst) worst = d, victim = &s;
    }
    if (!victim) {  // cannot happen when the range fits, kept as a guard
      error_ = "no cache slot outside the requested range";
      return false;
    }
    if (victim->used) ++evictions_;
    victim->used = false;
    const LoadStatus st = load(id, victim->v);
    if (st == LoadStatus::late) continue;  // a miss: left out of the window this time
    if (st == LoadStatus::failed) {
      error_ = loader_->error();
      return false;
    }
    victim->used = true;
    ++loads_;
  }
  return true;
}

}  // namespace relazy::map
