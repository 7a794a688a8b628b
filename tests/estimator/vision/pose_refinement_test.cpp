#include "estimator/vision/pose_refinement.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <random>
#include <vector>

#include "estimator/vision/triangulation.hpp"

namespace relazy::vision {
namespace {

StereoCamera kitti_like() {
  StereoCamera c;
  c.fx = c.fy = 707.0912;
  c.cx = 601.8873;
  c.cy = 183.1104;
  c.baseline_m = 0.5371;
  c.width = 1226;
  c.height = 370;
  return c;
}

// Through relazy's solver (Dogleg, DCS). Noisy stereo observations of triangulated keyframe
// landmarks, 20 % gross outliers (wrong matches 10-50 px off), a start 0.3 m and 2 degrees off: the
// refined pose must be at the noise level, and the covariance must predict the spread of the
// estimate over independent trials (Monte Carlo).
TEST(PoseRefinement, RecoversPoseAndCalibratedCovariance) {
  const StereoCamera cam = kitti_like();
  lie::Vec6 xi_true;
  xi_true << 0.05, -0.03, -1.2, 0.004, 0.03, -0.01;
  const lie::Mat4 T_true = lie::se3_exp(xi_true);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> ux(-10.0, 10.0), uy(-2.0, 1.5), uz(4.0, 50.0);
  std::normal_distribution<double> px(0.0, 1.0);
  std::bernoulli_distribution outlier(0.2);
  std::uniform_real_distribution<double> gross(10.0, 50.0);
  const double sigma = 0.5;
  const int n = 250, trials = 200;

  PoseRefiner refiner(cam, n, sigma, 2.0, 20);
  std::vector<lie::Vec6> errors;
  lie::Mat6 mean_cov = lie::Mat6::Zero();
  for (int trial = 0; trial < trials; ++trial) {
    std::vector<Vec3> p_k, m_c;
    std::vector<Mat3> cov_k;
    while (static_cast<int>(p_k.size()) < n) {
      const Vec3 p(ux(rng), uy(rng), uz(rng));
      const Vec3 mk = stereo_project(cam, p) + sigma * Vec3(px(rng), px(rng), px(rng));
      const auto tri = triangulate(cam, mk, sigma);
      if (!tri) continue;
      const Vec3 pc = T_true.topLeftCorner<3, 3>() * p + T_true.topRightCorner<3, 1>();
      if (pc.z() < 1.0) continue;
      Vec3 mc = stereo_project(cam, pc) + sigma * Vec3(px(rng), px(rng), px(rng));
      if (outlier(rng)) {  // a wrong match: 10-50 px away in a random direction
        const Vec3 dir = Vec3(px(rng), px(rng), px(rng)).normalized();
        mc += gross(rng) * dir;
      }
      p_k.push_back(tri->p_c);
      cov_k.push_back(tri->cov_c);
      m_c.push_back(mc);
    }
    lie::Vec6 off;
    off << 0.2, -0.1, 0.2, 0.02, -0.02, 0.01;
    std::vector<double> chi2(n);
    const auto r = refiner.refine(lie::se3_exp(off) * T_true, p_k.data(), cov_k.data(), m_c.data(),
                                  nullptr, n, chi2.data());
    ASSERT_TRUE(r.ok);
    errors.push_back(lie::se3_log(r.T * lie::se3_inverse(T_true)));
    mean_cov += r.cov / trials;
  }
  lie::Mat6 emp = lie::Mat6::Zero();
  for (const auto& e : errors) emp += e * e.transpose() / trials;
  for (int k = 0; k < 6; ++k) {
    // Sampling error of a variance from 200 trials is ~10 %; robust weights and outliers add a
    // little more. The estimate must be unbiased and the covariance neither over- nor
    // under-confident by more than 35 %.
    EXPECT_NEAR(std::sqrt(emp(k, k)), std::sqrt(mean_cov(k, k)), 0.35 * std::sqrt(mean_cov(k, k)))
        << "axis " << k;
  }
  EXPECT_LT(std::sqrt(mean_cov(2, 2)), 0.02);  // forward translation to ~cm
}

}  // namespace
}  // namespace relazy::vision
