#include "estimator/vision/triangulation.hpp"

#include <gtest/gtest.h>

#include <random>

namespace relazy::vision {
namespace {

StereoCamera kitti_like() {
  StereoCamera c;
  c.fx = 707.0912;
  c.fy = 707.0912;
  c.cx = 601.8873;
  c.cy = 183.1104;
  c.baseline_m = 0.5371;
  c.width = 1226;
  c.height = 370;
  return c;
}

TEST(Triangulation, InvertsStereoProjection) {
  const StereoCamera cam = kitti_like();
  for (const Vec3& p : {Vec3(1.0, -0.5, 4.0), Vec3(-7.0, 1.2, 25.0), Vec3(0.1, 0.0, 80.0)}) {
    const auto t = triangulate(cam, stereo_project(cam, p), 0.5);
    ASSERT_TRUE(t.has_value());
    EXPECT_LT((t->p_c - p).norm(), 1e-9 * p.norm());
  }
}

TEST(Triangulation, RejectsSmallDisparity) {
  const StereoCamera cam = kitti_like();
  EXPECT_FALSE(triangulate(cam, Vec3(600.0, 180.0, 599.95), 0.5, 0.1).has_value());
  EXPECT_FALSE(triangulate(cam, Vec3(600.0, 180.0, 601.0), 0.5, 0.1).has_value());  // negative
}

TEST(Triangulation, JacobianMatchesCentralDifferences) {
  const StereoCamera cam = kitti_like();
  const Vec3 m(700.0, 120.0, 660.0);
  const Mat3 J = triangulation_jacobian(cam, m);
  const double h = 1e-4;
  for (int k = 0; k < 3; ++k) {
    Vec3 mp = m, mm = m;
    mp(k) += h;
    mm(k) -= h;
    const Vec3 num = (triangulate(cam, mp, 1.0)->p_c - triangulate(cam, mm, 1.0)->p_c) / (2 * h);
    EXPECT_LT((J.col(k) - num).norm(), 1e-6 * std::max(1.0, num.norm())) << "column " << k;
  }
}

// The first-order covariance against a Monte Carlo estimate from noisy pixels. For a point at
// 10 m (disparity 38 px, relative disparity noise ~1.3 %) the linearisation error is far below
// the 5 % sampling tolerance used here (20000 samples: ~1 % standard error of a variance).
TEST(Triangulation, CovarianceMatchesMonteCarlo) {
  const StereoCamera cam = kitti_like();
  const Vec3 p(2.0, -1.0, 10.0);
  const Vec3 m = stereo_project(cam, p);
  const double sigma = 0.5;
  const auto t = triangulate(cam, m, sigma);
  ASSERT_TRUE(t.has_value());

  std::mt19937_64 rng(42);
  std::normal_distribution<double> noise(0.0, sigma);
  const int n = 20000;
  Vec3 mean = Vec3::Zero();
  Mat3 second = Mat3::Zero();
  for (int i = 0; i < n; ++i) {
    const Vec3 mn = m + Vec3(noise(rng), noise(rng), noise(rng));
    const Vec3 q = triangulate(cam, mn, sigma)->p_c;
    mean += q;
    second += q * q.transpose();
  }
  mean /= n;
  const Mat3 cov = second / n - mean * mean.transpose();
  for (int r = 0; r < 3; ++r) {
    EXPECT_NEAR(cov(r, r), t->cov_c(r, r), 0.05 * t->cov_c(r, r)) << "diagonal " << r;
  }
  // Depth and lateral position are correlated through the disparity.
  const double rho_mc = cov(0, 2) / std::sqrt(cov(0, 0) * cov(2, 2));
  const double rho = t->cov_c(0, 2) / std::sqrt(t->cov_c(0, 0) * t->cov_c(2, 2));
  EXPECT_NEAR(rho_mc, rho, 0.03);
  // Depth standard deviation of the textbook form z^2 / (f b) * sigma_d, sigma_d = sqrt(2) sigma.
  EXPECT_NEAR(std::sqrt(t->cov_c(2, 2)),
              p.z() * p.z() / (cam.fx * cam.baseline_m) * std::sqrt(2.0) * sigma, 1e-9);
}

}  // namespace
}  // namespace relazy::vision
