// FrameBudget + Solver: a frame's deadline stops its solves with their best iterate, and the cuts
// it notes make a replay stop each solve exactly where the live one stopped (bit for bit).
// Deterministic: the live deadlines used here are either long past or far in the future.
#include "estimator/solver/budget.hpp"

#include <gtest/gtest.h>

#include <cstring>
#include <memory>
#include <random>
#include <vector>

#include "estimator/lie/se3.hpp"
#include "estimator/solver/dense_solver.hpp"
#include "estimator/solver/problem.hpp"
#include "estimator/solver/solver.hpp"
#include "estimator/solver/stereo_cost.hpp"
#include "tests/estimator/solver/test_problems.hpp"

namespace relazy::solver {
namespace {

constexpr std::int64_t kPast = 1;                                  // CLOCK_MONOTONIC 1 ns
constexpr std::int64_t kFarFuture = std::int64_t{1} << 62;         // ~146 years of uptime

// One stereo pose from a poor start (1.5 m, ~20 deg off) with a small initial trust region:
// Dogleg needs many iterations, so where it stops shows.
struct SlowPose {
  StereoCamera cam = test::test_camera();
  lie::Mat4 T_true, T_start;
  PoseVar pose;
  std::vector<std::unique_ptr<StereoLandmarkCost>> terms;
  Problem problem;
  explicit SlowPose(unsigned seed) {
    std::mt19937 rng(seed);
    T_true = lie::se3_exp(test::random_twist(rng, 5.0, 1.0));
    problem.add_variable(&pose);
    for (const lie::Vec3& p : test::random_landmarks(rng, T_true, 150, 10.0, 40.0)) {
      terms.push_back(std::make_unique<StereoLandmarkCost>(
          &pose, p, cam, test::project_world(cam, T_true, p), lie::Mat3::Identity(),
          RobustLoss::l2()));
      problem.add_cost_term(terms.back().get());
    }
    lie::Vec6 off;
    off << 1.0, -0.8, 0.7, 0.2, -0.25, 0.15;
    T_start = lie::se3_exp(off) * T_true;
    pose.set_value(T_start);
  }
};

SolverOptions slow_options() {
  SolverOptions o;
  o.initial_trust_radius = 0.01;
  o.relative_cost_change = 1e-14;
  o.absolute_cost_change = 1e-14;
  return o;
}

bool bitwise_equal(const lie::Mat4& a, const lie::Mat4& b) {
  return std::memcmp(a.data(), b.data(), sizeof(double) * 16) == 0;
}

TEST(FrameBudget, APassedDeadlineStopsEverySolveAfterOneIterationWithItsBestIterate) {
  SlowPose a(11), b(12);
  DenseSolver la, lb;
  Solver sa(slow_options()), sb(slow_options());
  FrameBudget budget;
  sa.set_budget(&budget);
  sb.set_budget(&budget);
  budget.begin_live(kPast);
  const SolverReport ra = sa.solve(a.problem, la);
  const SolverReport rb = sb.solve(b.problem, lb);
  for (const SolverReport* r : {&ra, &rb}) {
    EXPECT_EQ(r->stop_reason, StopReason::kDeadline) << to_string(r->stop_reason);
    EXPECT_EQ(r->iterations, 1) << "at least one iteration, then the deadline";
    EXPECT_LT(r->final_cost, r->initial_cost) << "the first step is kept";
    EXPECT_FALSE(r->converged());
  }
  ASSERT_EQ(budget.cuts().size(), 2u);
  EXPECT_EQ(budget.cuts()[0].solve, 0);
  EXPECT_EQ(budget.cuts()[0].iterations, 1);
  EXPECT_EQ(budget.cuts()[1].solve, 1);
  // The values are those of a solve capped at one iteration.
  SlowPose c(11);
  SolverOptions one = slow_options();
  one.max_iterations = 1;
  DenseSolver lc;
  Solver(one).solve(c.problem, lc);
  EXPECT_TRUE(bitwise_equal(a.pose.value(), c.pose.value()));
}

TEST(FrameBudget, AFarDeadlineChangesNothing) {
  SlowPose a(21), b(21);
  DenseSolver la, lb;
  Solver sa(slow_options()), sb(slow_options());
  FrameBudget budget;
  sa.set_budget(&budget);
  budget.begin_live(kFarFuture);
  const SolverReport ra = sa.solve(a.problem, la);
  const SolverReport rb = sb.solve(b.problem, lb);
  ASSERT_TRUE(ra.converged()) << to_string(ra.stop_reason);
  EXPECT_GT(ra.iterations, 5) << "the test problem must need many iterations";
  EXPECT_EQ(ra.iterations, rb.iterations);
  EXPECT_TRUE(bitwise_equal(a.pose.value(), b.pose.value()));
  EXPECT_TRUE(budget.cuts().empty());
}

// The replay half: the recorded cuts {solve 1 after 4 iterations} reproduce exactly a solve that
// stopped at 4 iterations, and leave the frame's other solves alone.
TEST(FrameBudget, AReplayedCutStopsThatSolveWhereTheLiveOneStopped) {
  SlowPose live0(31), live1(32), live2(33);
  DenseSolver l0, l1, l2;
  SolverOptions four = slow_options();
  four.max_iterations = 4;
  Solver(slow_options()).solve(live0.problem, l0);
  const SolverReport cut = Solver(four).solve(live1.problem, l1);
  ASSERT_EQ(cut.iterations, 4);
  Solver(slow_options()).solve(live2.problem, l2);

  SlowPose r0(31), r1(32), r2(33);
  DenseSolver m0, m1, m2;
  Solver s0(slow_options()), s1(slow_options()), s2(slow_options());
  FrameBudget budget;
  for (Solver* s : {&s0, &s1, &s2}) s->set_budget(&budget);
  const SolveCut cuts[] = {{1, 4}};
  budget.begin_replay(cuts);
  const SolverReport q0 = s0.solve(r0.problem, m0);
  const SolverReport q1 = s1.solve(r1.problem, m1);
  const SolverReport q2 = s2.solve(r2.problem, m2);
  EXPECT_TRUE(q0.converged());
  EXPECT_EQ(q1.iterations, 4);
  EXPECT_TRUE(q2.converged());
  EXPECT_TRUE(bitwise_equal(r0.pose.value(), live0.pose.value()));
  EXPECT_TRUE(bitwise_equal(r1.pose.value(), live1.pose.value()));
  EXPECT_TRUE(bitwise_equal(r2.pose.value(), live2.pose.value()));
  EXPECT_TRUE(budget.cuts().size() == 1u) << "a replay notes nothing new";
  // The next frame starts afresh: no cuts, no deadline.
  budget.begin_off();
  SlowPose again(32);
  EXPECT_TRUE(s1.solve(again.problem, m1).converged());
}

TEST(FrameBudget, MoreCutsThanItHoldsAreCountedAsOverflow) {
  FrameBudget budget;
  budget.begin_live(kPast);
  for (int k = 0; k < static_cast<int>(FrameBudget::kMaxCuts) + 2; ++k) {
    std::int64_t deadline = 0;
    int cap = 0;
    EXPECT_EQ(budget.next_solve(&deadline, &cap), k);
    EXPECT_EQ(deadline, kPast);
    EXPECT_EQ(cap, -1);
    budget.note_cut(k, 1);
  }
  EXPECT_EQ(budget.cuts().size(), FrameBudget::kMaxCuts);
  EXPECT_TRUE(budget.overflow());
  budget.begin_live(kPast);
  EXPECT_FALSE(budget.overflow());
  EXPECT_TRUE(budget.cuts().empty());
}

}  // namespace
}  // namespace relazy::solver
