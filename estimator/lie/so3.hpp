#pragma once
// SO(3) after Barfoot, "State Estimation for Robotics" (DESIGN.md section 5).
//
// Rotation vectors phi (axis * angle, |phi| = theta in [0, pi]) map to rotation matrices C through
// C = exp(phi^). Perturbations are on the left: C <- exp(dphi^) C. The left Jacobian J(phi)
// relates a perturbation of the rotation vector to a left perturbation of the rotation:
//   exp((phi + dphi)^) ~= exp((J(phi) dphi)^) exp(phi^).
//
// Everything here is header-only, fixed-size Eigen, allocation-free, and robust at theta -> 0
// (Taylor series below kSmallAngle) and theta -> pi (log via Shepperd's quaternion extraction,
// J^-1 through cot(theta/2), which stays finite at pi).
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <cmath>

namespace relazy::lie {

using Vec3 = Eigen::Matrix<double, 3, 1>;
using Vec4 = Eigen::Matrix<double, 4, 1>;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat3 = Eigen::Matrix<double, 3, 3>;
using Mat4 = Eigen::Matrix<double, 4, 4>;
using Mat6 = Eigen::Matrix<double, 6, 6>;

// Below this angle the closed forms are replaced by their Taylor series (truncation error below
// 1e-18 with the terms kept; the closed forms are accurate in absolute terms above it).
inline constexpr double kSmallAngle = 1e-2;

// phi^ : the skew-symmetric matrix with phi^ v = phi x v.
inline Mat3 so3_hat(const Vec3& phi) {
  Mat3 m;
  m << 0.0, -phi.z(), phi.y(), phi.z(), 0.0, -phi.x(), -phi.y(), phi.x(), 0.0;
  return m;
}

// Inverse of so3_hat; uses the antisymmetric part so it tolerates a slightly non-skew input.
inline Vec3 so3_vee(const Mat3& m) {
  return 0.5 * Vec3(m(2, 1) - m(1, 2), m(0, 2) - m(2, 0), m(1, 0) - m(0, 1));
}

namespace detail {
// (1 - cos t) / t^2, written as 2 sin^2(t/2) / t^2 to avoid cancellation.
inline double one_minus_cos_over_t2(double t) {
  if (t < kSmallAngle) {
    const double t2 = t * t;
    return 0.5 - t2 / 24.0 + t2 * t2 / 720.0;
  }
  const double s = std::sin(0.5 * t);
  return 2.0 * s * s / (t * t);
}
// sin t / t
inline double sin_over_t(double t) {
  if (t < kSmallAngle) {
    const double t2 = t * t;
    return 1.0 - t2 / 6.0 + t2 * t2 / 120.0;
  }
  return std::sin(t) / t;
}
// (t - sin t) / t^3
inline double t_minus_sin_over_t3(double t) {
  const double t2 = t * t;
  if (t < kSmallAngle) return 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0;
  return (t - std::sin(t)) / (t2 * t);
}
// 1/t^2 - cot(t/2) / (2t): the phi^phi^ coefficient of J^-1 (finite at t = pi).
inline double inv_jacobian_coeff(double t) {
  const double t2 = t * t;
  if (t < kSmallAngle) return 1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0;
  const double h = 0.5 * t;
  return (1.0 - h * std::cos(h) / std::sin(h)) / t2;
}
}  // namespace detail

// Rodrigues' formula C = I + sin(t)/t phi^ + (1 - cos t)/t^2 phi^ phi^.
inline Mat3 so3_exp(const Vec3& phi) {
  const double t = phi.norm();
  const Mat3 P = so3_hat(phi);
  return Mat3::Identity() + detail::sin_over_t(t) * P + detail::one_minus_cos_over_t2(t) * P * P;
}

// Rotation vector of C with angle in [0, pi]. Goes through the unit quaternion (Shepperd's
// method picks the best-conditioned pivot), theta = 2 atan2(|v|, w) with w >= 0, which is
// accurate at every angle including 0 and pi. At exactly pi either sign of the axis is returned.
inline Vec3 so3_log(const Mat3& C) {
  Eigen::Quaterniond q(C);
  if (q.w() < 0.0) q.coeffs() = -q.coeffs();
  const Vec3 v = q.vec();
  const double n = v.norm();
  const double w = q.w();
  // phi = 2 atan2(n, w) / n * v; for small n: 2/w (1 - n^2/(3 w^2) + n^4/(5 w^4)).
  if (n < kSmallAngle * w) {
    const double r2 = (n * n) / (w * w);
    return (2.0 / w) * (1.0 - r2 / 3.0 + r2 * r2 / 5.0) * v;
  }
  return (2.0 * std::atan2(n, w) / n) * v;
}

// Left Jacobian J(phi) = I + (1 - cos t)/t^2 phi^ + (t - sin t)/t^3 phi^ phi^.
inline Mat3 so3_left_jacobian(const Vec3& phi) {
  const double t = phi.norm();
  const Mat3 P = so3_hat(phi);
  return Mat3::Identity() + detail::one_minus_cos_over_t2(t) * P +
         detail::t_minus_sin_over_t3(t) * P * P;
}

// J(phi)^-1 = I - 1/2 phi^ + (1/t^2 - cot(t/2)/(2t)) phi^ phi^ (singular only at t = 2 pi).
inline Mat3 so3_left_jacobian_inv(const Vec3& phi) {
  const double t = phi.norm();
  const Mat3 P = so3_hat(phi);
  return Mat3::Identity() - 0.5 * P + detail::inv_jacobian_coeff(t) * P * P;
}

// Nearest rotation matrix (Frobenius norm) to M: U V^T from the SVD with the sign of the last
// singular direction fixed so that det = +1. Use it on rotations that accumulated round-off.
inline Mat3 reorthonormalize(const Mat3& M) {
  Eigen::JacobiSVD<Mat3> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 U = svd.matrixU();
  const Mat3& V = svd.matrixV();
  if ((U * V.transpose()).determinant() < 0.0) U.col(2) = -U.col(2);
  return U * V.transpose();
}

}  // namespace relazy::lie
