// The repeat pipeline end to end on real stereo: teach a map from KITTI 06 frames 0-50 (even
// frames), repeat on the odd frames — every live keyframe lies between two teach vertices — and
// compare T_qm with the ground truth of poses.txt.
#include "src/app/repeat_session.hpp"
#include "src/app/teach_session.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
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

}  // namespace
}  // namespace relazy::app
