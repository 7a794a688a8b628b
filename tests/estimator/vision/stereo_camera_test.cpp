#include "estimator/vision/stereo_camera.hpp"

#include <gtest/gtest.h>

namespace relazy::vision {
namespace {

// The seven-number constructor (used as StereoCamera{fx, fy, cx, cy, b, w, h} across the code)
// must put every number in its field, and leave the solver model's min_depth at its default.
TEST(VisionStereoCamera, ConstructorKeepsFieldOrder) {
  const StereoCamera c{707.1, 707.2, 601.9, 183.1, 0.537, 1226, 370};
  EXPECT_EQ(c.fx, 707.1);
  EXPECT_EQ(c.fy, 707.2);
  EXPECT_EQ(c.cx, 601.9);
  EXPECT_EQ(c.cy, 183.1);
  EXPECT_EQ(c.baseline_m, 0.537);
  EXPECT_EQ(c.width, 1226);
  EXPECT_EQ(c.height, 370);
  EXPECT_EQ(c.min_depth, solver::StereoCamera{}.min_depth);
  EXPECT_TRUE(c.valid());
  EXPECT_FALSE(StereoCamera{}.valid());
}

// Closed form of the rectified stereo projection, written out here independently, and central
// differences for its Jacobian.
TEST(VisionStereoCamera, ProjectsAsTheClosedFormWithItsJacobian) {
  const StereoCamera c{700.0, 690.0, 600.0, 180.0, 0.5, 1226, 370};
  const Vec3 p(1.3, -0.4, 9.0);
  const Vec3 m = stereo_project(c, p);
  EXPECT_NEAR(m(0), 700.0 * 1.3 / 9.0 + 600.0, 1e-12);
  EXPECT_NEAR(m(1), 690.0 * -0.4 / 9.0 + 180.0, 1e-12);
  EXPECT_NEAR(m(2), 700.0 * (1.3 - 0.5) / 9.0 + 600.0, 1e-12);
  EXPECT_NEAR(m(0) - m(2), 700.0 * 0.5 / 9.0, 1e-12);  // disparity f b / z
  const Mat3 J = stereo_project_jacobian(c, p);
  const double h = 1e-6;
  for (int k = 0; k < 3; ++k) {
    const Vec3 d = Vec3::Unit(k) * h;
    const Vec3 num = (stereo_project(c, p + d) - stereo_project(c, p - d)) / (2.0 * h);
    EXPECT_LT((J.col(k) - num).norm(), 1e-6) << "column " << k;
  }
  // The solver's checked projection is the same model.
  Vec3 uvu;
  Mat3 Js;
  ASSERT_TRUE(c.project(p, &uvu, &Js));
  EXPECT_EQ(uvu, m);
  EXPECT_EQ(Js, J);
  EXPECT_FALSE(c.project(Vec3(1.0, 0.0, -2.0), &uvu));
}

}  // namespace
}  // namespace relazy::vision
