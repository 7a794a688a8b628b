// CholmodLlt and BlockCscMatrix against dense Eigen computations on random block-sparse SPD
// matrices; the symbolic-analysis reuse contract; no allocation after the first solve.
#include <cholmod.h>
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <random>
#include <vector>

#include "estimator/solver/cholmod_block_matrix.hpp"
#include "estimator/solver/cholmod_llt.hpp"
#include "tests/support/alloc_counter.hpp"

namespace relazy::solver {
namespace {

struct RandomBlockProblem {
  std::vector<int> sizes;
  std::vector<BlockPair> pairs;
  Eigen::MatrixXd H;  // dense reference
  Eigen::VectorXd b;
};

// A random SPD block matrix: H = Σ_terms Jᵀ J over random "cost terms" coupling 1 or 2 blocks,
// plus a small ridge so every block is positive definite (as Jᵀ W J of a well-posed problem is).
RandomBlockProblem make_problem(int nblocks, int nterms, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> pick(0, nblocks - 1);
  std::normal_distribution<double> g(0.0, 1.0);
  RandomBlockProblem p;
  std::vector<int> offset{0};
  for (int i = 0; i < nblocks; ++i) {
    p.sizes.push_back(i % 3 == 0 ? 6 : 3);
    offset.push_back(offset.back() + p.sizes.back());
  }
  const int n = offset.back();
  p.H = Eigen::MatrixXd::Identity(n, n) * 0.1;
  for (int t = 0; t < nterms; ++t) {
    const int a = pick(rng);
    const int c = pick(rng);
    p.pairs.push_back({a, c});
    // J restricted to the columns of blocks a and c (the term's Jacobian is zero elsewhere).
    Eigen::MatrixXd Ja = Eigen::MatrixXd::NullaryExpr(4, p.sizes[a], [&] { return g(rng); });
    Eigen::MatrixXd Jc = Eigen::MatrixXd::NullaryExpr(4, p.sizes[c], [&] { return g(rng); });
    if (a == c) {
      Ja += Jc;
      p.H.block(offset[a], offset[a], p.sizes[a], p.sizes[a]) += Ja.transpose() * Ja;
    } else {
      p.H.block(offset[a], offset[a], p.sizes[a], p.sizes[a]) += Ja.transpose() * Ja;
      p.H.block(offset[c], offset[c], p.sizes[c], p.sizes[c]) += Jc.transpose() * Jc;
      p.H.block(offset[a], offset[c], p.sizes[a], p.sizes[c]) += Ja.transpose() * Jc;
      p.H.block(offset[c], offset[a], p.sizes[c], p.sizes[a]) += Jc.transpose() * Ja;
    }
  }
  p.b = Eigen::VectorXd::NullaryExpr(n, [&] { return g(rng); });
  return p;
}

void fill(BlockCscMatrix& A, const RandomBlockProblem& p) {
  A.set_zero();
  for (int j = 0; j < A.blocks(); ++j) {
    for (int i = 0; i <= j; ++i) {
      if (A.slot(i, j) < 0) continue;
      // Add the reference block in two halves, one of them transposed, to exercise both paths.
      const Eigen::MatrixXd blk =
          p.H.block(A.block_offset(i), A.block_offset(j), A.block_size(i), A.block_size(j));
      if (i == j) {
        ASSERT_TRUE(A.add(i, j, blk));
      } else {
        ASSERT_TRUE(A.add(i, j, 0.5 * blk));
        ASSERT_TRUE(A.add(j, i, (0.5 * blk).transpose()));
      }
    }
  }
}

TEST(SparseCholmod, BlockLayoutReproducesDenseMatrix) {
  const RandomBlockProblem p = make_problem(20, 40, 1);
  BlockCscMatrix A;
  ASSERT_TRUE(A.set_structure(p.sizes, p.pairs));
  fill(A, p);
  // Entries outside the structure are exactly zero in the reference (no term couples them).
  EXPECT_EQ((A.to_dense() - p.H).cwiseAbs().maxCoeff(), 0.0);
  std::vector<double> y(A.rows());
  A.multiply(std::span<const double>(p.b.data(), p.b.size()), y);
  EXPECT_LT((Eigen::Map<Eigen::VectorXd>(y.data(), y.size()) - p.H * p.b).norm(),
            1e-12 * p.b.norm() * p.H.norm());
  std::vector<double> d(A.rows());
  A.diagonal(d);
  EXPECT_EQ((Eigen::Map<Eigen::VectorXd>(d.data(), d.size()) - p.H.diagonal()).norm(), 0.0);
  // A pair outside the structure is refused and adds nothing.
  int absent_i = -1, absent_j = -1;
  for (int j = 0; j < A.blocks() && absent_i < 0; ++j)
    for (int i = 0; i < j && absent_i < 0; ++i)
      if (A.slot(i, j) < 0) absent_i = i, absent_j = j;
  ASSERT_GE(absent_i, 0);
  EXPECT_FALSE(A.add(absent_i, absent_j,
                     Eigen::MatrixXd::Ones(A.block_size(absent_i), A.block_size(absent_j))));
  EXPECT_EQ((A.to_dense() - p.H).cwiseAbs().maxCoeff(), 0.0);
}

TEST(SparseCholmod, AssemblesDampedSystemWithoutChangingBlocks) {
  const RandomBlockProblem p = make_problem(15, 30, 2);
  BlockCscMatrix A;
  ASSERT_TRUE(A.set_structure(p.sizes, p.pairs));
  fill(A, p);
  const double lambda = 0.3;
  CholmodLlt llt;
  ASSERT_EQ(llt.set_pattern(A.rows(), A.col_ptr(), A.row_idx()), SparseStatus::kOk);
  ASSERT_EQ(llt.factorize(A.assemble(lambda, 1e-12)), SparseStatus::kOk);
  Eigen::MatrixXd damped = p.H;
  damped.diagonal() *= 1.0 + lambda;  // diag(H) > 1e-12 here, so D = diag(H)
  std::vector<double> x(A.rows());
  ASSERT_EQ(llt.solve(std::span<const double>(p.b.data(), p.b.size()), x), SparseStatus::kOk);
  const Eigen::VectorXd ref = damped.llt().solve(p.b);
  EXPECT_LT((Eigen::Map<Eigen::VectorXd>(x.data(), x.size()) - ref).norm(), 1e-10 * ref.norm());
  EXPECT_EQ((A.to_dense() - p.H).cwiseAbs().maxCoeff(), 0.0);  // blocks untouched
}

TEST(SparseCholmod, RejectsInvalidStructure) {
  BlockCscMatrix A;
  const std::vector<int> sizes{3, 0};
  EXPECT_FALSE(A.set_structure(sizes, {}));
  const std::vector<int> ok{3, 3};
  const std::vector<BlockPair> bad{{0, 2}};
  EXPECT_FALSE(A.set_structure(ok, bad));
  EXPECT_EQ(A.rows(), 0);
}

// Solves against Eigen's dense LLT; relative 2-norm error of x below 1e-10 (the matrices have
// condition numbers around 1e4, so double-precision Cholesky gives ~1e-12).
void expect_solves(const RandomBlockProblem& p, CholmodLlt& llt, BlockCscMatrix& A) {
  fill(A, p);
  ASSERT_EQ(llt.factorize(A.assemble()), SparseStatus::kOk);
  std::vector<double> x(A.rows());
  ASSERT_EQ(llt.solve(std::span<const double>(p.b.data(), p.b.size()), x), SparseStatus::kOk);
  const Eigen::VectorXd ref = p.H.llt().solve(p.b);
  EXPECT_LT((Eigen::Map<Eigen::VectorXd>(x.data(), x.size()) - ref).norm(), 1e-10 * ref.norm());
}

TEST(SparseCholmod, SolvesLikeDenseCholeskySimplicialAndSupernodal) {
  // A sparse chain-like matrix (simplicial) and a densely coupled one (supernodal): CHOLMOD
  // picks the method from the flop count; both paths must give the dense answer.
  bool saw_simplicial = false, saw_supernodal = false;
  for (auto [nb, nt] : {std::pair{60, 30}, std::pair{80, 3000}}) {
    const RandomBlockProblem p = make_problem(nb, nt, static_cast<unsigned>(nb + nt));
    BlockCscMatrix A;
    ASSERT_TRUE(A.set_structure(p.sizes, p.pairs));
    CholmodLlt llt;
    ASSERT_EQ(llt.set_pattern(A.rows(), A.col_ptr(), A.row_idx()), SparseStatus::kOk);
    expect_solves(p, llt, A);
    (llt.supernodal() ? saw_supernodal : saw_simplicial) = true;
  }
  EXPECT_TRUE(saw_simplicial);
  EXPECT_TRUE(saw_supernodal);
}

TEST(SparseCholmod, AnalysisReusedWhilePatternUnchanged) {
  RandomBlockProblem p = make_problem(30, 60, 7);
  BlockCscMatrix A;
  CholmodLlt llt;
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> scale(1.0, 2.0);  // keeps H positive definite
  for (int it = 0; it < 5; ++it) {
    // New values every iteration (as a Gauss-Newton solver relinearises), same pattern.
    p.H.diagonal() *= scale(rng);
    bool changed = true, analysed = true;
    ASSERT_TRUE(A.set_structure(p.sizes, p.pairs, &changed));
    EXPECT_EQ(changed, it == 0);
    ASSERT_EQ(llt.set_pattern(A.rows(), A.col_ptr(), A.row_idx(), &analysed), SparseStatus::kOk);
    EXPECT_EQ(analysed, it == 0);
    expect_solves(p, llt, A);
  }
  EXPECT_EQ(llt.analysis_count(), 1);
  EXPECT_EQ(llt.factorization_count(), 5);

  // A new coupling changes the pattern: the analysis is redone once, then reused again.
  RandomBlockProblem q = make_problem(30, 61, 7);
  bool changed = false;
  ASSERT_TRUE(A.set_structure(q.sizes, q.pairs, &changed));
  EXPECT_TRUE(changed);
  for (int it = 0; it < 3; ++it) {
    ASSERT_EQ(llt.set_pattern(A.rows(), A.col_ptr(), A.row_idx()), SparseStatus::kOk);
    expect_solves(q, llt, A);
  }
  EXPECT_EQ(llt.analysis_count(), 2);
  EXPECT_EQ(llt.factorization_count(), 8);
}

TEST(SparseCholmod, ReportsIndefiniteMatrixAndRecovers) {
  const RandomBlockProblem p = make_problem(10, 20, 11);
  BlockCscMatrix A;
  ASSERT_TRUE(A.set_structure(p.sizes, p.pairs));
  CholmodLlt llt;
  ASSERT_EQ(llt.set_pattern(A.rows(), A.col_ptr(), A.row_idx()), SparseStatus::kOk);
  std::vector<double> x(A.rows());
  EXPECT_EQ(llt.solve(std::span<const double>(p.b.data(), p.b.size()), x), SparseStatus::kNoFactor);
  fill(A, p);
  for (int j = 0; j < A.blocks(); ++j) {
    A.add(j, j, -1e6 * Eigen::MatrixXd::Identity(A.block_size(j), A.block_size(j)));
  }
  EXPECT_EQ(llt.factorize(A.assemble()), SparseStatus::kNotPositiveDefinite);
  EXPECT_EQ(llt.solve(std::span<const double>(p.b.data(), p.b.size()), x), SparseStatus::kNoFactor);
  const std::vector<double> short_values(3, 1.0);
  EXPECT_EQ(llt.factorize(short_values), SparseStatus::kSizeMismatch);
  expect_solves(p, llt, A);
}

// Counts CHOLMOD's own allocations (SuiteSparse routes them through SuiteSparse_config).
thread_local int t_cholmod_allocs = 0;
void* counting_malloc(std::size_t n) {
  ++t_cholmod_allocs;
  return std::malloc(n);
}
void* counting_calloc(std::size_t n, std::size_t s) {
  ++t_cholmod_allocs;
  return std::calloc(n, s);
}
void* counting_realloc(void* p, std::size_t n) {
  ++t_cholmod_allocs;
  return std::realloc(p, n);
}

TEST(SparseCholmod, NoAllocationAfterFirstSolve) {
  auto saved = SuiteSparse_config;
  SuiteSparse_config.malloc_func = counting_malloc;
  SuiteSparse_config.calloc_func = counting_calloc;
  SuiteSparse_config.realloc_func = counting_realloc;
  for (auto [nb, nt] : {std::pair{60, 30}, std::pair{80, 3000}}) {
    const RandomBlockProblem p = make_problem(nb, nt, 5);
    BlockCscMatrix A;
    CholmodLlt llt;
    std::vector<double> x(p.b.size());
    const std::span<const double> b(p.b.data(), p.b.size());
    auto iteration = [&] {
      A.set_structure(p.sizes, p.pairs);
      llt.set_pattern(A.rows(), A.col_ptr(), A.row_idx());
      A.set_zero();
      for (int j = 0; j < A.blocks(); ++j) {
        A.add(j, j,
              Eigen::Matrix<double, 6, 6>::Identity().topLeftCorner(A.block_size(j),
                                                                    A.block_size(j)));
      }
      EXPECT_EQ(llt.factorize(A.assemble()), SparseStatus::kOk);
      EXPECT_EQ(llt.solve(b, x), SparseStatus::kOk);
    };
    iteration();  // warm-up: layout, analysis, factor storage, solve workspace
    const std::size_t held = llt.memory_in_use();
    t_cholmod_allocs = 0;
    iteration();
    const int cholmod_allocs_per_iteration = t_cholmod_allocs;
    test::AllocCounter counter;
    t_cholmod_allocs = 0;
    for (int it = 0; it < 5; ++it) iteration();
    EXPECT_EQ(counter.count(), 0u) << nb << " blocks";
    // CHOLMOD's internal temporaries (the permuted copy of A) are freed inside each call: the
    // count per iteration is constant and the memory it holds does not grow.
    EXPECT_EQ(t_cholmod_allocs, 5 * cholmod_allocs_per_iteration);
    EXPECT_EQ(llt.memory_in_use(), held);
    EXPECT_EQ(llt.analysis_count(), 1);
  }
  SuiteSparse_config = saved;
}

}  // namespace
}  // namespace relazy::solver
