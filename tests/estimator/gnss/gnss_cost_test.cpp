#include "estimator/gnss/gnss_cost.hpp"

#include <gtest/gtest.h>

#include <random>

#include "estimator/gnss/path_error.hpp"
#include "estimator/solver/dense_solver.hpp"
#include "estimator/solver/pose_costs.hpp"
#include "estimator/solver/problem.hpp"
#include "estimator/solver/solver.hpp"
#include "tests/support/alloc_counter.hpp"

namespace relazy::gnss {
namespace {

lie::Vec6 random_xi(std::mt19937_64& rng, double trans, double rot) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  lie::Vec6 xi;
  for (int i = 0; i < 3; ++i) xi(i) = trans * u(rng);
  for (int i = 3; i < 6; ++i) xi(i) = rot * u(rng);
  return xi;
}

TEST(GnssError, IsZeroAtTheMeasurementAndTheLogOtherwise) {
  std::mt19937_64 rng(1);
  const lie::Mat4 T_hat = lie::se3_exp(random_xi(rng, 1.0, 0.5));
  EXPECT_LT(gnss_error(T_hat, T_hat).norm(), 1e-12);
  // A planar offset of the state from the measurement shows up as the measured minus the state.
  const lie::Vec6 d = (lie::Vec6() << 0.1, -0.2, 0.0, 0.0, 0.0, 0.03).finished();
  const lie::Vec6 e = gnss_error(lie::se3_exp(d) * T_hat, T_hat);
  EXPECT_LT((e - d).norm(), 1e-12);
}

TEST(GnssError, JacobianMatchesCentralDifferences) {
  std::mt19937_64 rng(2);
  for (int trial = 0; trial < 50; ++trial) {
    const lie::Mat4 T_hat = lie::se3_exp(random_xi(rng, 2.0, 1.0));
    // States from near the measurement to far away (e up to ~1.5 rad).
    const double scale = trial < 25 ? 0.05 : 0.7;
    const lie::Mat4 T = lie::se3_exp(random_xi(rng, scale, scale)) * T_hat;
    lie::Mat6 J;
    gnss_error(T_hat, T, &J);
    lie::Mat6 Jn;
    const double h = 1e-6;
    for (int k = 0; k < 6; ++k) {
      const lie::Vec6 dk = lie::Vec6::Unit(k) * h;
      Jn.col(k) =
          (gnss_error(T_hat, lie::se3_exp(dk) * T) - gnss_error(T_hat, lie::se3_exp(-dk) * T)) /
          (2.0 * h);
    }
    EXPECT_LT((J - Jn).cwiseAbs().maxCoeff(), 1e-6) << "trial " << trial << "\nJ\n"
                                                    << J << "\nJn\n"
                                                    << Jn;
  }
}

TEST(GnssSqrtInformation, WhitensByTheConfiguredSigmas) {
  GnssCostConfig cfg;
  const lie::Mat6 L = gnss_sqrt_information(cfg);
  const lie::Mat6 info = L.transpose() * L;
  for (int i = 0; i < 6; ++i) EXPECT_NEAR(info(i, i), 1.0 / (cfg.sigma(i) * cfg.sigma(i)), 1e-9);
  // Liberal on z, roll, pitch: those rows weigh much less than x, y, yaw.
  EXPECT_LT(L(2, 2), 0.1 * L(0, 0));
  EXPECT_LT(L(3, 3), 0.25 * L(5, 5));
  EXPECT_EQ(cfg.dcs_k, 2.0);
}

// A planar T̂_qm as compute_path_error() makes it: (x, y, yaw).
lie::Mat4 planar(double x, double y, double yaw) {
  return lie::se3_from(lie::so3_exp(lie::Vec3(0.0, 0.0, yaw)), lie::Vec3(x, y, 0.0));
}

TEST(GnssPathErrorCost, EvaluateMatchesCentralDifferencesAndWhitensWithDcs) {
  std::mt19937_64 rng(3);
  GnssCostConfig cfg;
  solver::PoseVar T(lie::se3_exp(random_xi(rng, 0.3, 0.1)));
  GnssPathErrorCost cost(&T, planar(0.2, -0.1, 0.05), cfg);
  ASSERT_TRUE(cost.valid());
  GnssPathErrorCost::Residual r;
  GnssPathErrorCost::Jacobians J;
  ASSERT_TRUE(cost.evaluate(r, &J));
  const lie::Mat4 T0 = T.value();
  const double h = 1e-6;
  for (int k = 0; k < 6; ++k) {
    GnssPathErrorCost::Residual rp, rm;
    T.set_value(lie::se3_exp(lie::Vec6::Unit(k) * h) * T0);
    cost.evaluate(rp, nullptr);
    T.set_value(lie::se3_exp(-lie::Vec6::Unit(k) * h) * T0);
    cost.evaluate(rm, nullptr);
    EXPECT_LT(((rp - rm) / (2 * h) - std::get<0>(J).col(k)).cwiseAbs().maxCoeff(), 1e-6);
  }
  T.set_value(T0);
  // cost() is the DCS loss of the whitened residual (k = 2; the u² > k² branch here).
  const double u2 = (gnss_sqrt_information(cfg) * r).squaredNorm();
  ASSERT_GT(u2, 4.0);
  double c = 0.0;
  ASSERT_TRUE(cost.cost(&c));
  EXPECT_NEAR(c, 2.0 * 4.0 * u2 / (4.0 + u2) - 0.5 * 4.0, 1e-9 * c);
  EXPECT_EQ(cost.loss().kind(), solver::RobustLoss::Kind::kDcs);
  EXPECT_EQ(cost.loss().k(), 2.0);
  relazy::test::AllocCounter allocs;
  for (int i = 0; i < 100; ++i) cost.evaluate(r, &J);
  EXPECT_EQ(allocs.count(), 0u);
}

TEST(GnssPathErrorCost, AloneTheSolverRecoversTheMeasuredPose) {
  solver::PoseVar T;  // start at identity
  GnssCostConfig cfg;
  const lie::Mat4 T_hat = planar(0.3, -0.2, 0.04);
  GnssPathErrorCost cost(&T, T_hat, cfg);
  solver::Problem problem;
  problem.add_variable(&T);
  ASSERT_TRUE(problem.add_cost_term(&cost));
  solver::DenseSolver linear(6);
  solver::Solver s;
  const solver::SolverReport report = s.solve(problem, linear);
  EXPECT_TRUE(report.converged()) << solver::to_string(report.stop_reason);
  EXPECT_LT(lie::se3_log(T_hat * lie::se3_inverse(T.value())).norm(), 1e-6);
}

// Fused with a VO prior on T_qm: a GNSS error that agrees is used like L2; one 2 m off (40 σ)
// is bounded by DCS, where L2 would drag the estimate most of the way.
TEST(GnssPathErrorCost, DcsBoundsAnOutlyingGnssErrorAgainstThePrior) {
  GnssCostConfig cfg;
  cfg.sigma(0) = cfg.sigma(1) = 0.05;  // this test's numbers, not the default floor
  const lie::Mat6 prior_sqrt_info = (lie::Vec6() << 10.0, 10.0, 10.0, 20.0, 20.0, 20.0)
                                        .finished()
                                        .asDiagonal();  // 0.1 m, 0.05 rad
  auto solve = [&](const lie::Mat4& T_hat, const solver::RobustLoss& loss) {
    solver::PoseVar T;
    solver::PosePriorCost prior(&T, lie::Mat4::Identity(), prior_sqrt_info);
    GnssPathErrorCost gnss(&T, T_hat, cfg);
    gnss.set_loss(loss);
    solver::Problem problem;
    problem.add_variable(&T);
    problem.add_cost_term(&prior);
    problem.add_cost_term(&gnss);
    solver::DenseSolver linear(6);
    solver::Solver s;
    s.solve(problem, linear);
    return lie::se3_translation(T.value());
  };
  const solver::RobustLoss dcs = solver::RobustLoss::dcs(cfg.dcs_k);
  // Agreeing (3 cm, u = 0.6 < k): the information-weighted mean, as with L2:
  // x = (0.03 / 0.05²) / (1 / 0.1² + 1 / 0.05²) = 0.024.
  const lie::Vec3 agree = solve(planar(0.03, 0.0, 0.0), dcs);
  EXPECT_NEAR(agree.x(), 0.024, 1e-6);
  EXPECT_NEAR(agree.x(), solve(planar(0.03, 0.0, 0.0), solver::RobustLoss::l2()).x(), 1e-9);
  // Outlying: L2 gives (2 / 0.05²) / (1 / 0.1² + 1 / 0.05²) = 1.6 m; DCS stays near the prior.
  EXPECT_NEAR(solve(planar(2.0, 0.0, 0.0), solver::RobustLoss::l2()).x(), 1.6, 1e-6);
  EXPECT_LT(std::abs(solve(planar(2.0, 0.0, 0.0), dcs).x()), 0.02);
}

TEST(GnssPathErrorCost, TakesTheMeasurementOnlyFromAValidPathError) {
  solver::PoseVar T;
  GnssPathErrorCost cost(&T, GnssCostConfig{});
  PathError invalid;
  invalid.status = PathErrorStatus::too_few_points;
  invalid.T_qm = planar(1.0, 0.0, 0.0);
  EXPECT_FALSE(cost.set_measurement(invalid));
  EXPECT_EQ(cost.measurement(), lie::Mat4::Identity());
  PathError ok;
  ok.status = PathErrorStatus::ok;
  ok.T_qm = planar(0.1, 0.2, 0.3);
  EXPECT_TRUE(cost.set_measurement(ok));
  EXPECT_EQ(cost.measurement(), ok.T_qm);
}

}  // namespace
}  // namespace relazy::gnss
