#include "estimator/vision/window_ba.hpp"

#include <gtest/gtest.h>

#include <deque>
#include <random>

#include "estimator/solver/dense_solver.hpp"
#include "estimator/solver/problem.hpp"
#include "estimator/solver/solver.hpp"
#include "estimator/solver/stereo_cost.hpp"
#include "estimator/vision/triangulation.hpp"
#include "estimator/vision/visual_odometry.hpp"
#include "tests/support/alloc_counter.hpp"

namespace relazy::vision {
namespace {

StereoCamera kitti_like_camera() {
  StereoCamera cam;
  cam.fx = cam.fy = 707.0;
  cam.cx = 600.0;
  cam.cy = 185.0;
  cam.baseline_m = 0.54;
  cam.width = 1226;
  cam.height = 370;
  return cam;
}

// Keyframes driving forward 1 m each past n_pts random points (track id = point index), stereo
// measurements with `noise_px` Gaussian noise and a fraction `outliers` of them displaced by
// 25 px. Every keyframe but the first starts 5 cm / 0.5 degrees off the truth.
struct SyntheticWindow {
  StereoCamera cam = kitti_like_camera();
  std::vector<Vec3> pts;
  std::vector<Keyframe> kfs;
  std::vector<lie::Mat4> truth, start;

  SyntheticWindow(int n_kf, int n_pts, double noise_px, double outliers, std::uint64_t seed) {
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> ux(-12.0, 12.0), uy(-2.5, 1.5), uz(8.0, 60.0), u01;
    std::normal_distribution<double> px(0.0, 1.0);
    pts.resize(static_cast<std::size_t>(n_pts));
    for (auto& p : pts) p = Vec3(ux(rng), uy(rng), uz(rng));
    kfs.resize(static_cast<std::size_t>(n_kf));
    truth.resize(kfs.size());
    start.resize(kfs.size());
    for (int k = 0; k < n_kf; ++k) {
      lie::Vec6 xi;
      xi << 0.02 * k, 0.0, -1.0 * k, 0.0, 0.01 * k, 0.0;  // T_k_world: world points move back
      truth[k] = lie::se3_exp(xi);
      Keyframe& kf = kfs[k];
      kf.reserve(n_pts);
      for (int i = 0; i < n_pts; ++i) {
        const Vec3 pc = truth[k].topLeftCorner<3, 3>() * pts[i] + truth[k].topRightCorner<3, 1>();
        if (pc.z() < 2.0) continue;
        Vec3 m = stereo_project(cam, pc) + noise_px * Vec3(px(rng), px(rng), px(rng));
        if (u01(rng) < outliers) m += Vec3(25.0, -25.0, 25.0);
        const auto tri = triangulate(cam, m, std::max(noise_px, 0.3));
        if (!tri) continue;
        const auto j = static_cast<std::size_t>(kf.size++);
        kf.p_k[j] = tri->p_c;
        kf.cov_k[j] = tri->cov_c;
        kf.meas[j] = m;
        kf.track_id[j] = static_cast<std::uint32_t>(i);
      }
      lie::Vec6 off;
      off << 0.05, -0.03, 0.05, 0.005, -0.008, 0.004;
      start[k] = k == 0 ? truth[k] : lie::se3_exp(off) * truth[k];
      kf.T_k_world = start[k];
    }
  }

