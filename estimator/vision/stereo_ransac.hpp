#pragma once
// Closed-form 3D-3D rigid alignment and RANSAC over 3-point stereo correspondences.
//
// align_rigid(): the rotation R and translation t minimising sum w_i |b_i - (R a_i + t)|^2
// (Umeyama 1991 without scale; SVD of the 3x3 cross-covariance, reflection corrected). Returns
// the 4x4 transform T_ba (maps points of frame a into frame b), or nullopt for a degenerate set.
//
// StereoRansac: landmarks p_k in a keyframe k, matched to stereo measurements m_c (u_l, v, u_r)
// and triangulated points p_c of the current frame c. Each hypothesis aligns 3 random
// correspondences (p_k -> p_c); a correspondence is an inlier when the landmark reprojects into
// the current stereo pair within inlier_px (Euclidean norm of the 3-vector residual). The best
// hypothesis is refit on its inliers. Sampling uses a seeded splitmix64 stream: the same inputs
// and seed give the same result on every machine (replay is deterministic). No heap allocation
// after construction.
#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <vector>

#include "estimator/vision/stereo_camera.hpp"

namespace relazy::vision {

using Mat4 = Eigen::Matrix4d;

std::optional<Mat4> align_rigid(const Vec3* a, const Vec3* b, const double* w, int n);

struct RansacConfig {
  int max_iterations = 200;
  int min_iterations = 20;
  double inlier_px = 2.0;
  double confidence = 0.999;
  int min_inliers = 12;
};

struct RansacResult {
  Mat4 T_ck = Mat4::Identity();
  int inliers = 0;
  int iterations = 0;
  bool ok = false;
};

class StereoRansac {
 public:
  StereoRansac(const RansacConfig& config, const StereoCamera& camera, int max_correspondences);

  // inlier[i] is set to 1 for inliers of the returned model, else 0.
  RansacResult run(const Vec3* p_k, const Vec3* p_c, const Vec3* m_c, int n, std::uint64_t seed,
                   std::uint8_t* inlier);

  const RansacConfig& config() const { return config_; }

 private:
  int count_inliers(const Mat4& T, const Vec3* p_k, const Vec3* m_c, int n,
                    std::uint8_t* mask) const;

  RansacConfig config_;
  StereoCamera camera_;
  std::vector<std::uint8_t> mask_;
  std::vector<Vec3> a_, b_;
  std::vector<double> w_;
};

}  // namespace relazy::vision
