#pragma once
// StereoCamera: a rectified stereo pair (both images share fx, fy, cx, cy; the right camera sits
// baseline_m along the left camera's +x axis). The left camera frame is the reference of every
// point and pose in estimator/vision: z forward, x right, y down (KITTI / OpenCV convention).
//
// A point p = (x, y, z) in the left camera frame projects to the stereo measurement
//   u_l = fx x / z + cx,   v = fy y / z + cy,   u_r = fx (x - b) / z + cx,
// and back (triangulation) with disparity d = u_l - u_r:
//   z = fx b / d,  x = (u_l - cx) z / fx,  y = (v - cy) z / fy.
#include <Eigen/Core>

namespace relazy::vision {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

struct StereoCamera {
  double fx = 0.0;
  double fy = 0.0;
  double cx = 0.0;
  double cy = 0.0;
  double baseline_m = 0.0;  // > 0: right camera at +baseline along the left camera's x axis
  int width = 0;
  int height = 0;

  bool valid() const { return fx > 0.0 && fy > 0.0 && baseline_m > 0.0 && width > 0 && height > 0; }
};

// (u_l, v, u_r) of a point in the left camera frame; z must be > 0.
inline Vec3 stereo_project(const StereoCamera& cam, const Vec3& p) {
  const double iz = 1.0 / p.z();
  return {cam.fx * p.x() * iz + cam.cx, cam.fy * p.y() * iz + cam.cy,
          cam.fx * (p.x() - cam.baseline_m) * iz + cam.cx};
}

// d(u_l, v, u_r) / d(x, y, z) at p.
inline Mat3 stereo_project_jacobian(const StereoCamera& cam, const Vec3& p) {
  const double iz = 1.0 / p.z();
  const double iz2 = iz * iz;
  Mat3 J;
  J << cam.fx * iz, 0.0, -cam.fx * p.x() * iz2,  //
      0.0, cam.fy * iz, -cam.fy * p.y() * iz2,   //
      cam.fx * iz, 0.0, -cam.fx * (p.x() - cam.baseline_m) * iz2;
  return J;
}

}  // namespace relazy::vision
