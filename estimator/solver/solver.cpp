#include "estimator/solver/solver.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "src/msg/time.hpp"

namespace relazy::solver {
namespace {
constexpr double kCostResolution = 8.0 * std::numeric_limits<double>::epsilon();
}  // namespace

const char* to_string(StopReason reason) {
  switch (reason) {
    case StopReason::kNotRun:
      return "not run";
    case StopReason::kGradientTolerance:
      return "gradient below tolerance";
    case StopReason::kStepTolerance:
      return "step below tolerance";
    case StopReason::kNoFurtherReduction:
      return "model predicts no further reduction";
    case StopReason::kAbsoluteCostChange:
      return "absolute cost change below threshold";
    case StopReason::kRelativeCostChange:
      return "relative cost change below threshold";
    case StopReason::kMaxIterations:
      return "maximum iterations reached";
    case StopReason::kDeadline:
      return "the frame's deadline passed";
    case StopReason::kTrustRegionExhausted:
      return "trust region shrunk too many times";
    case StopReason::kLinearSolverFailed:
      return "normal equations not positive definite";
    case StopReason::kEvaluationFailed:
      return "a cost term could not be evaluated";
    case StopReason::kNothingToSolve:
      return "no free variables";
  }
  return "unknown";
}

bool is_converged(StopReason reason) {
  switch (reason) {
    case StopReason::kGradientTolerance:
    case StopReason::kStepTolerance:
    case StopReason::kNoFurtherReduction:
    case StopReason::kAbsoluteCostChange:
    case StopReason::kRelativeCostChange:
      return true;
    default:
      return false;
  }
}

void Solver::ensure_workspace(int n) {
  for (Eigen::VectorXd* v : {&h_gn_, &h_sd_, &h_, &Hx_, &rhs_}) {
    if (v->size() < n) v->resize(n);
  }
}

double Solver::predicted_reduction(const LinearSolver& linear, Eigen::Ref<const Eigen::VectorXd> g,
                                   Eigen::Ref<const Eigen::VectorXd> h) {
  auto Hh = Hx_.head(h.size());
  linear.multiply(h, Hh);
  return -(g.dot(h) + 0.5 * h.dot(Hh));
}

StopReason Solver::iteration_limit(int iterations) const {
  if (iterations >= max_iterations_) return StopReason::kMaxIterations;
  if (deadline_ != 0 && iterations >= 1 && msg::mono_now_ns() >= deadline_)
    return StopReason::kDeadline;
  return StopReason::kNotRun;
}

SolverReport Solver::solve(Problem& problem, LinearSolver& linear) {
  // From here on the linearisation in `linear` is at the problem's current values.
  state_problem_ = &problem;
  state_linear_ = &linear;
  factorized_ = false;
  max_iterations_ = options_.max_iterations;
  deadline_ = 0;
  int solve_index = -1;
  if (budget_) {
    int cap = -1;
    solve_index = budget_->next_solve(&deadline_, &cap);
    if (cap >= 0) max_iterations_ = std::min(max_iterations_, cap);
  }
  SolverReport report = solve_within_limits(problem, linear);
  if (budget_ && report.stop_reason == StopReason::kDeadline)
    budget_->note_cut(solve_index, report.iterations);
  return report;
}

SolverReport Solver::solve_within_limits(Problem& problem, LinearSolver& linear) {
  SolverReport report;
  problem.prepare(linear);
  ensure_workspace(problem.total_dim());
  if (problem.total_dim() == 0) {
    double c = 0.0;
    const bool ok = problem.evaluate_cost(&c);
    report.initial_cost = report.final_cost = c;
    report.cost_evaluations = 1;
    report.stop_reason = ok ? StopReason::kNothingToSolve : StopReason::kEvaluationFailed;
    return report;
  }
  report = options_.method == SolverOptions::Method::kGaussNewton
               ? solve_gauss_newton(problem, linear, report)
               : solve_trust_region(problem, linear, report);
  // A failed linearisation leaves H incomplete: covariance() must re-linearise.
  if (report.stop_reason == StopReason::kEvaluationFailed) state_problem_ = nullptr;
  return report;
}

SolverReport Solver::solve_gauss_newton(Problem& problem, LinearSolver& linear,
                                        SolverReport report) {
  const int n = problem.total_dim();
  auto h = h_gn_.head(n);
  auto rhs = rhs_.head(n);
  double cost = 0.0;
  ++report.linearizations;
  if (!problem.linearize(linear, &cost)) {
    report.stop_reason = StopReason::kEvaluationFailed;
    return report;
  }
  report.initial_cost = report.final_cost = cost;
  while (true) {
    const auto g = problem.gradient();
    if (g.lpNorm<Eigen::Infinity>() <= options_.gradient_tolerance) {
      report.stop_reason = StopReason::kGradientTolerance;
      break;
    }
    if (const StopReason limit = iteration_limit(report.iterations); limit != StopReason::kNotRun) {
      report.stop_reason = limit;
      break;
    }
    ++report.iterations;
    if (!linear.factorize(0.0)) {
      report.stop_reason = StopReason::kLinearSolverFailed;
      break;
    }
    factorized_ = true;
    rhs = -g;
    linear.solve(rhs, h);
    if (h.norm() <= options_.step_tolerance) {
      report.stop_reason = StopReason::kStepTolerance;
      break;
    }
    problem.save();
    problem.plus(h);
    factorized_ = false;
    double new_cost = 0.0;
    ++report.linearizations;
    if (!problem.linearize(linear, &new_cost)) {
      problem.restore();
      report.stop_reason = StopReason::kEvaluationFailed;
      break;
    }
    const double change = std::abs(cost - new_cost);
    const double previous = cost;
    cost = report.final_cost = new_cost;
    if (change <= options_.absolute_cost_change) {
      report.stop_reason = StopReason::kAbsoluteCostChange;
      break;
    }
    if (change <= options_.relative_cost_change * previous) {
      report.stop_reason = StopReason::kRelativeCostChange;
      break;
    }
  }
  return report;
}

SolverReport Solver::solve_trust_region(Problem& problem, LinearSolver& linear,
                                        SolverReport report) {
  const bool dogleg = options_.method == SolverOptions::Method::kDogleg;
  const int n = problem.total_dim();
  auto h_gn = h_gn_.head(n);
  auto h_sd = h_sd_.head(n);
  auto h = h_.head(n);
  auto rhs = rhs_.head(n);
  double radius = options_.initial_trust_radius;
  double lambda = options_.lm_initial_lambda;

  double cost = 0.0;
  ++report.linearizations;
  if (!problem.linearize(linear, &cost)) {
    report.stop_reason = StopReason::kEvaluationFailed;
    return report;
  }
  report.initial_cost = report.final_cost = cost;

  while (true) {
    const auto g = problem.gradient();
    if (g.lpNorm<Eigen::Infinity>() <= options_.gradient_tolerance) {
      report.stop_reason = StopReason::kGradientTolerance;
      break;
    }
    if (const StopReason limit = iteration_limit(report.iterations); limit != StopReason::kNotRun) {
      report.stop_reason = limit;
      break;
    }
    ++report.iterations;

    if (dogleg) {
      // Gauss-Newton step and Cauchy point (minimiser of the model along -g).
      if (!linear.factorize(0.0)) {
        report.stop_reason = StopReason::kLinearSolverFailed;
        break;
      }
      factorized_ = true;
      rhs = -g;
      linear.solve(rhs, h_gn);
      if (h_gn.norm() <= options_.step_tolerance) {
        report.stop_reason = StopReason::kStepTolerance;
        break;
      }
      auto Hg = Hx_.head(n);
      linear.multiply(g, Hg);
      const double gg = g.squaredNorm();
      const double gHg = g.dot(Hg);
      h_sd = -(gg / gHg) * g;
      if (radius <= 0.0) radius = h_gn.norm();
    }

    bool accepted = false;
    bool stop = false;
    double new_cost = cost;
    for (int shrinks = 0; !accepted; ++shrinks) {
      if (shrinks >= options_.max_shrink_steps) {
        report.stop_reason = StopReason::kTrustRegionExhausted;
        stop = true;
        break;
      }
      if (dogleg) {
        const double gn_norm = h_gn.norm();
        const double sd_norm = h_sd.norm();
        if (gn_norm <= radius) {
          h = h_gn;
        } else if (sd_norm >= radius) {
          h = (radius / sd_norm) * h_sd;
        } else {
          // h = h_sd + beta (h_gn - h_sd) with |h| = radius, beta in [0, 1].
          const auto d = h_gn - h_sd;
          const double a = d.squaredNorm();
          const double b = h_sd.dot(d);
          const double c = h_sd.squaredNorm() - radius * radius;
          const double beta = (-b + std::sqrt(std::max(0.0, b * b - a * c))) / a;
          h = h_sd + beta * d;
        }
      } else {
        if (!linear.factorize(lambda)) {
          lambda *= options_.lm_grow_coeff;
          continue;
        }
        rhs = -g;
        linear.solve(rhs, h);
        if (h.norm() <= options_.step_tolerance) {
          report.stop_reason = StopReason::kStepTolerance;
          stop = true;
          break;
        }
      }
      const double predicted = predicted_reduction(linear, g, h);
      // Below a few ulps of the cost, actual reductions are rounding noise: nothing to gain.
      if (!(predicted > kCostResolution * cost)) {
        report.stop_reason = StopReason::kNoFurtherReduction;
        stop = true;
        break;
      }
      // Linearise at the trial point right away: when the step is accepted (the common case)
      // this is the next iteration's linearisation, so each iteration costs one pass over the
      // terms. A rejected step restores the values and re-linearises (H, g) at them.
      problem.save();
      problem.plus(h);
      ++report.cost_evaluations;
      ++report.linearizations;
      factorized_ = false;
      double trial = 0.0;
      const bool ok = problem.linearize(linear, &trial) && std::isfinite(trial);
      const double ratio = ok ? (cost - trial) / predicted : -1.0;
      const double threshold =
          dogleg ? options_.ratio_threshold_shrink : options_.lm_ratio_threshold;
      if (ok && ratio >= threshold) {
        accepted = true;
        new_cost = trial;
        if (dogleg) {
          if (ratio > options_.ratio_threshold_grow) {
            radius = std::max(radius, options_.grow_coeff * h.norm());
          }
        } else {
          lambda *= options_.lm_shrink_coeff;
        }
      } else {
        problem.restore();
        ++report.linearizations;
        double restored = 0.0;
        if (!problem.linearize(linear, &restored)) {
          report.stop_reason = StopReason::kEvaluationFailed;
          stop = true;
          break;
        }
        if (dogleg) {
          radius *= options_.shrink_coeff;
        } else {
          lambda *= options_.lm_grow_coeff;
        }
      }
    }
    if (stop) break;

    const double change = cost - new_cost;
    const double previous = cost;
    cost = report.final_cost = new_cost;
    if (change <= options_.absolute_cost_change) {
      report.stop_reason = StopReason::kAbsoluteCostChange;
      break;
    }
    if (change <= options_.relative_cost_change * previous) {
      report.stop_reason = StopReason::kRelativeCostChange;
      break;
    }
  }
  report.trust_radius = dogleg ? radius : lambda;
  // An LM factorisation is damped: not usable for covariances.
  if (!dogleg) factorized_ = false;
  return report;
}

bool Solver::covariance(Problem& problem, LinearSolver& linear, const StateVar& a,
                        const StateVar& b, Eigen::Ref<Eigen::MatrixXd> out) {
  if (out.rows() != a.dim() || out.cols() != b.dim()) return false;
  const bool in_a = std::find(problem.variables().begin(), problem.variables().end(), &a) !=
                    problem.variables().end();
  const bool in_b = std::find(problem.variables().begin(), problem.variables().end(), &b) !=
                    problem.variables().end();
  if (!in_a || !in_b) return false;
  if (state_problem_ != &problem || state_linear_ != &linear) {
    problem.prepare(linear);
    double cost;
    if (!problem.linearize(linear, &cost)) return false;
    state_problem_ = &problem;
    state_linear_ = &linear;
    factorized_ = false;
  }
  if (!factorized_ && problem.total_dim() > 0) {
    if (!linear.factorize(0.0)) return false;
    factorized_ = true;
  }
  if (a.index() < 0 || b.index() < 0) {
    out.setZero();
    return true;
  }
  return linear.inverse_block(a.index(), b.index(), out);
}

}  // namespace relazy::solver
