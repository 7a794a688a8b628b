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
  slot_pos_.resize(ns);
  col_slot_begin_.assign(nb + 1, 0);
  col_ptr_.assign(n + 1, 0);
  row_idx_.clear();

  std::size_t s = 0;
  for (int j = 0; j < nb; ++j) {
    col_slot_begin_[j] = static_cast<int>(s);
    const std::size_t first = s;
    int above = 0;  // rows of the off-diagonal blocks in this block column
    for (; s < ns && scratch_[s].first == j; ++s) {
      slot_col_[s] = j;
      slot_row_[s] = scratch_[s].second;
      slot_pos_[s] = above;
      if (scratch_[s].second != j) above += block_size_[scratch_[s].second];
    }
    // The diagonal block is the last slot of its column (largest row block), as CSC order needs.
    for (int c = 0; c < block_size_[j]; ++c) {
      for (std::size_t k = first; k < s; ++k) {
        const int bi = slot_row_[k];
        const int nr = bi == j ? c + 1 : block_size_[bi];
        for (int r = 0; r < nr; ++r) row_idx_.push_back(block_offset_[bi] + r);
      }
      col_ptr_[block_offset_[j] + c + 1] = static_cast<int>(row_idx_.size());
    }
  }
  col_slot_begin_[nb] = static_cast<int>(s);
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
  std::fill(values_.begin(), values_.end(), 0.0);
}

void BlockCscMatrix::add_diagonal(std::span<const double> d) {
  const int n = rows();
  for (int c = 0; c < n; ++c) values_[col_ptr_[c + 1] - 1] += d[c];  // diagonal ends each column
}

void BlockCscMatrix::diagonal(std::span<double> d) const {
  const int n = rows();
  for (int c = 0; c < n; ++c) d[c] = values_[col_ptr_[c + 1] - 1];
}

void BlockCscMatrix::multiply(std::span<const double> x, std::span<double> y) const {
  const int n = rows();
  std::fill(y.begin(), y.begin() + n, 0.0);
  for (int c = 0; c < n; ++c) {
    double acc = 0.0;
    for (int k = col_ptr_[c]; k < col_ptr_[c + 1]; ++k) {
      const int r = row_idx_[k];
      const double v = values_[k];
      acc += v * x[r];
      if (r != c) y[r] += v * x[c];
    }
    y[c] += acc;
  }
}

Eigen::MatrixXd BlockCscMatrix::to_dense() const {
  const int n = rows();
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(n, n);
  for (int c = 0; c < n; ++c) {
    for (int k = col_ptr_[c]; k < col_ptr_[c + 1]; ++k) {
      H(row_idx_[k], c) = values_[k];
      H(c, row_idx_[k]) = values_[k];
    }
  }
  return H;
}

}  // namespace relazy::solver