  void reset() {
    for (std::size_t k = 0; k < kfs.size(); ++k) kfs[k].T_k_world = start[k];
  }
  std::vector<Keyframe*> window() {
    std::vector<Keyframe*> w;
    for (auto& kf : kfs) w.push_back(&kf);
    return w;
  }
};

lie::Vec6 pose_error(const lie::Mat4& T, const lie::Mat4& ref) {
  return lie::se3_log(T * lie::se3_inverse(ref));
}

// Four keyframes, 300 points, 0.3 px noise. BA (oldest fixed) must bring the three perturbed
// poses back to the noise level, i.e. an order of magnitude closer to the truth.
TEST(WindowBundleAdjuster, RecoversPerturbedPoses) {
  SyntheticWindow s(4, 300, 0.3, 0.0, 5);
  auto window = s.window();
  WindowBundleAdjuster ba(WindowBaConfig{10, 2000, 0.3, 2.0}, s.cam, 4, 300);
  const WindowBaResult r = ba.adjust(window.data(), 4);
  ASSERT_TRUE(r.ok) << solver::to_string(r.stop_reason);
  EXPECT_GT(r.points, 250);
  EXPECT_LT(r.final_cost, r.initial_cost);
  EXPECT_TRUE((s.kfs[0].T_k_world.array() == s.truth[0].array()).all()) << "oldest must stay fixed";
  for (int k = 1; k < 4; ++k) {
    const lie::Vec6 e = pose_error(s.kfs[k].T_k_world, s.truth[k]);
    EXPECT_LT(e.head<3>().norm(), 0.01) << "keyframe " << k;
    EXPECT_LT(e.tail<3>().norm(), 0.05 * M_PI / 180.0) << "keyframe " << k;
  }
}

// Noise-free measurements: the minimum is the truth itself (zero cost), so BA must recover the
// poses to 1e-6 m / 1e-6 rad from 5 cm / 0.5 degrees off.
TEST(WindowBundleAdjuster, NoiseFreeWindowRecoversTruth) {
  SyntheticWindow s(5, 300, 0.0, 0.0, 11);
  auto window = s.window();
  WindowBundleAdjuster ba(WindowBaConfig{20, 2000, 1.0, 2.0}, s.cam, 5, 300);
  const WindowBaResult r = ba.adjust(window.data(), 5);
  ASSERT_TRUE(r.ok) << solver::to_string(r.stop_reason);
  EXPECT_LT(r.final_cost, 1e-12 * r.initial_cost + 1e-16);
  for (int k = 1; k < 5; ++k) {
    const lie::Vec6 e = pose_error(s.kfs[k].T_k_world, s.truth[k]);
    EXPECT_LT(e.head<3>().norm(), 1e-6) << "keyframe " << k;
    EXPECT_LT(e.tail<3>().norm(), 1e-6) << "keyframe " << k;
  }
}

// Independent computation: the same cost (every track seen in >= 2 keyframes, one stereo
// reprojection term per observation, pixel sigma, DCS) built here by hand and solved by
// Gauss-Newton on the dense backend, from the same start. With 0.5 px noise and 5 % gross
// outliers (so DCS is active) the two must reach the same minimum.
TEST(WindowBundleAdjuster, MatchesDenseGaussNewton) {
  const double sigma = 0.5, k_dcs = 2.0;
  SyntheticWindow s(5, 250, sigma, 0.05, 23);

  // Reference: dense Gauss-Newton, run to convergence.
  solver::StereoCamera cam = s.cam;
  cam.min_depth = 0.1;
  std::deque<solver::PoseVar> poses;
  std::deque<solver::PointVar> points;
  std::deque<solver::StereoReprojectionCost> terms;
  solver::Problem problem;
  for (const Keyframe& kf : s.kfs) problem.add_variable(&poses.emplace_back(kf.T_k_world));
  poses.front().set_constant(true);
  std::vector<std::vector<std::pair<int, int>>> obs(s.pts.size());  // (keyframe, landmark)
  for (int k = 0; k < 5; ++k) {
    for (int i = 0; i < s.kfs[k].size; ++i) obs[s.kfs[k].track_id[i]].push_back({k, i});
  }
  for (const auto& o : obs) {
    if (o.size() < 2) continue;
    const Keyframe& kf0 = s.kfs[o[0].first];
    const lie::Mat4 Twk = lie::se3_inverse(kf0.T_k_world);
    solver::PointVar& p = points.emplace_back(
        Vec3(Twk.topLeftCorner<3, 3>() * kf0.p_k[o[0].second] + Twk.topRightCorner<3, 1>()));
    problem.add_variable(&p);
    for (const auto& [k, i] : o) {
      problem.add_cost_term(&terms.emplace_back(&poses[k], &p, cam, s.kfs[k].meas[i],
                                                Mat3::Identity() / sigma,
                                                solver::RobustLoss::dcs(k_dcs)));
    }
  }
  solver::SolverOptions gn;
  gn.method = solver::SolverOptions::Method::kGaussNewton;
  gn.max_iterations = 50;
  gn.relative_cost_change = 1e-14;
  gn.absolute_cost_change = 0.0;
  solver::DenseSolver dense;
  solver::Solver ref_solver(gn);
  const solver::SolverReport ref = ref_solver.solve(problem, dense);
  ASSERT_TRUE(ref.converged()) << solver::to_string(ref.stop_reason);

  auto window = s.window();
  // Run the BA to convergence too (the VO stops it at a relative cost change of 1e-4).
  WindowBundleAdjuster ba(WindowBaConfig{50, 2000, sigma, k_dcs, 1e-14}, s.cam, 5, 250);
  const WindowBaResult r = ba.adjust(window.data(), 5);
  ASSERT_TRUE(r.ok) << solver::to_string(r.stop_reason);
  EXPECT_EQ(r.observations, static_cast<int>(terms.size()));
  EXPECT_NEAR(r.initial_cost, ref.initial_cost, 1e-9 * ref.initial_cost);
  EXPECT_NEAR(r.final_cost, ref.final_cost, 1e-10 * ref.final_cost);
  for (int k = 1; k < 5; ++k) {
    const lie::Vec6 e = pose_error(s.kfs[k].T_k_world, poses[k].value());
    EXPECT_LT(e.head<3>().norm(), 1e-7) << "keyframe " << k;
    EXPECT_LT(e.tail<3>().norm(), 1e-8) << "keyframe " << k;
    // And both well away from the start: the comparison is not trivially met.
    EXPECT_GT(pose_error(s.start[k], poses[k].value()).head<3>().norm(), 0.01);
  }
}

// Allocations: the pooled variables, terms, problem and solver workspace mean that a second
// adjustment of a window with the same co-visibility allocates nothing; a changed co-visibility
// allocates only in the Schur backend's structure analysis (counted and printed).
TEST(WindowBundleAdjuster, RepeatedAdjustmentDoesNotAllocate) {
  SyntheticWindow s(5, 300, 0.3, 0.0, 7);
  auto window = s.window();
  WindowBundleAdjuster ba(WindowBaConfig{8, 2000, 0.3, 2.0}, s.cam, 5, 300);
  std::uint64_t first = 0, second = 0, changed = 0;
  {
    test::AllocCounter c;
    ASSERT_TRUE(ba.adjust(window.data(), 5).ok);
    first = c.count();
  }
  s.reset();
  {
    test::AllocCounter c;
    ASSERT_TRUE(ba.adjust(window.data(), 5).ok);
    second = c.count();
  }
  s.reset();
  {
    test::AllocCounter c;
    ASSERT_TRUE(ba.adjust(window.data(), 4).ok);  // other co-visibility: structure re-analysed
    changed = c.count();
  }
  std::printf(
      "WindowBundleAdjuster allocations: first call %llu, same structure %llu, "
      "changed structure %llu\n",
      static_cast<unsigned long long>(first), static_cast<unsigned long long>(second),
      static_cast<unsigned long long>(changed));
  EXPECT_EQ(second, 0u);
}

}  // namespace
}  // namespace relazy::vision
