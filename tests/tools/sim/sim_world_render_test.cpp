// The stereo renderer: disparity against the geometry (d = fx b / Z), trackable texture, light,
// determinism and no allocation per frame.
#include <gtest/gtest.h>

#include <opencv2/features2d.hpp>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>
#include <vector>

#include "tests/support/alloc_counter.hpp"
#include "tools/sim/world/renderer.hpp"

namespace relazy::sim {
namespace {

Eigen::Matrix4d camera_pose(const Scenario& s, double x, double y, double yaw) {
  Eigen::Matrix4d T_wv = Eigen::Matrix4d::Identity();
  T_wv.block<3, 3>(0, 0) = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T_wv(0, 3) = x;
  T_wv(1, 3) = y;
  return T_wv * s.camera.T_vehicle_camera;
}

// Best integer disparity by SAD over a (2 hw + 1) x (2 hh + 1) patch, refined by a parabola.
double match_disparity(const std::vector<std::uint8_t>& L, const std::vector<std::uint8_t>& R,
                       int W, int u, int v, int hw, int hh, int dmax) {
  std::vector<double> sad(static_cast<std::size_t>(dmax + 1), 1e30);
  for (int d = 0; d <= dmax; ++d) {
    if (u - hw - d < 0) break;
    double acc = 0.0;
    for (int y = v - hh; y <= v + hh; ++y) {
      for (int x = u - hw; x <= u + hw; ++x) {
        acc += std::abs(int(L[static_cast<std::size_t>(y * W + x)]) -
                        int(R[static_cast<std::size_t>(y * W + x - d)]));
      }
    }
    sad[static_cast<std::size_t>(d)] = acc;
  }
  int best = 0;
  for (int d = 1; d <= dmax; ++d) {
    if (sad[static_cast<std::size_t>(d)] < sad[static_cast<std::size_t>(best)]) best = d;
  }
  if (best == 0 || best == dmax) return best;
  const double a = sad[static_cast<std::size_t>(best - 1)], b = sad[static_cast<std::size_t>(best)],
               c = sad[static_cast<std::size_t>(best + 1)];
  const double den = a - 2 * b + c;
  return den > 0 ? best + 0.5 * (a - c) / den : best;
}

const char* kWall = R"(
route: {segments: [{line: 10}]}
world:
  seed: 3
  boxes:
    - {center: [5.15, 0.0], size: [0.3, 30, 8]}   # face at x = 5.0, facing the camera
)";

TEST(StereoRenderer, FrontoParallelWallHasDisparityFxBaselineOverDepth) {
  const Scenario s = parse_scenario(kWall, "wall");
  StereoRenderer r(s, s.world_seed);
  const int W = r.width(), H = r.height();
  std::vector<std::uint8_t> L(static_cast<std::size_t>(W * H)), R(L.size());
  r.render_stereo(camera_pose(s, 0.0, 0.0, 0.0), 1.0, 0, L.data(), R.data());
  const double Z = 5.0 - 0.4;  // camera 0.4 m ahead of the vehicle origin
  const double d_true = s.camera.fx * s.camera.baseline_m / Z;
  ASSERT_NEAR(r.depth()[static_cast<std::size_t>(100 * W + 320)], Z, 1e-4);
  int n = 0;
  double worst = 0.0;
  for (int v = 40; v <= 200; v += 40) {
    for (int u = 120; u <= 600; u += 60) {
      const double d = match_disparity(L, R, W, u, v, 7, 7, 64);
      worst = std::max(worst, std::abs(d - d_true));
      EXPECT_NEAR(d, d_true, 0.5) << "at (" << u << ", " << v << ")";
      ++n;
    }
  }
  EXPECT_EQ(n, 45);
  RecordProperty("worst_disparity_error_px", std::to_string(worst));
}

TEST(StereoRenderer, GroundPlaneDisparityGrowsLinearlyBelowTheHorizon) {
  const Scenario s =
      parse_scenario("route: {segments: [{line: 10}]}\nworld: {seed: 5}\n", "ground");
  StereoRenderer r(s, s.world_seed);
  const int W = r.width(), H = r.height();
  std::vector<std::uint8_t> L(static_cast<std::size_t>(W * H)), R(L.size());
  r.render_stereo(camera_pose(s, 0.0, 0.0, 0.0), 1.0, 0, L.data(), R.data());
  // Level camera 0.8 m up: the ground at row v has depth Z = fy h / (v - cy).
  const double h = 0.8, cy = s.camera.cy;
  for (int v = 300; v <= 460; v += 40) {
    const double d_true = s.camera.fx * s.camera.baseline_m * (v - cy) / (s.camera.fy * h);
    for (int u = 200; u <= 500; u += 100) {
      const double d = match_disparity(L, R, W, u, v, 12, 2, 90);
      EXPECT_NEAR(d, d_true, 0.5) << "at (" << u << ", " << v << ")";
    }
  }
}

TEST(StereoRenderer, DisparityHoldsUnderSensorNoise) {
  const Scenario s = parse_scenario(kWall, "wall");
  StereoRenderer r(s, s.world_seed);
  const int W = r.width(), H = r.height();
  std::vector<std::uint8_t> L(static_cast<std::size_t>(W * H)), R(L.size());
  r.render_stereo(camera_pose(s, 0.0, 0.0, 0.0), 0.5, 99, L.data(), R.data());
  const double d_true = s.camera.fx * s.camera.baseline_m / 4.6;
  double sum = 0.0;
  int n = 0;
  for (int v = 40; v <= 200; v += 40) {
    for (int u = 120; u <= 600; u += 60, ++n)
      sum += std::abs(match_disparity(L, R, W, u, v, 7, 7, 64) - d_true);
  }
  EXPECT_LT(sum / n, 0.5);
}

TEST(StereoRenderer, ScenarioImagesHaveTrackableCornersIndoorsAndOut) {
  const Scenario s = load_scenario(RELAZY_SOURCE_DIR "/tools/sim/scenarios/indoor_outdoor.yaml");
  StereoRenderer r(s, s.world_seed);
  const int W = r.width(), H = r.height();
  cv::Mat L(H, W, CV_8UC1), R(H, W, CV_8UC1);
  struct Place {
    double x, y, yaw;
    const char* what;
  } places[] = {{2.0, 0.0, 0.0, "outdoor start"},
                {38.0, 28.0, M_PI / 2, "indoors"},
                {20.0, 66.0, M_PI, "outdoor north side"}};
  for (const Place& p : places) {
    r.render_stereo(camera_pose(s, p.x, p.y, p.yaw), 1.0, 7, L.data, R.data);
    std::vector<cv::KeyPoint> kp;
    cv::FAST(L, kp, 20, true);
    EXPECT_GT(kp.size(), 300u) << p.what;
    const double mean = cv::mean(L)[0];
    EXPECT_GT(mean, 40.0) << p.what;
    EXPECT_LT(mean, 215.0) << p.what;
  }
}

TEST(StereoRenderer, NightIsDarkAndNoisy) {
  const Scenario s = load_scenario(RELAZY_SOURCE_DIR "/tools/sim/scenarios/indoor_outdoor.yaml");
  StereoRenderer r(s, s.world_seed);
  const int W = r.width(), H = r.height();
  cv::Mat Ld(H, W, CV_8UC1), Rd(H, W, CV_8UC1), Ln(H, W, CV_8UC1), Rn(H, W, CV_8UC1),
      Ln2(H, W, CV_8UC1), Rn2(H, W, CV_8UC1);
  const Eigen::Matrix4d T = camera_pose(s, 2.0, 0.0, 0.0);
  r.render_stereo(T, 1.0, 5, Ld.data, Rd.data);
  r.render_stereo(T, 0.1, 5, Ln.data, Rn.data);
  r.render_stereo(T, 0.1, 6, Ln2.data, Rn2.data);
  EXPECT_LT(cv::mean(Ln)[0], 0.2 * cv::mean(Ld)[0]);
  // Two night frames of the same view differ by the sensor noise: sigma 1 + 6 * 0.9 = 6.4
  // grey levels each, so their difference has sd ~ 9 (clipping at 0 lowers it a little).
  cv::Mat diff;
  cv::subtract(Ln, Ln2, diff, cv::noArray(), CV_32F);
  cv::Scalar mean, sd;
  cv::meanStdDev(diff, mean, sd);
  EXPECT_GT(sd[0], 5.0);
  EXPECT_LT(sd[0], 10.0);
}

TEST(StereoRenderer, SameInputsSameBytesAndNoAllocationPerFrame) {
  const Scenario s = load_scenario(RELAZY_SOURCE_DIR "/tools/sim/scenarios/indoor_outdoor.yaml");
  StereoRenderer r1(s, s.world_seed), r2(s, s.world_seed);
  const auto n = static_cast<std::size_t>(r1.width() * r1.height());
  std::vector<std::uint8_t> a(n), b(n), c(n), d(n);
  const Eigen::Matrix4d T = camera_pose(s, 30.0, 4.0, 1.2);
  r1.render_stereo(T, 0.8, 17, a.data(), b.data());
  test::AllocCounter alloc;
  r2.render_stereo(T, 0.8, 17, c.data(), d.data());
  EXPECT_EQ(alloc.count(), 0u);
  EXPECT_EQ(a, c);
  EXPECT_EQ(b, d);
  r2.render_stereo(T, 0.8, 18, c.data(), d.data());
  EXPECT_NE(a, c);
}

}  // namespace
}  // namespace relazy::sim
