#pragma once
// Cost terms on SE(3) poses (left perturbations, xi = [rho; phi]).
//
// PosePriorCost: a measured pose T_meas of one pose variable T (both T_ab for the same frames),
//   e = log(T_meas T^-1)^v,  de/d(dxi) = -J(-e)^-1  (J the SE(3) left Jacobian).
//   The GNSS path-tracking term of DESIGN.md section 4 (e = ln(T^_qm T_qm^-1)) and any prior
//   carried forward by odometry take this form. sqrt_info: L with L^T L = Sigma_meas^-1.
//
// RelativePoseCost: a measured relative transform T_ab_meas between poses T_a = T_aw and
//   T_b = T_bw (both map world points into their own frame; T_ab = T_aw T_bw^-1):
//   e = log(T_ab_meas T_bw T_aw^-1)^v,
//   de/d(dxi_a) = -J(-e)^-1,  de/d(dxi_b) = J(e)^-1 Ad(T_ab_meas).
//   Pose-graph edges (odometry, loop closures, teach edges) take this form.
#include "estimator/lie/se3.hpp"
#include "estimator/solver/cost_term.hpp"

namespace relazy::solver {

class PosePriorCost final : public SizedCostTerm<6, 6> {
 public:
  PosePriorCost(PoseVar* T, const lie::Mat4& T_meas, const lie::Mat6& sqrt_info,
                const RobustLoss& loss = RobustLoss::l2());
  bool evaluate(Residual& residual, Jacobians* jacobians) const override;

  const lie::Mat4& measurement() const { return T_meas_; }
  void set_measurement(const lie::Mat4& T_meas) { T_meas_ = T_meas; }

 private:
  lie::Mat4 T_meas_;
};

class RelativePoseCost final : public SizedCostTerm<6, 6, 6> {
 public:
  RelativePoseCost(PoseVar* T_aw, PoseVar* T_bw, const lie::Mat4& T_ab_meas,
                   const lie::Mat6& sqrt_info, const RobustLoss& loss = RobustLoss::l2());
  bool evaluate(Residual& residual, Jacobians* jacobians) const override;

  const lie::Mat4& measurement() const { return T_ab_meas_; }
  void set_measurement(const lie::Mat4& T_ab_meas) { T_ab_meas_ = T_ab_meas; }

 private:
  lie::Mat4 T_ab_meas_;
};

}  // namespace relazy::solver
