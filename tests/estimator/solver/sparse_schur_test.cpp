// SchurComplementSolver against dense Eigen solutions of the same normal equations: random
// bundle-adjustment structures (poses interleaved with points so both block orientations occur,
// a non-6-dim "camera" block, point-to-point couplings that must stay in the reduced system),
// dense and CHOLMOD reduced systems, damping, covariance blocks, no allocation after warm-up.
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/LU>
#include <random>
#include <vector>

#include "estimator/solver/schur_complement.hpp"
#include "tests/support/alloc_counter.hpp"

namespace relazy::solver {
namespace {

struct RandomBa {
  std::vector<int> sizes;
  std::vector<std::uint8_t> eliminable;
  std::vector<BlockPair> pairs;
  std::vector<int> offset;
  Eigen::MatrixXd H;
  Eigen::VectorXd b;
};

// ncam poses (one 4-dim block among them), npts points; every point seen by 2..4 poses; a prior
// chain between consecutive poses; `linked` point pairs coupled directly (not both eliminable).
RandomBa make_ba(int ncam, int npts, int linked, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  RandomBa p;
  std::vector<int> cams, pts;
  // Interleave: a pose after every npts/ncam points, so some points precede their poses.
  for (int i = 0, c = 0; i < npts; ++i) {
    if (c < ncam && i % std::max(1, npts / ncam) == 0) {
      cams.push_back(static_cast<int>(p.sizes.size()));
      p.sizes.push_back(c == 1 ? 4 : 6);
      p.eliminable.push_back(0);
      ++c;
    }
    pts.push_back(static_cast<int>(p.sizes.size()));
    p.sizes.push_back(3);
    p.eliminable.push_back(1);
  }
  while (static_cast<int>(cams.size()) < ncam) {
    cams.push_back(static_cast<int>(p.sizes.size()));
    p.sizes.push_back(6);
    p.eliminable.push_back(0);
  }
  p.offset.assign(1, 0);
  for (int s : p.sizes) p.offset.push_back(p.offset.back() + s);
  const int n = p.offset.back();
  p.H = Eigen::MatrixXd::Zero(n, n);
  auto add_term = [&](int a, int c, int rows) {
    p.pairs.push_back({a, c});
    const Eigen::MatrixXd Ja =
        Eigen::MatrixXd::NullaryExpr(rows, p.sizes[a], [&] { return g(rng); });
    const Eigen::MatrixXd Jc =
        Eigen::MatrixXd::NullaryExpr(rows, p.sizes[c], [&] { return g(rng); });
    p.H.block(p.offset[a], p.offset[a], p.sizes[a], p.sizes[a]) += Ja.transpose() * Ja;
    p.H.block(p.offset[c], p.offset[c], p.sizes[c], p.sizes[c]) += Jc.transpose() * Jc;
    p.H.block(p.offset[a], p.offset[c], p.sizes[a], p.sizes[c]) += Ja.transpose() * Jc;
    p.H.block(p.offset[c], p.offset[a], p.sizes[c], p.sizes[a]) += Jc.transpose() * Ja;
  };
  std::uniform_int_distribution<int> cam_pick(0, ncam - 1);
  for (int pt : pts) {
    const int first = cam_pick(rng);
    const int count = 2 + static_cast<int>(rng() % 3);
    for (int k = 0; k < count; ++k) add_term(cams[(first + k) % ncam], pt, 2);
  }
  for (int c = 0; c + 1 < ncam; ++c) add_term(cams[c], cams[c + 1], 6);
  for (int l = 0; l < linked; ++l) add_term(pts[2 * l], pts[2 * l + 1], 3);
  p.H.diagonal().array() += 1e-3;
  p.b = Eigen::VectorXd::NullaryExpr(n, [&] { return g(rng); });
  return p;
}

// The upper-triangle blocks (a <= b) of the structure, diagonal included.
std::vector<std::pair<int, int>> upper_blocks(const RandomBa& p) {
  std::vector<std::pair<int, int>> blocks;
  for (int i = 0; i < static_cast<int>(p.sizes.size()); ++i) blocks.emplace_back(i, i);
  for (const BlockPair& q : p.pairs) blocks.emplace_back(std::min(q.a, q.b), std::max(q.a, q.b));
  std::sort(blocks.begin(), blocks.end());
  blocks.erase(std::unique(blocks.begin(), blocks.end()), blocks.end());
  return blocks;
}

// Writes H into the solver the way cost terms do: upper block triangle through hessian_block.
void write(SchurComplementSolver& s, const RandomBa& p,
           const std::vector<std::pair<int, int>>& blocks) {
  s.set_zero();
  for (const auto& [a, b] : blocks) {
    const SchurBlockRef r = s.hessian_block(a, b);
    ASSERT_NE(r.data, nullptr) << a << "," << b;
    Eigen::Map<Eigen::MatrixXd, 0, Eigen::OuterStride<>>(r.data, p.sizes[a], p.sizes[b],
                                                         Eigen::OuterStride<>(r.stride)) +=
        p.H.block(p.offset[a], p.offset[b], p.sizes[a], p.sizes[b]);
  }
}

void fill(SchurComplementSolver& s, const RandomBa& p) {
  write(s, p, upper_blocks(p));
}

Eigen::MatrixXd damped(const RandomBa& p, double lambda) {
  Eigen::MatrixXd A = p.H;
  A.diagonal() *= 1.0 + lambda;  // every H_ii > 1e-12 here
  return A;
}

void expect_matches_dense(SchurComplementSolver& s, const RandomBa& p, double lambda) {
  ASSERT_TRUE(s.factorize(lambda));
  Eigen::VectorXd x(p.b.size());
  ASSERT_TRUE(s.solve(std::span<const double>(p.b.data(), p.b.size()),
                      std::span<double>(x.data(), x.size())));
  const Eigen::VectorXd ref = damped(p, lambda).llt().solve(p.b);
  // Relative 2-norm error; the matrices have condition numbers up to ~1e6.
  EXPECT_LT((x - ref).norm(), 1e-9 * ref.norm()) << "lambda " << lambda;
}

class SparseSchur : public ::testing::TestWithParam<int> {};  // param: dense_max_dim

TEST_P(SparseSchur, SolvesLikeDenseCholesky) {
  const RandomBa p = make_ba(8, 120, 5, 1);
  SchurComplementSolver s(GetParam());
  ASSERT_TRUE(s.set_structure(p.sizes, p.eliminable, p.pairs));
  // The 10 linked points: one of each pair stays in the reduced system.
  EXPECT_EQ(s.eliminated_blocks(), 120 - 5);
  EXPECT_EQ(s.reduced_dim(), 7 * 6 + 4 + 5 * 3);
  EXPECT_EQ(s.reduced_is_dense(), GetParam() > 0);
  fill(s, p);
  EXPECT_EQ((s.to_dense() - p.H).cwiseAbs().maxCoeff(), 0.0);
  expect_matches_dense(s, p, 0.0);
  expect_matches_dense(s, p, 0.5);  // H unchanged by the damped factorisation
  expect_matches_dense(s, p, 0.0);
}

TEST_P(SparseSchur, MultipliesAndInvertsBlocks) {
  const RandomBa p = make_ba(6, 60, 2, 2);
  SchurComplementSolver s(GetParam());
  ASSERT_TRUE(s.set_structure(p.sizes, p.eliminable, p.pairs));
  fill(s, p);
  Eigen::VectorXd y(p.b.size());
  s.multiply(std::span<const double>(p.b.data(), p.b.size()),
             std::span<double>(y.data(), y.size()));
  EXPECT_LT((y - p.H * p.b).norm(), 1e-12 * (p.H * p.b).norm());
  ASSERT_TRUE(s.factorize(0.0));
  const Eigen::MatrixXd Hinv = p.H.inverse();
  // A pose block, a point block, and pose-point / point-pose cross blocks.
  for (auto [a, b] :
       {std::pair{0, 0}, std::pair{1, 1}, std::pair{0, 1}, std::pair{1, 0}, std::pair{5, 12}}) {
    Eigen::MatrixXd out(p.sizes[a], p.sizes[b]);
    ASSERT_TRUE(s.inverse_block(a, b, out));
    const Eigen::MatrixXd ref = Hinv.block(p.offset[a], p.offset[b], p.sizes[a], p.sizes[b]);
    EXPECT_LT((out - ref).norm(), 1e-8 * ref.norm() + 1e-12) << a << "," << b;
  }
}

TEST_P(SparseSchur, RejectsIndefinitePointBlock) {
  const RandomBa p = make_ba(4, 20, 0, 3);
  SchurComplementSolver s(GetParam());
  ASSERT_TRUE(s.set_structure(p.sizes, p.eliminable, p.pairs));
  fill(s, p);
  const int pt = 1;  // first point block (block 0 is a pose)
  ASSERT_EQ(p.sizes[pt], 3);
  Eigen::Map<Eigen::Matrix3d>(s.hessian_block(pt, pt).data) -= 1e6 * Eigen::Matrix3d::Identity();
  EXPECT_FALSE(s.factorize(0.0));
  Eigen::VectorXd x(p.b.size());
  EXPECT_FALSE(s.solve(std::span<const double>(p.b.data(), p.b.size()),
                       std::span<double>(x.data(), x.size())));
}

TEST_P(SparseSchur, NoAllocationAfterWarmUpAndAnalysisReused) {
  const RandomBa p = make_ba(12, 300, 3, 4);
  SchurComplementSolver s(GetParam());
  Eigen::VectorXd x(p.b.size()), y(p.b.size());
  const std::span<const double> b(p.b.data(), p.b.size());
  auto iteration = [&] {
    s.set_structure(p.sizes, p.eliminable, p.pairs);
    fill(s, p);
    EXPECT_TRUE(s.factorize(0.1));
    EXPECT_TRUE(s.solve(b, std::span<double>(x.data(), x.size())));
    s.multiply(b, std::span<double>(y.data(), y.size()));
  };
  iteration();
  const auto blocks = upper_blocks(p);
  test::AllocCounter counter;
  for (int it = 0; it < 3; ++it) {
    bool changed = true;
    s.set_structure(p.sizes, p.eliminable, p.pairs, &changed);
    EXPECT_FALSE(changed);
    write(s, p, blocks);
    EXPECT_TRUE(s.factorize(0.1));
    EXPECT_TRUE(s.solve(b, std::span<double>(x.data(), x.size())));
    s.multiply(b, std::span<double>(y.data(), y.size()));
  }
  EXPECT_EQ(counter.count(), 0u);
  EXPECT_LT((x - damped(p, 0.1).llt().solve(p.b)).norm(), 1e-9 * x.norm());
  if (!s.reduced_is_dense()) {
    EXPECT_EQ(s.reduced_cholmod().analysis_count(), 1);
  }
}

INSTANTIATE_TEST_SUITE_P(ReducedSystem, SparseSchur, ::testing::Values(600, 0),
                         [](const auto& info) { return info.param > 0 ? "Dense" : "Cholmod"; });

}  // namespace
}  // namespace relazy::solver
