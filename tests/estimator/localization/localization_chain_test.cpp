// LocalizationChain: T_qm carried between localizations. A non-finite VO edge used to make the
// chain NaN for good (the localizer refuses a non-finite prior, so no later vision or GNSS match
// could repair it and the robot stayed stopped); now it is refused, the estimate becomes
// uncertain (unsafe), and the next localization brings it back.
#include "estimator/localization/localization_chain.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "estimator/localization/repeat_localizer.hpp"

namespace relazy::localization {
namespace {

lie::Mat6 diag6(double pos_var, double rot_var) {
  lie::Mat6 c = lie::Mat6::Zero();
  c.diagonal() << pos_var, pos_var, pos_var, rot_var, rot_var, rot_var;
  return c;
}

lie::Mat4 forward(double x) {
  lie::Mat4 T = lie::Mat4::Identity();
  T(0, 3) = x;
  return T;
}

TEST(LocalizationChain, ComposesFiniteEdges) {
  LocalizationChain chain;
  chain.reset(3, lie::Mat4::Identity(), diag6(1e-4, 1e-6));
  // q' is 0.5 m ahead of q: T_{q'q} has translation -0.5 along x.
  EXPECT_TRUE(chain.propagate({forward(-0.5), diag6(1e-4, 1e-6)}));
  EXPECT_NEAR(chain.T_qm()(0, 3), -0.5, 1e-12);
  EXPECT_NEAR(chain.cov()(0, 0), 2e-4, 1e-12);
  EXPECT_EQ(chain.refused(), 0u);
}

TEST(LocalizationChain, ANonFiniteEdgeIsRefusedMakesTheEstimateUnsafeAndALocalizationRepairsIt) {
  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  constexpr double kSafetyLimit = 0.5;  // safety.max_position_sigma_m's default
  LocalizationChain chain;
  chain.reset(3, forward(-0.2), diag6(1e-4, 1e-6));
  lie::Mat4 bad = forward(-0.5);
  bad(1, 3) = kNaN;
  EXPECT_FALSE(chain.propagate({bad, diag6(1e-4, 1e-6)}));
  lie::Mat6 bad_cov = diag6(1e-4, 1e-6);
  bad_cov(5, 5) = std::numeric_limits<double>::infinity();
  EXPECT_FALSE(chain.propagate({forward(-0.5), bad_cov}));
  EXPECT_EQ(chain.refused(), 2u);
  ASSERT_TRUE(chain.T_qm().allFinite());
  ASSERT_TRUE(chain.cov().allFinite());
  EXPECT_NEAR(chain.T_qm()(0, 3), -0.2, 1e-12) << "the pose stays where it was";
  EXPECT_GT(position_sigma(chain.cov()), kSafetyLimit) << "an unknown motion is not safe";

  // A non-finite localization is refused too; a finite one replaces the carried estimate.
  EXPECT_FALSE(chain.correct(bad, diag6(1e-4, 1e-6)));
  EXPECT_EQ(chain.refused(), 3u);
  EXPECT_TRUE(chain.correct(forward(-0.7), diag6(1e-4, 1e-6)));
  EXPECT_NEAR(chain.T_qm()(0, 3), -0.7, 1e-12);
  EXPECT_LT(position_sigma(chain.cov()), kSafetyLimit);
  // And it carries on from there.
  EXPECT_TRUE(chain.propagate({forward(-0.5), diag6(1e-4, 1e-6)}));
  EXPECT_NEAR(chain.T_qm()(0, 3), -1.2, 1e-12);
}

// What the repeat does with the refused edge's prior: the localizer, given the inflated prior
// and a GNSS path error near the truth, is pulled back to the truth and is safe again (the prior
// of a NaN chain would have stayed NaN and unsafe for ever).
TEST(LocalizationChain, TheInflatedPriorIsCorrectedByTheNextGnssTerm) {
  LocalizationChain chain;
  chain.reset(0, forward(-0.2), diag6(1e-4, 1e-6));
  lie::Mat4 bad = forward(-0.5);
  bad(0, 3) = std::numeric_limits<double>::quiet_NaN();
  chain.propagate({bad, diag6(1e-4, 1e-6)});

  LocalizerConfig lc;
  lc.gnss.sigma << 0.05, 0.05, 1.0, 0.2, 0.2, 0.05;
  RepeatLocalizer localizer(lc);
  gnss::PathError pe;
  pe.status = gnss::PathErrorStatus::ok;
  pe.T_qm = forward(-0.7);  // where the robot truly is after the unknown step
  pe.cov = Eigen::Matrix3d::Identity() * 1e-4;
  LocalizationInput in;
  in.T_qm_prior = chain.T_qm();
  in.cov_prior = chain.cov();
  in.gnss = &pe;
  const LocalizationResult r = localizer.localize(in);
  ASSERT_TRUE(chain.correct(r.T_qm, r.cov));
  EXPECT_NEAR(chain.T_qm()(0, 3), -0.7, 0.01);
  EXPECT_TRUE(r.safe);
  EXPECT_TRUE(r.gnss_used);
}

}  // namespace
}  // namespace relazy::localization
