#pragma once
// The Ceres 2.1 baseline of the solver benchmark, configured as a Ceres user would: analytic
// Jacobians (SizedCostFunction, the same math as relazy's terms), the SE(3) left perturbation
// as a ceres::Manifold on [t; q] (its Jacobians lifted: cost functions give d/dδ in the first six
// ambient columns and PlusJacobian is [I6; 0]), DCS as a ceres::LossFunction, DOGLEG trust
// region, one thread. Ceres is a benchmark baseline only; no relazy library links it.
#include <string>
#include <vector>

#include "tools/bench/solver/problems.hpp"

namespace relazy::bench {

struct Termination {
  double relative_cost_change = 1e-10;
  int max_iterations = 100;
};

struct BaselineResult {
  double initial_cost = 0.0;
  double final_cost = 0.0;
  int iterations = 0;
  std::string message;
  std::vector<Mat4> poses;
  std::vector<Vec3> points;
};

// linear_solver: "DENSE_QR" or "DENSE_NORMAL_CHOLESKY" for (a), "DENSE_SCHUR" or "SPARSE_SCHUR"
// for (b).
BaselineResult ceres_localization(const LocalizationProblem& p, const Termination& t,
                                  const std::string& linear_solver);
BaselineResult ceres_window_ba(const WindowBaProblem& p, const Termination& t,
                               const std::string& linear_solver);

}  // namespace relazy::bench
