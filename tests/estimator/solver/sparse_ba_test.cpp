// The sparse backends inside the solver: a synthetic stereo bundle adjustment (10 SE(3) poses,
// the first held constant, 500 landmarks; problems.hpp of the solver benchmark) solved with the
// dense, CHOLMOD and Schur backends. Tolerances: states agree to 1e-8 (max over poses of
// |log(T_a T_b⁻¹)|₂ in metres/radians, max over landmarks of |p_a − p_b|₂ in metres), and with
// noise-free measurements every backend recovers the truth from a perturbed start to 1e-8.
#include <gtest/gtest.h>

#include <cstdio>
#include <deque>
#include <memory>

#include "estimator/solver/cholmod_solver.hpp"
#include "estimator/solver/dense_solver.hpp"
#include "estimator/solver/pose_costs.hpp"
#include "estimator/solver/problem.hpp"
#include "estimator/solver/schur_solver.hpp"
#include "estimator/solver/solver.hpp"
#include "estimator/solver/stereo_cost.hpp"
#include "tests/support/alloc_counter.hpp"
#include "tools/bench/solver/problems.hpp"

namespace relazy::solver {
namespace {

using bench::Mat4;
using bench::Vec3;

// One bundle adjustment built from a bench::WindowBaProblem with relazy's own cost terms.
struct Ba {
  explicit Ba(const bench::WindowBaProblem& p, const RobustLoss& loss = RobustLoss::l2())
      : data(p) {
    StereoCamera cam;
    cam.fx = p.cam.fu;
    cam.fy = p.cam.fv;
    cam.cx = p.cam.cu;
    cam.cy = p.cam.cv;
    cam.baseline_m = p.cam.baseline;
    for (const Mat4& T : p.T_start) problem.add_variable(&poses.emplace_back(T));
    poses.front().set_constant(true);
    for (const Vec3& x : p.p_start) problem.add_variable(&points.emplace_back(x));
    for (const bench::Observation& o : p.observations) {
      problem.add_cost_term(&terms.emplace_back(&poses[o.pose], &points[o.landmark], cam,
                                                o.measured, lie::Mat3::Identity(), loss));
    }
  }
  void reset() {
    for (std::size_t i = 0; i < poses.size(); ++i) poses[i].set_value(data.T_start[i]);
    for (std::size_t j = 0; j < points.size(); ++j) points[j].set_value(data.p_start[j]);
  }
  double pose_distance(const std::vector<Mat4>& other) const {
    double d = 0.0;
    for (std::size_t i = 0; i < poses.size(); ++i) {
      d = std::max(d, lie::se3_log(poses[i].value() * lie::se3_inverse(other[i])).norm());
    }
    return d;
  }
  double point_distance(const std::vector<Vec3>& other) const {
    double d = 0.0;
    for (std::size_t j = 0; j < points.size(); ++j)
      d = std::max(d, (points[j].value() - other[j]).norm());
    return d;
  }
  std::vector<Mat4> pose_values() const {
    std::vector<Mat4> v;
    for (const auto& p : poses) v.push_back(p.value());
    return v;
  }
  std::vector<Vec3> point_values() const {
    std::vector<Vec3> v;
    for (const auto& p : points) v.push_back(p.value());
    return v;
  }

