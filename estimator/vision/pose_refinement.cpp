#include "estimator/vision/pose_refinement.hpp"

#include <Eigen/Cholesky>
#include <cmath>

namespace relazy::vision {
namespace {

double dcs_weight(double u2, double k) {
  const double k2 = k * k;
  if (u2 <= k2) return 1.0;
  const double d = k2 + u2;
  return 4.0 * k2 * k2 / (d * d);
}

double dcs_cost(double u2, double k) {
  const double k2 = k * k;
  if (u2 <= k2) return 0.5 * u2;
  return 2.0 * k2 * u2 / (k2 + u2) - 0.5 * k2;
}

// Whitened residual and its Jacobian w.r.t. a left perturbation of T.
bool whitened_term(const StereoCamera& cam, const lie::Mat4& T, const Vec3& p_k, const Mat3& cov_k,
                   const Vec3& m, double sigma2, Vec3* e, Eigen::Matrix<double, 3, 6>* J) {
  const Mat3 C = T.topLeftCorner<3, 3>();
  const Vec3 p = C * p_k + T.topRightCorner<3, 1>();
  if (p.z() < 0.05) return false;
  const Mat3 S = stereo_project_jacobian(cam, p);
  const Mat3 Sigma = sigma2 * Mat3::Identity() + S * C * cov_k * C.transpose() * S.transpose();
  const Eigen::LLT<Mat3> llt(Sigma);
  if (llt.info() != Eigen::Success) return false;
  // L = chol(Sigma)^-1: whitened r = L^-1 r, solved as triangular systems.
  const Vec3 r = m - stereo_project(cam, p);
  *e = llt.matrixL().solve(r);
  Eigen::Matrix<double, 3, 6> dp;  // d(T p)/d xi = [I, -(T p)^]
  dp.leftCols<3>().setIdentity();
  dp.rightCols<3>() << 0.0, p.z(), -p.y(), -p.z(), 0.0, p.x(), p.y(), -p.x(), 0.0;
  *J = llt.matrixL().solve(Eigen::Matrix<double, 3, 6>(-S * dp));
  return true;
}

}  // namespace

// Iteratively reweighted Gauss-Newton with DCS weights (temporary until estimator/solver lands;
// the cost and its whitening are the same as the solver's stereo reprojection term).
PoseRefinementResult refine_pose_stereo(const StereoCamera& cam, const lie::Mat4& T_init,
                                        const Vec3* p_k, const Mat3* cov_k, const Vec3* m_c,
                                        const std::uint8_t* use, int n, double pixel_sigma,
                                        double dcs_k, int max_iterations, double* chi2_out) {
  PoseRefinementResult res;
  res.T = T_init;
  const double sigma2 = pixel_sigma * pixel_sigma;
  lie::Mat6 H = lie::Mat6::Zero();
  double prev_cost = INFINITY;
  for (int it = 0; it < max_iterations; ++it) {
    H.setZero();
    lie::Vec6 g = lie::Vec6::Zero();
    double cost = 0.0;
    int used = 0;
    for (int i = 0; i < n; ++i) {
      if (use && !use[i]) continue;
      Vec3 e;
      Eigen::Matrix<double, 3, 6> J;
      if (!whitened_term(cam, res.T, p_k[i], cov_k[i], m_c[i], sigma2, &e, &J)) continue;
      const double u2 = e.squaredNorm();
      const double w = dcs_weight(u2, dcs_k);
      cost += dcs_cost(u2, dcs_k);
      H.noalias() += w * J.transpose() * J;
      g.noalias() += w * J.transpose() * e;
      ++used;
    }
    if (used < 3) return res;
    const Eigen::LDLT<lie::Mat6> ldlt(H);
    if (ldlt.info() != Eigen::Success) return res;
    const lie::Vec6 dx = -ldlt.solve(g);
    res.T = lie::se3_exp(dx) * res.T;
    res.iterations = it + 1;
    if (dx.norm() < 1e-10 || std::abs(prev_cost - cost) <= 1e-6 * cost) break;
    prev_cost = cost;
  }
  res.T = lie::se3_reorthonormalize(res.T);
  // Covariance and per-term residuals at the solution.
  H.setZero();
  for (int i = 0; i < n; ++i) {
    Vec3 e;
    Eigen::Matrix<double, 3, 6> J;
    const bool ok = whitened_term(cam, res.T, p_k[i], cov_k[i], m_c[i], sigma2, &e, &J);
    if (chi2_out) chi2_out[i] = ok ? e.squaredNorm() : INFINITY;
    if (!ok || (use && !use[i])) continue;
    H.noalias() += dcs_weight(e.squaredNorm(), dcs_k) * J.transpose() * J;
  }
  const Eigen::LDLT<lie::Mat6> ldlt(H);
  if (ldlt.info() != Eigen::Success) return res;
  res.cov = ldlt.solve(lie::Mat6::Identity());
  res.cov = 0.5 * (res.cov + res.cov.transpose()).eval();
  res.ok = res.cov.allFinite();
  return res;
}

}  // namespace relazy::vision
