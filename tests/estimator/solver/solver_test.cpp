// End-to-end tests of Problem + Solver + DenseSolver on synthetic problems with known answers.
// Tolerances are stated next to each check.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <memory>
#include <random>
#include <vector>

#include "estimator/lie/se3.hpp"
#include "estimator/solver/dense_solver.hpp"
#include "estimator/solver/pose_costs.hpp"
#include "estimator/solver/problem.hpp"
#include "estimator/solver/solver.hpp"
#include "estimator/solver/stereo_cost.hpp"
#include "tests/estimator/solver/test_problems.hpp"
#include "tests/support/alloc_counter.hpp"

namespace relazy::solver {
namespace {

using lie::Mat3;
using lie::Mat4;
using lie::Mat6;
using lie::Vec3;
using lie::Vec6;

// Camera position error |r_world_cam(est) - r_world_cam(true)| in metres.
double position_error(const Mat4& T_cw_est, const Mat4& T_cw_true) {
  return (lie::se3_inverse(T_cw_est).topRightCorner<3, 1>() -
          lie::se3_inverse(T_cw_true).topRightCorner<3, 1>())
      .norm();
}

// A single-pose stereo localisation problem: fixed landmarks, one pose variable.
struct StereoPoseProblem {
  StereoCamera cam = test::test_camera();
  Mat4 T_true;
  std::vector<Vec3> landmarks;
  std::vector<Vec3> measurements;
  PoseVar pose;
  std::vector<std::unique_ptr<StereoLandmarkCost>> terms;
  Problem problem;

