#include "tools/bench/solver/relazy_side.hpp"

#include <deque>
#include <memory>

#include "estimator/solver/cholmod_solver.hpp"
#include "estimator/solver/dense_solver.hpp"
#include "estimator/solver/pose_costs.hpp"
#include "estimator/solver/problem.hpp"
#include "estimator/solver/schur_solver.hpp"
#include "estimator/solver/solver.hpp"
#include "estimator/solver/stereo_cost.hpp"

namespace relazy::bench {
namespace {

solver::StereoCamera camera_of(const StereoCamera& c) {
  solver::StereoCamera s;
  s.fx = c.fu;
  s.fy = c.fv;
  s.cx = c.cu;
  s.cy = c.cv;
  s.baseline_m = c.baseline;
  return s;
}

solver::SolverOptions options(const Termination& t) {
  solver::SolverOptions o;
  o.method = solver::SolverOptions::Method::kDogleg;
  o.max_iterations = t.max_iterations;
  o.relative_cost_change = t.relative_cost_change;
  o.absolute_cost_change = 0.0;  // as Ceres: only the relative cost change stops a converged run
  o.gradient_tolerance = 1e-16;
  o.step_tolerance = 1e-16;
  return o;
}

BaselineResult result_of(const solver::SolverReport& r) {
  BaselineResult out;
  out.initial_cost = r.initial_cost;
  out.final_cost = r.final_cost;
  out.iterations = r.iterations;
  out.message = solver::to_string(r.stop_reason);
  return out;
}

}  // namespace

BaselineResult relazy_localization(const LocalizationProblem& p, const Termination& t) {
  const solver::StereoCamera cam = camera_of(p.cam);
  const Mat3 L = Mat3::Identity() / kPixelSigma;
  const solver::RobustLoss dcs = solver::RobustLoss::dcs(kDcsK);
  solver::PoseVar T_qm(p.T_start);
  std::deque<solver::StereoLandmarkCost> stereo;
  solver::Problem problem;
  problem.reserve(1, static_cast<int>(p.landmarks_m.size()) + 1,
                  static_cast<int>(p.landmarks_m.size()) + 1);
  problem.add_variable(&T_qm);
  for (std::size_t i = 0; i < p.landmarks_m.size(); ++i) {
    problem.add_cost_term(
        &stereo.emplace_back(&T_qm, p.landmarks_m[i], cam, p.measurements[i], L, dcs));
  }
  solver::PosePriorCost prior(&T_qm, p.T_prior, p.prior_sqrt_info, dcs);
  problem.add_cost_term(&prior);
  solver::DenseSolver linear(6);
  solver::Solver s(options(t));
  BaselineResult r = result_of(s.solve(problem, linear));
  r.poses.push_back(T_qm.value());
  return r;
}

BaselineResult relazy_window_ba(const WindowBaProblem& p, const Termination& t, BaBackend backend) {
  const solver::StereoCamera cam = camera_of(p.cam);
  const Mat3 L = Mat3::Identity() / kPixelSigma;
  const solver::RobustLoss dcs = solver::RobustLoss::dcs(kDcsK);
  const int np = static_cast<int>(p.T_start.size());
  const int nl = static_cast<int>(p.p_start.size());
  std::deque<solver::PoseVar> poses;
  std::deque<solver::PointVar> points;
  std::deque<solver::StereoReprojectionCost> terms;
  solver::Problem problem;
  problem.reserve(np + nl, static_cast<int>(p.observations.size()),
                  2 * static_cast<int>(p.observations.size()));
  for (int i = 0; i < np; ++i) problem.add_variable(&poses.emplace_back(p.T_start[i]));
  poses.front().set_constant(true);
  for (int j = 0; j < nl; ++j) problem.add_variable(&points.emplace_back(p.p_start[j]));
  for (const Observation& o : p.observations) {
    problem.add_cost_term(
        &terms.emplace_back(&poses[o.pose], &points[o.landmark], cam, o.measured, L, dcs));
  }
  std::unique_ptr<solver::LinearSolver> linear;
  switch (backend) {
    case BaBackend::kDense:
      linear = std::make_unique<solver::DenseSolver>();
      break;
    case BaBackend::kCholmod:
      linear = std::make_unique<solver::CholmodSolver>();
      break;
    case BaBackend::kSchur:
      linear = std::make_unique<solver::SchurSolver>();
      break;
  }
  solver::Solver s(options(t));
  BaselineResult r = result_of(s.solve(problem, *linear));
  for (const auto& v : poses) r.poses.push_back(v.value());
  for (const auto& v : points) r.points.push_back(v.value());
  return r;
}

}  // namespace relazy::bench
