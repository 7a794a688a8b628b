#pragma once
// PoseRefiner: refinement of T_ck from stereo reprojection of keyframe landmarks, through
// relazy's solver (solver::Problem + StereoLandmarkCost + DCS, Dogleg, dense 6x6 backend).
//
// Minimises sum_i rho_DCS(|L_i (m_i - s(T_ck p_i))|) over T_ck (left perturbation), where s() is
// the stereo projection, m_i the current stereo measurement, p_i the landmark in the keyframe,
// and L_i the square-root information of the residual's covariance
//   Sigma_i = sigma_px^2 I + S_i C Sigma_p C^T S_i^T   (pixel noise + landmark uncertainty),
// S_i = d s / d p at the initial T_ck p_i. DCS with constant k on the whitened residual.
// Output: the refined transform, its 6x6 covariance (the solver's inverse Gauss-Newton
// information at the solution, IRLS weights included) and each correspondence's whitened squared
// residual at the solution (for inlier classification).
// Memory: the cost-term pool, problem and solver workspace are sized at construction; refine()
// does not allocate.
#include <cstdint>
#include <memory>
#include <vector>

#include "estimator/lie/se3.hpp"
#include "estimator/solver/dense_solver.hpp"
#include "estimator/solver/problem.hpp"
#include "estimator/solver/solver.hpp"
#include "estimator/solver/stereo_cost.hpp"
#include "estimator/vision/stereo_camera.hpp"
#include "estimator/solver/budget.hpp"

namespace relazy::vision {

struct PoseRefinementResult {
  lie::Mat4 T = lie::Mat4::Identity();
  lie::Mat6 cov = lie::Mat6::Zero();
  int iterations = 0;
  bool ok = false;
};

class PoseRefiner {
 public:
  PoseRefiner(const StereoCamera& camera, int max_correspondences, double pixel_sigma, double dcs_k,
              int max_iterations);

  // use[i] == 0 leaves correspondence i out of the cost (chi2_out is still filled for it).
  PoseRefinementResult refine(const lie::Mat4& T_init, const Vec3* p_k, const Mat3* cov_k,
                              const Vec3* m_c, const std::uint8_t* use, int n, double* chi2_out);

  // Its solves are its frame's (solver/budget.hpp); not owned.
  void set_budget(solver::FrameBudget* b) { solver_.set_budget(b); }

 private:
  StereoCamera camera_;
  double sigma2_, dcs_k_;
  solver::StereoCamera solver_camera_;
  solver::PoseVar T_ck_;
  std::vector<std::unique_ptr<solver::StereoLandmarkCost>> terms_;
  std::vector<Mat3> sqrt_info_;
  solver::Problem problem_;
  solver::DenseSolver linear_;
  solver::Solver solver_;
};

}  // namespace relazy::vision
