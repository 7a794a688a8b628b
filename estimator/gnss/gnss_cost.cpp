#include "estimator/gnss/gnss_cost.hpp"

namespace relazy::gnss {

lie::Mat6 gnss_sqrt_information(const GnssCostConfig& cfg) {
  return cfg.sigma.cwiseInverse().asDiagonal();
}

lie::Vec6 gnss_error(const lie::Mat4& T_qm_hat, const lie::Mat4& T_qm, lie::Mat6* J) {
  // eq. (10)
  const lie::Vec6 e = lie::se3_log(T_qm_hat * lie::se3_inverse(T_qm));
  if (J != nullptr) *J = -lie::se3_left_jacobian_inv(-e);
  return e;
}

GnssPathErrorCost::GnssPathErrorCost(solver::PoseVar* T_qm, const lie::Mat4& T_qm_hat,
                                     const GnssCostConfig& cfg)
    : SizedCostTerm({T_qm}, gnss_sqrt_information(cfg), solver::RobustLoss::dcs(cfg.dcs_k)),
      T_qm_hat_(T_qm_hat) {}

bool GnssPathErrorCost::set_measurement(const PathError& e) {
  if (!e.valid()) return false;
  T_qm_hat_ = e.T_qm;
  return true;
}

bool GnssPathErrorCost::evaluate(Residual& residual, Jacobians* jacobians) const {
  residual = gnss_error(T_qm_hat_, var<solver::PoseVar>(0).value(),
                        jacobians != nullptr ? &std::get<0>(*jacobians) : nullptr);
  return residual.allFinite();
}

}  // namespace relazy::gnss
