#pragma once
// When does the VO start a new keyframe (a new map vertex during teach)?
//
// Input: T_ck, the current frame relative to the last keyframe, and how many of that keyframe's
// landmarks the current frame tracked (RANSAC + refinement inliers). A keyframe is made when
//   - the camera moved at least max_translation_m (0.3-2 m), or
//   - it turned at least max_rotation_rad (3-20 degrees), or
//   - fewer than min_tracked landmarks are still tracked AND it moved at least
//     min_translation_m (0.3 m) or turned min_rotation_rad (3 degrees): keyframes stay at least
//     that far apart while tracking holds, so a slow or stopped robot does not flood the map, or
//   - fewer than critical_tracked landmarks are tracked, whatever the motion: the next frame
//     would lose the keyframe altogether.
// While tracking is lost (lost_keyframe_decision) the motion is dead-reckoned, and a keyframe is
// made when
//   - it moved max_translation_m or turned max_rotation_rad (a dark stretch gets vertices at the
//     usual spacing, not one per frame), or
//   - the current frame has enough landmarks to be tracked against (min_landmarks, VO's lost
//     threshold) and the reference has not, or it moved min_translation_m / min_rotation_rad:
//     once the view is back, the next frames can track again.
// validated() clamps the thresholds into the ranges above.
#include <Eigen/Core>

namespace relazy::vision {

// kRequested: the caller asked for one (VisualOdometry::request_keyframe: a repeat that must
// localize a robot standing still).
enum class KeyframeReason {
  kNone,
  kFirst,
  kTranslation,
  kRotation,
  kFewTracked,
  kLost,
  kRequested
};

const char* to_string(KeyframeReason r);

struct KeyframeRules {
  double max_translation_m = 1.0;
  double max_rotation_rad = 10.0 * 3.14159265358979323846 / 180.0;
  double min_translation_m = 0.3;
  double min_rotation_rad = 3.0 * 3.14159265358979323846 / 180.0;
  int min_tracked = 150;
  int critical_tracked = 40;

  KeyframeRules validated() const;
};

KeyframeReason keyframe_decision(const KeyframeRules& rules, const Eigen::Matrix4d& T_ck,
                                 int tracked);
// kLost or kNone. landmarks: the current frame's stereo landmarks; reference_landmarks: the
// reference keyframe's.
KeyframeReason lost_keyframe_decision(const KeyframeRules& rules, const Eigen::Matrix4d& T_ck,
                                      int landmarks, int reference_landmarks, int min_landmarks);

}  // namespace relazy::vision
