#include "estimator/solver/dense_solver.hpp"

#include <Eigen/Cholesky>
#include <algorithm>

namespace relazy::solver {

DenseSolver::DenseSolver(int capacity) {
  reserve(capacity);
}

void DenseSolver::reserve(int capacity) {
  if (capacity <= capacity_) return;
  capacity_ = capacity;
  H_.setZero(capacity_, capacity_);
  F_.setZero(capacity_, capacity_);
  work_.setZero(capacity_);
}

void DenseSolver::analyze(const ProblemStructure& s) {
  reserve(s.total_dim);
  n_ = s.total_dim;
  offsets_.assign(s.offsets.begin(), s.offsets.end());
  dims_.assign(s.dims.begin(), s.dims.end());
  factorized_ = false;
}

BlockRef DenseSolver::hessian_block(int a, int b) {
  return {H_.data() + static_cast<Eigen::Index>(offsets_[b]) * capacity_ + offsets_[a], capacity_};
}

void DenseSolver::set_zero() {
  H_.topLeftCorner(n_, n_).setZero();
  factorized_ = false;
}

bool DenseSolver::factorize(double lambda) {
  auto F = F_.topLeftCorner(n_, n_);
  F.triangularView<Eigen::Upper>() = H_.topLeftCorner(n_, n_).triangularView<Eigen::Upper>();
  if (lambda > 0.0) {
    for (int i = 0; i < n_; ++i) F(i, i) += lambda * std::max(H_(i, i), kMinDiagonal);
  }
  // In place: the factor overwrites the upper triangle of F (no allocation).
  Eigen::LLT<Eigen::Ref<Eigen::MatrixXd>, Eigen::Upper> llt(F);
  factorized_ = llt.info() == Eigen::Success;
  return factorized_;
}

void DenseSolver::solve(Eigen::Ref<const Eigen::VectorXd> rhs, Eigen::Ref<Eigen::VectorXd> x) {
  const auto U = F_.topLeftCorner(n_, n_).triangularView<Eigen::Upper>();
  x = rhs;
  U.transpose().solveInPlace(x);
  U.solveInPlace(x);
}

void DenseSolver::multiply(Eigen::Ref<const Eigen::VectorXd> x,
                           Eigen::Ref<Eigen::VectorXd> y) const {
  y.noalias() = H_.topLeftCorner(n_, n_).selfadjointView<Eigen::Upper>() * x;
}

bool DenseSolver::inverse_block(int a, int b, Eigen::Ref<Eigen::MatrixXd> out) {
  if (!factorized_ || out.rows() != dims_[a] || out.cols() != dims_[b]) return false;
  auto e = work_.head(n_);
  for (int j = 0; j < dims_[b]; ++j) {
    e.setZero();
    e(offsets_[b] + j) = 1.0;
    const auto U = F_.topLeftCorner(n_, n_).triangularView<Eigen::Upper>();
    U.transpose().solveInPlace(e);
    U.solveInPlace(e);
    out.col(j) = e.segment(offsets_[a], dims_[a]);
  }
  return true;
}

}  // namespace relazy::solver
