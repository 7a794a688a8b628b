// Robust losses against their closed forms and against numerical derivatives (the IRLS weight
// must equal rho'(u) / u for the gradient to be exact).
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "estimator/solver/loss.hpp"

namespace relazy::solver {
namespace {

std::vector<RobustLoss> all_losses(double k) {
  return {RobustLoss::l2(), RobustLoss::huber(k), RobustLoss::cauchy(k),
          RobustLoss::geman_mcclure(k), RobustLoss::dcs(k)};
}

TEST(RobustLoss, WeightIsDerivativeOverU) {
  for (double k : {0.5, 1.0, 2.0, 5.0}) {
    for (const RobustLoss& loss : all_losses(k)) {
      for (double u : {1e-3, 0.1, 0.7, 0.99 * k, 1.01 * k, 2.0 * k, 3.7, 10.0, 100.0}) {
        const double h = 1e-6 * std::max(1.0, u);
        const double d = (loss.cost((u + h) * (u + h)) - loss.cost((u - h) * (u - h))) / (2 * h);
        EXPECT_NEAR(loss.weight(u * u), d / u, 1e-6 * std::max(1.0, d / u))
            << "kind " << static_cast<int>(loss.kind()) << " k " << k << " u " << u;
      }
    }
  }
}

TEST(RobustLoss, AllBehaveLikeL2NearZero) {
  for (const RobustLoss& loss : all_losses(2.0)) {
    const double u = 1e-4;
    EXPECT_NEAR(loss.cost(u * u), 0.5 * u * u, 1e-16);
    EXPECT_NEAR(loss.weight(u * u), 1.0, 1e-8);
  }
}

TEST(RobustLoss, ClosedForms) {
  const double k = 1.5, u = 4.0, u2 = u * u, k2 = k * k;
  EXPECT_DOUBLE_EQ(RobustLoss::l2().cost(u2), 8.0);
  EXPECT_DOUBLE_EQ(RobustLoss::huber(k).cost(u2), k * (u - 0.5 * k));
  EXPECT_DOUBLE_EQ(RobustLoss::huber(k).cost(1.0), 0.5);
  EXPECT_DOUBLE_EQ(RobustLoss::huber(k).weight(u2), k / u);
  EXPECT_DOUBLE_EQ(RobustLoss::cauchy(k).cost(u2), 0.5 * k2 * std::log(1 + u2 / k2));
  EXPECT_DOUBLE_EQ(RobustLoss::cauchy(k).weight(u2), 1.0 / (1 + u2 / k2));
  EXPECT_DOUBLE_EQ(RobustLoss::geman_mcclure(k).cost(u2), 0.5 * k2 * u2 / (k2 + u2));
  EXPECT_DOUBLE_EQ(RobustLoss::geman_mcclure(k).weight(u2), k2 * k2 / ((k2 + u2) * (k2 + u2)));
}

TEST(RobustLoss, DcsIsTheCorrectedFormContinuousAndBounded) {
  const RobustLoss dcs = RobustLoss::dcs();
  EXPECT_DOUBLE_EQ(dcs.k(), 2.0);  // default k = 2 (DESIGN.md section 5)
  const double k = 2.0, k2 = 4.0;
  // Inside: L2.
  EXPECT_DOUBLE_EQ(dcs.cost(1.0), 0.5);
  EXPECT_DOUBLE_EQ(dcs.weight(3.9), 1.0);
  // Beyond: 2k^2 u^2 / (k^2 + u^2) - k^2 / 2 and weight 4k^4 / (k^2 + u^2)^2.
  for (double u : {2.5, 3.0, 10.0, 1e3}) {
    const double u2 = u * u;
    EXPECT_NEAR(dcs.cost(u2), 2 * k2 * u2 / (k2 + u2) - 0.5 * k2, 1e-12);
    EXPECT_NEAR(dcs.weight(u2), 4 * k2 * k2 / ((k2 + u2) * (k2 + u2)), 1e-15);
  }
  // Continuous in value and weight at u = k.
  const double eps = 1e-9;
  EXPECT_NEAR(dcs.cost((k - eps) * (k - eps)), dcs.cost((k + eps) * (k + eps)), 1e-8);
  EXPECT_NEAR(dcs.cost(k2), 0.5 * k2, 1e-15);
  EXPECT_NEAR(dcs.weight((k - eps) * (k - eps)), dcs.weight((k + eps) * (k + eps)), 1e-8);
  // Bounded by 3k^2/2, non-negative and non-decreasing (the paper's misprint, with -u^2/2 as the
  // last term, goes negative: at u = 10 it would be about -42.5).
  double prev = 0.0;
  for (double u = 0.0; u < 1e4; u = u * 1.1 + 0.01) {
    const double c = dcs.cost(u * u);
    EXPECT_GE(c, prev - 1e-12);
    EXPECT_LT(c, 1.5 * k2);
    EXPECT_GE(c, 0.0);
    prev = c;
  }
  EXPECT_NEAR(dcs.cost(1e12), 1.5 * k2, 1e-9);
  const double misprint_at_10 = 2 * k2 * 100 / (k2 + 100) - 0.5 * 100;
  EXPECT_LT(misprint_at_10, 0.0);
  EXPECT_GT(dcs.cost(100), 0.0);
}

}  // namespace
}  // namespace relazy::solver
