#pragma once
// SchurSolver: the bundle-adjustment LinearSolver backend (linear_solver.hpp). Free 3-dim
// Euclidean variables (landmarks) are eliminated by the Schur complement (schur_complement.hpp):
// only the reduced pose system is factorised, densely for few poses, through CHOLMOD when its
// dimension exceeds dense_max_dim. A 3-dim Euclidean variable coupled to another eliminated one
// stays in the reduced system. After the first factorisation of a structure nothing allocates.
#include <cstdint>
#include <vector>

#include "estimator/solver/linear_solver.hpp"
#include "estimator/solver/schur_complement.hpp"

namespace relazy::solver {

class SchurSolver final : public LinearSolver {
 public:
  explicit SchurSolver(int dense_max_dim = SchurComplementSolver::kDefaultDenseMaxDim)
      : schur_(dense_max_dim) {}

  void analyze(const ProblemStructure& structure) override;
  BlockRef hessian_block(int a, int b) override;
  void set_zero() override;
  bool factorize(double lambda) override;
  void solve(Eigen::Ref<const Eigen::VectorXd> rhs, Eigen::Ref<Eigen::VectorXd> x) override;
  void multiply(Eigen::Ref<const Eigen::VectorXd> x, Eigen::Ref<Eigen::VectorXd> y) const override;
  bool inverse_block(int a, int b, Eigen::Ref<Eigen::MatrixXd> out) override;

  const SchurComplementSolver& schur() const { return schur_; }

 private:
  SchurComplementSolver schur_;
  std::vector<BlockPair> pairs_;
  std::vector<std::uint8_t> eliminable_;
  bool structure_ok_ = false;
};

}  // namespace relazy::solver