  bench::WindowBaProblem data;
  std::deque<PoseVar> poses;
  std::deque<PointVar> points;
  std::deque<StereoReprojectionCost> terms;
  Problem problem;
};

SolverOptions tight() {
  SolverOptions o;
  o.relative_cost_change = 1e-14;
  o.absolute_cost_change = 0.0;
  o.gradient_tolerance = 1e-12;
  o.max_iterations = 100;
  return o;
}

struct Backends {
  DenseSolver dense;
  CholmodSolver cholmod;
  SchurSolver schur_dense;       // reduced pose system with Eigen LLT
  SchurSolver schur_cholmod{0};  // reduced pose system through CHOLMOD
  std::vector<std::pair<const char*, LinearSolver*>> all() {
    return {{"dense", &dense},
            {"cholmod", &cholmod},
            {"schur", &schur_dense},
            {"schur+cholmod", &schur_cholmod}};
  }
};

TEST(SparseBundleAdjustment, BackendsRecoverTruthAndAgree) {
  const bench::WindowBaProblem data = bench::make_window_ba(11, 10, 500, /*pixel_noise=*/0.0);
  Ba ba(data);
  Backends b;
  std::vector<std::vector<Mat4>> poses;
  std::vector<std::vector<Vec3>> points;
  for (auto [name, linear] : b.all()) {
    ba.reset();
    Solver solver(tight());
    const SolverReport r = solver.solve(ba.problem, *linear);
    EXPECT_TRUE(r.converged()) << name << ": " << to_string(r.stop_reason);
    EXPECT_LT(r.final_cost, 1e-12 * r.initial_cost) << name;
    EXPECT_LT(ba.pose_distance(data.T_true), 1e-8) << name;
    EXPECT_LT(ba.point_distance(data.p_true), 1e-8) << name;
    std::printf(
        "%-14s %2d iterations, final cost %.3e, max pose error %.2e, max point error %.2e\n", name,
        r.iterations, r.final_cost, ba.pose_distance(data.T_true), ba.point_distance(data.p_true));
    poses.push_back(ba.pose_values());
    points.push_back(ba.point_values());
  }
  EXPECT_EQ(b.schur_dense.schur().eliminated_blocks(), 500);
  EXPECT_TRUE(b.schur_dense.schur().reduced_is_dense());
  EXPECT_FALSE(b.schur_cholmod.schur().reduced_is_dense());
  for (std::size_t k = 1; k < poses.size(); ++k) {
    ba.reset();
    for (std::size_t i = 0; i < ba.poses.size(); ++i) ba.poses[i].set_value(poses[k][i]);
    for (std::size_t j = 0; j < ba.points.size(); ++j) ba.points[j].set_value(points[k][j]);
    EXPECT_LT(ba.pose_distance(poses[0]), 1e-8) << b.all()[k].first;
    EXPECT_LT(ba.point_distance(points[0]), 1e-8) << b.all()[k].first;
  }
}

// With noise and DCS the minimum is not the truth; the backends must still take the same path.
// The first Gauss-Newton step from one linearisation agrees to 1e-8 relative (2-norm) across all
// four backends; the sparse ones (the dense one needs ~1 s per iteration here) then solve to
// the same state and the same pose covariance (1e-8 relative, Frobenius norm).
TEST(SparseBundleAdjustment, BackendsAgreeOnNoisyRobustProblem) {
  const bench::WindowBaProblem data = bench::make_window_ba(12, 10, 500, /*pixel_noise=*/1.0);
  Ba ba(data, RobustLoss::dcs(2.0));
  Backends b;
  Eigen::VectorXd ref_step;
  for (auto [name, linear] : b.all()) {
    ba.reset();
    ba.problem.prepare(*linear);
    double cost = 0.0;
    ASSERT_TRUE(ba.problem.linearize(*linear, &cost));
    ASSERT_TRUE(linear->factorize(0.0)) << name;
    Eigen::VectorXd step(ba.problem.total_dim());
    linear->solve(-ba.problem.gradient(), step);
    if (ref_step.size() == 0) {
      ref_step = step;
    } else {
      EXPECT_LT((step - ref_step).norm(), 1e-8 * ref_step.norm()) << name;
    }
  }
  std::vector<Mat4> ref_poses;
  std::vector<Vec3> ref_points;
  Eigen::MatrixXd ref_cov(6, 6), cov(6, 6);
  for (auto [name, linear] : b.all()) {
    if (linear == &b.dense) continue;
    ba.reset();
    Solver solver(tight());
    const SolverReport r = solver.solve(ba.problem, *linear);
    EXPECT_TRUE(r.converged()) << name << ": " << to_string(r.stop_reason);
    ASSERT_TRUE(solver.covariance(ba.problem, *linear, ba.poses[9], ba.poses[5], cov)) << name;
    if (ref_poses.empty()) {
      ref_poses = ba.pose_values();
      ref_points = ba.point_values();
      ref_cov = cov;
      EXPECT_GT(ref_cov.norm(), 0.0);
    } else {
      EXPECT_LT(ba.pose_distance(ref_poses), 1e-8) << name;
      EXPECT_LT(ba.point_distance(ref_points), 1e-8) << name;
      EXPECT_LT((cov - ref_cov).norm(), 1e-8 * ref_cov.norm()) << name;
    }
  }
}

TEST(SparseBundleAdjustment, CholmodAnalysisReusedUntilPatternChanges) {
  const bench::WindowBaProblem data = bench::make_window_ba(13, 10, 200, 0.0);
  Ba ba(data);
  CholmodSolver cholmod;
  SchurSolver schur(0);  // CHOLMOD on the reduced system
  for (LinearSolver* linear :
       {static_cast<LinearSolver*>(&cholmod), static_cast<LinearSolver*>(&schur)}) {
    ba.reset();
    Solver(tight()).solve(ba.problem, *linear);
    ba.reset();
    Solver(tight()).solve(ba.problem, *linear);  // a second solve of the same pattern
  }
  EXPECT_EQ(cholmod.analysis_count(), 1);
  EXPECT_GT(cholmod.factorization_count(), 4);
  EXPECT_EQ(schur.schur().reduced_cholmod().analysis_count(), 1);
  EXPECT_GT(schur.schur().reduced_cholmod().factorization_count(), 4);

  // A loop-closure-like edge between poses 1 and 9 adds a block the pattern did not have.
  RelativePoseCost loop(&ba.poses[1], &ba.poses[9],
                        data.T_true[1] * lie::se3_inverse(data.T_true[9]), lie::Mat6::Identity());
  ASSERT_TRUE(ba.problem.add_cost_term(&loop));
  for (LinearSolver* linear :
       {static_cast<LinearSolver*>(&cholmod), static_cast<LinearSolver*>(&schur)}) {
    ba.reset();
    const SolverReport r = Solver(tight()).solve(ba.problem, *linear);
    EXPECT_TRUE(r.converged());
    EXPECT_LT(ba.pose_distance(data.T_true), 1e-8);
  }
  EXPECT_EQ(cholmod.analysis_count(), 2);
  // Poses 1 and 9 already shared no landmark, so the reduced pattern changed too.
  EXPECT_EQ(schur.schur().reduced_cholmod().analysis_count(), 2);
}

TEST(SparseBundleAdjustment, NoAllocationInSolveAfterWarmUp) {
  const bench::WindowBaProblem data = bench::make_window_ba(14, 10, 300, 1.0);
  Ba ba(data, RobustLoss::dcs(2.0));
  CholmodSolver cholmod;
  SchurSolver schur;
  for (LinearSolver* linear :
       {static_cast<LinearSolver*>(&cholmod), static_cast<LinearSolver*>(&schur)}) {
    Solver solver(tight());
    ba.reset();
    solver.solve(ba.problem, *linear);  // warm-up: layout, analysis, workspaces
    ba.reset();
    test::AllocCounter counter;
    const SolverReport r = solver.solve(ba.problem, *linear);
    EXPECT_EQ(counter.count(), 0u);
    EXPECT_TRUE(r.converged());
  }
}

}  // namespace
}  // namespace relazy::solver
