#include "src/app/landmark_window.hpp"

#include <algorithm>
#include <cstring>

namespace relazy::app {

LandmarkWindowResult gather_landmark_window(const map::VertexCache& cache, std::uint32_t run,
                                            std::uint32_t run_vertices, std::uint32_t m,
                                            std::uint32_t k, bool q_ahead_of_m,
                                            std::span<lie::Vec3> points,
                                            std::span<vision::Descriptor> desc,
                                            std::span<std::uint8_t> group,
                                            std::span<lie::Mat6> group_cov) {
  LandmarkWindowResult res;
  const std::size_t budget = std::min({points.size(), desc.size(), group.size()});
  std::size_t n = 0;
  // Vertex v's landmarks as p_m = T_mv p_v, until the budget is spent.
  auto append = [&](const map::CachedVertex& v, const lie::TransformWithCovariance& T_mv) {
    if (n >= budget || v.vertex.landmarks.empty() ||
        static_cast<std::size_t>(res.vertices) >= group_cov.size())
      return;
    const lie::Mat3 R = T_mv.T.topLeftCorner<3, 3>();
    const lie::Vec3 t = T_mv.T.topRightCorner<3, 1>();
    const auto g = static_cast<std::uint8_t>(res.vertices);
    group_cov[g] = T_mv.cov;
    for (const map::Landmark& l : v.vertex.landmarks) {
      if (n >= budget) break;
      points[n] = R * l.p_in_vertex + t;
      static_assert(sizeof(vision::Descriptor) == sizeof l.descriptor);
      std::memcpy(desc[n].data(), l.descriptor.data(), sizeof l.descriptor);
      group[n] = g;
      ++n;
    }
    ++res.vertices;
  };
  auto edge_ok = [](const map::CachedVertex* v) {
    return v && v->T_k_km1 && v->T_k_km1->T.allFinite() && v->T_k_km1->cov.allFinite();
  };

  const map::CachedVertex* vm = m < run_vertices ? cache.find({run, m}) : nullptr;
  if (!vm) return res;
  append(*vm, lie::TransformWithCovariance{});
  lie::TransformWithCovariance T_m_fwd, T_m_back;  // T_{m,m+d}, T_{m,m-d}
  bool fwd = true, back = true;
  const map::CachedVertex* back_edge = vm;  // vertex m-d+1, whose edge is T_{m-d+1,m-d}
  for (std::uint32_t d = 1; d <= k && n < budget && (fwd || back); ++d) {
    const map::CachedVertex* vf = nullptr;
    const map::CachedVertex* vb = nullptr;
    if (fwd) {
      vf = m + d < run_vertices ? cache.find({run, m + d}) : nullptr;
      fwd = edge_ok(vf);
      if (fwd) T_m_fwd = lie::compose(T_m_fwd, lie::inverse(*vf->T_k_km1));
    }
    if (back) {
      vb = d <= m ? cache.find({run, m - d}) : nullptr;
      back = vb && edge_ok(back_edge);
      if (back) {
        T_m_back = lie::compose(T_m_back, *back_edge->T_k_km1);
        back_edge = vb;
      }
    }
    if (q_ahead_of_m) {
      if (fwd) append(*vf, T_m_fwd);
      if (back) append(*vb, T_m_back);
    } else {
      if (back) append(*vb, T_m_back);
      if (fwd) append(*vf, T_m_fwd);
    }
  }
  res.landmarks = static_cast<int>(n);
  return res;
}

}  // namespace relazy::app
