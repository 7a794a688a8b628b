#include "estimator/solver/schur_solver.hpp"

#include "estimator/solver/cholmod_solver.hpp"

namespace relazy::solver {

void SchurSolver::analyze(const ProblemStructure& structure) {
  coupled_pairs(structure, pairs_);
  eliminable_.resize(structure.dims.size());
  for (std::size_t i = 0; i < structure.dims.size(); ++i) {
    eliminable_[i] = structure.kinds[i] == VariableKind::kEuclidean && structure.dims[i] == 3;
  }
  structure_ok_ = schur_.set_structure(structure.dims, eliminable_, pairs_);
}

BlockRef SchurSolver::hessian_block(int a, int b) {
  if (!structure_ok_) return {};
  const SchurBlockRef r = schur_.hessian_block(a, b);
  return {r.data, r.stride};
}

void SchurSolver::set_zero() {
  schur_.set_zero();
}

bool SchurSolver::factorize(double lambda) {
  return structure_ok_ && schur_.factorize(lambda, kMinDiagonal);
}

void SchurSolver::solve(Eigen::Ref<const Eigen::VectorXd> rhs, Eigen::Ref<Eigen::VectorXd> x) {
  if (!schur_.solve(std::span<const double>(rhs.data(), rhs.size()),
                    std::span<double>(x.data(), x.size()))) {
    x.setZero();  // no step rather than garbage
  }
}

void SchurSolver::multiply(Eigen::Ref<const Eigen::VectorXd> x,
                           Eigen::Ref<Eigen::VectorXd> y) const {
  schur_.multiply(std::span<const double>(x.data(), x.size()),
                  std::span<double>(y.data(), y.size()));
}

bool SchurSolver::inverse_block(int a, int b, Eigen::Ref<Eigen::MatrixXd> out) {
  return structure_ok_ && schur_.inverse_block(a, b, out);
}

}  // namespace relazy::solver
