#pragma once
// Stereo triangulation with a first-order covariance from pixel noise.
//
// Input: a rectified stereo measurement m = (u_l, v, u_r) with independent pixel noise of standard
// deviation sigma_px on each coordinate. Output: the point in the left camera frame and its 3x3
// covariance Sigma_p = J diag(sigma^2) J^T, where J = d p / d m is the Jacobian of the
// triangulation below. Fails (nullopt) when the disparity is below min_disparity_px.
#include <optional>

#include "estimator/vision/stereo_camera.hpp"

namespace relazy::vision {

struct TriangulatedPoint {
  Vec3 p_c;    // point in the left camera frame, m
  Mat3 cov_c;  // its covariance, m^2
};

// d p / d (u_l, v, u_r) of the triangulation at measurement m.
Mat3 triangulation_jacobian(const StereoCamera& cam, const Vec3& m);

std::optional<TriangulatedPoint> triangulate(const StereoCamera& cam, const Vec3& m,
                                             double sigma_px, double min_disparity_px = 0.1);

}  // namespace relazy::vision
