#include "estimator/solver/cholmod_solver.hpp"

#include <algorithm>

namespace relazy::solver {

void coupled_pairs(const ProblemStructure& structure, std::vector<BlockPair>& pairs) {
  pairs.clear();
  const int nt = static_cast<int>(structure.term_offsets.size()) - 1;
  for (int t = 0; t < nt; ++t) {
    const int begin = structure.term_offsets[t], end = structure.term_offsets[t + 1];
    for (int i = begin; i < end; ++i) {
      for (int j = i + 1; j < end; ++j)
        pairs.push_back({structure.term_vars[i], structure.term_vars[j]});
    }
  }
}

void CholmodSolver::analyze(const ProblemStructure& structure) {
  coupled_pairs(structure, pairs_);
  status_ = SparseStatus::kNoFactor;
  if (!H_.set_structure(structure.dims, pairs_) || H_.rows() == 0) return;
  status_ = llt_.set_pattern(H_.rows(), H_.col_ptr(), H_.row_idx());
  if (status_ == SparseStatus::kOk) status_ = SparseStatus::kNoFactor;
  unit_.assign(H_.rows(), 0.0);
  column_.assign(H_.rows(), 0.0);
}

BlockRef CholmodSolver::hessian_block(int a, int b) {
  const int s = H_.slot(a, b);
  if (s < 0 || a > b) return {};
  return {H_.block(s), H_.block_size(a)};
}

void CholmodSolver::set_zero() {
  H_.set_zero();
}

bool CholmodSolver::factorize(double lambda) {
  if (H_.rows() == 0) return false;
  status_ = llt_.factorize(H_.assemble(lambda, kMinDiagonal));
  return status_ == SparseStatus::kOk;
}

void CholmodSolver::solve(Eigen::Ref<const Eigen::VectorXd> rhs, Eigen::Ref<Eigen::VectorXd> x) {
  status_ = llt_.solve(std::span<const double>(rhs.data(), rhs.size()),
                       std::span<double>(x.data(), x.size()));
  if (status_ != SparseStatus::kOk) x.setZero();  // no step rather than garbage
}

void CholmodSolver::multiply(Eigen::Ref<const Eigen::VectorXd> x,
                             Eigen::Ref<Eigen::VectorXd> y) const {
  H_.multiply(std::span<const double>(x.data(), x.size()), std::span<double>(y.data(), y.size()));
}

bool CholmodSolver::inverse_block(int a, int b, Eigen::Ref<Eigen::MatrixXd> out) {
  if (a < 0 || b < 0 || a >= H_.blocks() || b >= H_.blocks()) return false;
  if (out.rows() != H_.block_size(a) || out.cols() != H_.block_size(b)) return false;
  for (int t = 0; t < H_.block_size(b); ++t) {
    std::ranges::fill(unit_, 0.0);
    unit_[H_.block_offset(b) + t] = 1.0;
    if (llt_.solve(unit_, column_) != SparseStatus::kOk) return false;
    out.col(t) =
        Eigen::Map<const Eigen::VectorXd>(column_.data() + H_.block_offset(a), H_.block_size(a));
  }
  return true;
}

}  // namespace relazy::solver
