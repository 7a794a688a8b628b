#pragma once
// DenseSolver: the dense LinearSolver backend (see linear_solver.hpp for the contract).
//
// Stores H as a dense column-major matrix (upper triangle used) in a workspace of fixed capacity
// and factorises H + lambda D with an in-place Cholesky (Eigen LLT) into a second workspace, so H
// survives for Levenberg-Marquardt retries and the Dogleg model. Capacity grows (allocates) only
// in analyze() when a problem has more unknowns than ever before; construct with the largest
// expected size to never allocate at all. Best for up to a few hundred unknowns (a localisation
// pose, a small window); use the CHOLMOD or Schur backends for bundle adjustment at scale.
// Failure mode: factorize() returns false when H + lambda D is not positive definite (an
// unobservable direction, e.g. a free variable no term constrains).
#include <Eigen/Core>
#include <vector>

#include "estimator/solver/linear_solver.hpp"

namespace relazy::solver {

class DenseSolver final : public LinearSolver {
 public:
  explicit DenseSolver(int capacity = 0);

  void analyze(const ProblemStructure& structure) override;
  BlockRef hessian_block(int a, int b) override;
  void set_zero() override;
  bool factorize(double lambda) override;
  void solve(Eigen::Ref<const Eigen::VectorXd> rhs, Eigen::Ref<Eigen::VectorXd> x) override;
  void multiply(Eigen::Ref<const Eigen::VectorXd> x, Eigen::Ref<Eigen::VectorXd> y) const override;
  bool inverse_block(int a, int b, Eigen::Ref<Eigen::MatrixXd> out) override;

  int capacity() const { return capacity_; }
  // The current H (n x n, upper triangle valid) for inspection and tests.
  Eigen::Block<const Eigen::MatrixXd> hessian() const { return H_.topLeftCorner(n_, n_); }

 private:
  void reserve(int capacity);

  int capacity_ = 0;
  int n_ = 0;
  bool factorized_ = false;
  std::vector<int> offsets_, dims_;
  Eigen::MatrixXd H_;  // capacity x capacity
  Eigen::MatrixXd F_;  // Cholesky factor U (upper), U^T U = H + lambda D
  Eigen::VectorXd work_;
};

}  // namespace relazy::solver
