// Analytic Jacobians of the provided cost terms against central differences through the
// variables' own manifold perturbation (left perturbation for poses).
#include <gtest/gtest.h>

#include <random>

#include "estimator/solver/pose_costs.hpp"
#include "estimator/solver/stereo_cost.hpp"
#include "tests/estimator/solver/test_problems.hpp"

namespace relazy::solver {
namespace {

using lie::Mat3;
using lie::Mat4;
using lie::Mat6;
using lie::Vec3;

double max_abs(const Eigen::MatrixXd& m) {
  return m.cwiseAbs().maxCoeff();
}

TEST(StereoCamera, ProjectsRectifiedStereoAndRejectsPointsBehind) {
  const StereoCamera cam = test::test_camera();
  Vec3 uvu;
  ASSERT_TRUE(cam.project(Vec3(1.0, -0.5, 4.0), &uvu));
  EXPECT_NEAR(uvu(0), 480.0 * 0.25 + 320.0, 1e-12);
  EXPECT_NEAR(uvu(1), 480.0 * -0.125 + 240.0, 1e-12);
  EXPECT_NEAR(uvu(2), 480.0 * (1.0 - 0.24) / 4.0 + 320.0, 1e-12);
  // Disparity u_l - u_r = fx b / z.
  EXPECT_NEAR(uvu(0) - uvu(2), 480.0 * 0.24 / 4.0, 1e-12);
  EXPECT_FALSE(cam.project(Vec3(1.0, 0.0, -2.0), &uvu));
  EXPECT_FALSE(cam.project(Vec3(1.0, 0.0, 0.0), &uvu));
}

TEST(StereoReprojectionCost, JacobiansMatchCentralDifferences) {
  std::mt19937 rng(1);
  const StereoCamera cam = test::test_camera();
  for (int trial = 0; trial < 50; ++trial) {
    const Mat4 T = lie::se3_exp(test::random_twist(rng, 2.0, 0.8));
    const Vec3 p = test::random_landmarks(rng, T, 1, 1.0, 30.0)[0];
    PoseVar pose(T);
    PointVar point(p);
    StereoReprojectionCost term(&pose, &point, cam, Vec3(300, 200, 280), Mat3::Identity());
    StereoReprojectionCost::Residual r;
    StereoReprojectionCost::Jacobians J;
    ASSERT_TRUE(term.evaluate(r, &J));
    const auto Jn = test::numeric_jacobians(term);
    const double scale = 1.0 + max_abs(std::get<0>(J));
    EXPECT_LT(max_abs(std::get<0>(J) - std::get<0>(Jn)), 1e-6 * scale);
    EXPECT_LT(max_abs(std::get<1>(J) - std::get<1>(Jn)), 1e-6 * scale);
    // Residual is measurement - prediction.
    EXPECT_LT(max_abs(r - (Vec3(300, 200, 280) - test::project_world(cam, T, p))), 1e-9);

    StereoLandmarkCost fixed(&pose, p, cam, Vec3(300, 200, 280), Mat3::Identity());
    StereoLandmarkCost::Residual rf;
    StereoLandmarkCost::Jacobians Jf;
    ASSERT_TRUE(fixed.evaluate(rf, &Jf));
    EXPECT_LT(max_abs(rf - r), 1e-12);
    EXPECT_LT(max_abs(std::get<0>(Jf) - std::get<0>(J)), 1e-12);
  }
}

TEST(StereoRelayLandmarkCost, JacobiansMatchCentralDifferencesAndIdentityIsTheFixedCost) {
  std::mt19937 rng(4);
  const StereoCamera cam = test::test_camera();
  for (int trial = 0; trial < 50; ++trial) {
    const Mat4 T = lie::se3_exp(test::random_twist(rng, 2.0, 0.8));
    const Vec3 p = test::random_landmarks(rng, T, 1, 1.0, 30.0)[0];
    // A correction near identity (what the solver moves it to): a few cm, a few mrad.
    const Mat4 E = lie::se3_exp(test::random_twist(rng, 0.05, 0.005));
    PoseVar pose(T), corr(E);
    StereoRelayLandmarkCost term(&pose, &corr, p, cam, Vec3(300, 200, 280), Mat3::Identity());
    StereoRelayLandmarkCost::Residual r;
    StereoRelayLandmarkCost::Jacobians J;
    if (!term.evaluate(r, &J)) continue;  // the correction moved it behind the camera
    // r = y - project(T E p).
    const Vec3 pe = E.topLeftCorner<3, 3>() * p + E.topRightCorner<3, 1>();
    EXPECT_LT(max_abs(r - (Vec3(300, 200, 280) - test::project_world(cam, T, pe))), 1e-9);
    const auto Jn = test::numeric_jacobians(term);
    const double scale = 1.0 + max_abs(std::get<0>(J)) + max_abs(std::get<1>(J));
    EXPECT_LT(max_abs(std::get<0>(J) - std::get<0>(Jn)), 1e-6 * scale);
    EXPECT_LT(max_abs(std::get<1>(J) - std::get<1>(Jn)), 1e-6 * scale);
    // With E = identity the pose part is StereoLandmarkCost's.
    corr.set_value(Mat4::Identity());
    ASSERT_TRUE(term.evaluate(r, &J));
    StereoLandmarkCost fixed(&pose, p, cam, Vec3(300, 200, 280), Mat3::Identity());
    StereoLandmarkCost::Residual rf;
    StereoLandmarkCost::Jacobians Jf;
    ASSERT_TRUE(fixed.evaluate(rf, &Jf));
    EXPECT_LT(max_abs(rf - r), 1e-12);
    EXPECT_LT(max_abs(std::get<0>(Jf) - std::get<0>(J)), 1e-12);
  }
}

TEST(PosePriorCost, JacobianMatchesCentralDifferences) {
  std::mt19937 rng(2);
  for (int trial = 0; trial < 50; ++trial) {
    const Mat4 T = lie::se3_exp(test::random_twist(rng, 3.0, 1.0));
    const Mat4 M = lie::se3_exp(test::random_twist(rng, 0.5, 0.6)) * T;
    PoseVar pose(T);
    PosePriorCost term(&pose, M, Mat6::Identity());
    PosePriorCost::Residual r;
    PosePriorCost::Jacobians J;
    ASSERT_TRUE(term.evaluate(r, &J));
    EXPECT_LT(max_abs(std::get<0>(J) - std::get<0>(test::numeric_jacobians(term))), 1e-7);
  }
}

TEST(RelativePoseCost, JacobiansMatchCentralDifferences) {
  std::mt19937 rng(3);
  for (int trial = 0; trial < 50; ++trial) {
    const Mat4 Ta = lie::se3_exp(test::random_twist(rng, 3.0, 1.0));
    const Mat4 Tb = lie::se3_exp(test::random_twist(rng, 3.0, 1.0));
    const Mat4 M = lie::se3_exp(test::random_twist(rng, 0.3, 0.3)) * Ta * lie::se3_inverse(Tb);
    PoseVar a(Ta), b(Tb);
    RelativePoseCost term(&a, &b, M, Mat6::Identity());
    RelativePoseCost::Residual r;
    RelativePoseCost::Jacobians J;
    ASSERT_TRUE(term.evaluate(r, &J));
    const auto Jn = test::numeric_jacobians(term);
    const double scale = 1.0 + max_abs(std::get<1>(J));
    EXPECT_LT(max_abs(std::get<0>(J) - std::get<0>(Jn)), 1e-6 * scale);
    EXPECT_LT(max_abs(std::get<1>(J) - std::get<1>(Jn)), 1e-6 * scale);
  }
}

TEST(SizedCostTerm, RejectsMismatchedOrRepeatedVariables) {
  PoseVar a, b;
  PointVar p;
  const Mat6 I = Mat6::Identity();
  EXPECT_TRUE(RelativePoseCost(&a, &b, Mat4::Identity(), I).valid());
  EXPECT_FALSE(RelativePoseCost(&a, &a, Mat4::Identity(), I).valid());
  EXPECT_FALSE(PosePriorCost(nullptr, Mat4::Identity(), I).valid());
}

}  // namespace
}  // namespace relazy::solver
