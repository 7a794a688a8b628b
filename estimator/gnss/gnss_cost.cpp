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

}  // namespace relazy::gnss
