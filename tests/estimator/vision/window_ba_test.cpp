#include "estimator/vision/window_ba.hpp"

#include <gtest/gtest.h>

#include <random>

#include "estimator/vision/triangulation.hpp"
#include "estimator/vision/visual_odometry.hpp"

namespace relazy::vision {
namespace {

// Four keyframes driving forward 1 m each past 300 points; exact stereo measurements with 0.3 px
// noise. The three newer poses start 5 cm / 0.5 degrees off; BA (oldest fixed) must bring them
// back to the noise level, i.e. an order of magnitude closer to the truth.
TEST(WindowBundleAdjuster, RecoversPerturbedPoses) {
  StereoCamera cam;
  cam.fx = cam.fy = 707.0;
  cam.cx = 600.0;
  cam.cy = 185.0;
  cam.baseline_m = 0.54;
  cam.width = 1226;
  cam.height = 370;
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> ux(-12.0, 12.0), uy(-2.5, 1.5), uz(8.0, 60.0);
  std::normal_distribution<double> px(0.0, 0.3);
  const int n_kf = 4, n_pts = 300;
  std::vector<Vec3> pts(n_pts);
  for (auto& p : pts) p = Vec3(ux(rng), uy(rng), uz(rng));
  std::vector<Keyframe> kfs(n_kf);
  std::vector<lie::Mat4> truth(n_kf);
  for (int k = 0; k < n_kf; ++k) {
    lie::Vec6 xi;
    xi << 0.02 * k, 0.0, -1.0 * k, 0.0, 0.01 * k, 0.0;  // T_k_world: world points move back
    truth[k] = lie::se3_exp(xi);
    Keyframe& kf = kfs[k];
    kf.reserve(n_pts);
    for (int i = 0; i < n_pts; ++i) {
      const Vec3 pc = truth[k].topLeftCorner<3, 3>() * pts[i] + truth[k].topRightCorner<3, 1>();
      if (pc.z() < 2.0) continue;
      const Vec3 m = stereo_project(cam, pc) + Vec3(px(rng), px(rng), px(rng));
      const auto tri = triangulate(cam, m, 0.3);
      if (!tri) continue;
      const auto j = static_cast<std::size_t>(kf.size++);
      kf.p_k[j] = tri->p_c;
      kf.cov_k[j] = tri->cov_c;
      kf.meas[j] = m;
      kf.track_id[j] = static_cast<std::uint32_t>(i);
    }
    lie::Vec6 off;
    off << 0.05, -0.03, 0.05, 0.005, -0.008, 0.004;
    kf.T_k_world = k == 0 ? truth[k] : lie::se3_exp(off) * truth[k];
  }
  std::vector<Keyframe*> window;
  for (auto& kf : kfs) window.push_back(&kf);
  WindowBundleAdjuster ba(WindowBaConfig{10, 2000, 0.3, 2.0}, cam, n_kf, n_pts);
  const WindowBaResult r = ba.adjust(window.data(), n_kf);
  ASSERT_TRUE(r.ok);
  EXPECT_GT(r.points, 250);
  EXPECT_LT(r.final_cost, r.initial_cost);
  EXPECT_TRUE((kfs[0].T_k_world.array() == truth[0].array()).all()) << "oldest must stay fixed";
  for (int k = 1; k < n_kf; ++k) {
    const lie::Vec6 e = lie::se3_log(kfs[k].T_k_world * lie::se3_inverse(truth[k]));
    EXPECT_LT(e.head<3>().norm(), 0.01) << "keyframe " << k;
    EXPECT_LT(e.tail<3>().norm(), 0.05 * M_PI / 180.0) << "keyframe " << k;
  }
}

}  // namespace
}  // namespace relazy::vision
