// Repeat vision against a window of teach vertices on real stereo (KITTI 06 frames 0-50): the
// map is taught from every fourth frame and repeated on the frames in between, so every live
// keyframe sits between two vertices. Matched against vertex m alone (window_vertices = 0, the
// old pipeline) and against m-1..m+1 (the default), the window finds more inliers; its error
// against the ground truth of poses.txt is no worse (both sit at about 2 cm, the level of
// KITTI's own ground truth between two frames, so a smaller error cannot be resolved here).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <vector>

#include "src/app/repeat_session.hpp"
#include "src/app/teach_session.hpp"
#include "tests/support/kitti.hpp"
#include "tests/support/shared_data.hpp"

namespace relazy::app {
namespace {

// Every fourth frame taught (vertices ~4.8 m apart: the widest spacing KITTI's 10 Hz frames
// teach reliably at); the repeat runs on the three frames between, 1.2-3.6 m from the vertices.
// RELAZY_WINDOW_TEACH_STEP=2|3 runs the same comparison on a denser map.
const int kTeachStep = std::getenv("RELAZY_WINDOW_TEACH_STEP")
                           ? std::atoi(std::getenv("RELAZY_WINDOW_TEACH_STEP"))
                           : 4;

struct RepeatStats {
  int keyframes = 0, vision = 0;
  double inliers = 0.0;  // mean per keyframe
  double window_landmarks = 0.0;
  double mean_err = 0.0, max_err = 0.0;  // |translation error of T_qm| (m)
  double mean_rot_err_deg = 0.0;
};

class RepeatWindowTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!std::filesystem::exists(test::shared_data_path("kitti/seq06_0-50/calib.txt"))) return;
    dir_ = test::shared_data_path("kitti/seq06_0-50");
    gt_ = test::read_kitti_poses(dir_ + "/poses.txt");
    kitti_ = new test::KittiFrames(test::read_kitti_frames(dir_));
    db_ = std::string(RELAZY_BINARY_DIR) + "/repeat_window_test.db";
    std::filesystem::remove(db_);
    map::MapStore store(db_, map::MapStore::Mode::create);
    TeachSessionConfig tc;
    tc.T_vehicle_camera = test::kitti_vehicle_camera();
    tc.source = "kitti:" + dir_;
    TeachSession teach(tc, store, kitti_->camera);
    for (std::size_t i = 0; i < kitti_->left.size(); i += kTeachStep) {
      vision::StereoInput in;
      in.left = &kitti_->left[i];
      in.right = &kitti_->right[i];
      in.t_s = kitti_->frames[i].t_sensor_s;
      if (teach.process(in)) vertex_frame_.push_back(static_cast<int>(i));
    }
  }
  static void TearDownTestSuite() {
    delete kitti_;
    kitti_ = nullptr;
  }
  void SetUp() override {
    if (!kitti_) GTEST_SKIP() << "../shared/data/kitti/seq06_0-50 absent (read its README)";
  }

  static RepeatStats repeat(std::uint32_t window_vertices) {
    map::MapStore store(db_, map::MapStore::Mode::read_only);
    RepeatSessionConfig rc;
    rc.T_vehicle_camera = test::kitti_vehicle_camera();
    rc.window_vertices = window_vertices;
    RepeatSession session(rc, store, 0, kitti_->camera);
    RepeatStats s;
    double sum_err = 0.0, sum_rot = 0.0, sum_inl = 0.0, sum_lm = 0.0;
    for (std::size_t i = 1; i < kitti_->left.size(); ++i) {
      if (i % kTeachStep == 0) continue;
      vision::StereoInput in;
      in.left = &kitti_->left[i];
      in.right = &kitti_->right[i];
      in.t_s = kitti_->frames[i].t_sensor_s;
      bool kf = false;
      KeyframeReport rep;
      const msg::LocalizationEstimate e = session.process(in, &kf, &rep);
      if (!kf) continue;
      ++s.keyframes;
      s.vision += rep.localization.vision_used;
      sum_inl += rep.localization.vision_inliers;
      sum_lm += rep.map_landmarks;
      // Truth: T_{c_q c_m} = P_q⁻¹ P_m (P camera-to-world), in vehicle frames.
      const lie::Mat4 P_m = gt_[static_cast<std::size_t>(vertex_frame_[e.vertex_index])];
      const lie::Mat4 T_qm_true = test::kitti_vehicle_camera() * lie::se3_inverse(gt_[i]) * P_m *
                                  lie::se3_inverse(test::kitti_vehicle_camera());
      const lie::Vec6 d = lie::se3_log(T_qm_true * lie::se3_inverse(e.T_qm));
      const double err = (T_qm_true.topRightCorner<3, 1>() - e.T_qm.topRightCorner<3, 1>()).norm();
      sum_err += err;
      sum_rot += d.tail<3>().norm() * 180.0 / M_PI;
      s.max_err = std::max(s.max_err, err);
    }
    const double n = std::max(s.keyframes, 1);
    s.inliers = sum_inl / n;
    s.window_landmarks = sum_lm / n;
    s.mean_err = sum_err / n;
    s.mean_rot_err_deg = sum_rot / n;
    return s;
  }

  static inline std::string dir_, db_;
  static inline std::vector<lie::Mat4> gt_;
  static inline test::KittiFrames* kitti_ = nullptr;
  static inline std::vector<int> vertex_frame_;
};

