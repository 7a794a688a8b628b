// Tests of estimator/lie against independent computations: round trips, central differences of
// the group operations for every Jacobian, and Monte Carlo sampling for covariance propagation.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include "estimator/lie/se3.hpp"
#include "estimator/lie/so3.hpp"
#include "tests/support/alloc_counter.hpp"

namespace relazy::lie {
namespace {

constexpr double kPi = std::numbers::pi;

Vec3 random_unit(std::mt19937& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  return Vec3(n(rng), n(rng), n(rng)).normalized();
}

// Rotation vectors covering random angles, tiny angles on both sides of the Taylor switch, and
// angles within 1e-6 (and closer) of pi.
std::vector<Vec3> test_rotation_vectors() {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> angle(0.0, kPi);
  std::vector<Vec3> out;
  for (int i = 0; i < 200; ++i) out.push_back(angle(rng) * random_unit(rng));
  for (double a : {0.0, 1e-14, 1e-10, 1e-7, 1e-5, 1e-3, 0.999 * kSmallAngle, 1.001 * kSmallAngle,
                   0.1, kPi - 1e-3, kPi - 1e-6, kPi - 5e-7, kPi - 1e-8, kPi - 1e-10}) {
    for (int k = 0; k < 5; ++k) out.push_back(a * random_unit(rng));
  }
  return out;
}

std::vector<Vec6> test_twists() {
  std::mt19937 rng(11);
  std::normal_distribution<double> n(0.0, 2.0);
  std::vector<Vec6> out;
  for (const Vec3& phi : test_rotation_vectors()) {
    Vec6 xi;
    xi << n(rng), n(rng), n(rng), phi;
    out.push_back(xi);
  }
  return out;
}

double max_abs(const Eigen::MatrixXd& m) {
  return m.cwiseAbs().maxCoeff();
}

TEST(So3, HatVeeRoundTripAndCrossProduct) {
  const Vec3 a(0.3, -1.2, 2.5), b(-0.7, 0.4, 1.1);
  EXPECT_LT(max_abs(so3_vee(so3_hat(a)) - a), 1e-15);
  EXPECT_LT(max_abs(so3_hat(a) * b - a.cross(b)), 1e-15);
}

TEST(So3, ExpIsRotationAndMatchesAngleAxis) {
  for (const Vec3& phi : test_rotation_vectors()) {
    const Mat3 C = so3_exp(phi);
    EXPECT_LT(max_abs(C * C.transpose() - Mat3::Identity()), 1e-14);
    EXPECT_NEAR(C.determinant(), 1.0, 1e-14);
    const double t = phi.norm();
    const Mat3 ref = t > 0 ? Eigen::AngleAxisd(t, phi / t).toRotationMatrix() : Mat3::Identity();
    EXPECT_LT(max_abs(C - ref), 1e-14) << phi.transpose();
  }
}

TEST(So3, LogExpRoundTripIncludingTinyAndNearPi) {
  for (const Vec3& phi : test_rotation_vectors()) {
    const Vec3 back = so3_log(so3_exp(phi));
    // Absolute 1e-12 on the vector; within 1e-6 of pi the angle is still recovered to ~1e-15,
    // the axis to ~1e-16 / sin(theta/2)-limited precision.
    EXPECT_LT((back - phi).norm(), 1e-12)
        << "phi = " << phi.transpose() << " |phi| = " << phi.norm();
  }
}

TEST(So3, ExpLogRoundTripOnRotationsAtExactlyPi) {
  std::mt19937 rng(3);
  for (int i = 0; i < 50; ++i) {
    const Vec3 a = random_unit(rng);
    const Mat3 C = Eigen::AngleAxisd(kPi, a).toRotationMatrix();
    const Vec3 phi = so3_log(C);
    EXPECT_NEAR(phi.norm(), kPi, 1e-12);
    EXPECT_LT(max_abs(so3_exp(phi) - C), 1e-14);
  }
}

// exp((phi + d)^) = exp((J d)^) exp(phi^): J e_i = d/dh log(exp((phi + h e_i)^) exp(phi^)^T).
Mat3 numeric_so3_left_jacobian(const Vec3& phi) {
  const double h = 1e-6;
  const Mat3 Ct = so3_exp(phi).transpose();
  Mat3 J;
  for (int i = 0; i < 3; ++i) {
    const Vec3 e = Vec3::Unit(i) * h;
    J.col(i) = (so3_log(so3_exp(phi + e) * Ct) - so3_log(so3_exp(phi - e) * Ct)) / (2 * h);
  }
  return J;
}

// J^-1 e_i = d/dh log(exp(h e_i^) exp(phi^)).
Mat3 numeric_so3_left_jacobian_inv(const Vec3& phi) {
  const double h = 1e-6;
  const Mat3 C = so3_exp(phi);
  Mat3 J;
  for (int i = 0; i < 3; ++i) {
    const Vec3 e = Vec3::Unit(i) * h;
    J.col(i) = (so3_log(so3_exp(e) * C) - so3_log(so3_exp(-e) * C)) / (2 * h);
  }
  return J;
}

TEST(So3, LeftJacobianMatchesCentralDifferences) {
  for (const Vec3& phi : test_rotation_vectors()) {
    if (phi.norm() > kPi - 1e-4) continue;  // log wraps at pi; checked by the inverse test below
    EXPECT_LT(max_abs(so3_left_jacobian(phi) - numeric_so3_left_jacobian(phi)), 1e-7)
        << phi.transpose();
    EXPECT_LT(max_abs(so3_left_jacobian_inv(phi) - numeric_so3_left_jacobian_inv(phi)), 1e-6)
        << phi.transpose();
  }
}

TEST(So3, InverseLeftJacobianIsInverseEverywhereUpToPi) {
  for (const Vec3& phi : test_rotation_vectors()) {
    const Mat3 P = so3_left_jacobian(phi) * so3_left_jacobian_inv(phi);
    EXPECT_LT(max_abs(P - Mat3::Identity()), 1e-12) << phi.norm();
  }
}

TEST(So3, ReorthonormalizeRecoversNearestRotation) {
  std::mt19937 rng(5);
  std::normal_distribution<double> n(0.0, 1e-6);
  for (int i = 0; i < 50; ++i) {
    const Mat3 C = so3_exp(2.0 * random_unit(rng));
    Mat3 noisy = C;
    for (int k = 0; k < 9; ++k) noisy(k) += n(rng);
    const Mat3 R = reorthonormalize(noisy);
    EXPECT_LT(max_abs(R * R.transpose() - Mat3::Identity()), 1e-14);
    EXPECT_NEAR(R.determinant(), 1.0, 1e-14);
    EXPECT_LT(max_abs(R - C), 1e-5);
  }
}

TEST(Se3, ExpLogRoundTrips) {
  for (const Vec6& xi : test_twists()) {
    const Mat4 T = se3_exp(xi);
    EXPECT_LT((se3_log(T) - xi).norm(), 1e-11 * (1.0 + xi.head<3>().norm())) << xi.transpose();
    EXPECT_LT(max_abs(se3_exp(se3_log(T)) - T), 1e-12);
    EXPECT_EQ(T.row(3), Eigen::RowVector4d(0, 0, 0, 1));
  }
}

TEST(Se3, ExpMatchesMatrixExponentialSeries) {
  // Independent: truncated power series of the 4x4 matrix exponential, scaled and squared.
  for (const Vec6& xi : test_twists()) {
    Mat4 A = se3_hat(xi) / 1024.0, term = Mat4::Identity(), sum = Mat4::Identity();
    for (int k = 1; k < 20; ++k) {
      term = term * A / k;
      sum += term;
    }
    for (int k = 0; k < 10; ++k) sum = sum * sum;
    EXPECT_LT(max_abs(se3_exp(xi) - sum), 1e-11 * (1.0 + xi.norm()));
  }
}

TEST(Se3, InverseAndAdjoint) {
  for (const Vec6& xi : test_twists()) {
    const Mat4 T = se3_exp(xi);
    EXPECT_LT(max_abs(T * se3_inverse(T) - Mat4::Identity()), 1e-13 * (1 + xi.norm()));
    const Vec6 x(0.1, -0.2, 0.3, 0.05, -0.4, 0.2);
    const Mat4 lhs = se3_exp(se3_adjoint(T) * x);
    const Mat4 rhs = T * se3_exp(x) * se3_inverse(T);
    EXPECT_LT(max_abs(lhs - rhs), 1e-12 * (1 + xi.squaredNorm()));
  }
}

Mat6 numeric_se3_left_jacobian(const Vec6& xi) {
  const double h = 1e-6;
  const Mat4 Ti = se3_inverse(se3_exp(xi));
  Mat6 J;
  for (int i = 0; i < 6; ++i) {
    const Vec6 e = Vec6::Unit(i) * h;
    J.col(i) = (se3_log(se3_exp(xi + e) * Ti) - se3_log(se3_exp(xi - e) * Ti)) / (2 * h);
  }
  return J;
}

Mat6 numeric_se3_left_jacobian_inv(const Vec6& xi) {
  const double h = 1e-6;
  const Mat4 T = se3_exp(xi);
  Mat6 J;
  for (int i = 0; i < 6; ++i) {
    const Vec6 e = Vec6::Unit(i) * h;
    J.col(i) = (se3_log(se3_exp(e) * T) - se3_log(se3_exp(-e) * T)) / (2 * h);
  }
  return J;
}

TEST(Se3, LeftJacobianMatchesCentralDifferences) {
  for (const Vec6& xi : test_twists()) {
    if (xi.tail<3>().norm() > kPi - 1e-4) continue;
    const double scale = 1.0 + xi.head<3>().norm();
    EXPECT_LT(max_abs(se3_left_jacobian(xi) - numeric_se3_left_jacobian(xi)), 1e-7 * scale)
        << xi.transpose();
    EXPECT_LT(max_abs(se3_left_jacobian_inv(xi) - numeric_se3_left_jacobian_inv(xi)), 1e-6 * scale)
        << xi.transpose();
  }
}

TEST(Se3, InverseLeftJacobianIsInverse) {
  for (const Vec6& xi : test_twists()) {
    const Mat6 P = se3_left_jacobian(xi) * se3_left_jacobian_inv(xi);
    EXPECT_LT(max_abs(P - Mat6::Identity()), 1e-11 * (1 + xi.head<3>().norm())) << xi.transpose();
  }
}

TEST(Se3, PointOdotIsHatTimesPointAndPerturbationJacobian) {
  std::mt19937 rng(9);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int i = 0; i < 100; ++i) {
    Vec6 xi, x;
    for (int k = 0; k < 6; ++k) xi(k) = n(rng), x(k) = n(rng);
    const Vec4 p(n(rng), n(rng), n(rng), i % 3 == 0 ? 0.0 : 1.0);
    EXPECT_LT(max_abs(se3_hat(x) * p - point_odot(p) * x), 1e-14);
    // d/d(dxi) exp(dxi^) T p at 0 = (T p)-odot.
    const Mat4 T = se3_exp(xi);
    const double h = 1e-6;
    Mat46 Jn;
    for (int k = 0; k < 6; ++k) {
      const Vec6 e = Vec6::Unit(k) * h;
      Jn.col(k) = (se3_exp(e) * T * p - se3_exp(-e) * T * p) / (2 * h);
    }
    EXPECT_LT(max_abs(point_odot(T * p) - Jn), 1e-8 * (1 + (T * p).norm()));
  }
}

TEST(Se3, CurlyHatIsAdjointOfAlgebra) {
  // Ad(exp(xi^)) = exp(xi curly-hat): compare with a truncated series.
  const Vec6 xi(0.3, -0.1, 0.4, 0.2, 0.5, -0.3);
  Mat6 A = se3_curlyhat(xi), term = Mat6::Identity(), sum = Mat6::Identity();
  for (int k = 1; k < 30; ++k) {
    term = term * A / k;
    sum += term;
  }
  EXPECT_LT(max_abs(se3_adjoint(se3_exp(xi)) - sum), 1e-13);
}

TEST(Se3, OperationsDoNotAllocate) {
  const Vec6 xi(0.3, -0.1, 0.4, 0.2, 0.5, -0.3);
  test::AllocCounter c;
  volatile double sink = 0;
  const Mat4 T = se3_exp(xi);
  sink = sink + se3_log(T).sum() + se3_left_jacobian(xi).sum() + se3_left_jacobian_inv(xi).sum() +
         se3_adjoint(T).sum() + se3_reorthonormalize(T).sum();
  TransformWithCovariance a{T, Mat6::Identity()};
  sink = sink + compose(a, inverse(a)).cov.sum();
  EXPECT_EQ(c.count(), 0u);
}

// Samples T = exp(e1^) T1 exp(e2^) T2, e_i ~ N(0, S_i), and compares the sample covariance of
// log(T (T1 T2)^-1) with the first-order composition S1 + Ad(T1) S2 Ad(T1)^T (100k samples).
TEST(TransformWithCovariance, ComposeAndInverseMatchMonteCarlo) {
  std::mt19937_64 rng(42);
  std::normal_distribution<double> n(0.0, 1.0);
  auto make_cov = [&](double st, double sr) {
    Eigen::Matrix<double, 6, 6> L = Eigen::Matrix<double, 6, 6>::Zero();
    for (int i = 0; i < 6; ++i) {
      for (int j = 0; j <= i; ++j) L(i, j) = (i == j ? 1.0 : 0.3 * n(rng));
      L.row(i) *= (i < 3 ? st : sr);
    }
    return Mat6(L * L.transpose());
  };
  const Mat6 S1 = make_cov(0.05, 0.01), S2 = make_cov(0.08, 0.015);
  const Eigen::LLT<Mat6> L1(S1), L2(S2);
  const Mat4 T1 = se3_exp((Vec6() << 2.0, -1.0, 0.5, 0.3, -0.2, 1.1).finished());
  const Mat4 T2 = se3_exp((Vec6() << -0.5, 3.0, 0.2, -0.4, 0.6, 0.1).finished());
  const TransformWithCovariance c = compose({T1, S1}, {T2, S2});
  const TransformWithCovariance inv = inverse({T1, S1});
  const Mat4 c_inv = se3_inverse(c.T);

  const int N = 100000;
  Mat6 Sc = Mat6::Zero(), Si = Mat6::Zero();
  for (int s = 0; s < N; ++s) {
    Vec6 z1, z2;
    for (int k = 0; k < 6; ++k) z1(k) = n(rng), z2(k) = n(rng);
    const Mat4 A = se3_exp(L1.matrixL() * z1) * T1;
    const Mat4 B = se3_exp(L2.matrixL() * z2) * T2;
    const Vec6 ec = se3_log(A * B * c_inv);
    const Vec6 ei = se3_log(se3_inverse(A) * T1);  // T_inv_sample * T_inv_mean^-1
    Sc += ec * ec.transpose();
    Si += ei * ei.transpose();
  }
  Sc /= N;
  Si /= N;
  // 2 % relative in Frobenius norm, and every diagonal entry within 2 %.
  EXPECT_LT((Sc - c.cov).norm() / c.cov.norm(), 0.02);
  EXPECT_LT((Si - inv.cov).norm() / inv.cov.norm(), 0.02);
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(Sc(i, i), c.cov(i, i), 0.02 * c.cov(i, i)) << i;
    EXPECT_NEAR(Si(i, i), inv.cov(i, i), 0.02 * inv.cov(i, i)) << i;
  }
}

}  // namespace
}  // namespace relazy::lie