  StereoPoseProblem(std::mt19937& rng, int n, double sigma_px, RobustLoss loss = RobustLoss::l2(),
                    double z_min = 3.0, double z_max = 25.0) {
    T_true = lie::se3_exp(test::random_twist(rng, 5.0, 1.0));
    landmarks = test::random_landmarks(rng, T_true, n, z_min, z_max);
    std::normal_distribution<double> noise(0.0, sigma_px);
    problem.add_variable(&pose);
    for (const Vec3& p : landmarks) {
      Vec3 y = test::project_world(cam, T_true, p);
      if (sigma_px > 0) y += Vec3(noise(rng), noise(rng), noise(rng));
      measurements.push_back(y);
      const double s = sigma_px > 0 ? sigma_px : 1.0;
      terms.push_back(
          std::make_unique<StereoLandmarkCost>(&pose, p, cam, y, Mat3::Identity() / s, loss));
      problem.add_cost_term(terms.back().get());
    }
  }
};

TEST(Solver, StereoPoseNoiseFreeRecoveredTo1e9) {
  std::mt19937 rng(100);
  for (auto method : {SolverOptions::Method::kDogleg, SolverOptions::Method::kLevenbergMarquardt,
                      SolverOptions::Method::kGaussNewton}) {
    StereoPoseProblem sp(rng, 200, 0.0);
    sp.pose.set_value(lie::se3_exp(test::random_twist(rng, 0.3, 0.1)) * sp.T_true);
    DenseSolver linear;
    SolverOptions opt;
    opt.method = method;
    Solver solver(opt);
    const SolverReport r = solver.solve(sp.problem, linear);
    EXPECT_TRUE(r.converged()) << to_string(r.stop_reason);
    // 1e-9 in every tangent coordinate (metres / radians).
    const Vec6 err = lie::se3_log(sp.T_true * lie::se3_inverse(sp.pose.value()));
    EXPECT_LT(err.lpNorm<Eigen::Infinity>(), 1e-9)
        << err.transpose() << " " << to_string(r.stop_reason);
    EXPECT_LT(r.final_cost, 1e-15);
    EXPECT_GT(r.initial_cost, 1.0);
    EXPECT_LE(r.iterations, 20);
  }
}

// Normalised estimation error squared eps^T Sigma^-1 eps, eps = log(T_true T_est^-1), averaged
// over 500 independent noisy problems, must be ~ chi^2_6 mean = 6. The mean of 500 chi^2_6 draws
// has standard deviation sqrt(12/500) = 0.155: accept [5.4, 6.6] (about 4 sigma).
TEST(Solver, StereoPoseCovarianceIsConsistentNees) {
  std::mt19937 rng(200);
  double nees_sum = 0.0;
  const int trials = 500;
  DenseSolver linear(6);
  Solver solver;
  for (int t = 0; t < trials; ++t) {
    StereoPoseProblem sp(rng, 200, 1.0);
    sp.pose.set_value(lie::se3_exp(test::random_twist(rng, 0.1, 0.03)) * sp.T_true);
    const SolverReport r = solver.solve(sp.problem, linear);
    ASSERT_TRUE(r.converged()) << to_string(r.stop_reason);
    Mat6 cov;
    ASSERT_TRUE(solver.covariance(sp.problem, linear, sp.pose, sp.pose, cov));
    const Vec6 eps = lie::se3_log(sp.T_true * lie::se3_inverse(sp.pose.value()));
    nees_sum += eps.dot(cov.ldlt().solve(eps));
  }
  const double nees = nees_sum / trials;
  RecordProperty("mean_nees", std::to_string(nees));
  std::printf("mean NEES over %d trials: %.3f\n", trials, nees);
  EXPECT_GT(nees, 5.4);
  EXPECT_LT(nees, 6.6);
}

// 30 % of the measurements replaced by gross outliers (20-80 px off in every coordinate).
TEST(Solver, DcsRejectsThirtyPercentOutliersWhereL2Fails) {
  std::mt19937 rng(300);
  std::uniform_real_distribution<double> mag(20.0, 80.0);
  std::bernoulli_distribution sign(0.5);
  for (int trial = 0; trial < 5; ++trial) {
    std::mt19937 rng_a(1000 + trial), rng_b(1000 + trial);
    StereoPoseProblem dcs(rng_a, 200, 0.5, RobustLoss::dcs(2.0));
    StereoPoseProblem l2(rng_b, 200, 0.5, RobustLoss::l2());
    for (int i = 0; i < 60; ++i) {
      Vec3 off;
      for (int k = 0; k < 3; ++k) off(k) = (sign(rng) ? 1 : -1) * mag(rng);
      const int idx = 3 * i;  // spread over the landmark list
      dcs.terms[idx]->set(dcs.landmarks[idx], dcs.measurements[idx] + off);
      l2.terms[idx]->set(l2.landmarks[idx], l2.measurements[idx] + off);
    }
    const Mat4 init = lie::se3_exp(test::random_twist(rng, 0.05, 0.01)) * dcs.T_true;
    dcs.pose.set_value(init);
    l2.pose.set_value(init);
    DenseSolver linear;
    Solver solver;
    const SolverReport rd = solver.solve(dcs.problem, linear);
    const SolverReport rl = solver.solve(l2.problem, linear);
    EXPECT_TRUE(rd.converged()) << to_string(rd.stop_reason);
    EXPECT_TRUE(rl.converged()) << to_string(rl.stop_reason);
    const double ed = position_error(dcs.pose.value(), dcs.T_true);
    const double el = position_error(l2.pose.value(), l2.T_true);
    EXPECT_LT(ed, 0.01) << "trial " << trial;  // DCS: within 1 cm
    EXPECT_GT(el, 0.01) << "trial " << trial;  // L2: dragged off by the outliers
    std::printf("outliers trial %d: DCS position error %.4f m, L2 %.4f m\n", trial, ed, el);
  }
}

// A ring of 8 poses with odometry edges and a loop closure 7 -> 0 (pose 0 fixed).
struct PoseGraph {
  std::vector<Mat4> truth;
  std::vector<std::unique_ptr<PoseVar>> poses;
  std::vector<std::unique_ptr<RelativePoseCost>> edges;
  Problem problem;
  Mat6 sqrt_info;

