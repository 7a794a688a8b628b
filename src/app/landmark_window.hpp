#pragma once
// The landmark window of repeat localization (src/app/repeat_session.hpp, step 2): the landmarks
// of teach vertices m-k..m+k, brought into vertex m's left camera frame through the teach edges,
// in fixed caller-owned buffers.
//
// In:  the vertex cache (vertices and their privileged edges T_{k,k-1}, left camera frames), the
//      teach run, its vertex count, m, k, and which side of m the live keyframe is on.
// Out: points p_m = T_{m,k} p_k, descriptors and a group per landmark (0 for m, then 1, 2, ... per
//      neighbour in the order taken), per group the covariance of its T_{m,k} (left perturbation
//      in m's frame, first order through the chained edges: lie::compose / lie::inverse; zero
//      for m), and how many of each were written.
// Order and budget: m's own landmarks first, then the neighbours by distance d = 1..k, at equal d
//      the side q is on first (m+d when q is ahead of m), each whole until the buffers are full
//      (the last one taken may be cut). A side ends at the first vertex or edge the cache does
//      not hold: a neighbour not loaded yet is skipped, never waited for.
//      T_{m,m+d} = T_{m,m+d-1} T_{m+d,m+d-1}⁻¹ and T_{m,m-d} = T_{m,m-d+1} T_{m-d+1,m-d}.
// No allocation, no I/O (only VertexCache::find).
#include <cstdint>
#include <span>

#include "estimator/lie/se3.hpp"
#include "estimator/map/vertex_cache.hpp"
#include "estimator/vision/features.hpp"

namespace relazy::app {

struct LandmarkWindowResult {
  int landmarks = 0;  // written to the buffers
  int vertices = 0;   // vertices they came from (m included); 0 when m is not cached
};

// The landmark buffers must be of equal size (the budget); group_cov needs 2k + 1 entries (no
// more groups are taken than it holds).
LandmarkWindowResult gather_landmark_window(const map::VertexCache& cache, std::uint32_t run,
                                            std::uint32_t run_vertices, std::uint32_t m,
                                            std::uint32_t k, bool q_ahead_of_m,
                                            std::span<lie::Vec3> points,
                                            std::span<vision::Descriptor> desc,
                                            std::span<std::uint8_t> group,
                                            std::span<lie::Mat6> group_cov);

}  // namespace relazy::app
