#include "estimator/solver/cholmod_block_matrix.hpp"

#include <algorithm>

namespace relazy::solver {

bool BlockCscMatrix::set_structure(std::span<const int> block_sizes,
                                   std::span<const BlockPair> pairs, bool* changed) {
  if (changed) *changed = false;
  const int nb = static_cast<int>(block_sizes.size());
  bool valid = true;
  for (int s : block_sizes) valid = valid && s > 0;
  for (const BlockPair& p : pairs) valid = valid && p.a >= 0 && p.b >= 0 && p.a < nb && p.b < nb;
  if (!valid) {
    *this = BlockCscMatrix{};
    if (changed) *changed = true;
    return false;
  }

  // Upper-triangle block pairs as (column, row), plus every diagonal block; sorted, unique.
  scratch_.clear();
  for (const BlockPair& p : pairs) {
    if (p.a != p.b) scratch_.emplace_back(std::max(p.a, p.b), std::min(p.a, p.b));
  }
  for (int j = 0; j < nb; ++j) scratch_.emplace_back(j, j);
  std::sort(scratch_.begin(), scratch_.end());
  scratch_.erase(std::unique(scratch_.begin(), scratch_.end()), scratch_.end());

  bool same =
      std::equal(block_sizes.begin(), block_sizes.end(), block_size_.begin(), block_size_.end()) &&
      scratch_.size() == slot_row_.size();
  for (std::size_t k = 0; same && k < scratch_.size(); ++k) {
    same = scratch_[k].first == slot_col_[k] && scratch_[k].second == slot_row_[k];
  }
  if (same) return true;
  if (changed) *changed = true;

  block_size_.assign(block_sizes.begin(), block_sizes.end());
  block_offset_.assign(nb + 1, 0);
  for (int i = 0; i < nb; ++i) block_offset_[i + 1] = block_offset_[i] + block_size_[i];
  const int n = block_offset_[nb];

  const std::size_t ns = scratch_.size();
  slot_row_.resize(ns);
  slot_col_.resize(ns);
  slot_data_.resize(ns);
  col_slot_begin_.assign(nb + 1, 0);
  col_ptr_.assign(n + 1, 0);
  row_idx_.clear();
  source_.clear();

  int data = 0;
  std::size_t s = 0;
  for (int j = 0; j < nb; ++j) {
    col_slot_begin_[j] = static_cast<int>(s);
    const std::size_t first = s;
    for (; s < ns && scratch_[s].first == j; ++s) {
      slot_col_[s] = j;
      slot_row_[s] = scratch_[s].second;
      slot_data_[s] = data;
      data += block_size_[slot_row_[s]] * block_size_[j];
    }
    // In CSC order each column lists its off-diagonal blocks' rows, then the diagonal block's
    // upper part (the diagonal block is the last slot of its block column).
    for (int c = 0; c < block_size_[j]; ++c) {
      for (std::size_t k = first; k < s; ++k) {
        const int bi = slot_row_[k];
        const int nr = block_size_[bi];
        const int rmax = bi == j ? c + 1 : nr;
        for (int r = 0; r < rmax; ++r) {
          row_idx_.push_back(block_offset_[bi] + r);
          source_.push_back(slot_data_[k] + c * nr + r);
        }
      }
      col_ptr_[block_offset_[j] + c + 1] = static_cast<int>(row_idx_.size());
    }
  }
  col_slot_begin_[nb] = static_cast<int>(s);
  blocks_.assign(data, 0.0);
  values_.assign(row_idx_.size(), 0.0);
  return true;
}

int BlockCscMatrix::slot(int i, int j) const {
  if (i > j) std::swap(i, j);
  if (i < 0 || j >= blocks()) return -1;
  const int* begin = slot_row_.data() + col_slot_begin_[j];
  const int* end = slot_row_.data() + col_slot_begin_[j + 1];
  const int* it = std::lower_bound(begin, end, i);
  if (it == end || *it != i) return -1;
  return static_cast<int>(it - slot_row_.data());
}

void BlockCscMatrix::set_zero() {
  std::fill(blocks_.begin(), blocks_.end(), 0.0);
}

std::span<const double> BlockCscMatrix::assemble(double lambda, double min_diagonal) {
  const std::size_t nnz = values_.size();
  for (std::size_t k = 0; k < nnz; ++k) values_[k] = blocks_[source_[k]];
  if (lambda != 0.0) {
    const int n = rows();
    for (int c = 0; c < n; ++c) {
      double& d = values_[col_ptr_[c + 1] - 1];  // the diagonal ends each column
      d += lambda * std::max(d, min_diagonal);
    }
  }
  return values_;
}

void BlockCscMatrix::diagonal(std::span<double> d) const {
  for (int j = 0; j < blocks(); ++j) {
    const int s = col_slot_begin_[j + 1] - 1;  // diagonal slot
    const int nj = block_size_[j];
    for (int c = 0; c < nj; ++c) d[block_offset_[j] + c] = block(s)[c * nj + c];
  }
}

void BlockCscMatrix::multiply(std::span<const double> x, std::span<double> y) const {
  using Eigen::Map;
  using Eigen::MatrixXd;
  using Eigen::VectorXd;
  std::fill(y.begin(), y.begin() + rows(), 0.0);
  for (int s = 0; s < slots(); ++s) {
    const int i = slot_row_[s];
    const int j = slot_col_[s];
    const Map<const MatrixXd> B(block(s), block_size_[i], block_size_[j]);
    Map<VectorXd>(y.data() + block_offset_[i], block_size_[i]).noalias() +=
        B * Map<const VectorXd>(x.data() + block_offset_[j], block_size_[j]);
    if (i != j) {
      Map<VectorXd>(y.data() + block_offset_[j], block_size_[j]).noalias() +=
          B.transpose() * Map<const VectorXd>(x.data() + block_offset_[i], block_size_[i]);
    }
  }
}

Eigen::MatrixXd BlockCscMatrix::to_dense() const {
  const int n = rows();
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(n, n);
  for (int s = 0; s < slots(); ++s) {
    const int i = slot_row_[s];
    const int j = slot_col_[s];
    const Eigen::Map<const Eigen::MatrixXd> B(block(s), block_size_[i], block_size_[j]);
    H.block(block_offset_[i], block_offset_[j], block_size_[i], block_size_[j]) = B;
    if (i != j)
      H.block(block_offset_[j], block_offset_[i], block_size_[j], block_size_[i]) = B.transpose();
  }
  return H;
}

}  // namespace relazy::solver
