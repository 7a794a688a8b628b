// The stereo renderer: disparity against the geometry (d = fx b / Z), trackable texture, light,
// determinism and no allocation per frame.
#include <gtest/gtest.h>

#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include <Eigen/Geometry>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "tests/support/alloc_counter.hpp"
#include "tools/sim/world/day_layout.hpp"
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
  struct Place {
    double x, y, yaw;
    const char* what;
  };
  const struct {
    const char* file;
    std::vector<Place> places;
  } scenarios[] = {
      {"indoor_outdoor.yaml",
       {{2.0, 0.0, 0.0, "outdoor start"},
        {38.0, 28.0, M_PI / 2, "indoors"},
        {20.0, 66.0, M_PI, "outdoor north side"}}},
      // The experiment's route: the hall's aisles and its U-turn, the car parks outside.
      {"indoor_outdoor_paper.yaml",
       {{12.0, 0.0, 0.0, "start, by the car park"},
        {38.0, 40.0, M_PI / 2, "up the west aisle"},
        {44.0, 73.0, -0.4, "in the U-turn"},
        {58.0, 30.0, -M_PI / 2, "down the east aisle"},
        {76.0, 20.0, M_PI / 2, "east side"}}},
  };
  for (const auto& sc : scenarios) {
    const Scenario s =
        load_scenario(std::string(RELAZY_SOURCE_DIR "/tools/sim/scenarios/") + sc.file);
    StereoRenderer r(s, s.world_seed);
    const int W = r.width(), H = r.height();
    cv::Mat L(H, W, CV_8UC1), R(H, W, CV_8UC1);
    for (const Place& p : sc.places) {
      r.render_stereo(camera_pose(s, p.x, p.y, p.yaw), 1.0, 7, L.data, R.data);
      std::vector<cv::KeyPoint> kp;
      cv::FAST(L, kp, 20, true);
      EXPECT_GT(kp.size(), 300u) << sc.file << ": " << p.what;
      const double mean = cv::mean(L)[0];
      EXPECT_GT(mean, 40.0) << sc.file << ": " << p.what;
      EXPECT_LT(mean, 215.0) << sc.file << ": " << p.what;
    }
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
  // Dark where the headlights do not reach (above the ground they light).
  const cv::Rect above(0, 0, W, 200);
  EXPECT_LT(cv::mean(Ln(above))[0], 0.2 * cv::mean(Ld(above))[0]);
  // Two night frames of the same view differ by the sensor noise: sigma 1 + 6 * 0.9 = 6.4
  // grey levels each, so their difference has sd ~ 9 (clipping at 0 lowers it a little).
  cv::Mat diff;
  cv::subtract(Ln, Ln2, diff, cv::noArray(), CV_32F);
  cv::Scalar mean, sd;
  cv::meanStdDev(diff, mean, sd);
  EXPECT_GT(sd[0], 5.0);
  EXPECT_LT(sd[0], 10.0);
}

