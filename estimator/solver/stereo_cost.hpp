#pragma once
// Rectified-stereo reprojection cost terms.
//
// StereoCamera: the one rectified stereo camera model of relazy (estimator/vision's
// StereoCamera derives from it and adds the image size). Left camera frame: x right, y down,
// z forward (optical axis); the right camera sits at +baseline_m along x. A point
// p = (x, y, z) in the left camera frame projects to the measurement (u_l, v, u_r) in pixels:
//   u_l = fx x / z + cx,   v = fy y / z + cy,   u_r = fx (x - baseline_m) / z + cx.
// Points closer than min_depth (or behind the camera) do not project.
//
// StereoReprojectionCost (3 residuals; a PoseVar T_cam_world and a PointVar p_world):
//   r = y_meas - project(T_cam_world p_world),
//   dr/d(dxi) = -P (T p)-odot[0:3] = -P [I  -(p_cam)^],   dr/dp_world = -P C_cam_world,
//   P = d project / d p_cam. Use it for bundle adjustment (landmarks are unknowns).
// StereoLandmarkCost (3 residuals; only the pose): the same with a known landmark p_world (map
//   landmarks during localisation). Both evaluate() return false when the point does not project.
// StereoRelayLandmarkCost (3 residuals; the pose T_cam_world and a correction E): a known landmark
//   p_world brought into the world frame by an uncertain transform (a neighbour vertex's landmark
//   through the teach edges): r = y_meas - project(T E p_world), E a PoseVar near identity held
//   by a prior with that transform's covariance (left perturbation in the world frame), shared by
//   every landmark that came through the same transform, so their common error is one unknown,
//   not independent noise. dr/d(dxi_T) = -P [I  -(p_cam)^], dr/d(dxi_E) = -P C [I  -(E p)^].
// sqrt_info is 3x3 in 1/pixels (e.g. identity / sigma_px).
#include "estimator/lie/se3.hpp"
#include "estimator/solver/cost_term.hpp"

namespace relazy::solver {

struct StereoCamera {
  double fx = 0.0, fy = 0.0, cx = 0.0, cy = 0.0;
  double baseline_m = 0.0;  // right camera at +baseline_m along the left camera's x axis
  double min_depth = 1e-3;  // metres

  // (u_l, v, u_r) of p_cam, with no depth check: p_cam.z must be > 0.
  lie::Vec3 project(const lie::Vec3& p_cam) const {
    const double iz = 1.0 / p_cam.z();
    return {fx * (p_cam.x() * iz) + cx, fy * (p_cam.y() * iz) + cy,
            fx * ((p_cam.x() - baseline_m) * iz) + cx};
  }
  // d(u_l, v, u_r) / d p_cam, with no depth check: p_cam.z must be > 0.
  lie::Mat3 project_jacobian(const lie::Vec3& p_cam) const {
    const double iz = 1.0 / p_cam.z();
    const double xl = p_cam.x() * iz, y = p_cam.y() * iz, xr = (p_cam.x() - baseline_m) * iz;
    lie::Mat3 J;
    J << fx * iz, 0.0, -fx * xl * iz,  //
        0.0, fy * iz, -fy * y * iz,    //
        fx * iz, 0.0, -fx * xr * iz;
    return J;
  }
  // (u_l, v, u_r) of p_cam, and optionally d(u_l, v, u_r)/d p_cam. False (outputs untouched) if
  // p_cam.z < min_depth.
  bool project(const lie::Vec3& p_cam, lie::Vec3* uvu, lie::Mat3* jacobian = nullptr) const {
    if (!(p_cam.z() >= min_depth)) return false;
    *uvu = project(p_cam);
    if (jacobian) *jacobian = project_jacobian(p_cam);
    return true;
  }
};

class StereoReprojectionCost final : public SizedCostTerm<3, 6, 3> {
 public:
  StereoReprojectionCost(PoseVar* T_cam_world, PointVar* p_world, const StereoCamera& camera,
                         const lie::Vec3& measurement, const lie::Mat3& sqrt_info,
                         const RobustLoss& loss = RobustLoss::l2());
  bool evaluate(Residual& residual, Jacobians* jacobians) const override;

  const lie::Vec3& measurement() const { return measurement_; }
  void set_measurement(const lie::Vec3& y) { measurement_ = y; }

 private:
  StereoCamera camera_;
  lie::Vec3 measurement_;
};

class StereoLandmarkCost final : public SizedCostTerm<3, 6> {
 public:
  StereoLandmarkCost(PoseVar* T_cam_world, const lie::Vec3& p_world, const StereoCamera& camera,
                     const lie::Vec3& measurement, const lie::Mat3& sqrt_info,
                     const RobustLoss& loss = RobustLoss::l2());
  bool evaluate(Residual& residual, Jacobians* jacobians) const override;

  const lie::Vec3& landmark() const { return p_world_; }
  const lie::Vec3& measurement() const { return measurement_; }
  // Re-targets a pooled term at another landmark and measurement (no structure change).
  void set(const lie::Vec3& p_world, const lie::Vec3& measurement) {
    p_world_ = p_world;
    measurement_ = measurement;
  }

 private:
  StereoCamera camera_;
  lie::Vec3 p_world_;
  lie::Vec3 measurement_;
};

class StereoRelayLandmarkCost final : public SizedCostTerm<3, 6, 6> {
 public:
  StereoRelayLandmarkCost(PoseVar* T_cam_world, PoseVar* E, const lie::Vec3& p_world,
                          const StereoCamera& camera, const lie::Vec3& measurement,
                          const lie::Mat3& sqrt_info, const RobustLoss& loss = RobustLoss::l2());
  bool evaluate(Residual& residual, Jacobians* jacobians) const override;

  // Re-targets a pooled term (no structure change until it is added to a problem).
  void set(PoseVar* E, const lie::Vec3& p_world, const lie::Vec3& measurement) {
    set_variable(1, E);
    p_world_ = p_world;
    measurement_ = measurement;
  }

 private:
  StereoCamera camera_;
  lie::Vec3 p_world_;
  lie::Vec3 measurement_;
};

}  // namespace relazy::solver
