#pragma once
// CholmodLlt: sparse Cholesky factorisation of a symmetric positive definite matrix through
// SuiteSparse CHOLMOD, with the symbolic analysis kept while the sparsity pattern is unchanged.
//
// Input: A (n x n) as its upper triangle in compressed-column form (CSC): col_ptr (n + 1 entries),
// row_idx (ascending inside each column, row <= column), values in the same order.
// Output: x = A⁻¹ b.
//
// set_pattern() runs cholmod_analyze (fill-reducing ordering, elimination tree, supernodal or
// simplicial structure as CHOLMOD chooses) only when the pattern differs from the last one;
// factorize() is the numeric factorisation of every solver iteration; solve() the two triangular
// solves. After the first factorize()/solve() of a pattern no C++ heap allocation is made: the
// matrix arrays are the caller's, the factor's storage and CHOLMOD's solve workspace are reused
// (CHOLMOD's own temporaries inside cholmod_factorize are allocated and freed by SuiteSparse).
// Failure modes are values: a matrix that is not positive definite, a size mismatch.
#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>

namespace relazy::solver {

enum class SparseStatus : std::uint8_t {
  kOk,
  kNotPositiveDefinite,  // numeric factorisation met a non-positive pivot
  kNoFactor,             // solve() before a successful factorize(), or no pattern set
  kSizeMismatch,         // values/b/x not of the pattern's size
  kCholmodError,         // CHOLMOD reported an error (out of memory, invalid input)
};

const char* to_string(SparseStatus s);

class CholmodLlt {
 public:
  CholmodLlt();
  ~CholmodLlt();
  CholmodLlt(const CholmodLlt&) = delete;
  CholmodLlt& operator=(const CholmodLlt&) = delete;

  // Sets the pattern of A. *analysed (when given) tells whether a new symbolic analysis was made;
  // a pattern equal to the previous one reuses the analysis. kSizeMismatch on inconsistent
  // arrays, kCholmodError when CHOLMOD rejects the pattern.
  SparseStatus set_pattern(int n, std::span<const int> col_ptr, std::span<const int> row_idx,
                           bool* analysed = nullptr);

  // Numeric factorisation; values follow the pattern's order (col_ptr[n] entries). The values
  // are read in place (not copied) and need only live for this call.
  SparseStatus factorize(std::span<const double> values);

  // x = A⁻¹ b with the last successful factorisation; b and x have n entries (may be the same).
  SparseStatus solve(std::span<const double> b, std::span<double> x);

  int rows() const { return n_; }
  int nonzeros() const;
  // Number of cholmod_analyze / cholmod_factorize calls so far (the reuse contract is testable).
  int analysis_count() const { return analysis_count_; }
  int factorization_count() const { return factorization_count_; }
  // Whether CHOLMOD chose a supernodal factor for the current pattern.
  bool supernodal() const;
  // Nonzeros of the factor L (fill-in diagnostics).
  double factor_nonzeros() const;
  // Bytes CHOLMOD holds for this object (factor, workspace); constant across iterations of one
  // pattern. CHOLMOD itself still makes a permuted copy of A inside every cholmod_factorize and
  // frees it before returning: that is its allocator's business (SuiteSparse_config), not ours.
  std::size_t memory_in_use() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  int n_ = 0;
  bool factor_ok_ = false;
  int analysis_count_ = 0;
  int factorization_count_ = 0;
};

}  // namespace relazy::solver
