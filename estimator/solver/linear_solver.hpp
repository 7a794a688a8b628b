#pragma once
// The linear-algebra backend of the nonlinear solver: storage and factorisation of the
// block-structured Gauss-Newton normal equations
//
//     H dx = -g,   H = sum_i w_i J_i^T J_i,   g = sum_i w_i J_i^T e_i
//
// (J_i, e_i whitened by the term's square-root information, w_i its IRLS weight). The unknowns are
// the problem's free variables 0..n-1 (StateVar::index()), variable a occupying dims[a] entries at
// offsets[a] of the stacked tangent vector. Constant variables are not unknowns.
//
// Contract every backend implements (dense here; CHOLMOD and Schur-complement backends live beside
// it in estimator/solver/cholmod_* and schur_*):
//   1. analyze(structure): called by the Problem whenever the set of free variables or the
//      term-to-variable incidence changed. Builds the storage for H (it may allocate here, and only
//      here; a symbolic factorisation belongs here too). The incidence lists, per cost term, the
//      free variables it touches, so a sparse backend knows which blocks H_ab are non-zero (every
//      pair of variables sharing a term, plus every diagonal block).
//   2. hessian_block(a, b), a <= b: where block H_ab (dims[a] x dims[b], column-major, leading
//      dimension `stride`) lives. Only the upper block triangle (a <= b) is ever written; diagonal
//      blocks are written in full (symmetric). The pointer must stay valid until the next analyze.
//      Cost terms cache these pointers and accumulate into them directly with fixed-size Eigen
//      maps: no virtual call per block per iteration.
//   3. set_zero(): H = 0 (before every linearisation).
//   4. factorize(lambda): factorises H + lambda D, D = diag(max(H_ii, kMinDiagonal)) (lambda = 0:
//      Gauss-Newton / Dogleg; > 0: Levenberg-Marquardt). Leaves H itself unchanged, so it may be
//      called again with another lambda. Returns false when the matrix is not positive definite.
//   5. solve(rhs, x): x = (H + lambda D)^-1 rhs with the last factorisation (x may not alias rhs).
//   6. multiply(x, y): y = H x (undamped; used for the Dogleg Cauchy point and model reduction).
//   7. inverse_block(a, b, out): block (a, b) of H^-1 (any a, b) from the last factorisation; the
//      Solver calls it after factorize(0) at the solution to report covariances.
// After analyze, steps 3-7 must not allocate on the heap (the real-time rule of DESIGN.md
// section 3); they are called from one thread.
#include <Eigen/Core>
#include <span>

#include "estimator/solver/variables.hpp"

namespace relazy::solver {

// A block of H (or a segment of g) in its backend's storage: column-major, leading dimension
// `stride`. data == nullptr means "not an unknown" (a constant variable): nothing is added.
struct BlockRef {
  double* data = nullptr;
  int stride = 0;
};

// Shape of the normal equations, valid during LinearSolver::analyze.
struct ProblemStructure {
  int total_dim = 0;                    // sum of dims
  std::span<const int> dims;            // per free variable
  std::span<const int> offsets;         // per free variable, into the stacked tangent vector
  std::span<const VariableKind> kinds;  // per free variable (a Schur backend eliminates points)
  // Term t touches the free variables term_vars[term_offsets[t] .. term_offsets[t+1]).
  std::span<const int> term_offsets;  // size num_terms + 1
  std::span<const int> term_vars;
};

class LinearSolver {
 public:
  static constexpr double kMinDiagonal = 1e-12;

  virtual ~LinearSolver() = default;
  virtual void analyze(const ProblemStructure& structure) = 0;
  virtual BlockRef hessian_block(int a, int b) = 0;
  virtual void set_zero() = 0;
  virtual bool factorize(double lambda) = 0;
  virtual void solve(Eigen::Ref<const Eigen::VectorXd> rhs, Eigen::Ref<Eigen::VectorXd> x) = 0;
  virtual void multiply(Eigen::Ref<const Eigen::VectorXd> x,
                        Eigen::Ref<Eigen::VectorXd> y) const = 0;
  virtual bool inverse_block(int a, int b, Eigen::Ref<Eigen::MatrixXd> out) = 0;
};

}  // namespace relazy::solver
