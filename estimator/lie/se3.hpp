#pragma once
// SE(3) after Barfoot, "State Estimation for Robotics" (DESIGN.md section 5).
//
// xi = [rho; phi] (translation first). T_ab (4x4) maps points in frame b to frame a.
// Perturbations are on the left: T <- exp(dxi^) T, so a covariance Sigma of T is the covariance
// of dxi in the frame T maps into. The left Jacobian satisfies
//   exp((xi + dxi)^) ~= exp((J(xi) dxi)^) exp(xi^).
// Header-only, fixed-size Eigen, no allocation.
#include "estimator/lie/so3.hpp"

namespace relazy::lie {

using Mat46 = Eigen::Matrix<double, 4, 6>;

inline Mat3 se3_rotation(const Mat4& T) {
  return T.topLeftCorner<3, 3>();
}
inline Vec3 se3_translation(const Mat4& T) {
  return T.topRightCorner<3, 1>();
}

// [C r; 0 1].
inline Mat4 se3_from(const Mat3& C, const Vec3& r) {
  Mat4 T = Mat4::Identity();
  T.topLeftCorner<3, 3>() = C;
  T.topRightCorner<3, 1>() = r;
  return T;
}

// xi^ = [phi^ rho; 0 0].
inline Mat4 se3_hat(const Vec6& xi) {
  Mat4 m = Mat4::Zero();
  m.topLeftCorner<3, 3>() = so3_hat(xi.tail<3>());
  m.topRightCorner<3, 1>() = xi.head<3>();
  return m;
}

inline Vec6 se3_vee(const Mat4& m) {
  Vec6 xi;
  xi.head<3>() = m.topRightCorner<3, 1>();
  xi.tail<3>() = so3_vee(m.topLeftCorner<3, 3>());
  return xi;
}

// xi curly-hat (the adjoint of the Lie algebra): [phi^ rho^; 0 phi^].
inline Mat6 se3_curlyhat(const Vec6& xi) {
  Mat6 m = Mat6::Zero();
  const Mat3 P = so3_hat(xi.tail<3>());
  m.topLeftCorner<3, 3>() = P;
  m.bottomRightCorner<3, 3>() = P;
  m.topRightCorner<3, 3>() = so3_hat(xi.head<3>());
  return m;
}

// exp(xi^) = [exp(phi^)  J(phi) rho; 0 1].
inline Mat4 se3_exp(const Vec6& xi) {
  const Vec3 phi = xi.tail<3>();
  return se3_from(so3_exp(phi), so3_left_jacobian(phi) * xi.head<3>());
}

// Inverse of se3_exp: phi = log(C) with angle in [0, pi], rho = J(phi)^-1 r.
inline Vec6 se3_log(const Mat4& T) {
  const Vec3 phi = so3_log(se3_rotation(T));
  Vec6 xi;
  xi.head<3>() = so3_left_jacobian_inv(phi) * se3_translation(T);
  xi.tail<3>() = phi;
  return xi;
}

// T^-1 = [C^T  -C^T r; 0 1] (exact, no general 4x4 inverse).
inline Mat4 se3_inverse(const Mat4& T) {
  const Mat3 Ct = se3_rotation(T).transpose();
  return se3_from(Ct, -Ct * se3_translation(T));
}

// Ad(T) = [C  r^ C; 0 C]: exp((Ad(T) xi)^) = T exp(xi^) T^-1.
inline Mat6 se3_adjoint(const Mat4& T) {
  const Mat3 C = se3_rotation(T);
  Mat6 A = Mat6::Zero();
  A.topLeftCorner<3, 3>() = C;
  A.bottomRightCorner<3, 3>() = C;
  A.topRightCorner<3, 3>() = so3_hat(se3_translation(T)) * C;
  return A;
}

// The Q block of the SE(3) left Jacobian (Barfoot eq. 7.86b).
inline Mat3 se3_q_block(const Vec6& xi) {
  const Mat3 R = so3_hat(xi.head<3>());
  const Mat3 P = so3_hat(xi.tail<3>());
  const double t = xi.tail<3>().norm();
  const double t2 = t * t;
  double a1, a2, a3;
  if (t < kSmallAngle) {
    a1 = 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0;
    a2 = 1.0 / 24.0 - t2 / 720.0 + t2 * t2 / 40320.0;
    a3 = 1.0 / 120.0 - t2 / 2520.0 + t2 * t2 / 120960.0;
  } else {
    const double s = std::sin(t), c = std::cos(t);
    a1 = (t - s) / (t2 * t);
    a2 = (t2 + 2.0 * c - 2.0) / (2.0 * t2 * t2);
    a3 = (2.0 * t - 3.0 * s + t * c) / (2.0 * t2 * t2 * t);
  }
  const Mat3 PR = P * R;
  const Mat3 RP = R * P;
  const Mat3 PRP = PR * P;
  const Mat3 PP = P * P;
  return 0.5 * R + a1 * (PR + RP + PRP) + a2 * (PP * R + RP * P - 3.0 * PRP) +
         a3 * (PRP * P + P * PRP);
}

// Left Jacobian of SE(3): [J  Q; 0 J].
inline Mat6 se3_left_jacobian(const Vec6& xi) {
  const Mat3 J = so3_left_jacobian(xi.tail<3>());
  Mat6 out = Mat6::Zero();
  out.topLeftCorner<3, 3>() = J;
  out.bottomRightCorner<3, 3>() = J;
  out.topRightCorner<3, 3>() = se3_q_block(xi);
  return out;
}

// Inverse left Jacobian of SE(3): [J^-1  -J^-1 Q J^-1; 0 J^-1].
inline Mat6 se3_left_jacobian_inv(const Vec6& xi) {
  const Mat3 Ji = so3_left_jacobian_inv(xi.tail<3>());
  Mat6 out = Mat6::Zero();
  out.topLeftCorner<3, 3>() = Ji;
  out.bottomRightCorner<3, 3>() = Ji;
  out.topRightCorner<3, 3>() = -Ji * se3_q_block(xi) * Ji;
  return out;
}

// p-odot for a homogeneous point p = [e; eta]: (xi^) p = p-odot xi, p-odot = [eta I  -e^; 0 0].
// So the left-perturbation Jacobian of T p is (T p)-odot.
inline Mat46 point_odot(const Vec4& p) {
  Mat46 m = Mat46::Zero();
  m.topLeftCorner<3, 3>() = p.w() * Mat3::Identity();
  m.topRightCorner<3, 3>() = -so3_hat(p.head<3>());
  return m;
}

// Re-orthonormalises the rotation block of T and sets the bottom row to [0 0 0 1].
inline Mat4 se3_reorthonormalize(const Mat4& T) {
  return se3_from(reorthonormalize(Mat3(se3_rotation(T))), se3_translation(T));
}

// A transform with its 6x6 covariance (left perturbation): T = exp(eps^) T_mean, eps ~ N(0, cov).
struct TransformWithCovariance {
  Mat4 T = Mat4::Identity();
  Mat6 cov = Mat6::Zero();
};

// T_ac = T_ab T_bc with independent uncertainties (first order):
// Sigma_ac = Sigma_ab + Ad(T_ab) Sigma_bc Ad(T_ab)^T.
inline TransformWithCovariance compose(const TransformWithCovariance& ab,
                                       const TransformWithCovariance& bc) {
  const Mat6 A = se3_adjoint(ab.T);
  return {ab.T * bc.T, ab.cov + A * bc.cov * A.transpose()};
}

// T_ba = T_ab^-1, Sigma_ba = Ad(T_ab^-1) Sigma_ab Ad(T_ab^-1)^T.
inline TransformWithCovariance inverse(const TransformWithCovariance& ab) {
  const Mat4 Ti = se3_inverse(ab.T);
  const Mat6 A = se3_adjoint(Ti);
  return {Ti, A * ab.cov * A.transpose()};
}

}  // namespace relazy::lie
