#pragma once
// The GNSS cost term of the repeat localizer (paper, eq. 10; DESIGN.md section 4, step 5).
//
// In:  T̂_qm from compute_path_error() (path_error.hpp), the state T_qm (the live vehicle frame q
//      relative to the map vertex's vehicle frame m, perturbed on the left: T_qm <- exp(δ^) T_qm).
// Out: e_GNSS = ln(T̂_qm T_qm⁻¹)^∨ (6: [ρ; φ]) and its analytic Jacobian
//      de/dδ = −J(−e)⁻¹ (J the SE(3) left Jacobian): with T_qm⁻¹ <- T_qm⁻¹ exp(−δ^),
//      ln(exp(e^) exp(−δ^)) = e − J_r(e)⁻¹ δ + O(δ²) and J_r(e) = J(−e).
// Σ_GNSS (RepeatLocalizer) = this config's floor + the windows' fit covariances, each divided by
// the share of it that is new to the prior (information_ledger.hpp). The fits' covariance is
// what a W-metre window of n fixes of σ says: σ/√n in position and σ √(12/n) / W in heading per
// window (12 fixes of 1.5 cm over 1 m: 4 mm and 0.9°). The floor is only what no window sees,
// here in relazy-sim's receiver numbers (tools/sim/world/gnss_receiver.hpp; on a robot: teach
// the route twice hours apart and difference the fixes at the same places):
//   x, y   0.033 m: the sky multipath's teach-day vs repeat-day difference, √2 × 0.02 m; the
//          receiver drift's, √2 × 0.01 m; the place multipath's gradient over the half-window
//          the trailing live window sits behind the centred teach one, 0.12 m × (2π/25 m)/√2 ×
//          0.5 m = 0.011 m. The place bias itself cancels (paper, section III-B), and so does a
//          lever-arm error (the same antenna on both days).
//   yaw    0.6°: the sky difference's gradient across the track, √2 × 0.02 m × (2π/12.5 m)/√2.
//   z, roll, pitch  1 m, 10°, 10°: the planar T̂_qm says nothing about them (a weak prior).
//   floor_correlation_m  12 m: how far the floor's error keeps its sign, its parts' lengths
//          weighted by their variance (sky λ/4 = 3 m, drift τ v = 60 s × 0.8 m/s = 48 m,
//          place 6 m).
// The solver applies the DCS loss with k = 2 to the whitened error (solver/loss.hpp), which
// bounds a GNSS error that disagrees with vision or the VO prior.
#include <numbers>

#include "estimator/gnss/path_error.hpp"
#include "estimator/lie/se3.hpp"
#include "estimator/solver/cost_term.hpp"
#include "estimator/solver/variables.hpp"

namespace relazy::gnss {

struct GnssCostConfig {
  // 1-σ of e_GNSS: x, y, z (m), roll, pitch, yaw (rad), in the order of ξ = [ρ; φ].
  lie::Vec6 sigma = (lie::Vec6() << 0.033, 0.033, 1.0, 10.0 * std::numbers::pi / 180.0,
                     10.0 * std::numbers::pi / 180.0, 0.6 * std::numbers::pi / 180.0)
                        .finished();
  double dcs_k = 2.0;
  // Path distance over which the floor's error (teach-day vs repeat-day bias) keeps its sign: a
  // recursive estimate counts the floor's information once per this distance
  // (information_ledger.hpp).
  double floor_correlation_m = 12.0;
};

// L with Lᵀ L = Σ_GNSS⁻¹ = diag(1/σ²).
lie::Mat6 gnss_sqrt_information(const GnssCostConfig& cfg);

// e = ln(T̂_qm T_qm⁻¹)^∨; when J != nullptr also de/dδ for the left perturbation of T_qm.
lie::Vec6 gnss_error(const lie::Mat4& T_qm_hat, const lie::Mat4& T_qm, lie::Mat6* J = nullptr);

// The solver's cost term: residual e_GNSS of one PoseVar T_qm, whitened by gnss_sqrt_information,
// under the DCS loss with cfg.dcs_k. Built once (e.g. in a pool sized at start-up) and re-armed
// per keyframe with set_measurement(); no allocation.
class GnssPathErrorCost final : public solver::SizedCostTerm<6, 6> {
 public:
  GnssPathErrorCost(solver::PoseVar* T_qm, const lie::Mat4& T_qm_hat, const GnssCostConfig& cfg);
  GnssPathErrorCost(solver::PoseVar* T_qm, const GnssCostConfig& cfg)
      : GnssPathErrorCost(T_qm, lie::Mat4::Identity(), cfg) {}

  void set_measurement(const lie::Mat4& T_qm_hat) { T_qm_hat_ = T_qm_hat; }
  // Takes T̂_qm of a valid path error; false (measurement unchanged) when there is no GNSS term.
  bool set_measurement(const PathError& e);
  const lie::Mat4& measurement() const { return T_qm_hat_; }

  bool evaluate(Residual& residual, Jacobians* jacobians) const override;

 private:
  lie::Mat4 T_qm_hat_;
};

}  // namespace relazy::gnss
