// The paper's baselines (config localization.method, issue 11) run a repeat end to end on real
// stereo: teach KITTI 06's even frames with GNSS fixes, repeat from the same start (frame 0) on
// the odd frames with GNSS and wheel odometry through the runtime's LocalizationPipeline +
// InputRecorder, once per method. Each must give finite estimates near the truth with the sources
// it can truthfully claim, and replay bit for bit (the pipeline is shared with `relazy replay`).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>

#include <Eigen/Geometry>

#include "estimator/gnss/utm.hpp"
#include "src/app/input_recorder.hpp"
#include "src/app/localization_pipeline.hpp"
#include "src/app/replay.hpp"
#include "tests/support/kitti.hpp"
#include "tests/support/shared_data.hpp"

namespace relazy::app {
namespace {

using msg::LocalizationSource;

struct Counts {
  int keyframes = 0, vision = 0, gnss = 0, vision_gnss = 0, dead_reckoning = 0, none = 0;
};

class Baselines : public ::testing::TestWithParam<const char*> {};

TEST_P(Baselines, RepeatKittiWithFiniteEstimatesTruthfulSourcesAndABitIdenticalReplay) {
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50/calib.txt");
  const std::string method = GetParam();
  const std::string data = test::shared_data_path("kitti/seq06_0-50");
  const std::string d = std::string(RELAZY_BINARY_DIR) + "/baseline_methods_test/" + method;
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  const test::KittiFrames kitti = test::read_kitti_frames(data);
  const vision::StereoCamera& cam = kitti.camera;
  ASSERT_EQ(kitti.left.size(), 51u);
  const auto gt = test::read_kitti_poses(data + "/poses.txt");
  ASSERT_EQ(gt.size(), 51u);
  // Ground-truth camera centres as UTM near Toronto (zone 17N): east = forward, north = left.
  std::vector<Eigen::Vector2d> en;
  for (const auto& P : gt) en.emplace_back(630000.0 + P(2, 3), 4850000.0 - P(0, 3));
  gnss::UtmProjection utm(17, true);
  auto fix_at = [&](double frame, msg::MonoNs t) {
    frame = std::max(0.0, frame);
    const int i = std::min(49, static_cast<int>(frame));
    const double a = frame - i;
    const Eigen::Vector2d p =
        (1 - a) * en[static_cast<std::size_t>(i)] + a * en[static_cast<std::size_t>(i + 1)];
    msg::GnssFix g;
    g.t_mono = t;
    EXPECT_TRUE(utm.reverse(p.x(), p.y(), g.lat_deg, g.lon_deg));
    g.fix = msg::FixType::rtk_fixed;
    g.sigma_h_m = 0.02;
    return g;
  };
  // The KITTI car: camera 1.65 m up looking forward, the antenna above it; ~12 m/s, so GNSS
  // windows of 8 m.
  std::ostringstream c;
  c << "robot:\n  T_vehicle_camera: {xyz: [0.0, 0.0, 1.65], rpy_deg: [-90, 0, -90]}\n"
    << "camera:\n  source: kitti:" << data << "\n  max_features: 1500\n"
    << "gnss:\n  window_width_m: 8.0\n  min_points: 3\n"
    << "localization:\n  method: " << method << "\n";
  const std::string text = c.str();
  const RelazyConfig cfg = parse_config(text, "kitti-" + method + ".yaml");
  ASSERT_EQ(cfg.localization.method, method);

  const std::string map = d + "/teach.db";
  std::vector<int> vertex_frame;
  {
    map::MapStore store(map, map::MapStore::Mode::create);
    LocalizationPipeline teach(cfg, RunMode::teach, store, 0, cam);
    for (std::size_t i = 0; i < 51; i += 2) {
      const msg::MonoNs t = 1'000'000'000 + static_cast<msg::MonoNs>(i) * 100'000'000;
      for (int k = 2; k >= 0; --k)
        teach.add_gnss(fix_at(static_cast<double>(i) - 0.5 * k, t - k * 50'000'000));
      msg::StereoFrame m = kitti.frames[i];
      m.t_mono = t;
      if (teach.process(m, kitti.left[i], kitti.right[i], nullptr).keyframe)
        vertex_frame.push_back(static_cast<int>(i));
    }
  }
  ASSERT_GT(vertex_frame.size(), 8u);

  const std::string log = d + "/repeat.rlog";
  Counts n;
  double max_err = 0.0;
  {
    map::MapStore store(map, map::MapStore::Mode::read_write);
    LocalizationPipeline repeat(cfg, RunMode::repeat, store, 0, cam);
    ASSERT_EQ(static_cast<int>(repeat.repeat()->method()),
              static_cast<int>(repeat_session_config(cfg).method));
    if (method == "global_filter") {
      // The teach track: every vertex a UTM pose near its camera centre (antenna = camera here).
      const auto track = repeat.repeat()->teach_utm_track();
      ASSERT_EQ(track.size(), vertex_frame.size());
      for (std::size_t k = 0; k < track.size(); ++k)
        EXPECT_LT((track[k].head<2>() - en[static_cast<std::size_t>(vertex_frame[k])]).norm(), 0.1)
            << "vertex " << k;
    }
    LogHeader h;
    h.mode = 1;
    h.fx = cam.fx, h.fy = cam.fy, h.cx = cam.cx, h.cy = cam.cy, h.baseline_m = cam.baseline_m;
    h.width = static_cast<std::uint32_t>(cam.width);
    h.height = static_cast<std::uint32_t>(cam.height);
    h.config_name = "kitti-" + method + ".yaml";
    h.config_text = text;
    h.map_path = map;
    InputRecorderConfig rc;
    rc.path = log;
    rc.frame_width = cam.width;
    rc.frame_height = cam.height;
    rc.frame_slots = 64;  // faster than real time: no drops
    InputRecorder rec(rc, h);
    rec.start();
    repeat.set_recorder(&rec);
    // Frame 0 first: the repeat starts where the teach did, as a robot placed at the start of
    // its path (the odd frames alone would start 1.2 m ahead of vertex 0, which no method
    // without vision can know).
    std::vector<std::size_t> frames = {0};
    for (std::size_t i = 1; i < 51; i += 2) frames.push_back(i);
    for (std::size_t i : frames) {
      const msg::MonoNs t = 50'000'000'000 + static_cast<msg::MonoNs>(i) * 100'000'000;
      for (int k = 1; k >= 0; --k)
        repeat.add_gnss(fix_at(static_cast<double>(i) - 0.5 * k, t - k * 50'000'000));
      msg::WheelOdometry w;
      w.t_mono = t - 10'000'000;
      w.v_mps = (en[i + 1] - en[i > 0 ? i - 1 : i]).norm() / (i > 0 ? 0.2 : 0.1);
      w.left_mps = w.right_mps = w.v_mps;
      w.valid = true;
      msg::StereoFrame m = kitti.frames[i];
      m.t_mono = t;
      const FrameOutcome out = repeat.process(m, kitti.left[i], kitti.right[i], &w);
      const msg::LocalizationEstimate& e = out.estimate;
      EXPECT_TRUE(msg::is_finite(e)) << "frame " << i;
      if (!out.keyframe) continue;
      ++n.keyframes;
      switch (e.source) {
        case LocalizationSource::vision:
          ++n.vision;
          break;
        case LocalizationSource::gnss:
          ++n.gnss;
          break;
        case LocalizationSource::vision_gnss:
          ++n.vision_gnss;
          break;
        case LocalizationSource::dead_reckoning:
          ++n.dead_reckoning;
          break;
        case LocalizationSource::none:
          ++n.none;
          break;
      }
      // Against the truth: T_qm in vehicle frames from the camera poses.
      ASSERT_LT(e.vertex_index, vertex_frame.size());
      const lie::Mat4 T_cc =
          lie::se3_inverse(gt[i]) * gt[static_cast<std::size_t>(vertex_frame[e.vertex_index])];
      const lie::Mat4 T_true =
          test::kitti_vehicle_camera() * T_cc * lie::se3_inverse(test::kitti_vehicle_camera());
      const double err = (T_true.topRightCorner<2, 1>() - e.T_qm.topRightCorner<2, 1>()).norm();
      max_err = std::max(max_err, err);
      EXPECT_LT((T_true.topRightCorner<3, 1>().norm()), 1.5) << "nearest vertex, frame " << i;
    }
    rec.stop();
    ASSERT_EQ(rec.stats().dropped.load(), 0u);
  }
  std::printf(
      "%s: %d keyframes: vision %d, gnss %d, vision_gnss %d, dead_reckoning %d; max |dT_qm| xy "
      "%.3f m\n",
      method.c_str(), n.keyframes, n.vision, n.gnss, n.vision_gnss, n.dead_reckoning, max_err);
  ASSERT_GE(n.keyframes, 8);
  EXPECT_EQ(n.none, 0);
  if (method == "lazy") {
    EXPECT_GT(n.vision + n.vision_gnss, n.keyframes / 2);
    EXPECT_LT(max_err, 0.10);
  } else if (method == "vo_only") {
    EXPECT_EQ(n.dead_reckoning, n.keyframes);  // nothing but the chain
    EXPECT_LT(max_err, 0.2);                   // 40 m of VO
  } else {                                     // gnss_only, global_filter: never vision
    EXPECT_EQ(n.vision + n.vision_gnss, 0);
    EXPECT_GT(n.gnss, n.keyframes / 2);
    EXPECT_LT(max_err, 0.15);
  }

  ReplayOptions o;
  o.log_path = log;
  ReplayReport rep;
  replay_log(o, rep);
  print_replay_report(o, rep, stdout);
  EXPECT_EQ(rep.frames, 26u);
  EXPECT_EQ(rep.compared, 26u);
  EXPECT_EQ(rep.differ, 0u);
  EXPECT_EQ(rep.unchecked, 0u);

  if (method != "global_filter") return;
  // Standing at the start (the same image, no keyframe after the first), the global filter takes
  // each fix as it comes, as robot_localization does: here fixes 0.3 m left of the start vertex.
  map::MapStore store(map, map::MapStore::Mode::read_only);
  LocalizationPipeline standing(cfg, RunMode::repeat, store, 0, cam);
  const Eigen::Vector2d left_of_start = en[0] + Eigen::Vector2d(0.0, 0.3);
  msg::LocalizationEstimate last;
  int keyframes = 0;
  for (int f = 0; f < 20; ++f) {
    const msg::MonoNs t = 90'000'000'000 + static_cast<msg::MonoNs>(f) * 100'000'000;
    msg::GnssFix g;
    g.t_mono = t - 20'000'000;
    ASSERT_TRUE(utm.reverse(left_of_start.x(), left_of_start.y(), g.lat_deg, g.lon_deg));
    g.fix = msg::FixType::rtk_fixed;
    g.sigma_h_m = 0.02;
    standing.add_gnss(g);
    msg::StereoFrame m = kitti.frames[0];
    m.t_mono = t;
    const FrameOutcome out = standing.process(m, kitti.left[0], kitti.right[0], nullptr);
    keyframes += out.keyframe;
    last = out.estimate;
    if (f >= 2) {
      EXPECT_EQ(last.source, LocalizationSource::gnss) << "frame " << f;
    }
  }
  EXPECT_EQ(keyframes, 1);
  // Every fix but the first (before any frame had a VO pose) corrected the pose.
  const RepeatSession::GlobalFilterCounts fc = standing.repeat()->global_filter_counts();
  EXPECT_EQ(fc.used, 19u);
  EXPECT_EQ(fc.skipped, 1u);
  EXPECT_EQ(fc.gated + fc.dropped, 0u);
  EXPECT_EQ(last.vertex_index, 0u);
  // T_qm: vertex 0's recorded UTM pose seen from the vehicle where the fixes put it, with the
  // recorded heading (standing still does not observe it, so its σ stays the start's 0.1 rad).
  const global::Vec3 v0 = standing.repeat()->teach_utm_track()[0];
  const Eigen::Vector2d expected = Eigen::Rotation2Dd(-v0.z()) * (v0.head<2>() - left_of_start);
  EXPECT_NEAR(expected.y(), -0.3,
              0.05);  // 0.3 m to the right of the vehicle, give or take the track
  EXPECT_NEAR(last.T_qm(0, 3), expected.x(), 0.01);
  EXPECT_NEAR(last.T_qm(1, 3), expected.y(), 0.01);
  EXPECT_LT(std::sqrt(last.cov_T_qm(1, 1)), 0.02);
  EXPECT_NEAR(std::sqrt(last.cov_T_qm(5, 5)), 0.1, 0.01);
  EXPECT_TRUE(last.safe);
}

INSTANTIATE_TEST_SUITE_P(Methods, Baselines,
                         ::testing::Values("lazy", "vo_only", "gnss_only", "global_filter"));

TEST(Baselines, GlobalFilterRefusesATeachRunWithoutGnss) {
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50/calib.txt");
  const std::string data = test::shared_data_path("kitti/seq06_0-50");
  const std::string d = std::string(RELAZY_BINARY_DIR) + "/baseline_methods_test/no-gnss";
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  const test::KittiFrames kitti = test::read_kitti_frames(data);
  const std::string text =
      "robot:\n  T_vehicle_camera: {xyz: [0.0, 0.0, 1.65], rpy_deg: [-90, 0, "
      "-90]}\ncamera:\n  source: kitti:" +
      data + "\nlocalization:\n  method: global_filter\n";
  const RelazyConfig cfg = parse_config(text, "kitti.yaml");
  const std::string map = d + "/teach.db";
  {
    map::MapStore store(map, map::MapStore::Mode::create);
    LocalizationPipeline teach(cfg, RunMode::teach, store, 0, kitti.camera);
    for (std::size_t i = 0; i < 20; i += 2) {
      msg::StereoFrame m = kitti.frames[i];
      m.t_mono = 1'000'000'000 + static_cast<msg::MonoNs>(i) * 100'000'000;
      teach.process(m, kitti.left[i], kitti.right[i], nullptr);
    }
  }
  map::MapStore store(map, map::MapStore::Mode::read_only);
  try {
    LocalizationPipeline repeat(cfg, RunMode::repeat, store, 0, kitti.camera);
    ADD_FAILURE() << "a teach run without GNSS has no UTM track to follow";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("0 usable GNSS fixes"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace relazy::app
