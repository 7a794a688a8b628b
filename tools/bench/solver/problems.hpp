#pragma once
// The solver benchmark's problems, shared by its relazy and Ceres sides and by the sparse
// backends' bundle-adjustment test: plain data (true values, start values, measurements) and the
// measurement models with their analytic Jacobians, written once so both solvers minimise
// exactly the same cost.
//
// (a) localization: one pose T_qm (live camera q from map vertex m) from 300 stereo landmarks in
//     frame m (10 % gross outliers) plus a planar GNSS-style prior T̂_qm, all under DCS (k = 2).
// (b) window BA: 10 keyframe poses T_cw (camera from world; the first held constant) and 2000
//     world landmarks, each seen by a run of consecutive keyframes, stereo reprojection under DCS.
//
// Stereo model (rectified pair, left camera frame, z forward): for p = (x, y, z)
//   [u_l, v, u_r] = [fu x / z + cu, fv y / z + cv, fu (x − b) / z + cu].
// GNSS prior: e = ln(T̂ T⁻¹)^∨, de/dδ = −J(−e)⁻¹ for the left perturbation T ← exp(δ^) T.
#include <Eigen/Core>

#include <random>
#include <vector>

#include "estimator/lie/se3.hpp"

namespace relazy::bench {

using lie::Mat3;
using lie::Mat4;
using lie::Mat6;
using lie::Vec3;
using lie::Vec6;

struct StereoCamera {
  double fu = 480.0, fv = 480.0, cu = 320.0, cv = 240.0, baseline = 0.24;
  int width = 640, height = 480;

  // Measurement of camera-frame point p; J (3x3) = d measurement / d p when given.
  Vec3 project(const Vec3& p, Mat3* J = nullptr) const {
    const double iz = 1.0 / p.z();
    const Vec3 m(fu * p.x() * iz + cu, fv * p.y() * iz + cv, fu * (p.x() - baseline) * iz + cu);
    if (J) {
      *J << fu * iz, 0.0, -fu * p.x() * iz * iz,  //
          0.0, fv * iz, -fv * p.y() * iz * iz,    //
          fu * iz, 0.0, -fu * (p.x() - baseline) * iz * iz;
    }
    return m;
  }
  bool visible(const Vec3& p) const {
    if (p.z() < 1.0) return false;
    const Vec3 m = project(p);
    return m.x() >= 0 && m.x() < width && m.y() >= 0 && m.y() < height && m.z() >= 0;
  }
};

// Stereo reprojection error r = project(T p) − measured and its Jacobians for the left
// perturbation of T (3x6: d(T p)/dδ = [I, −(T p)^]) and for p (3x3: C). False behind the camera.
inline bool stereo_error(const StereoCamera& cam, const Mat4& T, const Vec3& p,
                         const Vec3& measured, Vec3& r, Eigen::Matrix<double, 3, 6>* J_pose,
                         Mat3* J_point) {
  const Vec3 pc = T.topLeftCorner<3, 3>() * p + T.topRightCorner<3, 1>();
  if (pc.z() <= 1e-3) return false;
  Mat3 Jp;
  r = cam.project(pc, &Jp) - measured;
  if (J_pose) {
    J_pose->leftCols<3>() = Jp;
    J_pose->rightCols<3>() = -Jp * lie::so3_hat(pc);
  }
  if (J_point) *J_point = Jp * T.topLeftCorner<3, 3>();
  return true;
}

// GNSS-style prior e = ln(T̂ T⁻¹)^∨ and de/dδ.
inline Vec6 prior_error(const Mat4& T_prior, const Mat4& T, Mat6* J) {
  const Vec6 e = lie::se3_log(T_prior * lie::se3_inverse(T));
  if (J) *J = -lie::se3_left_jacobian_inv(-e);
  return e;
}

constexpr double kDcsK = 2.0;  // DESIGN.md section 5
constexpr double kPixelSigma = 1.0;

struct LocalizationProblem {
  StereoCamera cam;
  Mat4 T_true, T_start, T_prior;
  Mat6 prior_sqrt_info;  // L, LᵀL = Σ⁻¹; ξ = [ρ; φ]
  std::vector<Vec3> landmarks_m;
  std::vector<Vec3> measurements;
};

inline LocalizationProblem make_localization(unsigned seed, int landmarks = 300,
                                             double outlier_fraction = 0.1) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  LocalizationProblem p;
  Vec6 xi_true;
  xi_true << 0.6, -0.05, 1.2, 0.01, 0.08, -0.02;  // mostly in-plane offset and heading
  p.T_true = lie::se3_exp(xi_true);
  Vec6 d;
  d << 0.3, 0.1, 0.3, 0.02, 0.05, 0.02;  // start: VO prior carried forward, ~0.3 m / 3° off
  p.T_start = lie::se3_exp(d) * p.T_true;
  // Planar prior: the true pose with noise on x, z (ground plane: camera x right, z forward) and
  // heading; roll, pitch and height are not observed by GNSS (liberal covariance).
  Vec6 n;
  n << 0.3 * g(rng), 0.0, 0.3 * g(rng), 0.0, 0.03 * g(rng), 0.0;
  p.T_prior = lie::se3_exp(n) * p.T_true;
  const Vec6 sigma(0.5, 10.0, 0.5, 1.0, 0.05, 1.0);
  p.prior_sqrt_info = sigma.cwiseInverse().asDiagonal();
  const Mat4 T_mq = lie::se3_inverse(p.T_true);
  while (static_cast<int>(p.landmarks_m.size()) < landmarks) {
    const Vec3 pq(-8.0 + 16.0 * u(rng), -3.0 + 6.0 * u(rng), 3.0 + 27.0 * u(rng));
    if (!p.cam.visible(pq)) continue;
    p.landmarks_m.push_back(T_mq.topLeftCorner<3, 3>() * pq + T_mq.topRightCorner<3, 1>());
    Vec3 m = p.cam.project(pq) + kPixelSigma * Vec3(g(rng), g(rng), g(rng));
    if (u(rng) < outlier_fraction) {  // a wrong match: anywhere on the row band, any disparity
      m.x() = p.cam.width * u(rng);
      m.y() += 20.0 * g(rng);
      m.z() = m.x() - 60.0 * u(rng);
    }
    p.measurements.push_back(m);
  }
  return p;
}

