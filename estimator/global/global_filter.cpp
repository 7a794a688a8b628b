#include "estimator/global/global_filter.hpp"

#include <cmath>

#include <Eigen/LU>

namespace relazy::global {
namespace {

Mat2 rotation(double a) {
  const double c = std::cos(a), s = std::sin(a);
  Mat2 R;
  R << c, -s, s, c;
  return R;
}

// dR(a)/da v = R(a + π/2) v: the perpendicular of R(a) v.
Vec2 rotation_derivative(double a, const Vec2& v) {
  const Vec2 r = rotation(a) * v;
  return {-r.y(), r.x()};
}

// ∂atan2(v)/∂v.
Eigen::RowVector2d heading_gradient(const Vec2& v) {
  return Eigen::RowVector2d(-v.y(), v.x()) / v.squaredNorm();
}

}  // namespace

double wrap_angle(double a) {
  return std::atan2(std::sin(a), std::cos(a));
}

Vec3 compose(const Vec3& a, const Vec3& d) {
  const Vec2 p = a.head<2>() + rotation(a.z()) * d.head<2>();
  return {p.x(), p.y(), wrap_angle(a.z() + d.z())};
}

Vec3 between(const Vec3& b, const Vec3& a) {
  const Vec2 p = rotation(-b.z()) * (a.head<2>() - b.head<2>());
  return {p.x(), p.y(), wrap_angle(a.z() - b.z())};
}

void GlobalFilter::reset(const Vec3& x, const Mat3& P) {
  x_ = x;
  x_.z() = wrap_angle(x_.z());
  P_ = 0.5 * (P + P.transpose());
  state_ = FilterState::tracking;
}

void GlobalFilter::clear() {
  state_ = FilterState::waiting_for_fix;
  x_.setZero();
  P_.setZero();
}

bool GlobalFilter::predict(const Vec3& d, const Mat3& Q) {
  if (!d.allFinite() || !Q.allFinite()) return false;
  if (state_ == FilterState::waiting_for_fix) return true;  // no pose to carry yet
  Mat3 F = Mat3::Identity();
  F.block<2, 1>(0, 2) = rotation_derivative(x_.z(), d.head<2>());
  Mat3 G = Mat3::Identity();
  G.topLeftCorner<2, 2>() = rotation(x_.z());
  x_ = compose(x_, d);
  P_ = F * P_ * F.transpose() + G * Q * G.transpose();
  P_ = 0.5 * (P_ + P_.transpose());
  return true;
}

UpdateResult GlobalFilter::update(const Vec2& z, double sigma_m, const Vec2& lever) {
  UpdateResult out;
  if (!z.allFinite() || !lever.allFinite() || !std::isfinite(sigma_m) || !(sigma_m > 0.0))
    return out;
  if (state_ == FilterState::waiting_for_fix) {
    // The odometry frame starts here: x_ is the vehicle's pose in it from now on.
    x_.setZero();
    P_.setZero();
    z0_ = z;
    a0_ = lever;
    sigma0_ = sigma_m;
    state_ = FilterState::waiting_for_heading;
    out.status = UpdateStatus::waiting;
    return out;
  }
  if (state_ == FilterState::waiting_for_heading) return initialise_heading(z, sigma_m, lever);

  const Vec2 r = rotation(x_.z()) * lever;
  Eigen::Matrix<double, 2, 3> H;
  H << 1.0, 0.0, -r.y(), 0.0, 1.0, r.x();
  const Vec2 y = z - (x_.head<2>() + r);
  const Mat2 Rn = sigma_m * sigma_m * Mat2::Identity();
  const Mat2 S = H * P_ * H.transpose() + Rn;
  const Mat2 S_inv = S.inverse();
  out.innovation = y;
  out.nis = y.dot(S_inv * y);
  if (!std::isfinite(out.nis)) {
    out.status = UpdateStatus::bad_input;
    return out;
  }
  if (config_.gate_nis > 0.0 && out.nis > config_.gate_nis) {
    out.status = UpdateStatus::gated;
    return out;
  }
  const Eigen::Matrix<double, 3, 2> K = P_ * H.transpose() * S_inv;
  x_ += K * y;
  x_.z() = wrap_angle(x_.z());
  const Mat3 A = Mat3::Identity() - K * H;
  P_ = A * P_ * A.transpose() + K * Rn * K.transpose();  // Joseph form
  P_ = 0.5 * (P_ + P_.transpose());
  out.status = UpdateStatus::used;
  return out;
}

UpdateResult GlobalFilter::initialise_heading(const Vec2& z, double sigma_m, const Vec2& lever) {
  UpdateResult out;
  out.status = UpdateStatus::waiting;
  // The antenna now, in the odometry frame of the first fix (x_ = the vehicle's pose in it).
  const double o_yaw = x_.z();
  const Vec2 a1 = x_.head<2>() + rotation(o_yaw) * lever;
  const Vec2 h = a1 - a0_;
  if (h.norm() < config_.init_distance_m) return out;
  const Vec2 D = z - z0_;
  if (D.norm() < 0.5 * config_.init_distance_m) {
    // GNSS saw the antenna stand where odometry saw it drive (a wrong fix, or wheels spinning):
    // no heading from this pair; start again from this fix.
    state_ = FilterState::waiting_for_fix;
    return update(z, sigma_m, lever);
  }
  // ψ = ψ_offset + o_yaw with ψ_offset = atan2(D) − atan2(h); the vehicle's origin from this fix.
  const double yaw = wrap_angle(std::atan2(D.y(), D.x()) - std::atan2(h.y(), h.x()) + o_yaw);
  const Vec2 r = rotation(yaw) * lever;
  const Vec2 p = z - r;
  const Vec2 dr = Vec2(-r.y(), r.x());  // ∂(R(ψ) ℓ)/∂ψ
  // Covariance of the two-point fit: J over w = [z0 (2), z1 (2), odometry pose (3)].
  const Eigen::RowVector2d g = heading_gradient(D), k = heading_gradient(h);
  Eigen::Matrix<double, 2, 3> dh_do;
  dh_do << 1.0, 0.0, 0.0, 0.0, 1.0, 0.0;
  dh_do.col(2) = rotation_derivative(o_yaw, lever);
  Eigen::Matrix<double, 1, 7> dyaw;
  dyaw << -g, g, -k * dh_do;
  dyaw(6) += 1.0;
  Eigen::Matrix<double, 3, 7> J;
  J.row(2) = dyaw;
  J.topRows<2>() = -dr * dyaw;
  J.block<2, 2>(0, 2) += Mat2::Identity();
  Eigen::Matrix<double, 7, 7> W = Eigen::Matrix<double, 7, 7>::Zero();
  W.block<2, 2>(0, 0) = sigma0_ * sigma0_ * Mat2::Identity();
  W.block<2, 2>(2, 2) = sigma_m * sigma_m * Mat2::Identity();
  W.block<3, 3>(4, 4) = P_;
  const Mat3 P = J * W * J.transpose();
  if (!P.allFinite()) {
    out.status = UpdateStatus::bad_input;
    return out;
  }
  reset({p.x(), p.y(), yaw}, P);
  out.status = UpdateStatus::initialised;
  return out;
}

}  // namespace relazy::global
