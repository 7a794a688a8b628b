#include "estimator/vision/stereo_ransac.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <random>

#include "estimator/vision/triangulation.hpp"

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

Mat4 make_T(const Vec3& axis_angle, const Vec3& t) {
  Mat4 T = Mat4::Identity();
  const double a = axis_angle.norm();
  if (a > 0) T.topLeftCorner<3, 3>() = Eigen::AngleAxisd(a, axis_angle / a).toRotationMatrix();
  T.topRightCorner<3, 1>() = t;
  return T;
}

double rotation_angle(const Mat3& R) {
  return std::acos(std::clamp((R.trace() - 1.0) / 2.0, -1.0, 1.0));
}

TEST(AlignRigid, RecoversExactTransform) {
  const Mat4 T = make_T(Vec3(0.1, -0.3, 0.2), Vec3(0.5, -1.0, 2.0));
  Vec3 a[5] = {{1, 2, 3}, {-1, 0, 5}, {2, -2, 8}, {0, 1, 12}, {4, 1, 6}};
  Vec3 b[5];
  for (int i = 0; i < 5; ++i) b[i] = T.topLeftCorner<3, 3>() * a[i] + T.topRightCorner<3, 1>();
  const auto est = align_rigid(a, b, nullptr, 5);
  ASSERT_TRUE(est.has_value());
  EXPECT_LT((*est - T).norm(), 1e-9);
}

TEST(AlignRigid, RefusesCollinearPoints) {
  Vec3 a[3] = {{0, 0, 1}, {0, 0, 2}, {0, 0, 3}};
  EXPECT_FALSE(align_rigid(a, a, nullptr, 3).has_value());
}

// 300 landmarks seen from a keyframe; the current frame moved 1.1 m forward and turned 4 degrees.
// 35 % of the correspondences are gross outliers (random other points). RANSAC must find the
// motion to within the pixel noise and flag the outliers.
TEST(StereoRansac, FindsMotionDespiteOutliers) {
  const StereoCamera cam = kitti_like();
  const Mat4 T_ck = make_T(Vec3(0.0, 4.0 * M_PI / 180.0, 0.0), Vec3(0.05, -0.02, -1.1));
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> ux(-8.0, 8.0), uy(-2.0, 2.0), uz(4.0, 40.0);
  std::normal_distribution<double> px(0.0, 0.5);
  std::bernoulli_distribution outlier(0.35);

  const int n = 300;
  std::vector<Vec3> p_k(n), p_c(n), m_c(n);
  std::vector<int> is_outlier(n);
  int made = 0;
  while (made < n) {
    const Vec3 pk(ux(rng), uy(rng), uz(rng));
    Vec3 pc = T_ck.topLeftCorner<3, 3>() * pk + T_ck.topRightCorner<3, 1>();
    const bool out = outlier(rng);
    if (out) pc = Vec3(ux(rng), uy(rng), uz(rng));
    if (pc.z() < 2.0) continue;
    const Vec3 m = stereo_project(cam, pc) + Vec3(px(rng), px(rng), px(rng));
    const auto tri = triangulate(cam, m, 0.5);
    if (!tri) continue;
    p_k[made] = pk;
    p_c[made] = tri->p_c;
    m_c[made] = m;
    is_outlier[made] = out;
    ++made;
  }

  StereoRansac ransac(RansacConfig{}, cam, n);
  std::vector<std::uint8_t> inlier(n);
  const RansacResult r = ransac.run(p_k.data(), p_c.data(), m_c.data(), n, 1234, inlier.data());
  ASSERT_TRUE(r.ok);
  const Mat4 dT = r.T_ck * T_ck.inverse();
  const Vec3 dt = dT.topRightCorner<3, 1>();
  EXPECT_LT(dt.norm(), 0.05);
  const Mat3 dR = dT.topLeftCorner<3, 3>();
  EXPECT_LT(rotation_angle(dR), 0.2 * M_PI / 180.0);
  int true_in = 0, flagged_out_as_in = 0, missed_in = 0;
  for (int i = 0; i < n; ++i) {
    true_in += !is_outlier[i];
    if (is_outlier[i] && inlier[i]) ++flagged_out_as_in;
    if (!is_outlier[i] && !inlier[i]) ++missed_in;
  }
  std::printf("true inliers %d, missed %d, outliers accepted %d, iterations %d\n", true_in,
              missed_in, flagged_out_as_in, r.iterations);
  EXPECT_EQ(flagged_out_as_in, 0);
  // The 3D-3D model is fitted to triangulated points whose depth noise grows with z^2, so it is
  // not reprojection-optimal: some far inliers fall outside the 2 px gate until the solver's
  // reprojection refinement (visual_odometry.cpp) re-admits them.
  EXPECT_LT(missed_in, true_in / 4);
  EXPECT_EQ(r.inliers, true_in - missed_in);

  // Same seed, same answer (replay determinism); the model is bit-identical.
  std::vector<std::uint8_t> inlier2(n);
  const RansacResult r2 = ransac.run(p_k.data(), p_c.data(), m_c.data(), n, 1234, inlier2.data());
  EXPECT_EQ(r2.inliers, r.inliers);
  EXPECT_EQ(r2.iterations, r.iterations);
  EXPECT_TRUE((r2.T_ck.array() == r.T_ck.array()).all());
  EXPECT_EQ(inlier2, inlier);
}

TEST(StereoRansac, FailsOnPureNoise) {
  const StereoCamera cam = kitti_like();
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> ux(-8.0, 8.0), uy(-2.0, 2.0), uz(4.0, 40.0);
  const int n = 100;
  std::vector<Vec3> p_k(n), p_c(n), m_c(n);
  for (int i = 0; i < n; ++i) {
    p_k[i] = Vec3(ux(rng), uy(rng), uz(rng));
    p_c[i] = Vec3(ux(rng), uy(rng), uz(rng));
    m_c[i] = stereo_project(cam, p_c[i]);
  }
  StereoRansac ransac(RansacConfig{}, cam, n);
  std::vector<std::uint8_t> inlier(n);
  EXPECT_FALSE(ransac.run(p_k.data(), p_c.data(), m_c.data(), n, 1, inlier.data()).ok);
}

}  // namespace
}  // namespace relazy::vision
