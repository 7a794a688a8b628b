// The repeat pipeline end to end on real stereo: teach a map from KITTI 06 frames 0-50 (even
// frames), repeat on the odd frames — every live keyframe lies between two teach vertices — and
// compare T_qm with the ground truth of poses.txt.
#include "src/app/repeat_session.hpp"
#include "src/app/teach_session.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <random>
#include <opencv2/core.hpp>
#include <vector>

#include "tests/support/kitti.hpp"
#include "tests/support/shared_data.hpp"

namespace relazy::app {
namespace {

TEST(RepeatSession, LocalizesOddFramesAgainstAMapOfEvenFramesOnKitti) {
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50/calib.txt");
  const std::string dir = test::shared_data_path("kitti/seq06_0-50");
  const auto gt = test::read_kitti_poses(dir + "/poses.txt");
  ASSERT_EQ(gt.size(), 51u);
  const std::string db = std::string(RELAZY_BINARY_DIR) + "/repeat_session_test.db";
  std::filesystem::remove(db);

  const test::KittiFrames kitti = test::read_kitti_frames(dir);
  const vision::StereoCamera& cam = kitti.camera;
  const std::vector<cv::Mat>&left = kitti.left, &right = kitti.right;
  std::vector<double> times;
  for (const msg::StereoFrame& f : kitti.frames) times.push_back(f.t_sensor_s);
  ASSERT_EQ(left.size(), 51u);

  // Teach: VO over the even frames, every keyframe a vertex.
  std::vector<int> vertex_frame;
  {
    map::MapStore store(db, map::MapStore::Mode::create);
    TeachSessionConfig tc;
    tc.T_vehicle_camera = test::kitti_vehicle_camera();
    tc.source = "kitti:" + dir;
    TeachSession teach(tc, store, cam);
    for (std::size_t i = 0; i < left.size(); i += 2) {
      vision::StereoInput in;
      in.left = &left[i];
      in.right = &right[i];
      in.t_s = times[i];
      if (teach.process(in)) vertex_frame.push_back(static_cast<int>(i));
    }
    EXPECT_EQ(teach.store_failures(), 0u) << teach.last_error();
    EXPECT_EQ(teach.vertices(), vertex_frame.size());
  }
  ASSERT_GE(vertex_frame.size(), 10u);

  // Repeat: the odd frames.
  map::MapStore store(db, map::MapStore::Mode::read_only);
  RepeatSessionConfig rc;
  rc.T_vehicle_camera = test::kitti_vehicle_camera();
  RepeatSession session(rc, store, 0, cam);
  int keyframes = 0, localized = 0;
  double max_err = 0.0, sum_err = 0.0;
  for (std::size_t i = 1; i < left.size(); i += 2) {
    vision::StereoInput in;
    in.left = &left[i];
    in.right = &right[i];
    in.t_s = times[i];
    bool kf = false;
    KeyframeReport rep;
    const msg::LocalizationEstimate e = session.process(in, &kf, &rep);
    if (!kf) continue;
    ++keyframes;
    if (rep.localization.vision_used) ++localized;
    // Truth: T_{c_q c_m} = P_q^-1 P_m (P camera-to-world), moved into vehicle frames.
    const lie::Mat4 P_m = gt[static_cast<std::size_t>(vertex_frame[e.vertex_index])];
    const lie::Mat4 T_cc = lie::se3_inverse(gt[i]) * P_m;
    const lie::Mat4 T_qm_true =
        test::kitti_vehicle_camera() * T_cc * lie::se3_inverse(test::kitti_vehicle_camera());
    const double err = (T_qm_true.topRightCorner<3, 1>() - e.T_qm.topRightCorner<3, 1>()).norm();
    // The nearest vertex really is the nearest (within the 1 m spacing of the map).
    EXPECT_LT((T_qm_true.topRightCorner<3, 1>().norm()), 1.5) << "frame " << i;
    max_err = std::max(max_err, err);
    sum_err += err;
    EXPECT_TRUE(e.safe);
  }
  std::printf(
      "repeat on KITTI 06: %d keyframes, %d localized by vision, mean |dT_qm| %.3f m, "
      "max %.3f m\n",
      keyframes, localized, sum_err / std::max(keyframes, 1), max_err);
  EXPECT_GE(keyframes, 8);
  EXPECT_EQ(localized, keyframes);
  // Against ground truth: relative to a vertex at most ~1 m away, VO-grade accuracy.
  EXPECT_LT(max_err, 0.10);
  EXPECT_LT(sum_err / keyframes, 0.05);
}

// A robot standing still where vision cannot localize it (here: the world mirrored, so no map
// descriptor matches) makes no keyframe by the motion rules; without one it would never be
// localized, and the tracker would never move it (the night repeat of the experiment stood at
// vertex 0 for its whole run). With map.keyframe_standing_s it makes one per interval, each a
// fresh localization attempt, and none while it moves or once it is localized.
TEST(RepeatSession, StandingUnlocalizedRobotMakesAKeyframeEveryInterval) {
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50/calib.txt");
  const std::string dir = test::shared_data_path("kitti/seq06_0-50");
  const std::string db = std::string(RELAZY_BINARY_DIR) + "/repeat_session_standing_test.db";
  std::filesystem::remove(db);
  const test::KittiFrames kitti = test::read_kitti_frames(dir);
  {
    map::MapStore store(db, map::MapStore::Mode::create);
    TeachSessionConfig tc;
    tc.T_vehicle_camera = test::kitti_vehicle_camera();
    tc.source = "kitti:" + dir;
    TeachSession teach(tc, store, kitti.camera);
    for (std::size_t i = 0; i < kitti.left.size(); i += 2) {
      vision::StereoInput in;
      in.left = &kitti.left[i];
      in.right = &kitti.right[i];
      in.t_s = kitti.frames[i].t_sensor_s;
      teach.process(in);
    }
    ASSERT_GE(teach.vertices(), 10u);
  }
  // The mirrored world: both images flipped left-right and swapped, still a rectified pair.
  cv::Mat left, right;
  cv::flip(kitti.right[0], left, 1);
  cv::flip(kitti.left[0], right, 1);
  map::MapStore store(db, map::MapStore::Mode::read_only);
  for (const double interval : {1.0, 0.0}) {
    RepeatSessionConfig rc;
    rc.T_vehicle_camera = test::kitti_vehicle_camera();
    rc.standing_keyframe_s = interval;
    RepeatSession session(rc, store, 0, kitti.camera);
    std::vector<double> keyframe_t;
    int vision_used = 0;
    for (int k = 0; k < 60; ++k) {  // 6 s standing at 10 Hz
      vision::StereoInput in;
      in.left = &left;
      in.right = &right;
      in.t_s = 0.1 * k;
      bool kf = false;
      KeyframeReport rep;
      const msg::LocalizationEstimate e = session.process(in, &kf, &rep);
      if (!kf) continue;
      keyframe_t.push_back(in.t_s);
      vision_used += rep.localization.vision_used ? 1 : 0;
      EXPECT_EQ(e.source, msg::LocalizationSource::dead_reckoning);
      if (keyframe_t.size() > 1) {  // the first frame initializes VO; then it tracks itself
        EXPECT_EQ(rep.vo.status, vision::VoStatus::kTracking);
      }
    }
    EXPECT_EQ(vision_used, 0);
    if (interval == 0.0) {
      EXPECT_EQ(keyframe_t.size(), 1u);  // the first frame only, as before
      continue;
    }
    // The first frame, then one a frame after each interval: 0, 1.1, 2.2, ... (the request made
    // at the frame the interval is up, the keyframe on the next).
    ASSERT_GE(keyframe_t.size(), 5u);
    EXPECT_LE(keyframe_t.size(), 7u);
    for (std::size_t i = 1; i < keyframe_t.size(); ++i)
      EXPECT_NEAR(keyframe_t[i] - keyframe_t[i - 1], 1.1, 1e-6) << i;
  }
}

}  // namespace
}  // namespace relazy::app