  PoseGraph(std::mt19937& rng, int n, bool loop, double sigma_t, double sigma_r) {
    Vec6 sig;
    sig << sigma_t, sigma_t, sigma_t, sigma_r, sigma_r, sigma_r;
    for (int i = 0; i < 6; ++i) {
      if (sig(i) <= 0) sig(i) = 1.0;
    }
    sqrt_info = sig.cwiseInverse().asDiagonal();
    for (int i = 0; i < n; ++i) {
      const double a = 2.0 * M_PI * i / n;
      // Vehicle i at radius 10 m, heading tangent to the circle, some height and tilt.
      const Mat4 T_world_i =
          lie::se3_from(lie::so3_exp(Vec3(0.05 * std::sin(a), 0.0, a + M_PI / 2)),
                        Vec3(10 * std::cos(a), 10 * std::sin(a), 0.3 * std::sin(2 * a)));
      truth.push_back(lie::se3_inverse(T_world_i));  // T_iw
      poses.push_back(std::make_unique<PoseVar>(truth.back()));
      problem.add_variable(poses.back().get());
    }
    poses[0]->set_constant(true);
    auto add_edge = [&](int a, int b) {
      Mat4 M = truth[a] * lie::se3_inverse(truth[b]);
      if (sigma_t > 0) M = lie::se3_exp(test::random_twist(rng, sigma_t, sigma_r)) * M;
      edges.push_back(
          std::make_unique<RelativePoseCost>(poses[a].get(), poses[b].get(), M, sqrt_info));
      problem.add_cost_term(edges.back().get());
    };
    for (int i = 0; i + 1 < n; ++i) add_edge(i, i + 1);
    if (loop) add_edge(n - 1, 0);
  }
};

TEST(Solver, PoseGraphWithLoopNoiseFreeRecoversTruth) {
  std::mt19937 rng(400);
  PoseGraph pg(rng, 8, true, 0.0, 0.0);
  for (std::size_t i = 1; i < pg.poses.size(); ++i) {
    pg.poses[i]->set_value(lie::se3_exp(test::random_twist(rng, 0.3, 0.1)) * pg.truth[i]);
  }
  DenseSolver linear;
  Solver solver;
  const SolverReport r = solver.solve(pg.problem, linear);
  EXPECT_TRUE(r.converged()) << to_string(r.stop_reason);
  for (std::size_t i = 0; i < pg.poses.size(); ++i) {
    const Vec6 e = lie::se3_log(pg.truth[i] * lie::se3_inverse(pg.poses[i]->value()));
    EXPECT_LT(e.lpNorm<Eigen::Infinity>(), 1e-9) << "pose " << i;
  }
}

// Noisy ring: the solution is a stationary point of the total cost (central differences of
// Problem::evaluate_cost along every free tangent direction below 1e-6), and the loop closure
// makes the far pose more certain than odometry alone.
TEST(Solver, PoseGraphWithLoopIsStationaryAndLoopShrinksCovariance) {
  std::mt19937 rng(500);
  PoseGraph pg(rng, 8, true, 0.05, 0.01);
  DenseSolver linear;
  SolverOptions opt;
  opt.relative_cost_change = 1e-12;
  Solver solver(opt);
  const SolverReport r = solver.solve(pg.problem, linear);
  ASSERT_TRUE(r.converged()) << to_string(r.stop_reason);
  EXPECT_GT(r.final_cost, 0.5);  // a real compromise between inconsistent edges
  const double h = 1e-6;
  for (std::size_t i = 1; i < pg.poses.size(); ++i) {
    for (int k = 0; k < 6; ++k) {
      Vec6 d = Vec6::Zero();
      double cp, cm;
      PoseVar& p = *pg.poses[i];
      p.save();
      d(k) = h;
      p.plus(d.data());
      pg.problem.evaluate_cost(&cp);
      p.restore();
      d(k) = -h;
      p.plus(d.data());
      pg.problem.evaluate_cost(&cm);
      p.restore();
      EXPECT_LT(std::abs((cp - cm) / (2 * h)), 1e-4) << "pose " << i << " dir " << k;
    }
  }
  Mat6 cov_loop, cov_chain;
  ASSERT_TRUE(solver.covariance(pg.problem, linear, *pg.poses[4], *pg.poses[4], cov_loop));
  std::mt19937 rng2(500);
  PoseGraph chain(rng2, 8, false, 0.05, 0.01);
  DenseSolver linear2;
  ASSERT_TRUE(solver.solve(chain.problem, linear2).converged());
  ASSERT_TRUE(
      solver.covariance(chain.problem, linear2, *chain.poses[4], *chain.poses[4], cov_chain));
  EXPECT_LT(cov_loop.trace(), 0.75 * cov_chain.trace());
}

// Odometry chain (no loop): the solution is dead reckoning, and the solver's covariance of each
// pose equals first-order compounding with lie::compose / lie::inverse (relative 1e-9).
TEST(Solver, PoseChainCovarianceEqualsCompounding) {
  std::mt19937 rng(600);
  PoseGraph pg(rng, 6, false, 0.05, 0.01);
  DenseSolver linear;
  Solver solver;
  ASSERT_TRUE(solver.solve(pg.problem, linear).converged());
  const Mat6 sigma_edge = (pg.sqrt_info.transpose() * pg.sqrt_info).inverse();
  lie::TransformWithCovariance T{pg.truth[0], Mat6::Zero()};
  for (std::size_t i = 1; i < pg.poses.size(); ++i) {
    // T_iw = T_i,i-1 T_i-1,w with T_i,i-1 = M^-1, M the measured T_i-1,i.
    const lie::TransformWithCovariance step =
        lie::inverse({pg.edges[i - 1]->measurement(), sigma_edge});
    T = lie::compose(step, T);
    const Vec6 e = lie::se3_log(T.T * lie::se3_inverse(pg.poses[i]->value()));
    EXPECT_LT(e.norm(), 1e-9) << i;
    Mat6 cov;
    ASSERT_TRUE(solver.covariance(pg.problem, linear, *pg.poses[i], *pg.poses[i], cov));
    EXPECT_LT((cov - T.cov).norm(), 1e-9 * T.cov.norm()) << i;
  }
}

TEST(Solver, DoglegReachesSameMinimumAsLevenbergMarquardtFromPoorStart) {
  // Stereo pose 1.5 m and ~20 deg off, landmarks 10-40 m away (still in front of the camera).
  {
    std::mt19937 rng_a(700), rng_b(700);
    StereoPoseProblem a(rng_a, 200, 1.0, RobustLoss::l2(), 10.0, 40.0);
    StereoPoseProblem b(rng_b, 200, 1.0, RobustLoss::l2(), 10.0, 40.0);
    Vec6 off;
    off << 1.0, -0.8, 0.7, 0.2, -0.25, 0.15;
    a.pose.set_value(lie::se3_exp(off) * a.T_true);
    b.pose.set_value(lie::se3_exp(off) * b.T_true);
    SolverOptions opt;
    opt.relative_cost_change = 1e-14;
    opt.absolute_cost_change = 1e-14;
    DenseSolver la, lb;
    opt.method = SolverOptions::Method::kDogleg;
    const SolverReport rd = Solver(opt).solve(a.problem, la);
    opt.method = SolverOptions::Method::kLevenbergMarquardt;
    const SolverReport rl = Solver(opt).solve(b.problem, lb);
    ASSERT_TRUE(rd.converged()) << to_string(rd.stop_reason);
    ASSERT_TRUE(rl.converged()) << to_string(rl.stop_reason);
    EXPECT_NEAR(rd.final_cost, rl.final_cost, 1e-9 * rl.final_cost);
    EXPECT_LT(lie::se3_log(a.pose.value() * lie::se3_inverse(b.pose.value())).norm(), 1e-8);
    EXPECT_LT(position_error(a.pose.value(), a.T_true), 0.05);
    // A tiny initial trust region forces Cauchy and blended dogleg steps: same minimum.
    a.pose.set_value(lie::se3_exp(off) * a.T_true);
    opt.method = SolverOptions::Method::kDogleg;
    opt.initial_trust_radius = 0.01;
    const SolverReport rs = Solver(opt).solve(a.problem, la);
    ASSERT_TRUE(rs.converged()) << to_string(rs.stop_reason);
    EXPECT_GT(rs.iterations, rd.iterations);
    EXPECT_NEAR(rs.final_cost, rl.final_cost, 1e-9 * rl.final_cost);
    EXPECT_LT(lie::se3_log(a.pose.value() * lie::se3_inverse(b.pose.value())).norm(), 1e-8);
  }
  // Noisy pose graph with every free pose thrown 1 m and ~20 deg (1 sigma per axis) off.
  {
    std::mt19937 rng_a(800), rng_b(800), rng(801);
    PoseGraph a(rng_a, 8, true, 0.05, 0.01), b(rng_b, 8, true, 0.05, 0.01);
    for (std::size_t i = 1; i < a.poses.size(); ++i) {
      const Mat4 start = lie::se3_exp(test::random_twist(rng, 1.0, 0.35)) * a.truth[i];
      a.poses[i]->set_value(start);
      b.poses[i]->set_value(start);
    }
    SolverOptions opt;
    opt.relative_cost_change = 1e-14;
    opt.absolute_cost_change = 1e-14;
    DenseSolver la, lb;
    opt.method = SolverOptions::Method::kDogleg;
    const SolverReport rd = Solver(opt).solve(a.problem, la);
    opt.method = SolverOptions::Method::kLevenbergMarquardt;
    const SolverReport rl = Solver(opt).solve(b.problem, lb);
    ASSERT_TRUE(rd.converged()) << to_string(rd.stop_reason);
    ASSERT_TRUE(rl.converged()) << to_string(rl.stop_reason);
    EXPECT_GT(rd.initial_cost, 1e3 * rd.final_cost);
    EXPECT_NEAR(rd.final_cost, rl.final_cost, 1e-9 * rl.final_cost);
    for (std::size_t i = 0; i < a.poses.size(); ++i) {
      EXPECT_LT(lie::se3_log(a.poses[i]->value() * lie::se3_inverse(b.poses[i]->value())).norm(),
                1e-7)
          << i;
    }
  }
}

// A linear problem with a closed-form Hessian: e1 = A x + B y - c (4 rows), e2 = x - d (2 rows),
// each whitened; the covariance blocks must equal blocks of (J^T J)^-1 computed independently.
class LinearPairCost final : public SizedCostTerm<4, 2, 3> {
 public:
  LinearPairCost(VectorVar<2>* x, VectorVar<3>* y, const Eigen::Matrix<double, 4, 2>& A,
                 const Eigen::Matrix<double, 4, 3>& B, const Eigen::Vector4d& c,
                 const Eigen::Matrix4d& L)
      : SizedCostTerm({x, y}, L), A_(A), B_(B), c_(c) {}
  bool evaluate(Residual& r, Jacobians* J) const override {
    r = A_ * var<VectorVar<2>>(0).value() + B_ * var<VectorVar<3>>(1).value() - c_;
    if (J) {
      std::get<0>(*J) = A_;
      std::get<1>(*J) = B_;
    }
    return true;
  }

