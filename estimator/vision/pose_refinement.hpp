#pragma once
// Pose refinement of T_ck from stereo reprojection of keyframe landmarks.
//
// Minimises sum_i rho_DCS(|L_i (m_i - s(T_ck p_i))|) over T_ck (left perturbation), where s() is
// the stereo projection (stereo_camera.hpp), m_i the current stereo measurement, p_i the landmark
// in the keyframe, and L_i the square-root information of the residual's covariance
//   Sigma_i = sigma_px^2 I + S_i C Sigma_p C^T S_i^T   (pixel noise + landmark uncertainty),
// S_i = d s / d p at T_ck p_i. DCS with constant k on the whitened residual (DESIGN.md section 5).
// Output: the refined transform, its 6x6 covariance (inverse Gauss-Newton information at the
// solution, robust weights included) and a per-correspondence whitened squared residual.
#include <cstdint>

#include "estimator/lie/se3.hpp"
#include "estimator/vision/stereo_camera.hpp"

namespace relazy::vision {

struct PoseRefinementResult {
  lie::Mat4 T = lie::Mat4::Identity();
  lie::Mat6 cov = lie::Mat6::Zero();
  int iterations = 0;
  bool ok = false;
};

PoseRefinementResult refine_pose_stereo(const StereoCamera& cam, const lie::Mat4& T_init,
                                        const Vec3* p_k, const Mat3* cov_k, const Vec3* m_c,
                                        const std::uint8_t* use, int n, double pixel_sigma,
                                        double dcs_k, int max_iterations, double* chi2_out);

}  // namespace relazy::vision
