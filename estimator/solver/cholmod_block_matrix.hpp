#pragma once
// BlockCscMatrix: a symmetric block-sparse matrix (the normal equations H = Jᵀ W J of a problem
// whose parameter blocks have small dense dimensions) stored as the upper triangle of one
// compressed-column array, ready for CholmodLlt without conversion.
//
// set_structure() takes the block dimensions and the coupled block pairs (one per pair of
// parameter blocks that share a cost term; order and duplicates do not matter, diagonal blocks
// are always present) and lays out the CSC arrays so that every block (i <= j) is, in each of
// its columns, one contiguous run of values. Accumulation (add) then writes straight into the
// CHOLMOD array. When set_structure() is called again with the same structure nothing is rebuilt
// and nothing is allocated.
#include <Eigen/Core>

#include <cstdint>
#include <span>
#include <utility>
#include <vector>

namespace relazy::solver {

struct BlockPair {
  int a;
  int b;
};

class BlockCscMatrix {
 public:
  // Returns false (and leaves an empty matrix) when a block size is not positive or a pair
  // names a block out of range. *changed tells whether the layout was rebuilt.
  bool set_structure(std::span<const int> block_sizes, std::span<const BlockPair> pairs,
                     bool* changed = nullptr);

  int blocks() const { return static_cast<int>(block_size_.size()); }
  int rows() const { return block_offset_.empty() ? 0 : block_offset_.back(); }
  int block_size(int i) const { return block_size_[i]; }
  int block_offset(int i) const { return block_offset_[i]; }

  // Slot of block (i, j) in either order, -1 when the pair is not in the structure.
  int slot(int i, int j) const;
  int slots() const { return static_cast<int>(slot_row_.size()); }

  void set_zero();

  // Adds M (block_size(i) x block_size(j)) to block (i, j); for i > j adds Mᵀ to block (j, i);
  // for i == j M must be symmetric and only its upper triangle is read. Returns false when the
  // pair is not in the structure (nothing is added).
  template <typename Derived>
  bool add(int i, int j, const Eigen::MatrixBase<Derived>& M);
  // Same as add() with a slot from slot(i, j), skipping the search (i, j as in that call).
  template <typename Derived>
  void add_to_slot(int s, bool transposed, const Eigen::MatrixBase<Derived>& M);

  // Adds d to the diagonal (d has rows() entries), e.g. Levenberg-Marquardt damping.
  void add_diagonal(std::span<const double> d);
  // Diagonal entries of the matrix (rows() entries).
  void diagonal(std::span<double> d) const;
  // y = H x using the symmetric structure (x, y have rows() entries, must not alias).
  void multiply(std::span<const double> x, std::span<double> y) const;
  // The full symmetric matrix (tests and diagnostics; allocates).
  Eigen::MatrixXd to_dense() const;

  std::span<const int> col_ptr() const { return col_ptr_; }
  std::span<const int> row_idx() const { return row_idx_; }
  std::span<const double> values() const { return values_; }
  std::span<double> values() { return values_; }

 private:
  std::vector<int> block_size_;
  std::vector<int> block_offset_;    // blocks() + 1 entries
  std::vector<int> col_slot_begin_;  // blocks() + 1 entries: slots of block column j
  std::vector<int> slot_row_;        // block row of each slot (ascending inside a block column)
  std::vector<int> slot_col_;
  std::vector<int> slot_pos_;  // offset of the block's first row inside each of its columns
  std::vector<int> col_ptr_;
  std::vector<int> row_idx_;
  std::vector<double> values_;
  std::vector<std::pair<int, int>> scratch_;  // (col, row) pairs while sorting, reused
};

template <typename Derived>
bool BlockCscMatrix::add(int i, int j, const Eigen::MatrixBase<Derived>& M) {
  const int s = slot(i, j);
  if (s < 0) return false;
  add_to_slot(s, i > j, M);
  return true;
}

template <typename Derived>
void BlockCscMatrix::add_to_slot(int s, bool transposed, const Eigen::MatrixBase<Derived>& M) {
  const int bi = slot_row_[s];
  const int bj = slot_col_[s];
  const int nr = block_size_[bi];
  const int nc = block_size_[bj];
  const int col0 = block_offset_[bj];
  const int pos = slot_pos_[s];
  const bool diag = bi == bj;
  for (int c = 0; c < nc; ++c) {
    double* col = values_.data() + col_ptr_[col0 + c] + pos;
    const int rmax = diag ? c + 1 : nr;
    if (transposed) {
      for (int r = 0; r < rmax; ++r) col[r] += M(c, r);
    } else {
      for (int r = 0; r < rmax; ++r) col[r] += M(r, c);
    }
  }
}

}  // namespace relazy::solver