 private:
  Eigen::Matrix<double, 4, 2> A_;
  Eigen::Matrix<double, 4, 3> B_;
  Eigen::Vector4d c_;
};

class LinearUnaryCost final : public SizedCostTerm<2, 2> {
 public:
  LinearUnaryCost(VectorVar<2>* x, const Eigen::Vector2d& d, const Eigen::Matrix2d& L)
      : SizedCostTerm({x}, L), d_(d) {}
  bool evaluate(Residual& r, Jacobians* J) const override {
    r = var<VectorVar<2>>(0).value() - d_;
    if (J) std::get<0>(*J).setIdentity();
    return true;
  }

 private:
  Eigen::Vector2d d_;
};

TEST(Solver, CovarianceEqualsInverseHessianOfLinearProblem) {
  std::mt19937 rng(900);
  std::normal_distribution<double> n(0.0, 1.0);
  auto randm = [&](int r, int c) {
    Eigen::MatrixXd m(r, c);
    for (int i = 0; i < r * c; ++i) m(i) = n(rng);
    return m;
  };
  const Eigen::Matrix<double, 4, 2> A = randm(4, 2);
  const Eigen::Matrix<double, 4, 3> B = randm(4, 3);
  const Eigen::Vector4d c = randm(4, 1);
  const Eigen::Vector2d d = randm(2, 1);
  Eigen::Matrix4d L1 = randm(4, 4).triangularView<Eigen::Upper>();
  L1.diagonal() = L1.diagonal().cwiseAbs().array() + 1.0;
  Eigen::Matrix2d L2;
  L2 << 2.0, 0.3, 0.0, 0.5;
  VectorVar<2> x;
  VectorVar<3> y;
  LinearPairCost t1(&x, &y, A, B, c, L1);
  LinearUnaryCost t2(&x, d, L2);
  Problem problem;
  problem.add_variable(&x);
  problem.add_variable(&y);
  problem.add_cost_term(&t1);
  problem.add_cost_term(&t2);
  DenseSolver linear;
  Solver solver;
  ASSERT_TRUE(solver.solve(problem, linear).converged());

  // Independent: stacked whitened Jacobian J (6 x 5) and its least-squares solution.
  Eigen::Matrix<double, 6, 5> J = Eigen::Matrix<double, 6, 5>::Zero();
  Eigen::Matrix<double, 6, 1> b;
  J.topLeftCorner<4, 2>() = L1 * A;
  J.topRightCorner<4, 3>() = L1 * B;
  J.bottomLeftCorner<2, 2>() = L2;
  b.head<4>() = L1 * c;
  b.tail<2>() = L2 * d;
  const Eigen::Matrix<double, 5, 5> cov = (J.transpose() * J).inverse();
  const Eigen::Matrix<double, 5, 1> sol = J.colPivHouseholderQr().solve(b);
  EXPECT_LT((x.value() - sol.head<2>()).norm(), 1e-10);
  EXPECT_LT((y.value() - sol.tail<3>()).norm(), 1e-10);
  Eigen::Matrix2d cxx;
  Eigen::Matrix<double, 2, 3> cxy;
  Eigen::Matrix<double, 3, 2> cyx;
  Eigen::Matrix3d cyy;
  ASSERT_TRUE(solver.covariance(problem, linear, x, x, cxx));
  ASSERT_TRUE(solver.covariance(problem, linear, x, y, cxy));
  ASSERT_TRUE(solver.covariance(problem, linear, y, x, cyx));
  ASSERT_TRUE(solver.covariance(problem, linear, y, y, cyy));
  const double tol = 1e-10 * cov.norm();
  EXPECT_LT((cxx - cov.topLeftCorner<2, 2>()).norm(), tol);
  EXPECT_LT((cxy - cov.topRightCorner<2, 3>()).norm(), tol);
  EXPECT_LT((cyx - cov.bottomLeftCorner<3, 2>()).norm(), tol);
  EXPECT_LT((cyy - cov.bottomRightCorner<3, 3>()).norm(), tol);
  // Wrong output size and a variable outside the problem are refused.
  Eigen::Matrix3d wrong;
  EXPECT_FALSE(solver.covariance(problem, linear, x, x, wrong));
  VectorVar<2> stranger;
  EXPECT_FALSE(solver.covariance(problem, linear, stranger, stranger, cxx));
  // Held constant: zero covariance, the other variable conditioned on it.
  y.set_constant(true);
  ASSERT_TRUE(solver.solve(problem, linear).converged());
  ASSERT_TRUE(solver.covariance(problem, linear, y, y, cyy));
  EXPECT_EQ(cyy, Eigen::Matrix3d::Zero());
  ASSERT_TRUE(solver.covariance(problem, linear, x, x, cxx));
  const Eigen::Matrix2d cxx_cond = (J.leftCols<2>().transpose() * J.leftCols<2>()).inverse();
  EXPECT_LT((cxx - cxx_cond).norm(), 1e-10 * cxx_cond.norm());
}

TEST(Solver, PosePriorCovarianceIsThePriorCovariance) {
  Mat6 S = Mat6::Identity();
  S.diagonal() << 0.04, 0.09, 0.01, 1e-4, 4e-4, 9e-4;
  S(0, 1) = S(1, 0) = 0.01;
  const Mat6 L = Eigen::LLT<Mat6>(S.inverse()).matrixU();  // L^T L = S^-1
  const Mat4 M = lie::se3_exp((Vec6() << 1, 2, 3, 0.1, 0.2, 0.3).finished());
  PoseVar pose;
  PosePriorCost prior(&pose, M, L);
  Problem problem;
  problem.add_variable(&pose);
  problem.add_cost_term(&prior);
  DenseSolver linear;
  Solver solver;
  ASSERT_TRUE(solver.solve(problem, linear).converged());
  EXPECT_LT(lie::se3_log(pose.value() * lie::se3_inverse(M)).norm(), 1e-10);
  Mat6 cov;
  ASSERT_TRUE(solver.covariance(problem, linear, pose, pose, cov));
  EXPECT_LT((cov - S).norm(), 1e-10);
}

// Dense backend on a bundle adjustment (poses and points unknown, first pose fixed): noise-free
// data, perturbed start, recovered to 1e-8.
TEST(Solver, DenseBundleAdjustmentRecoversPosesAndPoints) {
  std::mt19937 rng(1100);
  const StereoCamera cam = test::test_camera();
  const int num_poses = 4, num_points = 60;
  std::vector<Mat4> truth;
  for (int i = 0; i < num_poses; ++i) {
    // Driving forward along the camera z axis, 1 m apart.
    truth.push_back(
        lie::se3_exp((Vec6() << 0.02 * i, 0.0, -1.0 * i, 0.0, 0.01 * i, 0.0).finished()));
  }
  const std::vector<Vec3> pts = test::random_landmarks(rng, truth[0], num_points, 6.0, 20.0);
  std::vector<std::unique_ptr<PoseVar>> poses;
  std::vector<std::unique_ptr<PointVar>> points;
  std::vector<std::unique_ptr<StereoReprojectionCost>> terms;
  Problem problem;
  for (int i = 0; i < num_poses; ++i) {
    poses.push_back(std::make_unique<PoseVar>(
        i == 0 ? truth[i] : lie::se3_exp(test::random_twist(rng, 0.05, 0.01)) * truth[i]));
    problem.add_variable(poses.back().get());
  }
  poses[0]->set_constant(true);
  std::normal_distribution<double> n(0.0, 0.1);
  for (const Vec3& p : pts) {
    points.push_back(std::make_unique<PointVar>(p + Vec3(n(rng), n(rng), n(rng))));
    problem.add_variable(points.back().get());
    for (int i = 0; i < num_poses; ++i) {
      terms.push_back(std::make_unique<StereoReprojectionCost>(
          poses[i].get(), points.back().get(), cam, test::project_world(cam, truth[i], p),
          Mat3::Identity()));
      ASSERT_TRUE(problem.add_cost_term(terms.back().get()));
    }
  }
  DenseSolver linear;
  Solver solver;
  const SolverReport r = solver.solve(problem, linear);
  EXPECT_TRUE(r.converged()) << to_string(r.stop_reason);
  for (int i = 0; i < num_poses; ++i) {
    EXPECT_LT(lie::se3_log(truth[i] * lie::se3_inverse(poses[i]->value())).norm(), 1e-8) << i;
  }
  for (int j = 0; j < num_points; ++j) EXPECT_LT((points[j]->value() - pts[j]).norm(), 1e-8) << j;
}

TEST(Solver, ReportsNothingToSolveAndEvaluationFailure) {
  PoseVar pose;
  pose.set_constant(true);
  PosePriorCost prior(&pose, Mat4::Identity(), Mat6::Identity());
  Problem problem;
  problem.add_variable(&pose);
  problem.add_cost_term(&prior);
  DenseSolver linear;
  Solver solver;
  EXPECT_EQ(solver.solve(problem, linear).stop_reason, StopReason::kNothingToSolve);

  // A landmark behind the camera at the start: the linearisation cannot be evaluated.
  PoseVar cam_pose;
  StereoLandmarkCost behind(&cam_pose, Vec3(0, 0, -5), test::test_camera(), Vec3(320, 240, 300),
                            Mat3::Identity());
  Problem p2;
  p2.add_variable(&cam_pose);
  p2.add_cost_term(&behind);
  EXPECT_EQ(solver.solve(p2, linear).stop_reason, StopReason::kEvaluationFailed);
  // Terms referring to variables not in the problem are refused.
  PoseVar outsider;
  PosePriorCost stray(&outsider, Mat4::Identity(), Mat6::Identity());
  EXPECT_FALSE(p2.add_cost_term(&stray));
}

// After warm-up, re-solving (new measurements, fewer terms from a pool, covariance) performs no
// heap allocation: the per-frame localisation pattern.
TEST(Solver, NoHeapAllocationAfterWarmUp) {
  std::mt19937 rng(1200);
  const StereoCamera cam = test::test_camera();
  const Mat4 T_true = lie::se3_exp(test::random_twist(rng, 3.0, 0.5));
  const std::vector<Vec3> pts = test::random_landmarks(rng, T_true, 300, 3.0, 25.0);
  PoseVar pose;
  PosePriorCost prior(&pose, T_true, Mat6::Identity() * 10.0, RobustLoss::dcs());
  std::vector<std::unique_ptr<StereoLandmarkCost>> pool;
  for (const Vec3& p : pts) {
    pool.push_back(std::make_unique<StereoLandmarkCost>(
        &pose, p, cam, test::project_world(cam, T_true, p), Mat3::Identity(), RobustLoss::dcs()));
  }
  Problem problem;
  problem.reserve(4, 301, 301);
  DenseSolver linear(6);
  Solver solver;
  Mat6 cov;
  auto frame = [&](int count) {
    problem.clear();
    problem.add_variable(&pose);
    problem.add_cost_term(&prior);
    for (int i = 0; i < count; ++i) problem.add_cost_term(pool[i].get());
    pose.set_value(lie::se3_exp(test::random_twist(rng, 0.1, 0.02)) * T_true);
    const SolverReport r = solver.solve(problem, linear);
    const bool ok = solver.covariance(problem, linear, pose, pose, cov);
    return r.converged() && ok;
  };
  ASSERT_TRUE(frame(300));  // warm-up
  relazy::test::AllocCounter counter;
  bool all_ok = true;
  for (int count : {300, 250, 280, 120}) all_ok = frame(count) && all_ok;
  EXPECT_EQ(counter.count(), 0u);
  EXPECT_TRUE(all_ok);

  // Same for a problem with poses and points (dense BA shape), re-solved from new starts.
  std::vector<std::unique_ptr<PoseVar>> poses;
  std::vector<std::unique_ptr<PointVar>> points;
  std::vector<std::unique_ptr<StereoReprojectionCost>> terms;
  Problem ba;
  for (int i = 0; i < 3; ++i) {
    poses.push_back(std::make_unique<PoseVar>(
        lie::se3_exp((Vec6() << 0.0, 0.0, -0.5 * i, 0.0, 0.0, 0.0).finished()) * T_true));
    ba.add_variable(poses.back().get());
  }
  poses[0]->set_constant(true);
  for (int j = 0; j < 30; ++j) {
    points.push_back(std::make_unique<PointVar>(pts[j]));
    ba.add_variable(points.back().get());
    for (int i = 0; i < 3; ++i) {
      terms.push_back(std::make_unique<StereoReprojectionCost>(
          poses[i].get(), points.back().get(), cam,
          test::project_world(cam, poses[i]->value(), pts[j]) + Vec3(0.3, -0.2, 0.1),
          Mat3::Identity(), RobustLoss::huber(1.0)));
      ba.add_cost_term(terms.back().get());
    }
  }
  DenseSolver ba_linear;
  Eigen::Matrix<double, 6, 6> c66;
  ASSERT_TRUE(solver.solve(ba, ba_linear).converged());
  ASSERT_TRUE(solver.covariance(ba, ba_linear, *poses[1], *poses[2], c66));
  relazy::test::AllocCounter counter2;
  for (int rep = 0; rep < 3; ++rep) {
    for (auto& p : points) p->set_value(p->value() + Vec3(0.05, -0.02, 0.1));
    all_ok = solver.solve(ba, ba_linear).converged() && all_ok;
    all_ok = solver.covariance(ba, ba_linear, *poses[1], *poses[2], c66) && all_ok;
  }
  EXPECT_EQ(counter2.count(), 0u);
  EXPECT_TRUE(all_ok);
}

}  // namespace
}  // namespace relazy::solver