// The headlights: the light they add at a surface point is intensity x beam x cos(incidence) /
// d^2 from the lamp, measured per pixel as (lit / unlit - 1) x ambient against the geometry of
// the depth map, on the ground ahead and on a wall 4.6 m ahead.
TEST(StereoRenderer, HeadlightsFallOffWithTheSquareOfTheDistance) {
  Scenario s = parse_scenario(kWall, "wall");
  s.camera.relief = 0.0;  // flat paint: the ratio is then the light alone
  Scenario dark = s;
  dark.camera.headlight_intensity = 0.0;
  StereoRenderer lit(s, s.world_seed), unlit(dark, dark.world_seed);
  const int W = lit.width(), H = lit.height();
  std::vector<std::uint8_t> L1(static_cast<std::size_t>(W * H)), R1(L1.size()), L0(L1.size()),
      R0(L1.size());
  const double ambient = 0.5;
  const Eigen::Matrix4d T = camera_pose(s, 0.0, 0.0, 0.0);
  lit.render_stereo(T, ambient, 0, L1.data(), R1.data());
  unlit.render_stereo(T, ambient, 0, L0.data(), R0.data());
  const CameraSimConfig& c = s.camera;
  const Eigen::Vector3d lamp = c.headlight_xyz;  // the vehicle at the origin, yaw 0
  const double pitch = c.headlight_pitch_deg * M_PI / 180.0;
  const Eigen::Vector3d axis(std::cos(pitch), 0.0, -std::sin(pitch));
  const double tb = std::tan(c.headlight_beam_deg * M_PI / 180.0);
  int n_ground = 0, n_wall = 0;
  double near_ground = 0.0, far_ground = 0.0;
  for (int v = 250; v < H; v += 6) {
    for (int u = 200; u <= 440; u += 40) {
      const auto i = static_cast<std::size_t>(v * W + u);
      const double z = lit.depth()[i];
      ASSERT_TRUE(std::isfinite(z));
      const Eigen::Vector3d Xc(z * (u - c.cx) / c.fx, z * (v - c.cy) / c.fy, z);
      const Eigen::Vector3d X = (T * Xc.homogeneous()).head<3>();
      const bool wall = X.x() > 4.99;
      const Eigen::Vector3d n = wall ? Eigen::Vector3d(-1, 0, 0) : Eigen::Vector3d(0, 0, 1);
      const Eigen::Vector3d d = X - lamp;
      const double dist = d.norm(), off = std::acos(d.dot(axis) / dist);
      const double beam = 1.0 / (1.0 + std::pow(std::tan(off) / tb, 2));
      const double e = c.headlight_intensity * beam * (-n.dot(d) / dist) / (dist * dist);
      // The wall's face turns away from the sun: shade 0.55 of the ambient; the ground 1.
      const double shade = wall ? 0.55 : 1.0;
      if (L0[i] < 25 || L1[i] > 250) continue;  // 8-bit resolution, clipping
      const double measured = (static_cast<double>(L1[i]) / L0[i] - 1.0) * ambient * shade;
      EXPECT_NEAR(measured, e, 0.03 * e + 2.0 / L0[i] * ambient * shade * (1.0 + e))
          << "u " << u << " v " << v << " dist " << dist;
      if (wall) {
        ++n_wall;
      } else {
        ++n_ground;
        if (std::abs(X.x() - 2.0) < 0.1) near_ground = e;
        if (std::abs(X.x() - 4.0) < 0.3) far_ground = e;
      }
    }
  }
  EXPECT_GT(n_ground, 60);
  EXPECT_GT(n_wall, 5);
  // On the ground the light falls faster than 1 / d^2 (grazing incidence too): 2 m vs 4 m.
  EXPECT_GT(near_ground, 4.0 * far_ground);
}

// Night as the paper had it: in the dark the headlights light the ground just ahead, so VO
// still finds corners there; but the relief under the lamps (from behind, grazing) is not the
// relief under the sun, so the same ground does not look the same as in the daylight map.
TEST(StereoRenderer, AtNightTheHeadlitGroundIsTrackableButLooksUnlikeTheDay) {
  const Scenario s = load_scenario(RELAZY_SOURCE_DIR "/tools/sim/scenarios/indoor_outdoor.yaml");
  StereoRenderer r(s, s.world_seed);
  const int W = r.width(), H = r.height();
  cv::Mat Ld(H, W, CV_8UC1), Rd(H, W, CV_8UC1), Ln(H, W, CV_8UC1), Rn(H, W, CV_8UC1),
      Ln2(H, W, CV_8UC1), Rn2(H, W, CV_8UC1);
  const Eigen::Matrix4d T = camera_pose(s, 2.0, 0.0, 0.0);
  const double night = 0.1 * 0.9;  // the darkest repeat
  r.render_stereo(T, 1.0, 5, Ld.data, Rd.data);
  r.render_stereo(T, night, 5, Ln.data, Rn.data);
  r.render_stereo(T, night, 6, Ln2.data, Rn2.data);
  // Same-sized regions: the headlit ground 1.4-2.3 m ahead, and the scene above the horizon.
  const cv::Rect ground(160, 380, 320, 90), above(160, 100, 320, 90);
  // Corners VO can track: FAST corners (relazy's threshold 12) found again within a pixel in a
  // second frame with other sensor noise; noise makes corners too, but not the same ones.
  auto persistent = [&](const cv::Rect& roi) {
    std::vector<cv::KeyPoint> a, b;
    cv::FAST(Ln(roi), a, 12, true);
    cv::FAST(Ln2(roi), b, 12, true);
    int n = 0;
    for (const auto& p : a) {
      for (const auto& q : b) {
        if (std::abs(p.pt.x - q.pt.x) <= 1.0f && std::abs(p.pt.y - q.pt.y) <= 1.0f) {
          ++n;
          break;
        }
      }
    }
    return n;
  };
  const int lit_corners = persistent(ground), dark_corners = persistent(above);
  auto ncc = [&](const cv::Mat& a, const cv::Mat& b, const cv::Rect& roi) {
    cv::Mat r;
    cv::matchTemplate(a(roi), b(roi), r, cv::TM_CCOEFF_NORMED);
    return static_cast<double>(r.at<float>(0, 0));
  };
  const double night_night = ncc(Ln, Ln2, ground), day_night = ncc(Ld, Ln, ground);
  const double dark_night_night = ncc(Ln, Ln2, above);
  std::printf(
      "night: persistent corners lit ground %d, above %d; NCC lit ground night-night %.2f, "
      "day-night %.2f; above night-night %.2f\n",
      lit_corners, dark_corners, night_night, day_night, dark_night_night);
  EXPECT_GT(lit_corners, 60);
  EXPECT_GT(lit_corners, 3 * dark_corners);
  // Frame to frame under the lamps the ground looks the same; against the day it does not.
  EXPECT_GT(night_night, 0.8);
  EXPECT_LT(dark_night_night, 0.5);
  EXPECT_LT(day_night, night_night - 0.3);
}

