#pragma once
// BlockCscMatrix: a symmetric block-sparse matrix — the normal equations H = Jᵀ W J of a problem
// whose parameter blocks have small dense dimensions — kept as dense blocks and assembled on
// demand into the upper triangle of one compressed-column (CSC) array for CholmodLlt.
//
// set_structure() takes the block dimensions and the coupled block pairs (one per pair of
// parameter blocks sharing a cost term; order and duplicates do not matter, diagonal blocks are
// always present). Each block (i <= j) is stored dense, column-major with leading dimension
// block_size(i), so a cost term can accumulate into it through a fixed-size Eigen map; diagonal
// blocks are stored in full (symmetric). assemble() copies the upper triangle, plus optional
// Levenberg-Marquardt damping, into the CSC values through a precomputed scatter map, leaving the
// blocks unchanged. Calling set_structure() again with the same structure rebuilds and allocates
// nothing; set_zero(), add(), assemble() and multiply() never allocate.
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

  // Slot of block (i, j) in either order, -1 when the pair is not in the structure. Slots are
  // ordered by block column, then block row; slot_row(s) <= slot_col(s).
  int slot(int i, int j) const;
  int slots() const { return static_cast<int>(slot_row_.size()); }
  int slot_row(int s) const { return slot_row_[s]; }
  int slot_col(int s) const { return slot_col_[s]; }
  // Storage of slot s: block_size(slot_row(s)) x block_size(slot_col(s)), column-major, leading
  // dimension block_size(slot_row(s)). Valid until the structure changes.
  double* block(int s) { return blocks_.data() + slot_data_[s]; }
  const double* block(int s) const { return blocks_.data() + slot_data_[s]; }

  void set_zero();
  // All blocks' storage, slot after slot (two matrices of the same structure share the layout).
  std::span<double> block_values() { return blocks_; }
  std::span<const double> block_values() const { return blocks_; }

  // Adds M (block_size(i) x block_size(j)) to block (i, j); for i > j adds Mᵀ to block (j, i);
  // for i == j M must be symmetric. Returns false when the pair is not in the structure.
  template <typename Derived>
  bool add(int i, int j, const Eigen::MatrixBase<Derived>& M);

  // CSC values (upper triangle, pattern col_ptr()/row_idx()) of H + lambda diag(max(H_ii,
  // min_diagonal)). The blocks are not changed, so it can be called again with another lambda.
  std::span<const double> assemble(double lambda = 0.0, double min_diagonal = 0.0);

  // Diagonal entries of H (rows() entries).
  void diagonal(std::span<double> d) const;
  // y = H x (x, y have rows() entries and must not alias).
  void multiply(std::span<const double> x, std::span<double> y) const;
  // The full symmetric matrix (tests and diagnostics; allocates).
  Eigen::MatrixXd to_dense() const;

  std::span<const int> col_ptr() const { return col_ptr_; }
  std::span<const int> row_idx() const { return row_idx_; }

 private:
  std::vector<int> block_size_;
  std::vector<int> block_offset_;    // blocks() + 1 entries
  std::vector<int> col_slot_begin_;  // blocks() + 1 entries: slots of block column j
  std::vector<int> slot_row_;        // block row of each slot (ascending inside a block column)
  std::vector<int> slot_col_;
  std::vector<int> slot_data_;  // offset of each slot's dense block in blocks_
  std::vector<double> blocks_;
  std::vector<int> col_ptr_;
  std::vector<int> row_idx_;
  std::vector<int> source_;                   // CSC entry k is blocks_[source_[k]]
  std::vector<double> values_;                // CSC values written by assemble()
  std::vector<std::pair<int, int>> scratch_;  // (col, row) pairs while sorting, reused
};

template <typename Derived>
bool BlockCscMatrix::add(int i, int j, const Eigen::MatrixBase<Derived>& M) {
  const int s = slot(i, j);
  if (s < 0) return false;
  const int nr = block_size_[slot_row_[s]];
  const int nc = block_size_[slot_col_[s]];
  double* b = block(s);
  for (int c = 0; c < nc; ++c) {
    for (int r = 0; r < nr; ++r) b[c * nr + r] += i <= j ? M(r, c) : M(c, r);
  }
  return true;
}

}  // namespace relazy::solver
