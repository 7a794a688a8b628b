#include "estimator/solver/pose_costs.hpp"

namespace relazy::solver {

PosePriorCost::PosePriorCost(PoseVar* T, const lie::Mat4& T_meas, const lie::Mat6& sqrt_info,
                             const RobustLoss& loss)
    : SizedCostTerm({T}, sqrt_info, loss), T_meas_(T_meas) {}

bool PosePriorCost::evaluate(Residual& residual, Jacobians* jacobians) const {
  const lie::Mat4& T = var<PoseVar>(0).value();
  residual = lie::se3_log(T_meas_ * lie::se3_inverse(T));
  // log(exp(e^) exp(-dxi^)) ~= e - J_r(e)^-1 dxi, J_r(e) = J(-e).
  if (jacobians) std::get<0>(*jacobians) = -lie::se3_left_jacobian_inv(-residual);
  return true;
}

RelativePoseCost::RelativePoseCost(PoseVar* T_aw, PoseVar* T_bw, const lie::Mat4& T_ab_meas,
                                   const lie::Mat6& sqrt_info, const RobustLoss& loss)
    : SizedCostTerm({T_aw, T_bw}, sqrt_info, loss), T_ab_meas_(T_ab_meas) {}

bool RelativePoseCost::evaluate(Residual& residual, Jacobians* jacobians) const {
  const lie::Mat4& T_aw = var<PoseVar>(0).value();
  const lie::Mat4& T_bw = var<PoseVar>(1).value();
  residual = lie::se3_log(T_ab_meas_ * T_bw * lie::se3_inverse(T_aw));
  if (jacobians) {
    std::get<0>(*jacobians) = -lie::se3_left_jacobian_inv(-residual);
    // T_meas exp(dxi_b^) T_bw T_aw^-1 = exp((Ad(T_meas) dxi_b)^) exp(e^).
    std::get<1>(*jacobians) = lie::se3_left_jacobian_inv(residual) * lie::se3_adjoint(T_ab_meas_);
  }
  return true;
}

}  // namespace relazy::solver