namespace relazy::app {
namespace {

// The teach learns the wheels' slip against VO and stores it with the run (map::RunSlip through
// the map writer thread, at vertices and at finish()); the repeat of that run starts its dead
// reckoning's slip model from it, as at most slip_carry_stretches stretches, unless its configured
// slip σ are not the teach's. KITTI 06 frames 0-50 (60 m) with wheels slipping at 3 × the
// configured longitudinal σ, made from the ground truth as in SlipCalibration's KITTI test.
// The longitudinal scale a calibrator with every teach stretch would give.
double teach_scale(const vision::SlipStatistics& s) {
  vision::SlipCalibrator c(s.configured, vision::SlipCalibrationConfig{});
  c.restore(s, 1e9);
  return c.scales().longitudinal;
}

TEST(RepeatSession, StartsItsSlipModelFromWhatItsTeachLearnt) {
  RELAZY_REQUIRE_DATA("kitti/seq06_0-50/calib.txt");
  const std::string dir = test::shared_data_path("kitti/seq06_0-50");
  const test::KittiFrames k = test::read_kitti_frames(dir);
  const std::vector<lie::Mat4> gt = test::read_kitti_poses(dir + "/poses.txt");
  ASSERT_EQ(gt.size(), k.left.size());
  const std::string db = std::string(RELAZY_BINARY_DIR) + "/repeat_session_slip.db";
  for (const char* s : {"", "-wal", "-shm"}) std::filesystem::remove(db + s);
  const lie::Mat4 T_vc = test::kitti_vehicle_camera(), T_cv = lie::se3_inverse(T_vc);

  TeachSessionConfig tc;
  tc.T_vehicle_camera = T_vc;
  tc.source = "kitti:" + dir;
  tc.writer_slots = 16;  // as relazy run: the map writer thread
  vision::SlipStatistics learnt;
  {
    map::MapStore store(db, map::MapStore::Mode::create);
    TeachSession teach(tc, store, k.camera);
    std::mt19937_64 rng(4);
    std::normal_distribution<double> n01(0.0, 1.0);
    const double sigma = 3.0 * tc.vo.dead_reckoning.sigma_longitudinal_m_per_sqrt_m;
    for (std::size_t i = 0; i < k.left.size(); ++i) {
      vision::StereoInput in;
      in.left = &k.left[i];
      in.right = &k.right[i];
      in.t_s = 0.1 * static_cast<double>(i);
      msg::WheelOdometry w;
      if (i > 0) {
        const lie::Mat4 T = T_vc * lie::se3_inverse(gt[i - 1]) * gt[i] * T_cv;
        const double d = T.topRightCorner<3, 1>().norm();
        w.v_mps = (d + sigma * std::sqrt(d) * n01(rng)) / 0.1;
        w.omega_rps = lie::so3_log(T.topLeftCorner<3, 3>())(2) / 0.1;
        w.valid = true;
        in.wheel = &w;
      }
      teach.process(in);
    }
    ASSERT_TRUE(teach.finish()) << teach.last_error();
    learnt = teach.vo().slip_calibration().statistics();
  }
  ASSERT_GE(learnt.stretches, 20u);
  map::MapStore store(db, map::MapStore::Mode::read_only);
  const std::optional<map::RunSlip> stored = store.run_slip(0);
  ASSERT_TRUE(stored.has_value());
  EXPECT_EQ(stored->stretches, learnt.stretches);  // the last stretches, after the last vertex
  EXPECT_EQ(stored->moment[0], learnt.moment[0]);
  EXPECT_EQ(stored->part_sum[2][1], learnt.part_sum[2][1]);

  RepeatSessionConfig rc;
  rc.T_vehicle_camera = T_vc;
  rc.vo.dead_reckoning = tc.vo.dead_reckoning;
  // The expected start: the teach's sums restored by hand.
  vision::SlipCalibrator by_hand(rc.vo.dead_reckoning, rc.vo.slip_calibration);
  ASSERT_EQ(by_hand.restore(learnt, rc.slip_carry_stretches),
            vision::SlipCalibrator::Restore::restored);
  {
    RepeatSession repeat(rc, store, 0, k.camera);
    EXPECT_EQ(repeat.slip_restore(), vision::SlipCalibrator::Restore::restored);
    const vision::SlipCalibrator& slip = repeat.vo().slip_calibration();
    EXPECT_EQ(slip.stretches(), std::min<std::uint32_t>(learnt.stretches, 25u));
    EXPECT_EQ(slip.scales().longitudinal, by_hand.scales().longitudinal);
    EXPECT_EQ(slip.model().sigma_longitudinal_m_per_sqrt_m,
              by_hand.model().sigma_longitudinal_m_per_sqrt_m);
    std::printf("teach: %u stretches, longitudinal variance x %.2f; the repeat starts at x %.2f "
                "(as %u stretches)\n",
                learnt.stretches, teach_scale(learnt), slip.scales().longitudinal,
                slip.stretches());
    EXPECT_GT(slip.scales().longitudinal, 2.0);
  }
  {
    RepeatSessionConfig other = rc;
    other.vo.dead_reckoning.sigma_longitudinal_m_per_sqrt_m *= 2.0;
    RepeatSession repeat(other, store, 0, k.camera);
    EXPECT_EQ(repeat.slip_restore(), vision::SlipCalibrator::Restore::other_model);
    EXPECT_EQ(repeat.vo().slip_calibration().stretches(), 0u);
    EXPECT_EQ(repeat.vo().slip_calibration().scales().longitudinal, 1.0);
  }
  {
    RepeatSessionConfig none = rc;
    none.slip_carry_stretches = 0.0;
    RepeatSession repeat(none, store, 0, k.camera);
    EXPECT_EQ(repeat.slip_restore(), vision::SlipCalibrator::Restore::empty);
    EXPECT_EQ(repeat.vo().slip_calibration().scales().longitudinal, 1.0);
  }
}

}  // namespace
}  // namespace relazy::app
