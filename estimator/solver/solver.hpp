#pragma once
// Solver: Gauss-Newton, Levenberg-Marquardt and Powell's Dogleg over a Problem and a LinearSolver.
//
//   Problem problem;             // variables and cost terms (problem.hpp)
//   DenseSolver linear(6);       // or a CHOLMOD / Schur backend
//   Solver solver;               // SolverOptions{} = Dogleg with the steam constants
//   SolverReport r = solver.solve(problem, linear);
//   Mat6 cov; solver.covariance(problem, linear, pose, pose, cov);
//
// Every method linearises with IRLS (loss.hpp), solves H dx = -g through the backend and applies
// dx on the variables' manifolds. Dogleg (DESIGN.md section 5, after UTIAS steam): blend of the
// Gauss-Newton step and the Cauchy point inside a trust region that starts at the first
// Gauss-Newton step length; accept when actual/predicted cost reduction > 0.25, grow x3 (to at
// least 3 |step|) when > 0.75, otherwise shrink x0.5 and retry, at most 50 times per iteration.
// Levenberg-Marquardt: (H + lambda diag(H)) dx = -g, accept when the ratio > 0.25 and
// lambda x0.1, else lambda x10. Gauss-Newton takes every full step.
//
// Termination (checked in this order each iteration):
//   |g|_inf <= gradient_tolerance                    -> kGradientTolerance      (converged)
//   |dx| <= step_tolerance                            -> kStepTolerance          (converged)
//   predicted reduction <= 8 eps cost (rounding floor) -> kNoFurtherReduction    (converged)
//   after a step: cost change <= absolute_cost_change -> kAbsoluteCostChange     (converged)
//                 cost change <= relative_cost_change * previous cost
//                                                     -> kRelativeCostChange     (converged)
//   iterations == max_iterations (or the budget's cap) -> kMaxIterations
//   iterations >= 1 and CLOCK_MONOTONIC past the frame budget's deadline
//                                                     -> kDeadline  (budget.hpp; checked where
//                                                        the cap is, so a cut at k iterations is
//                                                        a cap of k)
//   trust region shrunk max_shrink_steps times        -> kTrustRegionExhausted
//   H not positive definite                           -> kLinearSolverFailed
//   a term cannot be evaluated at the current values  -> kEvaluationFailed
//   no free variables                                 -> kNothingToSolve
// The variables always hold the best accepted values, whatever the stop reason.
//
// Covariance: covariance(problem, linear, a, b, out) returns block (a, b) of H^-1 with H the
// Gauss-Newton Hessian J^T W J at the variables' current values (the IRLS weights included):
// the first-order covariance of the left perturbations of a and b. For a constant variable the
// block is zero. After the first solve of a problem shape nothing here allocates.
#include <Eigen/Core>

#include "estimator/solver/budget.hpp"
#include "estimator/solver/linear_solver.hpp"
#include "estimator/solver/problem.hpp"

namespace relazy::solver {

enum class StopReason {
  kNotRun,
  kGradientTolerance,
  kStepTolerance,
  kNoFurtherReduction,
  kAbsoluteCostChange,
  kRelativeCostChange,
  kMaxIterations,
  kDeadline,
  kTrustRegionExhausted,
  kLinearSolverFailed,
  kEvaluationFailed,
  kNothingToSolve,
};

const char* to_string(StopReason reason);
// True for the reasons that mean "at a minimum" (gradient, step, cost-change criteria).
bool is_converged(StopReason reason);

struct SolverOptions {
  enum class Method { kGaussNewton, kLevenbergMarquardt, kDogleg };
  Method method = Method::kDogleg;

  int max_iterations = 100;
  double relative_cost_change = 1e-4;  // steam's default
  double absolute_cost_change = 1e-10;
  double gradient_tolerance = 1e-10;
  double step_tolerance = 1e-12;

  // Dogleg trust region (steam constants, DESIGN.md section 5). initial_trust_radius <= 0: the
  // length of the first Gauss-Newton step.
  double ratio_threshold_shrink = 0.25;
  double ratio_threshold_grow = 0.75;
  double shrink_coeff = 0.5;
  double grow_coeff = 3.0;
  int max_shrink_steps = 50;
  double initial_trust_radius = 0.0;

  // Levenberg-Marquardt (steam constants).
  double lm_initial_lambda = 1e-4;
  double lm_ratio_threshold = 0.25;
  double lm_shrink_coeff = 0.1;
  double lm_grow_coeff = 10.0;
};

struct SolverReport {
  StopReason stop_reason = StopReason::kNotRun;
  int iterations = 0;        // accepted + rejected outer iterations (linearisations - 1)
  int cost_evaluations = 0;  // trial points evaluated (cost only)
  int linearizations = 0;
  double initial_cost = 0.0;
  double final_cost = 0.0;
  double trust_radius = 0.0;  // Dogleg: final trust-region radius; LM: final lambda
  bool converged() const { return is_converged(stop_reason); }
};

class Solver {
 public:
  explicit Solver(const SolverOptions& options = {}) : options_(options) {}
  const SolverOptions& options() const { return options_; }
  void set_options(const SolverOptions& options) { options_ = options; }

  SolverReport solve(Problem& problem, LinearSolver& linear);
  // Every solve from now on is one of its frame's (budget.hpp); nullptr: none. Not owned.
  void set_budget(FrameBudget* budget) { budget_ = budget; }

  // Block (a, b) of the covariance (a.dim() x b.dim()). Uses the factorisation the last solve()
  // left when that was taken at its final values, otherwise re-linearises at the current values
  // (so call it right after solve(), or expect one extra linearisation). False if a variable is
  // not in the problem, `out` has the wrong size, a term fails, or H is singular.
  bool covariance(Problem& problem, LinearSolver& linear, const StateVar& a, const StateVar& b,
                  Eigen::Ref<Eigen::MatrixXd> out);

 private:
  SolverReport solve_within_limits(Problem& problem, LinearSolver& linear);
  SolverReport solve_gauss_newton(Problem& problem, LinearSolver& linear, SolverReport report);
  SolverReport solve_trust_region(Problem& problem, LinearSolver& linear, SolverReport report);
  void ensure_workspace(int n);
  // Model reduction -(g.h + h.H h / 2) using workspace Hx_.
  double predicted_reduction(const LinearSolver& linear, Eigen::Ref<const Eigen::VectorXd> g,
                             Eigen::Ref<const Eigen::VectorXd> h);

  // The stop for the iteration about to start (after the cap and the deadline), or kNotRun.
  StopReason iteration_limit(int iterations) const;

  SolverOptions options_;
  FrameBudget* budget_ = nullptr;
  int max_iterations_ = 0;     // this solve's: options_ or the budget's cap
  std::int64_t deadline_ = 0;  // this solve's CLOCK_MONOTONIC deadline; 0: none
  Eigen::VectorXd h_gn_, h_sd_, h_, Hx_, rhs_;
  // The problem/backend pair whose H (linearised at the values solve() left) `linear` holds, and
  // whether `linear` also holds its undamped factorisation.
  const Problem* state_problem_ = nullptr;
  const LinearSolver* state_linear_ = nullptr;
  bool factorized_ = false;
};

}  // namespace relazy::solver