// The sun stands where it does at the run's place and time: at Toronto's solar noon on June 19
// due south at 90 - 43.78 + 23.43 deg; in Sydney at noon to the north; lower and in the west in
// the evening, so a teach at noon and a repeat at 17:19 local see other shading.
TEST(StereoRenderer, SunFollowsThePlaceAndTheTimeOfDay) {
  const double day = 1781870400.0;  // 2026-06-19 12:00 UTC
  double best_el = -1.0, best_t = 0.0, best_az = 0.0;
  for (double t = day; t < day + 12 * 3600.0; t += 30.0) {
    const Eigen::Vector3d s = sun_direction(43.7822, -79.4660, t);
    const double el = std::asin(s.z()) * 180.0 / M_PI;
    if (el > best_el) {
      best_el = el;
      best_t = t;
      best_az = std::atan2(s.x(), s.y()) * 180.0 / M_PI;
    }
  }
  EXPECT_NEAR(best_el, 90.0 - 43.7822 + 23.43, 0.3);
  EXPECT_NEAR(std::abs(best_az), 180.0, 1.5);
  EXPECT_NEAR((best_t - day) / 3600.0, 79.466 / 15.0 + 0.02, 0.1);  // 17:19 UTC, 13:19 EDT
  // Sydney, 2026-03-20 02:00 UTC (13:00 AEDT): high, to the north.
  const Eigen::Vector3d syd = sun_direction(-33.8888, 151.1872, 1773972000.0);
  EXPECT_GT(syd.y(), 0.3);
  EXPECT_GT(syd.z(), 0.7);
  // Toronto, 21:19 UTC (17:19 EDT in June): in the west, at about 37 deg.
  const Eigen::Vector3d eve = sun_direction(43.7822, -79.4660, day + 9.0 * 3600.0 + 19 * 60.0);
  EXPECT_LT(eve.x(), -0.6);
  EXPECT_NEAR(std::asin(eve.z()) * 180.0 / M_PI, 37.0, 3.0);
  // The renderer uses it: the same view at noon and in the evening differs by more than noise.
  Scenario s = load_scenario(RELAZY_SOURCE_DIR "/tools/sim/scenarios/indoor_outdoor.yaml");
  Scenario later = s;
  later.start_utc_s = s.start_utc_s + 5.0 * 3600.0 + 19 * 60.0;
  StereoRenderer noon(s, s.world_seed), evening(later, later.world_seed);
  const int W = noon.width(), H = noon.height();
  cv::Mat a(H, W, CV_8UC1), b(H, W, CV_8UC1), ra(H, W, CV_8UC1), rb(H, W, CV_8UC1);
  const Eigen::Matrix4d T = camera_pose(s, 20.0, 66.0, M_PI);
  noon.render_stereo(T, 1.0, 0, a.data, ra.data);
  evening.render_stereo(T, 1.0, 0, b.data, rb.data);
  cv::Mat diff;
  cv::absdiff(a, b, diff);
  EXPECT_GT(cv::mean(diff)[0], 4.0);
}

