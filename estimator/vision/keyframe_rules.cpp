#include "estimator/vision/keyframe_rules.hpp"

#include <algorithm>
#include <cmath>

namespace relazy::vision {

const char* to_string(KeyframeReason r) {
  switch (r) {
    case KeyframeReason::kNone:
      return "none";
    case KeyframeReason::kFirst:
      return "first";
    case KeyframeReason::kTranslation:
      return "translation";
    case KeyframeReason::kRotation:
      return "rotation";
    case KeyframeReason::kFewTracked:
      return "few-tracked";
    case KeyframeReason::kLost:
      return "lost";
    case KeyframeReason::kRequested:
      return "requested";
  }
  return "?";
}

KeyframeRules KeyframeRules::validated() const {
  constexpr double kDeg = 3.14159265358979323846 / 180.0;
  KeyframeRules r = *this;
  r.min_translation_m = std::clamp(r.min_translation_m, 0.3, 2.0);
  r.max_translation_m = std::clamp(r.max_translation_m, r.min_translation_m, 2.0);
  r.min_rotation_rad = std::clamp(r.min_rotation_rad, 3.0 * kDeg, 20.0 * kDeg);
  r.max_rotation_rad = std::clamp(r.max_rotation_rad, r.min_rotation_rad, 20.0 * kDeg);
  r.critical_tracked = std::max(r.critical_tracked, 3);
  r.min_tracked = std::max(r.min_tracked, r.critical_tracked);
  return r;
}

KeyframeReason keyframe_decision(const KeyframeRules& rules, const Eigen::Matrix4d& T_ck,
                                 int tracked) {
  // The translation of the current frame seen from the keyframe (|r_kc| = |r_ck|).
  const double translation = T_ck.topRightCorner<3, 1>().norm();
  const double c = std::clamp((T_ck.topLeftCorner<3, 3>().trace() - 1.0) * 0.5, -1.0, 1.0);
  const double rotation = std::acos(c);
  if (translation >= rules.max_translation_m) return KeyframeReason::kTranslation;
  if (rotation >= rules.max_rotation_rad) return KeyframeReason::kRotation;
  if (tracked < rules.critical_tracked) return KeyframeReason::kFewTracked;
  if (tracked < rules.min_tracked &&
      (translation >= rules.min_translation_m || rotation >= rules.min_rotation_rad)) {
    return KeyframeReason::kFewTracked;
  }
  return KeyframeReason::kNone;
}

KeyframeReason lost_keyframe_decision(const KeyframeRules& rules, const Eigen::Matrix4d& T_ck,
                                      int landmarks, int reference_landmarks, int min_landmarks) {
  const double translation = T_ck.topRightCorner<3, 1>().norm();
  const double c = std::clamp((T_ck.topLeftCorner<3, 3>().trace() - 1.0) * 0.5, -1.0, 1.0);
  const double rotation = std::acos(c);
  if (translation >= rules.max_translation_m || rotation >= rules.max_rotation_rad)
    return KeyframeReason::kLost;
  if (landmarks >= min_landmarks &&
      (reference_landmarks < min_landmarks || translation >= rules.min_translation_m ||
       rotation >= rules.min_rotation_rad))
    return KeyframeReason::kLost;
  return KeyframeReason::kNone;
}

}  // namespace relazy::vision