struct Observation {
  int pose;
  int landmark;
  Vec3 measured;
};

struct WindowBaProblem {
  StereoCamera cam;
  std::vector<Mat4> T_true, T_start;  // T_cw per keyframe
  std::vector<Vec3> p_true, p_start;  // world landmarks
  std::vector<Observation> observations;
};

// Keyframes 1 m apart along z with small turns; landmarks seen by runs of 3..7 keyframes.
// pixel_noise 0 gives noise-free measurements (the solution is then the truth).
inline WindowBaProblem make_window_ba(unsigned seed, int poses = 10, int landmarks = 2000,
                                      double pixel_noise = kPixelSigma, double pose_offset = 0.05,
                                      double point_offset = 0.2) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  WindowBaProblem p;
  for (int i = 0; i < poses; ++i) {
    const Mat3 C = lie::so3_exp(Vec3(0.01 * g(rng), 0.03 * std::sin(0.5 * i), 0.01 * g(rng)));
    const Vec3 center(0.2 * std::sin(0.3 * i), 0.02 * g(rng), 1.0 * i);
    p.T_true.push_back(lie::se3_from(C, -C * center));  // T_cw: world into camera
    Vec6 d = Vec6::Zero();
    if (i > 0) {
      for (int k = 0; k < 3; ++k) d(k) = pose_offset * g(rng);
      for (int k = 3; k < 6; ++k) d(k) = 0.2 * pose_offset * g(rng);
    }
    p.T_start.push_back(lie::se3_exp(d) * p.T_true.back());
  }
  while (static_cast<int>(p.p_true.size()) < landmarks) {
    const int run = 3 + static_cast<int>(rng() % 5);
    const int first = static_cast<int>(rng() % std::max(1, poses - run + 1));
    const int last = std::min(poses - 1, first + run - 1);
    const Vec3 pc(-10.0 + 20.0 * u(rng), -3.0 + 6.0 * u(rng), 4.0 + 30.0 * u(rng));
    const Mat4 T_wc = lie::se3_inverse(p.T_true[first]);
    const Vec3 pw = T_wc.topLeftCorner<3, 3>() * pc + T_wc.topRightCorner<3, 1>();
    bool seen = true;
    for (int i = first; i <= last && seen; ++i) {
      seen = p.cam.visible(p.T_true[i].topLeftCorner<3, 3>() * pw +
                           p.T_true[i].topRightCorner<3, 1>());
    }
    if (!seen) continue;
    const int id = static_cast<int>(p.p_true.size());
    p.p_true.push_back(pw);
    p.p_start.push_back(pw + point_offset * Vec3(g(rng), g(rng), g(rng)));
    for (int i = first; i <= last; ++i) {
      const Vec3 pc_i = p.T_true[i].topLeftCorner<3, 3>() * pw + p.T_true[i].topRightCorner<3, 1>();
      p.observations.push_back(
          {i, id, p.cam.project(pc_i) + pixel_noise * Vec3(g(rng), g(rng), g(rng))});
    }
  }
  return p;
}

}  // namespace relazy::bench
