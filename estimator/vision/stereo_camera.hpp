#pragma once
// StereoCamera: a rectified stereo pair (both images share fx, fy, cx, cy; the right camera sits
// baseline_m along the left camera's +x axis) with its image size. The left camera frame is the
// reference of every point and pose in estimator/vision: z forward, x right, y down (KITTI /
// OpenCV convention).
//
// The projection model is solver::StereoCamera's (estimator/solver/stereo_cost.hpp), the single
// definition used by the solver's cost terms and by the front end alike: a point p = (x, y, z) in
// the left camera frame projects to the stereo measurement
//   u_l = fx x / z + cx,   v = fy y / z + cy,   u_r = fx (x - b) / z + cx,
// and back (triangulation.hpp) with disparity d = u_l - u_r:
//   z = fx b / d,  x = (u_l - cx) z / fx,  y = (v - cy) z / fy.
// This type adds the image size; a vision::StereoCamera is a solver::StereoCamera (pass it to
// the cost terms directly).
#include <Eigen/Core>

#include "estimator/solver/stereo_cost.hpp"

namespace relazy::vision {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

struct StereoCamera : solver::StereoCamera {
  int width = 0;
  int height = 0;

  StereoCamera() = default;
  StereoCamera(double fx_px, double fy_px, double cx_px, double cy_px, double baseline,
               int width_px, int height_px)
      : solver::StereoCamera{fx_px, fy_px, cx_px, cy_px, baseline},
        width(width_px),
        height(height_px) {}

  bool valid() const { return fx > 0.0 && fy > 0.0 && baseline_m > 0.0 && width > 0 && height > 0; }
};

// (u_l, v, u_r) of a point in the left camera frame; z must be > 0. (solver::StereoCamera::project)
inline Vec3 stereo_project(const StereoCamera& cam, const Vec3& p) {
  return cam.project(p);
}

// d(u_l, v, u_r) / d(x, y, z) at p; z must be > 0.
inline Mat3 stereo_project_jacobian(const StereoCamera& cam, const Vec3& p) {
  return cam.project_jacobian(p);
}

}  // namespace relazy::vision
