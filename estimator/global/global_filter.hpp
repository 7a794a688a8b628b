#pragma once
// GlobalFilter: the baseline relazy's lazy GNSS is compared with (issue 11) — one EKF over the
// vehicle's planar pose in UTM, as a robot_localization (ekf_localization_node, two_d_mode) +
// navsat_transform user would build it on a robot with odometry and GNSS but no IMU or compass.
//
// State x = [x, y, ψ]: the vehicle frame's origin (easting, northing, m) and its heading (rad,
// counter-clockwise from east) in the map's UTM zone, with a 3x3 covariance P.
// In:  - motion: the vehicle's displacement d = [dx, dy, dψ] since the last prediction,
//        expressed in the vehicle frame at the previous pose, with its covariance Q (relazy's VO,
//        or wheel odometry when VO is lost — the same motion relazy's chain carries):
//          x' = x ⊕ d:  [x; y] += R(ψ) [dx; dy],  ψ += dψ;
//        F = ∂x'/∂x, G = blockdiag(R(ψ), 1);  P' = F P Fᵀ + G Q Gᵀ.
//      - GNSS: an antenna position z (UTM, m) with its 1-σ, the antenna's position ℓ in the
//        CURRENT vehicle frame (the lever arm, or where the antenna was at the fix's time
//        relative to now: lag-compensated by the caller with its odometry):
//          h(x) = [x; y] + R(ψ) ℓ,  H = [I₂ | R'(ψ) ℓ],  S = H P Hᵀ + σ² I₂,
//        a Joseph-form update; its normalised innovation squared ν = yᵀ S⁻¹ y is reported, and
//        an update with ν above `gate_nis` is refused (0: no gate, robot_localization's default).
// Heading. Nothing measures ψ directly: it is observed through the GNSS positions once the
//   vehicle moves (P's x-ψ correlation grows with every metre driven), not while it stands.
//   Without a known start pose (reset()) the filter initialises itself navsat-style from the
//   GNSS course: the first fix fixes the antenna's odometry position; when the odometry has
//   carried the antenna init_distance_m from there, the second fix gives the heading offset
//   between the odometry track and UTM (ψ = atan2(Δz) − atan2(Δa)), and the pose follows with
//   the covariance of that two-point fit (both fixes' σ and the odometry's Q in between).
// Pure computation: fixed-size Eigen, no allocation, no exceptions. Errors are values (the
// update's status); non-finite inputs are refused and leave the state as it was.
#include <cstdint>

#include <Eigen/Core>

namespace relazy::global {

using Vec2 = Eigen::Vector2d;
using Vec3 = Eigen::Vector3d;  // a planar pose or displacement [x, y, ψ]
using Mat2 = Eigen::Matrix2d;
using Mat3 = Eigen::Matrix3d;

struct GlobalFilterConfig {
  double init_distance_m = 3.0;  // antenna travel between the two fixes that give the heading
  double gate_nis = 0.0;         // refuse updates with ν above this; 0: accept all
};

enum class FilterState : std::uint8_t {
  waiting_for_fix,      // no pose yet
  waiting_for_heading,  // one fix seen; driving init_distance_m to get the heading
  tracking,             // a pose and its covariance
};

enum class UpdateStatus : std::uint8_t {
  used,         // the fix corrected the pose
  initialised,  // the fix completed the start-up (first fix or heading)
  waiting,      // kept for the heading (start-up) or not yet far enough
  gated,        // ν above gate_nis
  bad_input,    // non-finite, or σ <= 0
};

struct UpdateResult {
  UpdateStatus status = UpdateStatus::bad_input;
  double nis = 0.0;                // ν of an update (tracking), else 0
  Vec2 innovation = Vec2::Zero();  // z − h(x) before the update (tracking), m
};

// x ⊕ d and its inverse (d = a ⊖ b: the pose a in b's frame); ψ wrapped to (−π, π].
Vec3 compose(const Vec3& a, const Vec3& d);
Vec3 between(const Vec3& b, const Vec3& a);
double wrap_angle(double a);

class GlobalFilter {
 public:
  explicit GlobalFilter(const GlobalFilterConfig& config = {}) : config_(config) {}

  // A known pose (e.g. a repeat that starts at the taught path's first vertex).
  void reset(const Vec3& x, const Mat3& P);
  // Forgets everything: waits for a fix again.
  void clear();

  // Motion d (vehicle frame at the previous pose) with covariance Q. False (state unchanged) for
  // a non-finite input.
  bool predict(const Vec3& d, const Mat3& Q);
  // A GNSS antenna position z (UTM) of 1-σ `sigma_m` per axis, the antenna at `lever` in the
  // current vehicle frame.
  UpdateResult update(const Vec2& z, double sigma_m, const Vec2& lever);

  FilterState state() const { return state_; }
  bool tracking() const { return state_ == FilterState::tracking; }
  const Vec3& x() const { return x_; }
  const Mat3& P() const { return P_; }

 private:
  UpdateResult initialise_heading(const Vec2& z, double sigma_m, const Vec2& lever);

  GlobalFilterConfig config_;
  FilterState state_ = FilterState::waiting_for_fix;
  Vec3 x_ = Vec3::Zero();
  Mat3 P_ = Mat3::Zero();
  // Start-up: the odometry pose since the first fix (x_, P_ hold it) and that fix.
  Vec2 z0_ = Vec2::Zero(), a0_ = Vec2::Zero();
  double sigma0_ = 0.0;
};

}  // namespace relazy::global
