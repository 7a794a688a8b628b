#pragma once
// LocalizationChain: T_qm carried between localizations (DESIGN.md section 1, "a prior: the last
// T_qm carried forward by repeat VO and the teach edges").
//
// In:  repeat VO edges T_{q'q} (new live keyframe q' from the previous one q) with covariance;
//      the teach path's privileged edges T_{k+1,k} with covariance (through an edge lookup);
//      localization results (which replace the carried estimate).
// Out: the current vertex m and T_qm with its covariance, with m kept at the teach vertex nearest
//      to the live vehicle (by the translation of T_qm).
// Covariances compose as Σ = Σ₁ + Ad(T₁) Σ₂ Ad(T₁)ᵀ (estimator/lie). No allocation.
#include <cstdint>

#include "estimator/lie/se3.hpp"

namespace relazy::localization {

class LocalizationChain {
 public:
  void reset(std::uint32_t vertex, const lie::Mat4& T_qm, const lie::Mat6& cov) {
    vertex_ = vertex;
    T_qm_ = {T_qm, cov};
  }

  // A new live keyframe q', T_{q'q} from repeat VO: T_{q'm} = T_{q'q} T_qm.
  // An edge with a NaN or inf (a numerical failure upstream) is not composed: a non-finite chain
  // could never be repaired (the localizer refuses a non-finite prior, so every later result is
  // the same NaN). Instead the pose stays where it was and its covariance grows by
  // kUnknownMotion — the motion since the last keyframe is not known, only bounded — so the
  // estimate is unsafe (σ above any sane safety limit) until vision or GNSS corrects it.
  // Returns false (and counts) for such an edge.
  bool propagate(const lie::TransformWithCovariance& T_qnew_q) {
    if (!T_qnew_q.T.allFinite() || !T_qnew_q.cov.allFinite()) {
      T_qm_.cov += unknown_motion();
      ++refused_;
      return false;
    }
    T_qm_ = lie::compose(T_qnew_q, T_qm_);
    return true;
  }

  // Replaces the carried estimate with a localization at the same vertex; a non-finite one is
  // refused (false, counted) and the carried estimate stands.
  bool correct(const lie::Mat4& T_qm, const lie::Mat6& cov) {
    if (!T_qm.allFinite() || !cov.allFinite()) {
      ++refused_;
      return false;
    }
    T_qm_ = {T_qm, cov};
    return true;
  }

  // The covariance an unknown keyframe-to-keyframe motion adds: 2 m and 0.5 rad (1 σ) per axis,
  // about twice the largest keyframe spacing relazy makes (map.keyframe_max_translation_m 1 m
  // and 10°, both up to a few m and tens of degrees in configurations).
  static lie::Mat6 unknown_motion() {
    lie::Mat6 c = lie::Mat6::Zero();
    c.diagonal() << 4.0, 4.0, 4.0, 0.25, 0.25, 0.25;
    return c;
  }
  std::uint64_t refused() const { return refused_; }  // non-finite edges and corrections

  // Moves m along the teach path to the vertex nearest the live vehicle. `edge(k, out)` fills
  // out = T_{k+1,k} (privileged edge into vertex k+1) and returns false when vertex k+1 does not
  // exist. Returns the number of vertices moved (negative: backwards).
  template <class EdgeLookup>
  int advance_to_nearest(EdgeLookup&& edge, int max_steps = 64) {
    int moved = 0;
    lie::TransformWithCovariance e;
    // Forward: T_{q,m+1} = T_qm T_{m,m+1} = T_qm T_{m+1,m}⁻¹.
    while (moved < max_steps && edge(vertex_, e)) {
      const auto next = lie::compose(T_qm_, lie::inverse(e));
      if (distance(next.T) >= distance(T_qm_.T)) break;
      T_qm_ = next;
      ++vertex_;
      ++moved;
    }
    if (moved > 0) return moved;
    // Backward (the robot reversed or was pushed back): T_{q,m-1} = T_qm T_{m,m-1}.
    while (vertex_ > 0 && -moved < max_steps && edge(vertex_ - 1, e)) {
      const auto prev = lie::compose(T_qm_, e);
      if (distance(prev.T) >= distance(T_qm_.T)) break;
      T_qm_ = prev;
      --vertex_;
      --moved;
    }
    return moved;
  }

  std::uint32_t vertex() const { return vertex_; }
  const lie::Mat4& T_qm() const { return T_qm_.T; }
  const lie::Mat6& cov() const { return T_qm_.cov; }

 private:
  static double distance(const lie::Mat4& T) { return T.topRightCorner<3, 1>().norm(); }

  std::uint32_t vertex_ = 0;
  std::uint64_t refused_ = 0;
  lie::TransformWithCovariance T_qm_{lie::Mat4::Identity(), lie::Mat6::Zero()};
};

}  // namespace relazy::localization