TEST_F(RepeatWindowTest, WindowOfVerticesFindsMoreInliersThanOneVertexAtNoLossOfAccuracy) {
  ASSERT_GE(vertex_frame_.size(), 12u);
  // The teach edges' uncertainty (what a neighbour's landmarks are brought in with).
  {
    map::MapStore store(db_, map::MapStore::Mode::read_only);
    double max_rho = 0.0, max_phi = 0.0;
    for (std::uint32_t k = 1; k < store.vertex_count(0); ++k) {
      const auto e = store.temporal_edge({0, k});
      ASSERT_TRUE(e.has_value());
      max_rho = std::max(max_rho, std::sqrt(e->cov.topLeftCorner<3, 3>().trace()));
      max_phi = std::max(max_phi, std::sqrt(e->cov.bottomRightCorner<3, 3>().trace()));
    }
    std::printf("teach edges (%zu vertices, every %d frames): largest sigma %.4f m, %.5f rad\n",
                vertex_frame_.size(), kTeachStep, max_rho, max_phi);
  }
  const RepeatStats one = repeat(0);
  const RepeatStats win = repeat(1);
  for (const auto& [name, s] :
       {std::pair{"vertex m alone  ", one}, std::pair{"m-1..m+1 window", win}})
    std::printf(
        "%s: %d keyframes, %d by vision, %.0f landmarks, %.1f inliers, error mean %.3f m "
        "max %.3f m, rotation %.3f deg\n",
        name, s.keyframes, s.vision, s.window_landmarks, s.inliers, s.mean_err, s.max_err,
        s.mean_rot_err_deg);
  EXPECT_EQ(one.keyframes, win.keyframes);
  EXPECT_EQ(win.vision, win.keyframes);
  EXPECT_GT(win.window_landmarks, 2.5 * one.window_landmarks);  // three vertices' landmarks
  // Measured (step 4): 160.5 inliers alone, 187.2 with the window.
  EXPECT_GT(win.inliers, 1.1 * one.inliers);
  // Measured: mean 0.020 m alone, 0.018 m with the window; max 0.061 m and 0.056 m.
  EXPECT_LT(win.mean_err, one.mean_err + 0.003);
  EXPECT_LT(win.max_err, 0.08);
  EXPECT_LT(win.mean_rot_err_deg, 0.1);
}

}  // namespace
}  // namespace relazy::app
