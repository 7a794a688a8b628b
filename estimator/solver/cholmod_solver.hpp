#pragma once
// CholmodSolver: the sparse LinearSolver backend (linear_solver.hpp) over SuiteSparse CHOLMOD.
//
// H is kept as dense blocks (BlockCscMatrix) that cost terms accumulate into; factorize(lambda)
// assembles the upper triangle of H + lambda D into CHOLMOD's compressed-column array and runs
// the numeric factorisation. The symbolic analysis (fill-reducing ordering, supernodes) is made
// in analyze() only when the block sparsity pattern differs from the previous one, so a Problem
// re-analysed with the same structure, or rebuilt each frame with the same shape, keeps it.
// Supernodal or simplicial as CHOLMOD chooses. After the first factorisation of a pattern,
// set_zero/factorize/solve/multiply/inverse_block make no C++ heap allocation.
#include <vector>

#include "estimator/solver/cholmod_block_matrix.hpp"
#include "estimator/solver/cholmod_llt.hpp"
#include "estimator/solver/linear_solver.hpp"

namespace relazy::solver {

class CholmodSolver final : public LinearSolver {
 public:
  void analyze(const ProblemStructure& structure) override;
  BlockRef hessian_block(int a, int b) override;
  void set_zero() override;
  bool factorize(double lambda) override;
  void solve(Eigen::Ref<const Eigen::VectorXd> rhs, Eigen::Ref<Eigen::VectorXd> x) override;
  void multiply(Eigen::Ref<const Eigen::VectorXd> x, Eigen::Ref<Eigen::VectorXd> y) const override;
  bool inverse_block(int a, int b, Eigen::Ref<Eigen::MatrixXd> out) override;

  // Symbolic analyses / numeric factorisations made so far (the reuse contract is testable).
  int analysis_count() const { return llt_.analysis_count(); }
  int factorization_count() const { return llt_.factorization_count(); }
  const CholmodLlt& cholmod() const { return llt_; }
  // Status of the last factorize()/solve().
  SparseStatus status() const { return status_; }

 private:
  BlockCscMatrix H_;
  CholmodLlt llt_;
  std::vector<BlockPair> pairs_;
  std::vector<double> unit_, column_;
  SparseStatus status_ = SparseStatus::kNoFactor;
};

// Pairs of free variables that share a cost term (the off-diagonal blocks of H).
void coupled_pairs(const ProblemStructure& structure, std::vector<BlockPair>& pairs);

}  // namespace relazy::solver
