#include "estimator/vision/pose_refinement.hpp"

#include <Eigen/Cholesky>
#include <cmath>

namespace relazy::vision {

PoseRefiner::PoseRefiner(const StereoCamera& camera, int max_correspondences, double pixel_sigma,
                         double dcs_k, int max_iterations)
    : camera_(camera), sigma2_(pixel_sigma * pixel_sigma), dcs_k_(dcs_k), linear_(6) {
  solver_camera_ = camera;  // the projection model, without the image size
  solver_camera_.min_depth = 0.05;
  terms_.reserve(static_cast<std::size_t>(max_correspondences));
  for (int i = 0; i < max_correspondences; ++i) {
    terms_.push_back(std::make_unique<solver::StereoLandmarkCost>(
        &T_ck_, Vec3::Zero(), solver_camera_, Vec3::Zero(), Mat3::Identity(),
        solver::RobustLoss::dcs(dcs_k)));
  }
  sqrt_info_.resize(static_cast<std::size_t>(max_correspondences));
  problem_.reserve(1, max_correspondences, max_correspondences);
  solver::SolverOptions options;  // Dogleg with the steam constants (DESIGN.md section 5)
  options.max_iterations = max_iterations;
  solver_.set_options(options);
}

PoseRefinementResult PoseRefiner::refine(const lie::Mat4& T_init, const Vec3* p_k,
                                         const Mat3* cov_k, const Vec3* m_c,
                                         const std::uint8_t* use, int n, double* chi2_out) {
  PoseRefinementResult res;
  res.T = T_init;
  n = std::min(n, static_cast<int>(terms_.size()));
  T_ck_.set_value(T_init);
  problem_.clear();
  problem_.add_variable(&T_ck_);
  const Mat3 C = T_init.topLeftCorner<3, 3>();
  const Vec3 r = T_init.topRightCorner<3, 1>();
  int used = 0;
  for (int i = 0; i < n; ++i) {
    const auto si = static_cast<std::size_t>(i);
    // Whitening: landmark uncertainty mapped into pixels at the initial pose, plus pixel noise.
    const Vec3 p = C * p_k[i] + r;
    Mat3 L = Mat3::Zero();
    if (p.z() > 0.05) {
      const Mat3 S = stereo_project_jacobian(camera_, p);
      const Mat3 Sigma =
          sigma2_ * Mat3::Identity() + S * C * cov_k[i] * C.transpose() * S.transpose();
      const Eigen::LLT<Mat3> llt(Sigma);
      if (llt.info() == Eigen::Success) L = llt.matrixL().solve(Mat3::Identity());
    }
    sqrt_info_[si] = L;
    solver::StereoLandmarkCost& t = *terms_[si];
    t.set(p_k[i], m_c[i]);
    t.set_sqrt_information(L);
    if ((use && !use[i]) || L.isZero(0.0)) continue;
    problem_.add_cost_term(&t);
    ++used;
  }
  if (used >= 3) {
    const solver::SolverReport rep = solver_.solve(problem_, linear_);
    res.iterations = rep.iterations;
    res.T = lie::se3_reorthonormalize(T_ck_.value());
    T_ck_.set_value(res.T);
    lie::Mat6 cov;
    const bool have_cov = rep.stop_reason != solver::StopReason::kLinearSolverFailed &&
                          rep.stop_reason != solver::StopReason::kEvaluationFailed &&
                          solver_.covariance(problem_, linear_, T_ck_, T_ck_, cov);
    if (have_cov && cov.allFinite()) {
      res.cov = 0.5 * (cov + cov.transpose());
      res.ok = true;
    }
  }
  if (chi2_out) {
    const Mat3 Cf = res.T.topLeftCorner<3, 3>();
    const Vec3 rf = res.T.topRightCorner<3, 1>();
    for (int i = 0; i < n; ++i) {
      const Vec3 p = Cf * p_k[i] + rf;
      const Mat3& L = sqrt_info_[static_cast<std::size_t>(i)];
      chi2_out[i] = (p.z() > 0.05 && !L.isZero(0.0))
                        ? (L * (m_c[i] - stereo_project(camera_, p))).squaredNorm()
                        : INFINITY;
    }
  }
  return res;
}

}  // namespace relazy::vision
