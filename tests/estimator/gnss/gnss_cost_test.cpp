#include "estimator/gnss/gnss_cost.hpp"

#include <gtest/gtest.h>

#include <random>

#include "estimator/gnss/path_error.hpp"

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

}  // namespace
}  // namespace relazy::gnss
