#pragma once
// SchurComplementSolver: solves the block-structured normal equations of a bundle adjustment
//
//     [ C   E ] [dc]   [bc]        C: camera/pose blocks (any mix of sizes), coupled arbitrarily
//     [ Eᵀ  P ] [dp] = [bp]        P: block diagonal, one 3x3 block per eliminated point
//
// by eliminating the points: S = C − E P⁻¹ Eᵀ (the reduced camera system), S dc = bc − E P⁻¹ bp,
// then dp = P⁻¹ (bp − Eᵀ dc). S is factorised densely (Eigen LLT) when its dimension is at most
// `dense_max_dim`, otherwise sparsely through CholmodLlt (symbolic analysis kept while the
// pattern is unchanged).
//
// Which blocks are points: set_structure() takes, per block, whether it may be eliminated (a
// 3-dim Euclidean block, e.g. a landmark). A candidate coupled to an already eliminated candidate
// stays in the reduced system (greedy in index order), so P is always block diagonal.
//
// The matrix is stored as blocks the caller accumulates into (hessian_block); factorize() forms
// S for H + lambda D, D = diag(max(H_ii, min_diagonal)), and leaves H unchanged. After the first
// factorize/solve of a structure nothing allocates.
#include <Eigen/Cholesky>
#include <Eigen/Core>

#include <cstdint>
#include <optional>
#include <span>
#include <vector>

#include "estimator/solver/cholmod_block_matrix.hpp"
#include "estimator/solver/cholmod_llt.hpp"

namespace relazy::solver {

// A block of H in its backend's storage: column-major with leading dimension `stride`;
// data == nullptr when the block is not part of the structure.
struct SchurBlockRef {
  double* data = nullptr;
  int stride = 0;
};

class SchurComplementSolver {
 public:
  static constexpr int kDefaultDenseMaxDim = 600;  // 100 poses: dense LLT still beats CHOLMOD

  explicit SchurComplementSolver(int dense_max_dim = kDefaultDenseMaxDim)
      : dense_max_dim_(dense_max_dim) {}

  // block_sizes: every unknown block in stacked order; eliminable[i] != 0 marks a point candidate
  // (ignored unless block_sizes[i] == 3); pairs: blocks sharing a cost term. Returns false on
  // invalid input. Reuses everything (no allocation) when the structure is unchanged.
  bool set_structure(std::span<const int> block_sizes, std::span<const std::uint8_t> eliminable,
                     std::span<const BlockPair> pairs, bool* changed = nullptr);

  // Storage of H_ab for a <= b (a == b: full symmetric block).
  SchurBlockRef hessian_block(int a, int b);
  void set_zero();

  // Forms and factorises the reduced system of H + lambda D. False when H + lambda D is not
  // positive definite (a point block or S).
  bool factorize(double lambda = 0.0, double min_diagonal = 1e-12);
  // x = (H + lambda D)⁻¹ rhs with the last factorisation (rhs, x of rows() entries, no alias).
  bool solve(std::span<const double> rhs, std::span<double> x);
  // y = H x (undamped).
  void multiply(std::span<const double> x, std::span<double> y) const;
  // Block (a, b) of (H + lambda D)⁻¹ (dims a x b) from the last factorisation.
  bool inverse_block(int a, int b, Eigen::Ref<Eigen::MatrixXd> out);
  // The full symmetric H (tests; allocates).
  Eigen::MatrixXd to_dense() const;

  int rows() const { return offset_.empty() ? 0 : offset_.back(); }
  int eliminated_blocks() const { return static_cast<int>(point_block_.size()); }
  int reduced_dim() const { return hcc_.rows(); }
  bool reduced_is_dense() const { return reduced_dim() <= dense_max_dim_; }
  const CholmodLlt& reduced_cholmod() const { return sparse_llt_; }

 private:
  bool eliminate_point(int p, double lambda, double min_diagonal);
  int cam_size(int c) const { return hcc_.block_size(c); }

  int dense_max_dim_;
  // Structure, as last given (for change detection).
  std::vector<int> sizes_in_;
  std::vector<std::uint8_t> elim_in_;
  std::vector<std::pair<int, int>> pairs_in_;
  std::vector<std::pair<int, int>> scratch_;

  std::vector<int> offset_;  // stacked offsets of all blocks (+ total)
  std::vector<int> cam_of_;  // block -> camera index or -1
  std::vector<int> pt_of_;   // block -> point index or -1
  std::vector<int> cam_block_;
  std::vector<int> point_block_;

  BlockCscMatrix hcc_;        // C as accumulated (pattern: direct pairs and co-observing pairs)
  BlockCscMatrix s_;          // S, same layout
  std::vector<double> hpp_;   // 9 per point
  std::vector<double> vinv_;  // 9 per point: (P + lambda D_p)⁻¹
  // Observations of point p: obs_begin_[p] .. obs_begin_[p+1], sorted by camera.
  std::vector<int> obs_begin_;
  std::vector<int> obs_cam_;
  std::vector<int> obs_data_;                 // offset into hcp_ / w_ (cd x 3 doubles)
  std::vector<std::uint8_t> obs_transposed_;  // stored as H_pc (3 x cd) because point < camera
  std::vector<double> hcp_;
  std::vector<double> e_;  // E_k (cd x 3) per observation, normalised orientation
  std::vector<double> w_;  // W_k = E_k P⁻¹ per observation (cd x 3)
  // Per point, the S slot of each observation pair (k1 <= k2), row-major upper triangle.
  std::vector<int> pair_begin_;
  std::vector<int> pair_slot_;

  Eigen::MatrixXd s_dense_;
  // Sized by set_structure with emplace: Eigen's LLT(size) leaves its info and norm unset, so
  // moving one into place (operator=) reads an indeterminate enum (UBSan, make asan).
  std::optional<Eigen::LLT<Eigen::MatrixXd>> dense_llt_;
  CholmodLlt sparse_llt_;
  std::vector<double> rc_, xc_, unit_, column_;
  mutable std::vector<double> mx_, my_;  // multiply() scratch
  bool factor_ok_ = false;
};

}  // namespace relazy::solver