// Objects that moved between days (day_layout.hpp) change the image where they stood and where
// they stand now, and nowhere else: the rest of the world (structural walls, the ground, the
// boxes that stayed) renders to the same bytes. Same sun: the layout's day is shifted instead of
// the run's UTC (a day later the sun would shade every face a little differently).
const char* kYard = R"(
start_utc_s: 1781884800
route: {segments: [{line: 10}]}
world:
  seed: 5
  changes:
    kiosk: {move_prob_per_day: 1.0, shift_m: 0.8, yaw_deg: 30, gone_prob: 0.0}
  boxes:
    - {center: [14, 0], size: [0.3, 20, 5]}                        # a wall, structural
    - {center: [7, 1.5], size: [0.8, 0.8, 1.0], movable: kiosk}
    - {center: [8, -2.0], size: [0.6, 1.2, 0.8], yaw_deg: 20, movable: kiosk}
    - {center: [9, 3.5], size: [1, 1, 1.5]}                        # stays
)";
TEST(StereoRenderer, MovedObjectsChangeTheImageOnlyWhereTheyStoodAndStand) {
  const Scenario teach = parse_scenario(kYard, "yard");
  Scenario later = teach;
  later.layout_utc_s = teach.start_utc_s - 86400.0;  // the run is one day after the layout
  const auto home = boxes_on_day(teach, teach.start_utc_s);
  const auto moved = boxes_on_day(later, later.start_utc_s);
  ASSERT_TRUE(moved[1].displaced && moved[2].displaced && !moved[0].displaced &&
              !moved[3].displaced);
  StereoRenderer a(teach, teach.world_seed), b(later, later.world_seed);
  const int W = a.width(), H = a.height();
  std::vector<std::uint8_t> ia(static_cast<std::size_t>(W * H)), ib(ia.size()), r(ia.size());
  const Eigen::Matrix4d T = camera_pose(teach, 0.0, 0.0, 0.0);
  a.render_view(T, 1.0, 0, ia.data());
  b.render_view(T, 1.0, 0, ib.data());
  // Screen bounding boxes of the movable boxes, home and moved, from their corners (independent
  // of the renderer: the pinhole projection of the camera pose), 2 px margin.
  const Eigen::Matrix4d T_cw = T.inverse();
  const CameraSimConfig& c = teach.camera;
  std::vector<std::array<double, 4>> rects;
  for (const auto* layout : {&home, &moved}) {
    for (std::size_t i : {1u, 2u}) {
      const Box& bx = (*layout)[i].box;
      std::array<double, 4> rc{1e9, 1e9, -1e9, -1e9};
      for (int k = 0; k < 8; ++k) {
        const double lx = (k & 1 ? 0.5 : -0.5) * bx.size_x, ly = (k & 2 ? 0.5 : -0.5) * bx.size_y;
        const Eigen::Vector4d pw(bx.x + std::cos(bx.yaw) * lx - std::sin(bx.yaw) * ly,
                                 bx.y + std::sin(bx.yaw) * lx + std::cos(bx.yaw) * ly,
                                 k & 4 ? bx.height : 0.0, 1.0);
        const Eigen::Vector4d pc = T_cw * pw;
        ASSERT_GT(pc.z(), 1.0);
        const double u = c.fx * pc.x() / pc.z() + c.cx, v = c.fy * pc.y() / pc.z() + c.cy;
        rc = {std::min(rc[0], u - 2), std::min(rc[1], v - 2), std::max(rc[2], u + 2),
              std::max(rc[3], v + 2)};
      }
      rects.push_back(rc);
    }
  }
  int differ = 0, outside = 0;
  for (int v = 0; v < H; ++v) {
    for (int u = 0; u < W; ++u) {
      const std::size_t i = static_cast<std::size_t>(v * W + u);
      if (ia[i] == ib[i]) continue;
      ++differ;
      bool in = false;
      for (const auto& rc : rects)
        in = in || (u >= rc[0] && u <= rc[2] && v >= rc[1] && v <= rc[3]);
      outside += !in;
    }
  }
  EXPECT_GT(differ, 2000);  // the two objects moved by decimetres at 7-8 m: thousands of pixels
  EXPECT_EQ(outside, 0);
  // The same layout day renders the same bytes.
  StereoRenderer a2(teach, teach.world_seed);
  a2.render_view(T, 1.0, 0, r.data());
  EXPECT_EQ(r, ia);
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
