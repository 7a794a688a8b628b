#pragma once
// GnssInformationLedger: each GNSS fix's information counted once by the recursive repeat
// estimate (issue #10; DESIGN.md section 4, "beyond the paper").
//
// In:  per live keyframe, the path error about to be fused (its windows' inlier flags and the
//      windows themselves), the live odometry distance, and the prior's covariance; after a term
//      was fused, the same with the posterior's covariance (commit).
// Out: GnssTermShare, the share of each error component's information the estimate does not
//      hold yet; RepeatLocalizer fuses the term with
//          R_eff = Σ_floor / g + Σ_teach / f_teach + Σ_live / f_live.
//
// Why. A term's error is e_k = e_teach,k + e_live,k + b_k:
//   e_live   the live window's fix noise through its fit (PathError::cov_live). Consecutive live
//            windows share 1 − Δs/W of their fixes (W the window, Δs the keyframe spacing);
//   e_teach  the same for the teach window around vertex m (cov_teach): identical while m stays,
//            partly shared when m moves on;
//   b_k      what no window sees (the configured floor Σ_floor, gnss_cost.hpp): the teach-day vs
//            repeat-day multipath and receiver drift, of one sign over floor_correlation_m.
// Fusing every term with R_k = Σ_floor + Σ_teach + Σ_live adds R_k⁻¹ per keyframe: a fix that
// sits in n windows (n ≈ W/Δs: 3 at 0.3 m keyframes, 12 when every frame is one) is counted n
// times and the floor once per keyframe, so the estimate becomes far more certain than it is.
//
// The rule. For each window, ν = Σ_new w_i / Σ w_i over its inliers (w_i = 1/σ_i²), a fix being
// new when no fused term held it (live: later than the newest fused live fix; teach: outside the
// time span of the fused teach fixes); for the floor, γ = min(1, Δs/floor_correlation_m) with Δs
// the live distance since the last fused term. The estimate keeps a fraction r of what it was
// told (odometry noise between keyframes makes it forget), so the old part is partly new again:
//     f = ν + (1 − ν)(1 − r),   g = γ + (1 − γ)(1 − r),
//     r = max over directions v of (vᵀ P_prior⁻¹ v) / (vᵀ P_post⁻¹ v)   (x, y, yaw block)
// = the largest generalised eigenvalue of (P_post, P_prior), clamped to [0, 1] (P_post the
// posterior the last fused term left, P_prior the prior now).
// Checks: a static state, windows of N equal fixes, one new fix per keyframe: ν = 1/N, each term
// enters with N·R_live = σ² (one fix), and after K keyframes the information is K/σ², the batch
// value; the estimate, an average of overlapping window means, weighs every interior fix 1/K, so
// its variance is the batch one too. With no memory (r = 0) every term enters whole: the window
// alone, exact. In between it errs towards caution: r is the largest retained fraction over
// directions, and the components' shares enter as a sum of inflated covariances. It is not a
// Schmidt filter: the term-prior correlation is bounded by size, not modelled in full.
// A share below kMinShare is 0: nothing new, no term (e.g. a second keyframe at the same vertex
// while the prior forgot nothing).
// Biased windows (fixes below RTK fixed, PathError::cov_teach_bias / cov_live_bias): their common
// bias is a Gauss-Markov error, correlation ρ = exp(−Δt/τ) between two terms Δt apart in the
// window's time (τ = bias_correlation_s). Over K terms of a static state, each of variance σ_b²,
// that information is (1 + (K − 1)(1 − ρ)/(1 + ρ))/σ_b², so each term after the first adds the
// share h = (1 − ρ)/(1 + ρ) (≈ Δt / 2τ); with the prior's forgetting, h + (1 − h)(1 − r), as
// above. Unlike the other shares it is never rounded to 0 below kMinShare: the bias part enters
// as cov_bias / h, so a small share only makes that part large, which is right whatever its size
// (a window with one float fix among twelve fixed has a tiny cov_bias; one that is all float in a
// 0.1 s keyframe rhythm a large one), and every term that fuses it restarts Δt. A window without
// bias (back to RTK fixed) ends the episode: the next bias is a new one (a receiver re-converging
// draws it afresh).
// Measured: tests/estimator/localization/gnss_information_test.cpp (NEES of x, y, yaw).
//
// Pure bookkeeping: no I/O, no allocation.
#include <Eigen/Core>
#include <limits>

#include "estimator/gnss/gnss_window.hpp"
#include "estimator/gnss/path_error.hpp"

namespace relazy::gnss {

struct GnssTermShare {
  double teach = 1.0, live = 1.0, floor = 1.0;  // in [0, 1]; all 1: the term counted whole
  // The windows' biases (cov_teach_bias, cov_live_bias), in [kMinBiasShare, 1].
  double teach_bias = 1.0, live_bias = 1.0;
  bool any() const { return teach > 0.0 && live > 0.0 && floor > 0.0; }
};

class GnssInformationLedger {
 public:
  static constexpr double kMinShare = 0.01;
  static constexpr double kMinBiasShare = 1e-9;  // only to keep cov_bias / share finite

  // cfg: the σ rules for fixes (default_sigma_m, min_sigma_m), as the window fits use them.
  GnssInformationLedger(const PathErrorConfig& cfg, double floor_correlation_m)
      : cfg_(cfg), floor_correlation_m_(floor_correlation_m) {}

  void reset() { *this = GnssInformationLedger(cfg_, floor_correlation_m_); }

  // The shares of a valid path error `e` fitted from `teach` and `live` (the windows as fitted;
  // e.teach.inlier / e.live.inlier index them), at live odometry distance s_live, against the
  // prior covariance (6x6, left perturbation of T_qm; the (x, y, yaw) block is used).
  GnssTermShare share(const PathError& e, const GnssWindow& teach, const GnssWindow& live,
                      double s_live, const Eigen::Matrix<double, 6, 6>& cov_prior) const;
  // Records that `e` was fused, leaving the posterior covariance cov_post.
  void commit(const PathError& e, const GnssWindow& teach, const GnssWindow& live, double s_live,
              const Eigen::Matrix<double, 6, 6>& cov_post);

 private:
  double new_fraction(const WindowFit& fit, const GnssWindow& w, bool teach) const;
  double retained(const Eigen::Matrix<double, 6, 6>& cov_prior) const;
  double bias_share(const WindowFit& fit, double t_last, double r) const;

  PathErrorConfig cfg_;
  double floor_correlation_m_;
  bool committed_ = false;
  double live_t_hi_ = -std::numeric_limits<double>::infinity();
  double teach_t_lo_ = std::numeric_limits<double>::infinity();
  double teach_t_hi_ = -std::numeric_limits<double>::infinity();
  double s_committed_ = 0.0;
  // Window time of the last fused bias per side; NaN: no bias episode under way.
  double teach_bias_t_ = std::numeric_limits<double>::quiet_NaN();
  double live_bias_t_ = std::numeric_limits<double>::quiet_NaN();
  Eigen::Matrix3d cov_post_ = Eigen::Matrix3d::Zero();
};

}  // namespace relazy::gnss
