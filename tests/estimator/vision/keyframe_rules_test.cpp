#include "estimator/vision/keyframe_rules.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

namespace relazy::vision {
namespace {

constexpr double kDeg = M_PI / 180.0;

Eigen::Matrix4d motion(double forward_m, double yaw_deg) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() =
      Eigen::AngleAxisd(yaw_deg * kDeg, Eigen::Vector3d::UnitY()).toRotationMatrix();
  T(2, 3) = -forward_m;  // T_ck: the keyframe's points move towards the camera
  return T;
}

TEST(KeyframeRules, TranslationTrigger) {
  const KeyframeRules r = KeyframeRules{}.validated();  // 1.0 m, 10 deg, 150 / 40 tracked
  EXPECT_EQ(keyframe_decision(r, motion(0.99, 0.0), 500), KeyframeReason::kNone);
  EXPECT_EQ(keyframe_decision(r, motion(1.0, 0.0), 500), KeyframeReason::kTranslation);
}

TEST(KeyframeRules, RotationTrigger) {
  const KeyframeRules r = KeyframeRules{}.validated();
  EXPECT_EQ(keyframe_decision(r, motion(0.0, 9.9), 500), KeyframeReason::kNone);
  EXPECT_EQ(keyframe_decision(r, motion(0.0, 10.1), 500), KeyframeReason::kRotation);
  EXPECT_EQ(keyframe_decision(r, motion(0.0, -10.1), 500), KeyframeReason::kRotation);
}

TEST(KeyframeRules, FewTrackedNeedsMinimumMotionUnlessCritical) {
  const KeyframeRules r = KeyframeRules{}.validated();
  // Few tracked but hardly moved: keep the keyframe (no map flooding while stopped).
  EXPECT_EQ(keyframe_decision(r, motion(0.1, 1.0), 100), KeyframeReason::kNone);
  // Few tracked and moved past the 0.3 m / 3 degree minimum.
  EXPECT_EQ(keyframe_decision(r, motion(0.31, 0.0), 100), KeyframeReason::kFewTracked);
  EXPECT_EQ(keyframe_decision(r, motion(0.0, 3.1), 100), KeyframeReason::kFewTracked);
  // Critically few: a keyframe whatever the motion.
  EXPECT_EQ(keyframe_decision(r, motion(0.0, 0.0), 39), KeyframeReason::kFewTracked);
}

TEST(KeyframeRules, ValidatedClampsToTheDesignRanges) {
  KeyframeRules r;
  r.max_translation_m = 5.0;
  r.min_translation_m = 0.05;
  r.max_rotation_rad = 45.0 * kDeg;
  r.min_rotation_rad = 0.5 * kDeg;
  const KeyframeRules v = r.validated();
  EXPECT_DOUBLE_EQ(v.max_translation_m, 2.0);
  EXPECT_DOUBLE_EQ(v.min_translation_m, 0.3);
  EXPECT_NEAR(v.max_rotation_rad, 20.0 * kDeg, 1e-12);
  EXPECT_NEAR(v.min_rotation_rad, 3.0 * kDeg, 1e-12);
  EXPECT_EQ(keyframe_decision(v, motion(2.0, 0.0), 500), KeyframeReason::kTranslation);
  EXPECT_EQ(keyframe_decision(v, motion(1.9, 19.0), 500), KeyframeReason::kNone);
}

TEST(KeyframeRules, WhileLostByDeadReckonedMotionOrOnceTheViewIsBack) {
  const KeyframeRules r = KeyframeRules{}.validated();  // 1.0 / 0.3 m, 10 / 3 deg
  constexpr int kMin = 20;                              // VO's lost threshold
  // Dark (no landmarks): only the max translation / rotation.
  EXPECT_EQ(lost_keyframe_decision(r, motion(0.99, 9.9), 0, 0, kMin), KeyframeReason::kNone);
  EXPECT_EQ(lost_keyframe_decision(r, motion(1.0, 0.0), 0, 0, kMin), KeyframeReason::kLost);
  EXPECT_EQ(lost_keyframe_decision(r, motion(0.0, -10.1), 5, 300, kMin), KeyframeReason::kLost);
  // A trackable frame: at once when the reference cannot be tracked ...
  EXPECT_EQ(lost_keyframe_decision(r, motion(0.0, 0.0), 300, 5, kMin), KeyframeReason::kLost);
  // ... else after the minimum motion.
  EXPECT_EQ(lost_keyframe_decision(r, motion(0.1, 1.0), 300, 300, kMin), KeyframeReason::kNone);
  EXPECT_EQ(lost_keyframe_decision(r, motion(0.31, 0.0), 300, 300, kMin), KeyframeReason::kLost);
  EXPECT_EQ(lost_keyframe_decision(r, motion(0.0, 3.1), 300, 300, kMin), KeyframeReason::kLost);
}

}  // namespace
}  // namespace relazy::vision
