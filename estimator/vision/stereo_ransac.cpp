#include "estimator/vision/stereo_ransac.hpp"

#include <Eigen/LU>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <cstring>

namespace relazy::vision {
namespace {

std::uint64_t splitmix64(std::uint64_t& s) {
  std::uint64_t z = (s += 0x9e3779b97f4a7c15ULL);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

int uniform_index(std::uint64_t& s, int n) {
  return static_cast<int>(
      (static_cast<unsigned __int128>(splitmix64(s)) * static_cast<unsigned>(n)) >> 64);
}

}  // namespace

std::optional<Mat4> align_rigid(const Vec3* a, const Vec3* b, const double* w, int n) {
  if (n < 3) return std::nullopt;
  double wsum = 0.0;
  Vec3 ma = Vec3::Zero(), mb = Vec3::Zero();
  for (int i = 0; i < n; ++i) {
    const double wi = w ? w[i] : 1.0;
    wsum += wi;
    ma += wi * a[i];
    mb += wi * b[i];
  }
  if (!(wsum > 0.0)) return std::nullopt;
  ma /= wsum;
  mb /= wsum;
  Mat3 S = Mat3::Zero();
  for (int i = 0; i < n; ++i) {
    const double wi = w ? w[i] : 1.0;
    S += wi * (b[i] - mb) * (a[i] - ma).transpose();
  }
  Eigen::JacobiSVD<Mat3> svd(S, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Vec3 sv = svd.singularValues();
  // Collinear or coincident points leave the rotation about their line undetermined.
  if (!(sv(1) > 1e-9 * std::max(1.0, sv(0)))) return std::nullopt;
  Mat3 D = Mat3::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0.0) D(2, 2) = -1.0;
  const Mat3 R = svd.matrixU() * D * svd.matrixV().transpose();
  Mat4 T = Mat4::Identity();
  T.topLeftCorner<3, 3>() = R;
  T.topRightCorner<3, 1>() = mb - R * ma;
  return T;
}

StereoRansac::StereoRansac(const RansacConfig& config, const StereoCamera& camera,
                           int max_correspondences)
    : config_(config), camera_(camera) {
  const auto n = static_cast<std::size_t>(max_correspondences);
  mask_.resize(n);
  a_.resize(n);
  b_.resize(n);
  w_.resize(n);
}

int StereoRansac::count_inliers(const Mat4& T, const Vec3* p_k, const Vec3* m_c, int n,
                                std::uint8_t* mask) const {
  const Mat3 R = T.topLeftCorner<3, 3>();
  const Vec3 t = T.topRightCorner<3, 1>();
  const double thr2 = config_.inlier_px * config_.inlier_px;
  int count = 0;
  for (int i = 0; i < n; ++i) {
    const Vec3 p = R * p_k[i] + t;
    bool in = false;
    if (p.z() > 0.05) in = (stereo_project(camera_, p) - m_c[i]).squaredNorm() < thr2;
    mask[i] = in ? 1 : 0;
    count += in ? 1 : 0;
  }
  return count;
}

RansacResult StereoRansac::run(const Vec3* p_k, const Vec3* p_c, const Vec3* m_c, int n,
                               std::uint64_t seed, std::uint8_t* inlier) {
  RansacResult res;
  n = std::min(n, static_cast<int>(mask_.size()));
  std::memset(inlier, 0, static_cast<std::size_t>(std::max(n, 0)));
  if (n < 3) return res;
  std::uint64_t s = seed ^ 0xa0761d6478bd642fULL;
  int best = -1;
  int needed = config_.max_iterations;
  int it = 0;
  for (; it < needed && it < config_.max_iterations; ++it) {
    int idx[3];
    idx[0] = uniform_index(s, n);
    do idx[1] = uniform_index(s, n);
    while (idx[1] == idx[0]);
    do idx[2] = uniform_index(s, n);
    while (idx[2] == idx[0] || idx[2] == idx[1]);
    const Vec3 a[3] = {p_k[idx[0]], p_k[idx[1]], p_k[idx[2]]};
    const Vec3 b[3] = {p_c[idx[0]], p_c[idx[1]], p_c[idx[2]]};
    const auto T = align_rigid(a, b, nullptr, 3);
    if (!T) continue;
    const int c = count_inliers(*T, p_k, m_c, n, mask_.data());
    if (c > best) {
      best = c;
      res.T_ck = *T;
      std::memcpy(inlier, mask_.data(), static_cast<std::size_t>(n));
      // Adaptive stopping: iterations for `confidence` of one all-inlier sample.
      const double w = static_cast<double>(c) / n;
      const double p_fail = 1.0 - w * w * w;
      if (p_fail <= 1e-12) {
        needed = config_.min_iterations;
      } else {
        const double k = std::log(1.0 - config_.confidence) / std::log(p_fail);
        needed = std::max(config_.min_iterations, static_cast<int>(std::ceil(k)));
      }
    }
  }
  res.iterations = it;
  if (best < config_.min_inliers) return res;

  // Refit on the inliers (weights favour near points, whose triangulation is precise), twice.
  for (int round = 0; round < 2; ++round) {
    int m = 0;
    for (int i = 0; i < n; ++i) {
      if (!inlier[i]) continue;
      a_[static_cast<std::size_t>(m)] = p_k[i];
      b_[static_cast<std::size_t>(m)] = p_c[i];
      w_[static_cast<std::size_t>(m)] = 1.0 / (p_c[i].z() * p_c[i].z());
      ++m;
    }
    const auto T = align_rigid(a_.data(), b_.data(), w_.data(), m);
    if (!T) break;
    const int c = count_inliers(*T, p_k, m_c, n, mask_.data());
    if (c < best) break;
    best = c;
    res.T_ck = *T;
    std::memcpy(inlier, mask_.data(), static_cast<std::size_t>(n));
  }
  res.inliers = best;
  res.ok = true;
  return res;
}

}  // namespace relazy::vision
