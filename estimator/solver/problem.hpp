#pragma once
// Problem: the set of state variables and cost terms of one least-squares problem,
//
//     minimise  J(x) = sum_i rho_i(| L_i r_i(x) |)   over the free (non-constant) variables.
//
// The Problem does not own its variables or terms (the caller keeps them alive, typically in
// pools sized at start-up). It numbers the free variables, asks the LinearSolver to lay out H for
// their incidence, and caches, per term, where that term's blocks of H and g live, so that each
// linearisation is one virtual call per term writing straight into H.
//
// Real-time use: reserve() once for the largest problem, then per frame clear(), add the frame's
// variables and terms, and solve. Nothing allocates while the counts stay within the reservation
// and the backend's capacity. The structure is re-analysed only when it changed (variables or
// terms added or removed, a variable's constant flag toggled, or mark_structure_changed()).
#include <Eigen/Core>
#include <span>
#include <vector>

#include "estimator/solver/cost_term.hpp"
#include "estimator/solver/linear_solver.hpp"
#include "estimator/solver/variables.hpp"

namespace relazy::solver {

class Problem {
 public:
  Problem() = default;
  Problem(const Problem&) = delete;
  Problem& operator=(const Problem&) = delete;

  // Pre-sizes the internal arrays for up to this many variables, terms and (variable, term)
  // incidences, so that building and preparing such a problem does not allocate.
  void reserve(int max_variables, int max_terms, int max_incidences);

  // Adds a variable. False (and nothing happens) if it is null or already in this problem.
  bool add_variable(StateVar* var);
  // Adds a cost term. False if the term is invalid (null variable, dimension mismatch, repeated
  // variable) or uses a variable that has not been added to this problem.
  bool add_cost_term(CostTerm* term);
  // Removes all variables and terms, keeping the reserved capacity.
  void clear();
  // Tells the problem that a term's variables changed (SizedCostTerm::set_variable).
  void mark_structure_changed() { structure_changed_ = true; }

  std::span<StateVar* const> variables() const { return vars_; }
  std::span<CostTerm* const> cost_terms() const { return terms_; }

  // Total robust cost J at the current values. False if a term cannot be evaluated.
  bool evaluate_cost(double* cost) const;

  // --- used by Solver ---
  // Numbers the free variables and, when the structure changed (or `linear` is another backend
  // than last time), calls linear.analyze() and re-caches the block pointers.
  void prepare(LinearSolver& linear);
  int total_dim() const { return total_dim_; }
  // Zeroes H and g, then adds every term's IRLS linearisation; returns the cost in *cost.
  bool linearize(LinearSolver& linear, double* cost);
  // The gradient g from the last linearize() (length total_dim()).
  Eigen::Ref<const Eigen::VectorXd> gradient() const { return g_.head(total_dim_); }
  // Applies a stacked tangent step to the free variables.
  void plus(Eigen::Ref<const Eigen::VectorXd> dx);
  void save();
  void restore();
  // Offset and dimension of a free variable in the stacked state (offset -1 when constant).
  int offset_of(const StateVar& var) const;

 private:
  std::vector<StateVar*> vars_;
  std::vector<CostTerm*> terms_;
  std::vector<char> constant_cache_;
  std::vector<StateVar*> free_vars_;
  std::vector<int> dims_, offsets_;
  std::vector<VariableKind> kinds_;
  std::vector<int> term_offsets_, term_vars_;
  std::vector<int> slot_offsets_;  // per term: first gradient slot; hessian slots follow
  std::vector<BlockRef> slots_;
  Eigen::VectorXd g_;
  int total_dim_ = 0;
  bool structure_changed_ = true;
  const LinearSolver* analyzed_for_ = nullptr;
};

}  // namespace relazy::solver
