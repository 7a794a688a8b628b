#include "estimator/solver/stereo_cost.hpp"

namespace relazy::solver {
namespace {
// d r / d(dxi) = -P [I  -p^] = [-P  P p^]; P has the sparsity of a stereo projection
// (rows 0 and 2 differ only in the last column), so write it out.
void pose_jacobian(const lie::Mat3& P, const lie::Vec3& p, Eigen::Matrix<double, 3, 6>& J) {
  const double x = p.x(), y = p.y(), z = p.z();
  for (int r = 0; r < 3; ++r) {
    const double a = P(r, 0), b = P(r, 1), c = P(r, 2);
    J(r, 0) = -a;
    J(r, 1) = -b;
    J(r, 2) = -c;
    // P p^ row r: [b z - c y, c x - a z, a y - b x]
    J(r, 3) = b * z - c * y;
    J(r, 4) = c * x - a * z;
    J(r, 5) = a * y - b * x;
  }
}
}  // namespace

StereoReprojectionCost::StereoReprojectionCost(PoseVar* T_cam_world, PointVar* p_world,
                                               const StereoCamera& camera,
                                               const lie::Vec3& measurement,
                                               const lie::Mat3& sqrt_info, const RobustLoss& loss)
    : SizedCostTerm({T_cam_world, p_world}, sqrt_info, loss),
      camera_(camera),
      measurement_(measurement) {}

bool StereoReprojectionCost::evaluate(Residual& residual, Jacobians* jacobians) const {
  const lie::Mat4& T = var<PoseVar>(0).value();
  const lie::Vec3& p_world = var<PointVar>(1).value();
  const lie::Mat3 C = T.topLeftCorner<3, 3>();
  const lie::Vec3 p_cam = C * p_world + T.topRightCorner<3, 1>();
  lie::Vec3 uvu;
  lie::Mat3 P;
  if (!camera_.project(p_cam, &uvu, jacobians ? &P : nullptr)) return false;
  residual = measurement_ - uvu;
  if (jacobians) {
    pose_jacobian(P, p_cam, std::get<0>(*jacobians));
    std::get<1>(*jacobians).noalias() = -P * C;
  }
  return true;
}

StereoLandmarkCost::StereoLandmarkCost(PoseVar* T_cam_world, const lie::Vec3& p_world,
                                       const StereoCamera& camera, const lie::Vec3& measurement,
                                       const lie::Mat3& sqrt_info, const RobustLoss& loss)
    : SizedCostTerm({T_cam_world}, sqrt_info, loss),
      camera_(camera),
      p_world_(p_world),
      measurement_(measurement) {}

bool StereoLandmarkCost::evaluate(Residual& residual, Jacobians* jacobians) const {
  const lie::Mat4& T = var<PoseVar>(0).value();
  const lie::Vec3 p_cam = T.topLeftCorner<3, 3>() * p_world_ + T.topRightCorner<3, 1>();
  lie::Vec3 uvu;
  lie::Mat3 P;
  if (!camera_.project(p_cam, &uvu, jacobians ? &P : nullptr)) return false;
  residual = measurement_ - uvu;
  if (jacobians) pose_jacobian(P, p_cam, std::get<0>(*jacobians));
  return true;
}

StereoRelayLandmarkCost::StereoRelayLandmarkCost(PoseVar* T_cam_world, PoseVar* E,
                                                 const lie::Vec3& p_world,
                                                 const StereoCamera& camera,
                                                 const lie::Vec3& measurement,
                                                 const lie::Mat3& sqrt_info, const RobustLoss& loss)
    : SizedCostTerm({T_cam_world, E}, sqrt_info, loss),
      camera_(camera),
      p_world_(p_world),
      measurement_(measurement) {}

bool StereoRelayLandmarkCost::evaluate(Residual& residual, Jacobians* jacobians) const {
  const lie::Mat4& T = var<PoseVar>(0).value();
  const lie::Mat4& E = var<PoseVar>(1).value();
  const lie::Vec3 p_corr = E.topLeftCorner<3, 3>() * p_world_ + E.topRightCorner<3, 1>();
  const lie::Mat3 C = T.topLeftCorner<3, 3>();
  const lie::Vec3 p_cam = C * p_corr + T.topRightCorner<3, 1>();
  lie::Vec3 uvu;
  lie::Mat3 P;
  if (!camera_.project(p_cam, &uvu, jacobians ? &P : nullptr)) return false;
  residual = measurement_ - uvu;
  if (jacobians) {
    pose_jacobian(P, p_cam, std::get<0>(*jacobians));
    pose_jacobian(P * C, p_corr, std::get<1>(*jacobians));
  }
  return true;
}

}  // namespace relazy::solver
